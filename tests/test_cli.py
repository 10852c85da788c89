"""The porolines command, case files and result files."""

import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

import porolines
from porolines import cli, results
from porolines.casefile import load_case

from helpers import CASES, run


@pytest.mark.parametrize("name", sorted(p.name for p in CASES.glob("*.yaml")))
def test_every_shipped_case_validates_and_runs(workdir, capsys, name):
    status, out, err = run(capsys, "validate", workdir / name)
    assert status == 0 and "valid" in out, err
    status, out, err = run(capsys, "run", workdir / name)
    assert status == 0, err
    result = workdir / name.replace(".yaml", ".h5")
    sol, attrs = results.read(result)
    assert attrs["completed"] and attrs["case"] == (workdir / name).read_text()
    size = sol.size_name  # the cavity's area, or its volume in a spherical cell
    assert sol.units("time") == "s" and sol.units(size) == ("m^2" if size == "cavity area" else "m^3")
    plot = "_area.png" if size == "cavity area" else "_volume.png"
    if sol.kinematics.piston:  # its position, approaching its rest under each load
        plot, size = "_position.png", "cavity radius"
    assert (workdir / name.replace(".yaml", plot)).stat().st_size > 10_000
    # the run ends each injection (or load) near the semi-analytic steady area
    steady = attrs["steady"]
    key = size.replace(" ", "_")
    assert steady[key].shape == steady["alpha"].shape
    if steady[key].size:  # a piston moved at held velocities has no rest state to approach
        assert sol[size].max() <= steady[key].max() * (1 + 1e-6)


def test_q16_run_writes_the_documented_layout(workdir, capsys):
    before = set(workdir.iterdir())
    status, out, _ = run(capsys, "run", workdir / "q16.yaml")
    assert status == 0
    wrote = out.splitlines()[-1]
    assert wrote.startswith("  wrote ")  # every file the run made, by name
    assert sorted(wrote[len("  wrote "):].split(", ")) == sorted(map(str, set(workdir.iterdir()) - before))
    assert "alpha = 0.003991" in out and "beta = 5" in out and "T_pe = 1.5 s" in out
    with h5py.File(workdir / "q16.h5") as f:
        T = f["time"].shape[0]
        for name, units in [("time", "s"), ("cavity_radius", "m"), ("cavity_area", "m^2"),
                            ("injection_pressure", "1"), ("phase", "1"), ("state/y", "1"),
                            ("state/area_rate", "1"), ("state/alpha", "1"),
                            ("steady/cavity_area", "m^2"), ("phases/start", "s"),
                            ("r", "m"), ("r_faces", "m"), ("porosity_change", "1"),
                            ("porosity", "1"), ("stress", "1"), ("pressure", "1"),
                            ("displacement", "m"), ("solid_velocity", "m/s")]:
            assert f[name].attrs["units"] == units, name
        assert f["state/y"].shape == (T, 801) and f["grid/xi_faces"].shape == (401,)
        assert f["stress"].shape == (T, 400) and f["r_faces"].shape == (T, 401)
        assert f["stress"].dtype == np.float32 and f["stress"].compression == "gzip"
        assert "cavity" not in f and "state/kappa" not in f and "state/branch" not in f
        assert f["state/y"].chunks is not None and f["state/y"].compression == "gzip"
        assert list(f["phase"].attrs["names"].astype(str))[:2] == ["injection 1", "relaxation 1"]
        assert f.attrs["T_pe"] == pytest.approx(1.5, rel=1e-4)
        assert f.attrs["beta"] == pytest.approx(5.0, rel=1e-4)
        assert f.attrs["stats_steps"] > 10 and f.attrs["porolines_version"] == porolines.__version__
        # 135 s of injection reaches the steady area to 0.5 %
        assert f["cavity_area"][()].max() == pytest.approx(f["steady/cavity_area"][0], rel=5e-3)
    # measured 11.5 MB: 4.6 MB without the fields (float32; 21.4 MB with them as float64)
    assert (workdir / "q16.h5").stat().st_size <= 12e6


