"""porolines fit: any field, recovery of a known truth, honest intervals,
several experiments, and bad input."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

import independent_data
import porolines
from porolines import fit
from porolines.casefile import load_case
from porolines.executor import Executor
from porolines.experiments import areas_at, read_data, write_data

from helpers import CASES, run

TRUTH = {"packing.Kk": 1.2e-4, "packing.etak": 4e-4, "law.parameters.unloading": 0.4}
UNITS = {"packing.Kk": " Pa*m^2", "packing.etak": " Pa*s*m^2", "law.parameters.unloading": ""}
START = {"packing.Kk": 1.6e-4, "packing.etak": 2.5e-4, "law.parameters.unloading": 0.7}
THREE = ["packing.Kk", "packing.etak", "law.parameters.unloading"]
BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
DOCS = BENCH.parent / "docs"


def given(values: dict) -> list[str]:
    return [f"{k}={v!r}{UNITS[k]}" for k, v in values.items()]


def one_cycle(cells, hysteretic=False) -> list[str]:
    return ["schedule.cycles=1", f"numerics.cells={cells}",
            *(["law.name=hysteretic"] if hysteretic else [])]


def synthetic(path, sets, noise=0.0, seed=0, case=CASES / "q16.yaml"):
    """Data from a porolines run of ``case`` with ``sets``: its outputs at
    odd seconds (exact outputs, no interpolation), plus Gaussian noise of
    ``noise`` times the largest area (the cavity's volume in a spherical or
    planar cell). Only for what independent data cannot test: that a fit
    reaches its own model's truth to 1e-4 (the optimiser's tolerances), in
    cells and schedules the independent solvers do not run; every other
    test takes :func:`independent` data."""
    sol = porolines.solve(load_case(case, sets))
    keep = sol.distinct
    t, area = sol["time"][keep][1::2], sol[sol.size_name][keep][1::2]
    area = area + np.random.default_rng(seed).normal(0, noise * area.max(), area.size)
    return write_data(path, t, area, ["SYNTHETIC data for tests/test_fit.py"],
                      sol.size_name.split()[1])


def independent(path, noise=0.0, seed=0, hysteretic=False, times=independent_data.TIMES,
                **schedule):
    """Data of one q16 cycle (TRUTH's K k and eta k; its unloading if
    ``hysteretic``) from the independent solvers of tests/independent_data.py
    (never porolines) at ``times``, noise as :func:`synthetic`'s;
    ``schedule``: the rate and phase durations (independent_data.areas)."""
    unloading = TRUTH["law.parameters.unloading"] if hysteretic else 1.0
    clean = independent_data.areas(TRUTH["packing.Kk"], TRUTH["packing.etak"], unloading, times,
                                   **schedule)
    return independent_data.write(path, clean, noise, seed, times)


def fitted(result) -> dict:
    return {e.path: e for e in result.estimates}


@pytest.mark.parametrize("method", ["joint", "sequential"])
@pytest.mark.parametrize("hysteretic", [False, True])
def test_noise_free_data_are_fitted_to_their_truth(tmp_path, method, hysteretic):
    """At the fit's own N the optimum is the truth: reached to 1e-4 from a
    start 33 % (K k), 38 % (eta k) and 75 % (unloading) off."""
    fields = THREE if hysteretic else THREE[:2]
    data = synthetic(tmp_path / "d.csv", one_cycle(60, hysteretic) +
                     given({k: TRUTH[k] for k in fields}))
    problem = fit.problem([CASES / "q16.yaml"], [data], one_cycle(60, hysteretic) +
                          given({k: START[k] for k in fields}), fields, method)
    with Executor(2) as executor:
        result = fit.fit(problem, method, "linearised", executor)
    for name in fields:
        assert fitted(result)[name].value == pytest.approx(TRUTH[name], rel=1e-4), name
    if method == "sequential":
        # the old sequential fit took the largest area for the steady one:
        # the K k whose steady area that is misses the truth by more than
        # the 1e-4 this fit reaches (135 s of injection fall short of steady)
        def short(kk):
            case = load_case(CASES / "q16.yaml", one_cycle(60, hysteretic) +
                             given({**{k: TRUTH[k] for k in fields}, "packing.Kk": kk}))
            a_ss = porolines.steady_states(case)[0].cavity_radius * case.cell.outer_radius
            steady = math.pi * a_ss**2  # the cavity's area in q16's cylindrical cell
            return steady - problem.data.max()

        old = brentq(short, 0.5 * TRUTH["packing.Kk"], 2 * TRUTH["packing.Kk"], xtol=1e-12)
        assert abs(old / TRUTH["packing.Kk"] - 1) > 1.2e-4


def test_three_parameter_fit_of_noisy_hysteretic_data(workdir, capsys):
    """K k, eta k and the unloading ratio from one noisy exact-switch
    hysteretic cycle of the independent solver: within 3 % of the truth,
    intervals covering it; the JSON report and the fitted case carry them."""
    sets = one_cycle(100, hysteretic=True)
    independent(workdir / "h.csv", noise=0.01, seed=7, hysteretic=True)
    args = ["fit", workdir / "q16.yaml", "--data", workdir / "h.csv", "--fit", ",".join(THREE),
            *[a for s in sets + given(START) for a in ("--set", s)], "--json",
            "-o", workdir / "h_fitted.yaml"]
    status, out, err = run(capsys, *args)
    assert status == 0, err
    assert "warning" not in err  # 135 s of injection come close to steady
    report = json.loads(out)
    assert set(report) >= {"parameters", "rms", "rms_units", "model_runs"}
    assert report["rms_units"] == "mm^2" and 5 < report["rms"] < 12  # noise: 1 % of ~870 mm^2
    for entry in report["parameters"]:
        truth = TRUTH[entry["field"]]
        low, high = entry["interval_95"]
        assert abs(entry["value"] / truth - 1) < 0.03, entry
        assert low <= truth <= high, entry
        assert 0 < entry["standard_error"] < 0.05 * truth
        assert entry["units"] == (UNITS[entry["field"]].strip() or "1"), entry  # "1": a pure number
    case = load_case(workdir / "h_fitted.yaml")
    values = {e["field"]: e["value"] for e in report["parameters"]}
    assert case.packing.Kk == values["packing.Kk"]  # to the last digit
    assert case.law.parameters["unloading"] == values["law.parameters.unloading"]
    header = (workdir / "h_fitted.yaml").read_text().split("\ncell:")[0]
    assert "95 %" in header and "law.parameters.unloading" in header
    assert (workdir / "h_fitted.png").exists()


def test_sequential_fit_warns_when_the_data_never_approach_steady(workdir, capsys):
    short = ["schedule.phases.0.duration=12 s", "schedule.phases.1.duration=30 s"]
    independent(workdir / "s.csv", noise=0.005, times=np.arange(1.0, 42.0, 2.0), injection=12.0,
                relaxation=30.0)
    args = ["fit", workdir / "q16.yaml", "--data", workdir / "s.csv", "--method", "sequential",
            *[a for s in one_cycle(40) + short for a in ("--set", s)], "-o", workdir / "s.yaml"]
    status, out, err = run(capsys, *args)
    assert status == 0, err
    assert "warning" in err and "never approach steady state" in err and "s.csv" in err


def test_several_experiments_share_one_set_of_fields(workdir, capsys):
    """Two rates, each its own case and data file (Fig. 2c's one K k for
    every rate): one K k and eta k, from the independent solver's areas at
    8 and 16 mL/min with 1 % noise; each 95 % interval covers the truth and
    is narrower than from the 16 mL/min data alone."""
    data = yaml.safe_load((workdir / "q16.yaml").read_text())
    data["schedule"]["phases"][0]["rate"] = "8 mL/min"
    (workdir / "q8.yaml").write_text(yaml.safe_dump(data))
    sets = one_cycle(40)
    for name, seed in (("q8", 1), ("q16", 2)):
        independent(workdir / f"{name}.csv", 0.01, seed, rate=int(name[1:]) * 1e-6 / 60)
    status, out, err = run(capsys, "fit", workdir / "q8.yaml", workdir / "q16.yaml", "--data",
                           workdir / "q8.csv", workdir / "q16.csv", "--json",
                           *[a for s in sets for a in ("--set", s)], "-o", workdir / "both")
    assert status == 0, err
    both = {e["field"]: e for e in json.loads(out)["parameters"]}
    values = {name: e["value"] for name, e in both.items()}
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", workdir / "q16.csv",
                           "--json", *[a for s in sets for a in ("--set", s)],
                           "-o", workdir / "alone.yaml")
    assert status == 0, err
    alone = {e["field"]: e for e in json.loads(out)["parameters"]}
    for name in THREE[:2]:
        low, high = both[name]["interval_95"]
        assert low < TRUTH[name] < high, both[name]
        assert high - low < alone[name]["interval_95"][1] - alone[name]["interval_95"][0]
    for name in ("q8", "q16"):
        assert load_case(workdir / "both" / f"{name}_fitted.yaml").packing.Kk == values["packing.Kk"]
    assert load_case(workdir / "both" / "q8_fitted.yaml").schedule.phases[0].rate == \
        pytest.approx(8e-6 / 60)
    assert (workdir / "both" / "fit.png").exists()


def test_profile_intervals_solve_their_defining_equation(tmp_path):
    """Each end of a profile-likelihood interval is where the sum of squares,
    minimised over the other fields (here by scipy's minimize_scalar, not
    the fit's least squares), has risen by t^2 s^2; in this nearly linear
    problem the ends agree with the linearised ones."""
    from scipy.optimize import minimize_scalar

    from porolines.intervals import quantile
    from porolines.leastsq import Model

    sets = one_cycle(40)
    data = independent(tmp_path / "p.csv", 0.02, 5)
    problem = fit.problem([CASES / "q16.yaml"], [data], sets, THREE[:2])
    with Executor(2) as executor:
        profiled = fit.fit(problem, "joint", "profile", executor)
        linear = fit.fit(problem, "joint", "linearised", executor)
    model = Model(problem)
    rss_min = model.rss([profiled.x])[0]
    dof = problem.data.size - 2
    rise = quantile(dof) ** 2 * rss_min / dof
    kk, etak = fitted(profiled)["packing.Kk"], fitted(profiled)["packing.etak"]
    assert kk.interval_method == "profile"
    for end, lin in zip(kk.interval, fitted(linear)["packing.Kk"].interval):
        assert abs(end - lin) < 0.1 * abs(lin - kk.value)
        best = minimize_scalar(lambda q: model.rss([np.array([math.log(end), q])])[0],
                               bounds=(math.log(etak.value) - 0.2, math.log(etak.value) + 0.2),
                               method="bounded", options={"xatol": 1e-7})
        assert best.fun - rss_min == pytest.approx(rise, rel=0.03)


def test_the_linearisation_check():
    from porolines.intervals import nonlinear

    resolved = np.array([True, True, False])
    rises = np.array([1.0, 1.05, 0.5, 1.0, 0.3, 4.0])  # in units of t^2 s^2
    assert nonlinear(rises, 1.0, resolved) == [False, True, False]
    assert nonlinear(np.array([1.0, np.inf]), 1.0, np.array([True])) == [True]


def test_forward_differences_agree_with_accurate_central_ones(tmp_path):
    """The difference step at rtol 1e-6 gives the Jacobian to 2e-4 of
    central differences at rtol 1e-10 (hysteretic law, three fields)."""
    from porolines.leastsq import Model

    sets = one_cycle(60, hysteretic=True) + given(TRUTH)
    data = independent(tmp_path / "j.csv", hysteretic=True)
    jacobians = []
    for rtol in ("1e-6", "1e-10"):
        problem = fit.problem([CASES / "q16.yaml"], [data], [*sets, f"numerics.rtol={rtol}"], THREE)
        jacobians.append((Model(problem), problem))
    (model, problem), (fine, fine_problem) = jacobians
    x = problem.start
    forward = model.jacobian(x, [0, 1, 2])
    h = 1e-3
    central = np.column_stack([(fine.residuals(x + h * e) - fine.residuals(x - h * e)) / (2 * h)
                               for e in np.eye(3)])
    for k in range(3):
        error = np.linalg.norm(forward[:, k] - central[:, k]) / np.linalg.norm(central[:, k])
        assert error < 2e-4, (THREE[k], error)


@pytest.mark.parametrize("hysteretic", [False, True])
def test_model_areas_between_outputs_are_fourth_order_accurate(hysteretic):
    """The model's area at times between its outputs (every 1 s), from the
    Hermite spline of A and dA/dt, against a run with outputs every 0.05 s:
    the error falls as the fourth power of h / (time since the phase
    started); to 2e-5 after two output intervals of each phase, to 2 %
    before (the injection's fast start), where early_points counts the
    times between outputs."""
    from porolines.experiments import Experiment, early_points

    sets = one_cycle(40, hysteretic) + (["law.parameters.unloading=0.4"] if hysteretic else [])
    case = load_case(CASES / "q16.yaml", sets)
    fine = porolines.solve(load_case(CASES / "q16.yaml", sets + ["numerics.output_interval=0.05 s"]))
    keep = fine.distinct
    times, exact = fine["time"][keep][1:-1], fine["cavity area"][keep][1:-1]
    error = np.abs(areas_at(porolines.solve(case), times) / exact - 1)
    item = Experiment(CASES / "q16.yaml", (), Path("d.csv"), times, exact, times < 135, 0.0)
    early = (times < 2) | ((times > 135) & (times < 137))
    at_outputs = np.isin(times, [1, 136])
    assert early_points(item, case) == np.sum(early & ~at_outputs) == 76
    assert np.max(error[~early]) < 2e-5 and np.max(error[early]) < 0.02
    assert np.max(error[~early][times[~early] < 3]) > 1e-6  # the bound is not loose
    late = times > 10
    assert np.max(error[late]) < 1e-6  # (the hysteretic law switches in the relaxation)


def test_model_areas_reach_the_ends_of_the_phases():
    """A measured time at the schedule's end has a model area even when the
    solver's last output falls short of the end by round-off (here by
    2.8e-14 s, which once made a fit's Jacobian NaN)."""
    sets = one_cycle(40, True) + ["schedule.phases.1.duration=20 s",
                                  "packing.Kk=0.00012067446644049651 Pa*m^2",
                                  "packing.etak=0.0004054577042734599 Pa*s*m^2",
                                  "law.parameters.unloading=0.3920739348617477"]
    solution = porolines.solve(load_case(CASES / "q16.yaml", sets))
    ends = np.array([135.0, 155.0])
    areas = areas_at(solution, ends)
    assert np.all(np.isfinite(areas))
    np.testing.assert_allclose(areas, solution["cavity area"][[135, -1]], rtol=1e-12)


def test_dotted_fields_take_units_bounds_and_coordinates_from_the_models():
    from porolines.fields import fit_field

    from porolines.casefile import load_built

    case = load_built(CASES / "q16.yaml", ["law.name=stress-dependent"])  # and its laws
    kk = fit_field(*case, "packing.Kk", "c.yaml")
    assert (kk.unit, kk.log, kk.start) == ("Pa*m^2", True, 8.862e-5)
    exponent = fit_field(*case, "law.parameters.exponent", "c.yaml")  # unbounded: linear
    assert not exponent.log and exponent.x_bounds() == (-math.inf, math.inf)
    sigma = fit_field(*case, "law.parameters.sigma_ref", "c.yaml")  # gt 0 in the law's model
    assert sigma.log and sigma.lower == 0 and sigma.lower_open
    porosity = fit_field(*case, "packing.porosity", "c.yaml")  # (0, 1): log, below log 1
    low, high = porosity.x_bounds()
    assert low == -math.inf and -1e-8 < high < 0 and porosity.from_x(high) < 1
    rate = fit_field(*case, "schedule.phases.0.rate", "c.yaml")
    assert rate.unit == "m^3/s" and rate.start == pytest.approx(16e-6 / 60)
    assert load_case(CASES / "q16.yaml", [rate.override(2e-7)]).schedule.phases[0].rate == 2e-7


BAD = {  # (--fit, data file text or None for good data, expected text in the one line)
    "unknown field": ("packing.nope", None, "no field 'nope' in packing"),
    "unknown section": ("nope.Kk", None, "no field 'nope' in the case"),
    "not a number": ("law.name", None, "is not a number (it is 'kelvin-voigt')"),
    "a section": ("packing", None, "is a section, not a number"),
    "whole numbers": ("schedule.cycles", None, "takes whole numbers"),
    "solver setting": ("numerics.rtol", None, "settings of the solver"),
    "empty": ("", None, "--fit: no field given"),
    "twice": ("packing.Kk,packing.Kk", None, "given twice"),
    "no time column": (None, "t [s], area [mm^2]\n1, 2\n2, 3\n3, 4\n", "missing column(s) time"),
    "no area column": (None, "time [s], a [mm^2]\n1, 2\n2, 3\n3, 4\n", "missing column(s) area"),
    "wrong units": (None, "time [s], area [kg]\n1, 2\n2, 3\n3, 4\n", "unit 'kg' is not a m^2 unit"),
    "time in metres": (None, "time [m], area [mm^2]\n1, 2\n2, 3\n3, 4\n", "unit 'm' is not a s unit"),
    "no unit": (None, "time [s], area\n1, 2\n2, 3\n3, 4\n", "column 'area' has no unit"),
    "after the schedule": (None, "time [s], area [mm^2]\n1, 2\n2, 3\n300, 4\n",
                           "the times must lie inside it"),
    "before the schedule": (None, "time [s], area [mm^2]\n-1, 2\n2, 3\n3, 4\n",
                            "the times must lie inside it"),
    "areas in m^2 that are mm^2": (None, "time [s], area [m^2]\n1, 20\n2, 30\n3, 40\n",
                                   "are the area's units right?"),
    "not a number in the data": (None, "# a comment\ntime [s], area [mm^2]\n1, 2\n2, x\n3, 4\n",
                                 "line 4: 'area' is not a number"),
    "times going back": (None, "time [s], area [mm^2]\n1, 2\n3, 3\n2, 4\n",
                         "line 4: times must increase"),
    "areas below the port's": (None, "time [s], area [mm^2]\n1, 2\n2, 4\n3, 6\n",
                               "line 2: column 'area': 2 mm^2 (and 1 more) is at or below the "
                               "port's area of"),
    "a negative area": (None, "time [s], area [mm^2]\n1, 20\n2, -4\n3, 60\n",
                        "line 3: column 'area': -4 mm^2 is not positive"),
    "a zero area": (None, "time [s], area [mm^2]\n1, 20\n2, 40\n3, 0\n",
                    "line 4: column 'area': 0 mm^2 is not positive"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_is_one_line_exit_2_and_nothing_written(workdir, capsys, name):
    field, text, message = BAD[name]
    if text is None:
        independent(workdir / "bad.csv")
    else:
        (workdir / "bad.csv").write_text(text)
    before = set(workdir.iterdir())
    args = ["fit", workdir / "q16.yaml", "--data", workdir / "bad.csv", "--set", "schedule.cycles=1"]
    status, out, err = run(capsys, *args, *(["--fit", field] if field is not None else []))
    assert status == 2, err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert ("bad.csv" if text is not None else "q16.yaml") in err
    assert "Traceback" not in err and set(workdir.iterdir()) == before


def test_commands_that_cannot_fit_are_refused_before_any_run(workdir, capsys):
    independent(workdir / "d.csv")
    base = ["fit", workdir / "q16.yaml", "--data", workdir / "d.csv", "--set", "schedule.cycles=1"]
    for extra, message in (
            (["--method", "sequential", "--fit", "packing.etak"], "fits packing.Kk first"),
            (["--set", "schedule.phases.1.until=[closed]"], "a fit needs phases of fixed duration"),
            (["--set", "cell.geometry=spherical", "--set", "cell.gap=null"],
             "the data give the cavity's area, but a spherical cell reports its volume: give a "
             "column 'volume [mL]'"),
            (["--fit", "packing.bulk_modulus"], "has no value in the case"),
            (["-o", workdir / "nowhere" / "f.yaml"], "no such folder"),
            (["-o", "/proc/f.yaml"], "cannot write there")):
        before = set(workdir.iterdir())
        status, _, err = run(capsys, *base, *extra)
        assert status == 2 and message in err and "Traceback" not in err, (extra, err)
        assert set(workdir.iterdir()) == before
    status, _, err = run(capsys, "fit", workdir / "q16.yaml", workdir / "q16.yaml", "--data",
                         workdir / "d.csv", workdir / "d.csv", workdir / "d.csv")
    assert status == 2 and "one case per data file (2 cases, 3 data files)" in err


def test_data_between_the_first_outputs_of_a_phase_are_warned_of(tmp_path):
    """Times between outputs in the first two output intervals of a phase
    (here 0.5 s and 136.5 s) are counted; times at outputs are not."""
    times = np.array([0.5, 1.0, 3.0, 5.5, 136.0, 136.5, 140.5])
    data = write_data(tmp_path / "e.csv", times, np.full(times.size, 1e-4))
    problem = fit.problem([CASES / "q16.yaml"], [data], ["schedule.cycles=1"], THREE[:2])
    (warning,) = fit._early_warnings(problem)
    assert "e.csv: 2 times lie between the model's outputs" in warning
    later = write_data(tmp_path / "l.csv", times[1:4], np.full(3, 1e-4))
    assert fit._early_warnings(fit.problem([CASES / "q16.yaml"], [later], ["schedule.cycles=1"],
                                           THREE[:2])) == []


def test_data_files_keep_comments_and_excels_byte_order_mark(tmp_path):
    rows = "".join(f"{t}, {100 + t}\n" for t in range(1, 50, 10))
    (tmp_path / "bom.csv").write_bytes("\ufeff# SYNTHETIC\ntime [s], area [mm^2]\n".encode()
                                      + rows.encode())
    times, areas, _ = read_data(tmp_path / "bom.csv")
    assert times[0] == 1 and areas[0] == pytest.approx(101e-6)
    written = write_data(tmp_path / "w.csv", times, areas, ["SYNTHETIC"])
    again = read_data(written)
    np.testing.assert_array_equal(again[0], times)
    np.testing.assert_allclose(again[1], areas, rtol=1e-15)


def test_the_shipped_example_data_are_what_their_script_makes(tmp_path):
    """docs/fit_example.csv, marked synthetic, is remade by docs/fit_example.py."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("fit_example", DOCS / "fit_example.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    path, said = script.main(tmp_path / "remade.csv")
    made, shipped = read_data(path), read_data(DOCS / "fit_example.csv")
    assert said == f"wrote {path}"
    assert (DOCS / "fit_example.csv").read_text().startswith("# SYNTHETIC data, not a measurement")
    np.testing.assert_array_equal(made[0], shipped[0])
    np.testing.assert_allclose(made[1], shipped[1], rtol=1e-6)
    # run again beside the shipped file (a copy): it is kept byte for byte; one
    # area off by 1e-4 of the largest is rewritten
    copy = tmp_path / "fit_example.csv"
    copy.write_bytes((DOCS / "fit_example.csv").read_bytes())
    path, said = script.main(copy)
    assert said.startswith(f"kept {copy}: it agrees with this run to ")
    assert copy.read_bytes() == (DOCS / "fit_example.csv").read_bytes()
    lines = copy.read_text().splitlines()
    time, area = lines[4].split(", ")
    lines[4] = f"{time}, {float(area) + 1e-4 * 1e6 * float(shipped[1].max())!r}"
    copy.write_text("\n".join(lines) + "\n")
    assert script.main(copy)[1] == f"wrote {copy}"
    np.testing.assert_allclose(read_data(copy)[1], made[1], rtol=1e-15)


def test_fit_on_a_dask_cluster_matches_the_local_pool(workdir, capsys):
    from dask.distributed import LocalCluster

    sets = one_cycle(40)
    independent(workdir / "areas.csv", 0.01)
    args = ["fit", workdir / "q16.yaml", "--data", workdir / "areas.csv", "--json",
            *[a for s in sets for a in ("--set", s)], "--intervals", "profile"]
    status, local, err = run(capsys, *args, "-o", workdir / "local.yaml", "--workers", "2")
    assert status == 0, err
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        status, remote, err = run(capsys, *args, "-o", workdir / "remote.yaml",
                                  "--scheduler", cluster.scheduler_address)
    assert status == 0, err
    assert json.loads(remote)["parameters"] == json.loads(local)["parameters"]


@pytest.mark.slow
def test_coverage_of_the_95_percent_intervals():
    """benchmarks/fit_coverage.py at 60 noisy datasets of the default fit
    (K k and eta k, joint, N = 40): each interval covers the truth in 90-99 %
    of them. About 3 minutes on two cores; run with -m slow."""
    done = subprocess.run([sys.executable, BENCH / "fit_coverage.py", "--fields", "two",
                           "--datasets", "60", "--methods", "joint", "--workers", "2", "--json"],
                          capture_output=True, text=True, timeout=3600)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])["summary"]["two"]
    for name, row in summary["joint"]["fields"].items():
        assert 0.90 <= row["coverage"] <= 0.99, (name, row)


@pytest.mark.parametrize("case, fields, truth, start", [
    ("sphere.yaml", ["packing.Kk", "packing.etak"], [8.862e-5, 1.5e-4], [1.1e-4, 1e-4]),
    ("pressure.yaml", ["packing.permeability", "packing.etak"], [4.431e-8, 6.646e-4],
     [5.5e-8, 5e-4]),
])
def test_noise_free_volumes_and_held_pressures_are_fitted_to_their_truth(tmp_path, case, fields,
                                                                         truth, start):
    """A spherical cell's cavity volumes, and the areas of a run that holds a
    pressure (where the rate follows from k): the truth to 1e-4 at the
    fit's own N, jointly and sequentially (the sequential fit's steady state
    under the pressure held)."""
    units = {"packing.Kk": " Pa*m^2", "packing.etak": " Pa*s*m^2", "packing.permeability": " m^2"}
    sets = ["numerics.cells=40"]
    data = synthetic(tmp_path / "d.csv", sets + [f"{f}={v!r}{units[f]}" for f, v in zip(fields, truth)],
                     case=CASES / case)
    for method in ("joint", "sequential"):
        if method == "sequential" and "packing.Kk" not in fields:
            continue
        problem = fit.problem([CASES / case], [data], sets + [f"{f}={v!r}{units[f]}"
                                                              for f, v in zip(fields, start)],
                              fields, method)
        with Executor(2) as executor:
            result = fit.fit(problem, method, "linearised", executor)
        for name, value in zip(fields, truth):
            assert fitted(result)[name].value == pytest.approx(value, rel=1e-4), (method, name)


def test_the_interval_quantile_is_students_t():
    """The 97.5 % points of Student's t from the tables (Abramowitz and
    Stegun 26.7; the normal's 1.959964 for infinitely many degrees of freedom)."""
    from porolines.intervals import quantile

    for dof, table in ((1, 12.706205), (3, 3.182446), (30, 2.042272), (10**9, 1.959964)):
        assert quantile(dof) == pytest.approx(table, abs=1e-6)


def test_the_sequential_fit_is_two_stages(tmp_path):
    """Data of the hysteretic law (unloading 0.4, 1 % noise) fitted with
    Kelvin-Voigt, which relaxes too slowly: the sequential K k is the one
    that best fits the injection data alone with eta k free (found here by
    scipy directly on the model's residuals), and differs from the joint
    K k, which the misfit of the relaxation moves."""
    from scipy.optimize import least_squares

    from porolines.leastsq import Model

    fields = THREE[:2]
    data = independent(tmp_path / "d.csv", noise=0.01, seed=3, hysteretic=True)
    runs = {}
    for method in ("joint", "sequential"):
        problem = fit.problem([CASES / "q16.yaml"], [data], one_cycle(40) +
                              given({k: START[k] for k in fields}), fields, method)
        runs[method] = fitted(fit.fit(problem, method, "linearised"))["packing.Kk"].value
    model = Model(problem)
    rows = problem.injecting
    alone = least_squares(lambda z: model.residuals(z)[rows], problem.start, xtol=1e-12,
                          ftol=1e-12, gtol=1e-12, x_scale=problem.scales)
    stage_one = problem.values(alone.x)[0]
    assert runs["sequential"] == pytest.approx(stage_one, rel=2e-4)
    assert abs(runs["joint"] / runs["sequential"] - 1) > 2e-3


def test_sequential_intervals_follow_the_two_stage_estimator():
    """On a linear model y = J x + e the two-stage estimator is linear, x =
    L y: L built here column by column with numpy's lstsq is the map the
    sequential intervals use."""
    from porolines.intervals import sequential_map

    rng = np.random.default_rng(5)
    jac = rng.normal(size=(40, 3))
    rows = np.arange(40) < 25
    first, pinned = [0, 1], 0

    def two_stage(y):
        stage_one = np.linalg.lstsq(jac[rows][:, first], y[rows], rcond=None)[0]
        x = np.empty(3)
        x[pinned] = stage_one[first.index(pinned)]
        rest = [1, 2]
        x[rest] = np.linalg.lstsq(jac[:, rest], y - jac[:, pinned] * x[pinned], rcond=None)[0]
        return x

    expected = np.column_stack([two_stage(e) for e in np.eye(40)])
    np.testing.assert_allclose(sequential_map(jac, rows, first, pinned), expected, atol=1e-12)
