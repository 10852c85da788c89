"""porolines compare and sweep."""

import csv

import numpy as np
import pytest

from porolines import results, studies

from helpers import run


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_compare_unloading_viscosities(workdir, capsys):
    """Lower unloading viscosity: same largest area, faster relaxation."""
    files = [workdir / f"relaxation_unloading_{u}.yaml" for u in ("1.0", "0.5", "0.2")]
    status, out, err = run(capsys, "compare", *files, "-o", workdir / "cmp", "--workers", "2")
    assert status == 0, err
    rows = read_csv(workdir / "cmp" / "compare.csv")
    assert [r["run"] for r in rows] == [f.stem for f in files]
    largest = [float(r["largest_area [mm^2]"]) for r in rows]
    half = [float(r["half_time [s]"]) for r in rows]
    assert np.ptp(largest) < 1e-3 * largest[0]
    assert half[0] > half[1] > half[2] and half[2] < 0.5 * half[0]
    # each run's result equals a serial run of the same case, bit for bit
    sol, attrs = results.read(workdir / "cmp" / "relaxation_unloading_0.2.h5")
    import porolines
    from porolines.casefile import load_case

    serial = porolines.solve(load_case(files[2]))
    np.testing.assert_array_equal(sol["cavity area"], serial["cavity area"])
    # and it holds the steady block a run's file holds (for porolines plot's profiles)
    ss = porolines.steady_states(load_case(files[2]))[0]
    assert attrs["steady"]["cavity_radius"][0] == pytest.approx(ss.cavity_radius * 0.10525, rel=1e-12)
    assert (workdir / "cmp" / "compare.png").stat().st_size > 10_000


def test_sweep_rate_gives_steady_area_against_q(workdir, capsys):
    status, out, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                           "schedule.phases.0.rate=4 mL/min,8 mL/min,16 mL/min",
                           "--set", "schedule.cycles=1", "--set", "numerics.cells=100",
                           "-o", workdir / "sw")
    assert status == 0, err
    rows = read_csv(workdir / "sw" / "sweep.csv")
    steady = [float(r["steady_area [mm^2]"]) for r in rows]
    largest = [float(r["largest_area [mm^2]"]) for r in rows]
    assert np.all(np.diff(steady) > 0)
    assert np.all(np.array(largest) <= np.array(steady) * 1.001)
    assert (workdir / "sw" / "sweep.png").exists()
    # an existing study is not overwritten without --force
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                         "schedule.phases.0.rate=4 mL/min", "-o", workdir / "sw")
    assert status == 2 and "--force" in err


def test_bad_variants_are_reported_before_any_run(workdir, capsys):
    out = workdir / "bad"
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                         "schedule.phases.0.rate=4 mL/min,4 m", "-o", out)
    assert status == 2 and "has dimension" in err and not out.exists()
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary", "nope.field=1,2", "-o", out)
    assert status == 2 and "nope" in err and not out.exists()


def test_a_failing_run_is_reported_and_the_others_finish(workdir, capsys):
    status, out, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                           "numerics.max_steps_per_output=3,5000", "--set", "schedule.cycles=1",
                           "--set", "numerics.cells=50", "-o", workdir / "sw")
    assert status == 1
    assert "run numerics.max_steps_per_output=3 failed" in err
    rows = read_csv(workdir / "sw" / "sweep.csv")
    assert rows[0]["completed"] == "False" and rows[1]["completed"] == "True"
    assert (workdir / "sw" / "numerics.max_steps_per_output=5000.h5").exists()


def test_studies_keep_every_result_and_refuse_to_overwrite(workdir, capsys):
    fast = ("--set", "schedule.cycles=1", "--set", "numerics.cells=40")
    rates = "schedule.phases.0.rate=8 mL/min,0.016 L/min"
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary", rates, *fast, "-o", workdir / "s")
    assert status == 0, err
    rows = read_csv(workdir / "s" / "sweep.csv")
    # the second run injects 0.016 L/min = 16 mL/min: a larger steady cavity than at 8
    assert float(rows[1]["steady_area [mm^2]"]) > float(rows[0]["steady_area [mm^2]"])
    # a compare of the same variants into the same folder would overwrite the sweep's runs
    status, _, err = run(capsys, "compare", workdir / "q16.yaml", "--vary", rates, *fast, "-o", workdir / "s")
    assert status == 2 and "rate=8_mL_min.h5 exists" in err
    status, _, err = run(capsys, "compare", workdir / "q16.yaml", workdir / "q16.yaml", *fast,
                         "-o", workdir / "two")
    assert status == 0 and (workdir / "two" / "q16.h5").exists() and (workdir / "two" / "q16-2.h5").exists()
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary", "law.name=kelvin-voigt,hysteretic",
                         "-o", workdir / "names")
    assert status == 2 and "sweep takes numbers" in err and not (workdir / "names").exists()
    (workdir / "dimless.yaml").write_text("dimensionless: {a0: 0.0119}\nlaw: {name: hertz}\n"
                                          "schedule: {phases: [{rate: 0.004, duration: 1}]}\n")
    status, _, err = run(capsys, "compare", workdir / "q16.yaml", workdir / "dimless.yaml",
                         "-o", workdir / "mixed")
    assert status == 2 and "not both" in err