def test_result_file_round_trips_bit_for_bit(workdir, capsys):
    case = load_case(workdir / "q16.yaml", ["schedule.cycles=1", "numerics.cells=50"])
    sol = porolines.solve(case)
    path = results.write(workdir / "x.h5", sol, porolines.Simulation(case))
    back, attrs = results.read(path)
    assert back.names == sol.names
    for name in sol.names:
        np.testing.assert_array_equal(back[name], sol[name])
        assert back.units(name) == sol.units(name)
    np.testing.assert_array_equal(back.phase, sol.phase)
    assert back.phase_names == sol.phase_names and back.completed


def test_set_overrides_with_units(workdir, capsys):
    status, out, _ = run(capsys, "validate", workdir / "q16.yaml", "--set",
                         "schedule.phases.0.rate=8 mL/min")
    assert status == 0 and "alpha = 0.001995" in out


def test_steady_json_has_the_documented_shape(workdir, capsys):
    status, out, _ = run(capsys, "steady", workdir / "rates.yaml", "--json")
    report = json.loads(out)
    assert status == 0 and report["units"] == "SI" and len(report["phases"]) == 7
    first = report["phases"][0]
    assert first["rate_m3_s"] == pytest.approx(4e-6 / 60)
    assert first["cavity_area_m2"] == pytest.approx(np.pi * first["cavity_radius_m"] ** 2)
    areas = [p["cavity_area_m2"] for p in report["phases"]]
    assert np.all(np.diff(areas) > 0) and report["alpha"][3] == pytest.approx(0.003991, rel=1e-3)


def test_existing_result_is_kept_without_force(workdir, capsys):
    target = workdir / "q16.h5"
    target.write_text("precious")
    status, _, err = run(capsys, "run", workdir / "q16.yaml")
    assert status == 2 and "--force" in err and target.read_text() == "precious"


def test_failed_run_keeps_partial_result_under_an_unmistakable_name(workdir, capsys):
    plugin = workdir / "fragile.py"
    plugin.write_text(
        "import numpy as np\nimport porolines\n"
        "class Fragile(porolines.StressLaw):\n"
        "    name = 'fragile'\n"
        "    rate_dependent = True\n"
        "    def elastic(self, phi):\n"
        "        return phi * np.sqrt(np.abs(phi))\n"
        "    def viscous(self, phi, rate):\n"
        "        return np.where(phi < -0.01, np.inf, self.beta * rate)\n"
        "@porolines.hookimpl\n"
        "def porolines_register_laws(register):\n"
        "    register(Fragile)\n")
    data = yaml.safe_load((workdir / "q16.yaml").read_text())
    data["plugins"] = ["fragile.py"]
    data["law"] = {"name": "fragile"}
    (workdir / "fragile.yaml").write_text(yaml.safe_dump(data))
    status, _, err = run(capsys, "run", workdir / "fragile.yaml")
    assert status == 1 and "fragile.partial.h5" in err and "fragile" in err
    assert not (workdir / "fragile.h5").exists()
    sol, attrs = results.read(workdir / "fragile.partial.h5")
    assert not attrs["completed"] and len(sol) > 1 and sol["time"][-1] > 0


BAD_INPUT = [
    ("cell: [1, 2\n", "line 2", None),
    ("q16 with extra\n", "fluid.colour: Extra inputs are not permitted", ("fluid", "colour", "blue")),
    ("missing gap\n", "cell: Value error, a cylindrical cell needs 'gap'", ("cell", "gap", None)),
    ("wrong type\n", "numerics.cells", ("numerics", "cells", "many")),
    ("wrong unit\n", "fluid.viscosity: Value error, '0.012 m' has dimension", ("fluid", "viscosity", "0.012 m")),
    ("no unit\n", "cell.gap: Value error, give units", ("cell", "gap", 1.44)),
    ("negative rate\n", "schedule.phases.0.rate", ("phase0", "rate", "-16 mL/min")),
    ("negative duration\n", "schedule.phases.0.duration", ("phase0", "duration", "-1 s")),
    ("port as large as cell\n", "port_radius must be smaller", ("cell", "port_radius", "105.25 mm")),
    ("porosity\n", "packing.porosity", ("packing", "porosity", 1.2)),
    ("zero cells\n", "numerics.cells", ("numerics", "cells", 0)),
    ("unknown law\n", "unknown stress law 'hertzz'", ("law", "name", "hertzz")),
    # pint alone reads these as 144 mm and 0 mL/min, and inf runs for ever
    ("decimal comma\n", "cell.gap: Value error, '1,44 mm' is not a quantity", ("cell", "gap", "1,44 mm")),
    ("thousands separator\n", "schedule.phases.0.rate: Value error, '1 000 mL/min' is not",
     ("phase0", "rate", "1 000 mL/min")),
    ("infinite duration\n", "schedule.phases.0.duration: Value error, 'inf s' is not",
     ("phase0", "duration", "inf s")),
    ("yes as a rate\n", "schedule.phases.0.rate: Value error, expected a quantity", ("phase0", "rate", True)),
]


@pytest.mark.parametrize("text, message, change", BAD_INPUT, ids=[b[0].strip() for b in BAD_INPUT])
def test_bad_input_is_one_line_per_problem_exit_2_nothing_written(workdir, capsys, text, message, change):
    path = workdir / "bad.yaml"
    if change is None:
        path.write_text(text)
    else:
        data = yaml.safe_load((workdir / "q16.yaml").read_text())
        section, key, value = change
        node = data["schedule"]["phases"][0] if section == "phase0" else data[section]
        if value is None:
            del node[key]
        else:
            node[key] = value
        path.write_text(yaml.safe_dump(data))
    before = set(workdir.iterdir())
    status, out, err = run(capsys, "run", path)
    assert status == 2
    assert message in err and str(path) in err
    assert all(line.startswith("porolines: ") for line in err.strip().splitlines())
    assert "Traceback" not in err
    assert set(workdir.iterdir()) == before


def test_console_script_has_help_and_version():
    exe = Path(sys.executable).parent / "porolines"
    for args in (["--version"], ["run", "--help"], ["steady", "--help"], ["plot", "--help"],
                 ["validate", "--help"], ["plugins", "--help"], ["compare", "--help"],
                 ["sweep", "--help"], ["fit", "--help"], ["export", "--help"]):
        done = subprocess.run([exe, *args], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0 and done.stdout.strip(), args


def test_plot_remakes_plots_and_rejects_a_corrupt_file(workdir, capsys):
    assert run(capsys, "run", workdir / "q16.yaml", "--set", "schedule.cycles=1")[0] == 0
    (workdir / "q16_area.png").unlink()
    status, out, _ = run(capsys, "plot", workdir / "q16.h5")
    assert status == 0 and (workdir / "q16_area.png").exists()
    corrupt = workdir / "corrupt.h5"
    corrupt.write_bytes((workdir / "q16.h5").read_bytes()[:5000])
    status, _, err = run(capsys, "plot", corrupt)
    assert status == 2 and "corrupt.h5" in err and "Traceback" not in err


def test_plugins_lists_every_law_with_origin_and_parameters(capsys):
    status, out, _ = run(capsys, "plugins")
    assert status == 0
    for name in ("hertz", "linear", "kelvin-voigt", "hysteretic", "constant", "kozeny-carman"):
        assert f"  {name}  [built-in]" in out
    assert "unloading: default 1.0  Unloading over loading viscosity" in out
    assert "elastic: default 'hertz'" in out
    assert "sigma_ref: default 1.0  Stress at which the viscosity has grown" in out
    # a description is its docstring's whole first paragraph, on one line
    assert ("  kozeny-carman  [built-in]  k / k0 = [phi_f^3 / (1 - phi_f)^2] / [phi_f0^3 / "
            "(1 - phi_f0)^2], phi_f = phi_f0 + (1 - phi_f0) phi the porosity. Needs the "
            "packing's porosity.\n") in out
    assert not any(line.rstrip().endswith(",") for line in out.splitlines())


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_interrupted_run_leaves_a_readable_partial_result(workdir, signame):
    import signal
    import time

    exe = Path(sys.executable).parent / "porolines"
    proc = subprocess.Popen([exe, "run", workdir / "q16.yaml", "--set", "schedule.cycles=30",
                             "--set", "numerics.cells=800"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert "alpha" in proc.stdout.readline()  # the solve has begun
    time.sleep(1.5)
    proc.send_signal(getattr(signal, signame))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert re.match(r"porolines: interrupted at t = [0-9.]+ s in phase '(injection|relaxation) [0-9]+'\n", err), err
    assert "q16.partial.h5" in err and "Traceback" not in err and "failed" not in err
    assert "--set schedule.cycles=30 --set numerics.cells=800 -o " in err  # the restart hint
    assert not (workdir / "q16.h5").exists()
    sol, attrs = results.read(workdir / "q16.partial.h5")
    assert not attrs["completed"] and 0 < sol["time"][-1] < 30 * 270


def test_traceback_only_when_asked(workdir, capsys):
    bad = workdir / "bad.yaml"
    bad.write_text("law: {name: nope}\nschedule: {phases: [{rate: 0.004, duration: 1}]}\n"
                   "dimensionless: {a0: 0.01}\n")
    status, _, err = run(capsys, "validate", bad)
    assert status == 2 and "unknown stress law 'nope'" in err
    from porolines.casefile import CaseError
    with pytest.raises(CaseError):
        cli.main(["--traceback", "validate", str(bad)])


def test_more_bad_input_is_reported_not_raised(workdir, capsys):
    status, _, err = run(capsys, "validate", workdir / "q16.yaml", "--set", "numerics.cells=[1")
    assert status == 2 and "--set numerics.cells" in err
    binary = workdir / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00bad")
    status, _, err = run(capsys, "validate", binary)
    assert status == 2 and "not a text" in err
    status, _, err = run(capsys, "run", workdir / "q16.yaml", "-o", workdir, "--force")
    assert status == 2 and "is a folder" in err


def test_result_names_must_be_h5_files_not_folders_or_the_case(workdir, capsys):
    for option, message in ((".", "is a folder"), ("sub/", "is a folder"),
                            (str(workdir / "q16.yaml"), "name ending in .h5"),
                            ("/proc/q16.h5", "cannot write there")):  # before solving
        status, _, err = run(capsys, "run", workdir / "q16.yaml", "-o", option, "--force")
        assert status == 2 and message in err, option
    assert (workdir / "q16.yaml").read_text().startswith("#")  # the case file is intact


def test_run_whose_only_phase_has_ended_at_its_start(workdir):
    """Relaxing at rest until steady: one output, no IDA step. (scikit-sundae
    1.2.0 crashed freeing an initialised, never stepped sparse IDA.)"""
    case = workdir / "rest.yaml"
    case.write_text("dimensionless: {a0: 0.0119}\nlaw: {name: hertz}\n"
                    "schedule: {phases: [{rate: 0, until: [steady]}]}\nnumerics: {cells: 50}\n")
    exe = Path(sys.executable).parent / "porolines"
    done = subprocess.run([exe, "run", case], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    sol, attrs = results.read(workdir / "rest.h5")
    assert attrs["completed"] and len(sol) == 1 and sol.stats["steps"] == 0


def test_result_without_outputs_is_a_clear_error(workdir, capsys):
    sim = porolines.Simulation(load_case(workdir / "q16.yaml"))
    empty = results.ResultWriter(workdir / "empty.h5", sim).finish(False, {})
    status, _, err = run(capsys, "plot", empty)
    assert status == 2 and "holds no outputs" in err


def test_steady_json_has_one_entry_per_distinct_rate(tmp_path, capsys):
    path = tmp_path / "repeat.yaml"
    path.write_text("dimensionless: {a0: 0.0119}\nlaw: {name: hertz}\nschedule: {phases: ["
                    "{name: a, rate: 0.004, duration: 1}, {name: b, rate: 0.004, duration: 1}, "
                    "{name: c, rate: 0.002, duration: 1}]}\n")
    status, out, _ = run(capsys, "steady", path, "--json")
    phases = json.loads(out)["phases"]
    assert [(p["name"], p["alpha"]) for p in phases] == [("a", 0.004), ("c", 0.002)]


def test_law_problems_name_their_case_section(workdir, capsys):
    data = yaml.safe_load((workdir / "q16.yaml").read_text())
    for section, change, message in (
            ("permeability", {"permeability": {"name": "kozeny-carman", "parameters": {"exp": 3}}},
             "exp: Extra inputs"),
            ("plugins", {"plugins": ["missing.py"]}, "missing.py does not exist"),
            ("law", {"law": {"name": "hysteretic", "parameters": {"unloading": "wide"}}}, "unloading")):
        (workdir / "bad.yaml").write_text(yaml.safe_dump({**data, **change}))
        status, _, err = run(capsys, "validate", workdir / "bad.yaml")
        assert status == 2 and f"bad.yaml: {section}: " in err and message in err, err


def test_steady_warns_as_validate_does(workdir, capsys):
    status, out, err = run(capsys, "steady", workdir / "q16.yaml", "--set",
                           "schedule.phases.0.rate=100000 mL/min")
    assert status == 0 and "zero porosity" in err
    status, out, err = run(capsys, "steady", workdir / "q16.yaml", "--set", "schedule.phases.0.rate=0 mL/min")
    assert status == 0 and "no phase injects" in err and not out.strip()


def test_misspelt_fields_get_a_suggestion_and_their_line(workdir, capsys):
    """outer_raduis -> outer_radius, on the line it is written; the
    'Field required' that only the misspelling causes is not repeated; a
    misspelt law parameter and law name get a suggestion too."""
    text = (workdir / "q16.yaml").read_text()
    lines = text.splitlines()
    line = next(k for k, s in enumerate(lines, 1) if "outer_radius" in s)
    (workdir / "bad.yaml").write_text(text.replace("outer_radius", "outer_raduis")
                                      .replace("rtol:", "rtoll:"))
    status, out, err = run(capsys, "validate", workdir / "bad.yaml")
    assert status == 2 and out == ""
    rtol_line = next(k for k, s in enumerate(lines, 1) if "rtol:" in s)
    assert err.splitlines() == [
        f"porolines: {workdir / 'bad.yaml'}: line {line}: cell.outer_raduis: Extra inputs are "
        "not permitted (did you mean 'outer_radius'?)",
        f"porolines: {workdir / 'bad.yaml'}: line {rtol_line}: numerics.rtoll: Extra inputs are "
        "not permitted (did you mean 'rtol'?)"]
    status, _, err = run(capsys, "validate", workdir / "q16.yaml", "--set",
                         "law.parameters.elastik=linear")
    assert status == 2 and "elastik: Extra inputs are not permitted (did you mean 'elastic'?)" in err
    status, _, err = run(capsys, "validate", workdir / "q16.yaml", "--set", "law.name=kelvin-vogt")
    assert status == 2 and "unknown stress law 'kelvin-vogt' (did you mean 'kelvin-voigt'?)" in err



def test_a_parameter_of_another_law_names_the_laws_that_have_it(workdir, capsys):
    """Kelvin-Voigt has no 'unloading': the message names the law that has
    it and the field that chooses it, from --set and from --vary alike; a
    parameter no registered law (or, for the spring, no elastic law) has
    gets no such suggestion."""
    hint = "unloading: Extra inputs are not permitted (a parameter of law 'hysteretic': " \
           "give law.name=hysteretic)"
    status, out, err = run(capsys, "validate", workdir / "q16.yaml", "--set",
                           "law.parameters.unloading=0.2")
    assert status == 2 and out == "" and err.count("\n") == 1 and hint in err, err
    status, _, err = run(capsys, "compare", workdir / "q16.yaml", "--vary",
                         "law.parameters.unloading=0.2,0.5", "-o", workdir / "study")
    assert status == 2 and hint in err and not (workdir / "study").exists(), err
    status, _, err = run(capsys, "validate", workdir / "q16.yaml", "--set",
                         "law.name=linear", "--set", "packing.etak=0 Pa*s*m^2",
                         "--set", "law.parameters.elastic=hertz")
    assert status == 2 and ("elastic: Extra inputs are not permitted (a parameter of the laws "
                            "'hysteretic', 'kelvin-voigt', 'stress-dependent': give law.name "
                            "one of them)") in err, err
    for key in ("law.parameters.colour", "law.parameters.elastic_parameters.unloading"):
        status, _, err = run(capsys, "validate", workdir / "q16.yaml", "--set", f"{key}=0.5")
        name = key.rpartition(".")[2]  # a spring is elastic: no viscous law is suggested
        assert status == 2 and err.rstrip().endswith(f"{name}: Extra inputs are not permitted"), err


def test_plugins_of_a_case_are_listed_with_their_file(workdir, capsys, fresh_plugins):
    """porolines plugins CASE loads the case's single-file plugins (without
    validating the rest of it) and lists their laws with the file they come from."""
    docs = Path(__file__).resolve().parent.parent / "docs"
    shutil.copy(docs / "capped_hertz.py", workdir)
    (workdir / "capped.yaml").write_text("dimensionless: {a0: 0.01}\nplugins: [capped_hertz.py]\n"
                                         "law: {name: capped-hertz, parameters: {cap: -1}}\n"
                                         "schedule: {phases: [{rate: 0.004, duration: 1}]}\n")
    status, out, _ = run(capsys, "plugins")
    assert status == 0 and "capped-hertz" not in out
    status, out, _ = run(capsys, "plugins", workdir / "capped.yaml")
    file = workdir / "capped_hertz.py"
    assert status == 0 and f"  capped-hertz  [file {file}]  f(phi) = c tanh" in out
    assert out.splitlines()[-1] == f"{workdir / 'capped.yaml'} loads: {file}"
    status, out, _ = run(capsys, "plugins", workdir / "q16.yaml")
    assert status == 0 and out.endswith("q16.yaml loads: no single-file plugins\n")
    (workdir / "missing.yaml").write_text("plugins: [nowhere.py]\n")
    status, _, err = run(capsys, "plugins", workdir / "missing.yaml")
    assert status == 2 and "missing.yaml: plugins: plugin file" in err and "does not exist" in err


@pytest.mark.parametrize("command", [["plugins"], ["steady", "cases/q16.yaml"]])
def test_a_closed_pipe_exits_quietly(command):
    """Output to a pipe nobody reads (porolines plugins | head -1, with head
    gone): no message, the status of a tool killed by SIGPIPE."""
    read, write = os.pipe()
    os.close(read)  # every write fails with EPIPE, however small the output
    root = Path(__file__).resolve().parent.parent
    done = subprocess.run([Path(sys.executable).parent / "porolines", *command], stdout=write,
                          stderr=subprocess.PIPE, text=True, cwd=root, timeout=120,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    os.close(write)
    assert done.returncode == 141 and done.stderr == ""


def test_a_problem_from_an_override_names_the_override_not_a_line(workdir, capsys):
    status, _, err = run(capsys, "validate", workdir / "q16.yaml", "--set", "packing.Kk=3 m",
                         "--set", "numerics.cels=8")
    assert status == 2
    kk, cells = err.splitlines()
    assert kk.startswith(f"porolines: {workdir / 'q16.yaml'}: --set packing.Kk: Value error, "
                         "'3 m' has dimension")
    assert cells == (f"porolines: {workdir / 'q16.yaml'}: --set numerics.cels: Extra inputs are "
                     "not permitted (did you mean 'cells'?)")


def test_run_summary_gives_phase_times_in_seconds_or_pe_times(workdir, capsys):
    """Each phase's line reads '0 to 10 T_pe' in a dimensionless case (not
    the stored unit '1') and in seconds in a physical one."""
    case = workdir / "d.yaml"
    case.write_text("dimensionless: {a0: 0.05, beta: 5}\nschedule: {phases: "
                    "[{rate: 0.004, duration: 10}, {rate: 0, duration: 5}]}\n"
                    "numerics: {cells: 30, output_interval: 1}\n")
    status, out, err = run(capsys, "run", case)
    assert status == 0, err
    assert "  injection: 0 to 10 T_pe, ended by duration" in out
    assert "  relaxation: 10 to 15 T_pe, ended by duration" in out
    (workdir / "p.yaml").write_text((workdir / "q16.yaml").read_text()
                                    .replace("cycles: 3", "cycles: 1").replace("cells: 400", "cells: 40"))
    status, out, err = run(capsys, "run", workdir / "p.yaml")
    assert status == 0, err
    assert "  injection: 0 to 135 s, ended by duration" in out


def test_run_summary_says_each_symbol_once_and_tells_like_named_phases_apart(workdir, capsys):
    """rates.yaml: seven unnamed phases, all 'injection', each with its rate;
    'alpha = ' once; the wall time says what it covers."""
    status, out, err = run(capsys, "run", workdir / "rates.yaml", "--set", "numerics.cells=40")
    assert status == 0, err
    first = out.splitlines()[0]
    assert first.count("alpha = ") == 1 and "alpha = 0.0009977, 0.001995, 0.002993," in first
    assert [line.split(":")[0] for line in out.splitlines() if "ended by" in line] == [
        f"  injection at {q} mL/min" for q in (4, 8, 12, 16, 20, 24, 28)]
    timing, = [line for line in out.splitlines() if "wall time" in line]
    assert re.fullmatch(r"  wall time: solve and result file \d+\.\d\d s \(\d+ steps\), "
                        r"plots \d+\.\d\d s; start-up and checks not counted", timing)
    status, out, err = run(capsys, "run", workdir / "pressure.yaml", "--set",
                           "numerics.cells=40", "--no-plots", "--force")
    assert status == 0 and "P = 14 Pa; alpha = 0; beta" in out and "plots" not in out
    assert "  injection: 0 to 135 s" in out  # a name no other phase has stands alone


def test_run_without_plots_writes_the_result_only(workdir, capsys):
    """--no-plots writes the HDF5 file alone (and never imports matplotlib's
    plotting); porolines plot makes the plots from it afterwards."""
    (workdir / "p.yaml").write_text((workdir / "q16.yaml").read_text()
                                    .replace("cycles: 3", "cycles: 1").replace("cells: 400", "cells: 40"))
    status, out, err = run(capsys, "run", workdir / "p.yaml", "--no-plots")
    assert status == 0, err
    assert out.strip().endswith(f"wrote {workdir / 'p.h5'}")
    assert not list(workdir.glob("p_*.png"))
    status, out, err = run(capsys, "plot", workdir / "p.h5")
    assert status == 0 and (workdir / "p_area.png").exists(), err


def test_the_restart_hint_repeats_the_run_it_continues():
    """The command printed after an interrupt continues that run: the same
    case, --set values (quoted), result file and --force."""
    import shlex

    from porolines import cli

    args = cli.parser().parse_args(["run", "my case.yaml", "--set", "schedule.phases.0.rate=8 mL/min",
                                    "--set", "numerics.cells=800", "-o", "out/r.h5", "--force"])
    hint = cli._restart_command(args, Path("out/r.h5"), Path("out/r.partial.h5"))
    again = cli.parser().parse_args(shlex.split(hint)[1:])
    assert (again.case, again.set, again.output, again.force, again.restart) == (
        "my case.yaml", ["schedule.phases.0.rate=8 mL/min", "numerics.cells=800"], "out/r.h5",
        True, "out/r.partial.h5")


def test_every_command_returns_an_exit_code_the_readme_gives(workdir, capsys):
    """main returns an ExitCode, never a bare int: the README's 0 done, 1
    failed, 2 bad input, 130 interrupted, 141 reader gone."""
    assert {code.name: int(code) for code in cli.ExitCode} == {
        "OK": 0, "FAILED": 1, "BAD_INPUT": 2, "INTERRUPTED": 130, "BROKEN_PIPE": 141}
    assert run(capsys, "validate", workdir / "q16.yaml")[0] is cli.ExitCode.OK
    assert run(capsys, "validate", workdir / "q16.yaml", "--set", "law.name=nope")[0] \
        is cli.ExitCode.BAD_INPUT


@pytest.mark.parametrize("words", [["compare", "--help"], ["--help"]])
def test_help_says_90_percent_once(capsys, words):
    with pytest.raises(SystemExit):
        run(capsys, *words)
    out = capsys.readouterr().out
    assert "%%" not in out and "90 % closure" in " ".join(out.split())


class _Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self):
        return True


def test_a_run_on_a_terminal_says_what_its_start_may_cost(workdir, monkeypatch):
    """On a terminal, before its first progress line, a run says that the
    first run after an install compiles (25-30 s of silence otherwise); the
    first progress line takes that line's place, and off a terminal
    nothing of it is written."""
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    status = cli.main(["run", str(workdir / "q16.yaml"), "--no-plots", "--set",
                       "schedule.cycles=1", "--set", "numerics.cells=40"])
    assert status == 0
    shown = terminal.getvalue().split("\r\033[K  ")
    assert shown[1] == cli.FIRST_RUN  # first, and alone on its line
    assert "first run after an install compiles" in shown[1] and len(shown[1]) < 76
    assert shown[2].startswith("injection")  # in its place: nothing between
    assert terminal.getvalue().endswith("\n")
    quiet = io.StringIO()
    monkeypatch.setattr(sys, "stderr", quiet)
    assert cli.main(["run", str(workdir / "q16.yaml"), "--no-plots", "--force", "--set",
                     "schedule.cycles=1", "--set", "numerics.cells=40"]) == 0
    assert quiet.getvalue() == ""