def test_a_swept_field_is_named_as_people_name_it():
    assert studies.field_name("schedule.phases.0.rate") == "injection rate Q"
    assert studies.field_name("schedule.phases.2.pressure") == \
        "injection pressure P of schedule.phases.2"
    assert studies.field_name("packing.Kk") == "K k"
    assert studies.field_name("law.parameters.unloading") == "unloading / loading viscosity"
    assert studies.field_name("numerics.cells") == "numerics.cells"  # no other name


def test_sweep_axis_is_in_the_units_of_the_first_value():
    from porolines.studies import sweep_axis as _sweep_axis

    x, unit = _sweep_axis("c.yaml", "rate", ["8 mL/min", "0.016 L/min", "5e-7 m^3/s"])
    assert x == pytest.approx([8.0, 16.0, 30.0]) and unit == " [mL/min]"
    assert _sweep_axis("c.yaml", "gap", ["1.44mm", "2 mm"])[1] == " [mm]"


def test_runs_whose_files_would_clash_get_labels_of_their_own(workdir):
    from porolines.studies import file_stem, variants

    for name in ("a/q16.yaml", "b/q16.yaml", "q16-2.yaml", "x y.yaml", "x_y.yaml"):
        (workdir / name).parent.mkdir(exist_ok=True)
        (workdir / name).write_text((workdir / "q16.yaml").read_text())
    found = variants([workdir / n for n in ("a/q16.yaml", "b/q16.yaml", "q16-2.yaml", "x y.yaml",
                                            "x_y.yaml")], None, [])
    assert len({file_stem(v.label) for v in found}) == 5
    twice = variants([workdir / "q16.yaml"], "schedule.phases.0.rate=8 mL/min,8 mL/min", [])
    assert file_stem(twice[0].label) != file_stem(twice[1].label)


def test_sweep_on_a_dask_cluster_matches_the_local_pool(workdir, capsys):
    from dask.distributed import LocalCluster

    vary = ["--vary", "schedule.phases.0.rate=4 mL/min,16 mL/min", "--set", "schedule.cycles=1",
            "--set", "numerics.cells=100"]
    assert run(capsys, "sweep", workdir / "q16.yaml", *vary, "-o", workdir / "local")[0] == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        status, _, err = run(capsys, "sweep", workdir / "q16.yaml", *vary, "-o", workdir / "dask",
                             "--scheduler", cluster.scheduler_address)
    assert status == 0, err
    for name in ("schedule.phases.0.rate=4_mL_min.h5", "schedule.phases.0.rate=16_mL_min.h5"):
        local, _ = results.read(workdir / "local" / name)
        remote, _ = results.read(workdir / "dask" / name)
        np.testing.assert_array_equal(remote["cavity area"], local["cavity area"])
        np.testing.assert_array_equal(remote["porosity change"], local["porosity change"])


def test_a_rate_sweep_of_the_one_rate_case_reaches_each_steady_area(workdir, capsys,
                                                                   monkeypatch):
    """cases/rate_sweep.yaml (Fig. 2c): one run per rate, each held until
    steady, ends within 0.1 % of the semi-analytic steady area (measured
    0.06 % at 16 mL/min: the steady event stops at |da/dt| = 1e-6 b/T_pe);
    the CSV has the swept rate in its units, and no note (no half-time was
    due: nothing relaxes); the plot names the rate and starts at area 0."""
    from porolines import plots

    figures = []
    save = plots.save
    monkeypatch.setattr(plots, "save", lambda fig, path: figures.append(fig) or save(fig, path))
    status, out, err = run(capsys, "sweep", workdir / "rate_sweep.yaml", "--vary",
                           "schedule.phases.0.rate=4 mL/min,16 mL/min,28 mL/min",
                           "--set", "numerics.cells=100", "-o", workdir / "sw")
    assert status == 0, err
    rows = read_csv(workdir / "sw" / "sweep.csv")
    assert [float(r["schedule.phases.0.rate [mL/min]"]) for r in rows] == [4.0, 16.0, 28.0]
    steady = np.array([float(r["steady_area [mm^2]"]) for r in rows])
    final = np.array([float(r["final_area [mm^2]"]) for r in rows])
    assert final == pytest.approx([results.read(r["file"])[0]["cavity area"][-1] * 1e6
                                   for r in rows], rel=1e-12)
    np.testing.assert_allclose(final, steady, rtol=1e-3)
    assert np.all(final < steady)  # approached from below
    assert [float(r["largest_area [mm^2]"]) for r in rows] == pytest.approx(final, rel=1e-12)
    assert all("note" not in r for r in rows) and "note" not in out
    ax = figures[0].axes[0]
    assert ax.get_xlabel() == "injection rate Q [mL/min]" and ax.get_ylim()[0] == 0
    assert "nan" not in out and "nan" not in (workdir / "sw" / "sweep.csv").read_text()


def test_times_not_reached_are_explained_not_nan(workdir, capsys):
    """A relaxation too short to half close: empty cells, and a note with
    the relaxation's length, in the table and on the screen."""
    status, out, err = run(capsys, "compare", workdir / "q16.yaml", "--vary",
                           "schedule.phases.1.duration=10 s,135 s", "--set", "schedule.cycles=1",
                           "--set", "numerics.cells=100", "-o", workdir / "cmp")
    assert status == 0, err
    short, long = read_csv(workdir / "cmp" / "compare.csv")
    assert short["half_time [s]"] == "" and short["closure_90_time [s]"] == ""
    assert short["note"] == "not half-closed or 90 % closed within the 10 s of relaxation"
    assert float(long["half_time [s]"]) > 0 and long["note"] in ("", "not 90 % closed within "
                                                                 "the 135 s of relaxation")
    assert "nan" not in out.lower() and "within the 10 s of relaxation" in out
    folder = workdir / "cmp"
    assert out.splitlines()[-1] == "wrote " + ", ".join(map(str, [
        folder / "compare.csv", folder / "compare.png", folder / "schedule.phases.1.duration=10_s.h5",
        folder / "schedule.phases.1.duration=135_s.h5"]))
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["compare.csv", "compare.png", "schedule.phases.1.duration=10_s.h5",
         "schedule.phases.1.duration=135_s.h5"])


def test_an_invalid_vary_value_names_its_variant(workdir, capsys):
    status, out, err = run(capsys, "compare", workdir / "q16.yaml", "--vary",
                           "schedule.phases.0.rate=8 mL/min,fast,16 m", "-o", workdir / "bad")
    lines = err.splitlines()
    assert status == 2 and out == "" and len(lines) == 2
    assert lines[0].endswith("(variant schedule.phases.0.rate=fast)") and "'fast' is not a quantity" in lines[0]
    assert lines[0].startswith(f"porolines: {workdir / 'q16.yaml'}: --vary schedule.phases.0.rate: ")
    assert lines[1].endswith("(variant schedule.phases.0.rate=16 m)") and "has dimension" in lines[1]
    assert not (workdir / "bad").exists()


def test_compare_in_a_spherical_cell_reports_volumes_and_half_times(workdir, capsys):
    """The relaxation table in a spherical cell: the cavity's volume, the
    half-time at the volume half way back to the port's, found on a(t)
    through V = 4/3 pi a^3 (checked here against the stored volumes)."""
    status, out, err = run(capsys, "compare", workdir / "sphere.yaml", "--vary",
                           "law.parameters.elastic=hertz,linear", "--set", "numerics.cells=100",
                           "-o", workdir / "sph")
    assert status == 0, err
    rows = read_csv(workdir / "sph" / "compare.csv")
    assert {"largest_volume [mL]", "final_volume [mL]", "half_time [s]"} <= set(rows[0])
    for row in rows:
        sol, _ = results.read(row["file"])
        volume = sol["cavity volume"] * 1e6
        relax = sol.phase == 1
        t = sol["time"][relax]
        port = 4 / 3 * np.pi * 2.5**3 * 1e-3  # mL
        half = port + (volume[relax][0] - port) / 2
        t_half = float(row["half_time [s]"]) + t[0]
        i = np.searchsorted(t, t_half)  # the outputs on either side of the half-time
        assert volume[relax][i - 1] > half >= volume[relax][i]
        assert float(row["largest_volume [mL]"]) == pytest.approx(volume[sol.phase == 0].max())


def test_a_sweep_of_held_pressures_in_a_spherical_cell_reports_steady_volumes(workdir, capsys):
    """A sweep over the pressure held in a spherical cell: the steady volume
    column is the semi-analytic steady state under each pressure."""
    import yaml

    data = yaml.safe_load((workdir / "sphere.yaml").read_text())
    data["packing"] = {"porosity": 0.51, "bulk_modulus": "2 kPa", "permeability": "4.431e-8 m^2",
                       "etak": "1.5e-4 Pa*s*m^2"}
    data["schedule"] = {"phases": [{"pressure": "20 Pa", "duration": "20 s"}]}
    (workdir / "sp.yaml").write_text(yaml.safe_dump(data))
    status, out, err = run(capsys, "sweep", workdir / "sp.yaml", "--vary",
                           "schedule.phases.0.pressure=20 Pa,40 Pa", "--set", "numerics.cells=60",
                           "-o", workdir / "spsw")
    assert status == 0, err
    rows = read_csv(workdir / "spsw" / "sweep.csv")
    import porolines
    from porolines.casefile import load_case

    for row, pressure in zip(rows, ("20 Pa", "40 Pa")):
        case = load_case(workdir / "sp.yaml", [f"schedule.phases.0.pressure={pressure}"])
        expected = porolines.steady_states(case)[0].size * case.scales().volume * 1e6  # mL
        assert float(row["steady_volume [mL]"]) == pytest.approx(expected, rel=1e-12)
        assert float(row["final_volume [mL]"]) < float(row["steady_volume [mL]"])


def test_the_steady_column_is_that_of_the_first_injecting_phase(workdir, capsys):
    """A schedule that holds a pressure first and injects at a rate later:
    the sweep's steady area is the one under the pressure."""
    import porolines
    from porolines.casefile import load_case

    sets = ["schedule.phases.0.rate=null", "schedule.phases.0.pressure=10 Pa",
            "schedule.phases.1.rate=16 mL/min", "packing.Kk=null", "packing.bulk_modulus=2 kPa",
            "packing.permeability=4.431e-8 m^2", "schedule.cycles=1",
            "schedule.phases.0.duration=20 s", "schedule.phases.1.duration=20 s"]
    args = [a for s in sets for a in ("--set", s)]
    status, out, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary", "numerics.cells=50,60",
                           *args, "-o", workdir / "mix")
    assert status == 0, err
    case = load_case(workdir / "q16.yaml", sets)
    held = porolines.Simulation(case).steady_under_pressure(10.0).size * case.scales().unit("area")[0]
    for row in read_csv(workdir / "mix" / "sweep.csv"):
        assert float(row["steady_area [mm^2]"]) == pytest.approx(held * 1e6, rel=1e-12)


def test_a_bad_set_under_vary_is_said_once(workdir, capsys):
    """A --set that no variant can take is one line, not one per variant;
    the varied values that fail still name their variant."""
    status, out, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                           "packing.porosity=0.5,1.5,2", "--set", "numerics.cells=1",
                           "-o", workdir / "bad")
    lines = err.splitlines()
    assert status == 2 and len(lines) == 3, err
    assert lines[0].endswith("--set numerics.cells: Input should be greater than or equal to 8")
    assert lines[1].endswith("Input should be less than 1 (variant packing.porosity=1.5)")
    assert lines[2].endswith("Input should be less than 1 (variant packing.porosity=2)")
    assert not (workdir / "bad").exists()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_study_runs_the_cases_it_parsed_without_reading_their_files_again(workdir, workers):
    """The runs (here, or pickled to workers) take the variants' parsed
    cases: the case file, gone after the variants are made, is not read."""
    from porolines.executor import Executor

    path = workdir / "gone.yaml"
    path.write_text((workdir / "q16.yaml").read_text())
    items = studies.variants([path], "schedule.phases.0.rate=4 mL/min,8 mL/min",
                             ["schedule.cycles=1", "numerics.cells=40"])
    path.unlink()
    study = studies.Study("sweep", items, workdir / "gone")
    with Executor(workers) as executor:
        runs, written = study.run(executor)
    assert [error for _, error in runs] == [None, None]
    assert results.read(written[1])[1]["case"] == items[1].case.as_yaml()
