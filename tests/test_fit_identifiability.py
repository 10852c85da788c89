"""Identifiability (issue 25, goal 3): a fit says which field its data do
not determine and why, in a bounded number of model runs; a nearly
degenerate pair leaves both fields not identified, their intervals not to
be trusted; a condition number beyond CONDITION_LIMIT is warned of even
when no pair is degenerate; a fit that determines nothing exits 2. The data
come from the independent solvers of tests/independent_data.py; the
numbers the fit reports are checked against that solver's Jacobian."""

import json
import math

import numpy as np
import pytest

import independent_data
from porolines import fit
from porolines.intervals import (condition_number, correlation_bound, correlations,
                                 weakest_combination)
from test_fit_correlations import independent

from helpers import CASES, run

CELLS = ["schedule.cycles=1", "numerics.cells=40"]
EARLY = [1.0, 3.0, 5.0]  # issue 25: three points in the first 5 s
RELAXATION = [151.0, 181.0, 211.0, 251.0]  # and four in the relaxation only


def _data(workdir, name, times, unloading=0.4):
    """The hysteretic cycle of the shipped example (K k 1.2e-4, eta k 4e-4,
    unloading 0.4) by the independent solver, 1 % noise of its largest
    area (seed 14), at ``times`` only."""
    from porolines.experiments import write_data

    areas = independent_data.noisy(independent_data.areas(1.2e-4, 4e-4, unloading), 0.01, 14)
    keep = np.isin(independent_data.TIMES, times)
    return write_data(workdir / name, independent_data.TIMES[keep], areas[keep],
                      ["SYNTHETIC data from an independent solver, 0.01 noise, seed 14"])


def _log_widths(values: dict, data_path, times) -> np.ndarray:
    """The widths in log of the linearised 95 % intervals of K k and eta k
    (2 t se) from the independent Kelvin-Voigt solver at ``values``:
    central differences of step 1e-3 in the logs, s^2 = RSS / (M - 2)."""
    from porolines.experiments import read_data
    from porolines.intervals import quantile

    _, measured, _ = read_data(data_path)
    kk, etak, h = values["packing.Kk"], values["packing.etak"], 1e-3
    at = np.asarray(times)
    columns = [(independent_data.areas(kk * math.exp(dk), etak * math.exp(de), times=at) -
                independent_data.areas(kk * math.exp(-dk), etak * math.exp(-de), times=at))
               / (2 * h) for dk, de in ((h, 0.0), (0.0, h))]
    jac = np.column_stack(columns)
    residuals = measured - independent_data.areas(kk, etak, times=at)
    s2 = float(residuals @ residuals) / (at.size - 2)
    se = np.sqrt(np.diag(s2 * np.linalg.inv(jac.T @ jac)))
    return 2 * quantile(at.size - 2) * se


def test_three_points_while_opening_determine_nothing_exit_2(workdir, capsys):
    """Issue 25's first ill-posed fit (once 639 model runs, exit 0 with
    intervals): each 95 % interval spans more than a factor 10 (as wide as
    the independent solver's Jacobian makes them, within 10 % in log), so
    nothing is determined: one line naming both fields and why, exit 2,
    nothing written, after the warning that 3 points cannot check 2 fields."""
    data = _data(workdir, "early.csv", EARLY)
    before = set(workdir.iterdir())
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--json",
                           *[a for s in CELLS for a in ("--set", s)], "-o", workdir / "e.yaml")
    assert status == 2 and out == "", err
    lines = err.strip().splitlines()
    assert "3 points for 2 fields (fewer than fields + 2 = 4)" in lines[0]
    assert lines[-1].startswith(f"porolines: {data}: nothing is determined by these data: "
                                "packing.Kk: its 95 % interval "), lines[-1]
    assert "; packing.etak: its 95 % interval " in lines[-1] and "nothing written" in lines[-1]
    assert lines[-1].count("spans more than a factor 10") == 2
    assert set(workdir.iterdir()) == before

    problem = fit.problem([workdir / "q16.yaml"], [data], CELLS, list(fit.DEFAULT_FIELDS))
    with pytest.raises(fit.NotDetermined) as raised:
        fit.fit(problem)
    result = raised.value.result
    assert result.model_runs < 60
    found = np.array([math.log(e.interval[1] / e.interval[0]) for e in result.estimates])
    expected = _log_widths({e.path: e.value for e in result.estimates}, data, EARLY)
    assert np.all(found > math.log(10)) and np.all(expected > math.log(10))
    np.testing.assert_allclose(found, expected, rtol=0.1)


def test_four_points_in_relaxation_leave_a_degenerate_pair(workdir, capsys):
    """Issue 25's second (once 805 runs and K k 1400 times its start, exit
    0; then a profile that ran to its limit, exit 1): the correlation of K
    k and eta k is 0.9986 (the independent solver's at the fitted values,
    to 0.02 in atanh), beyond 0.99: both fields are marked not identified,
    with the other's name, their intervals not to be trusted; no profile is
    run for them, so the fit takes under 100 model runs; exit 0."""
    data = _data(workdir, "relax.csv", RELAXATION)
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--json",
                           *[a for s in CELLS for a in ("--set", s)], "-o", workdir / "r.yaml")
    assert status == 0, err
    report = json.loads(out)
    assert report["model_runs"] < 100
    assert "no data during injection: packing.Kk is not determined" in report["warnings"][0]
    values = {p["field"]: p["value"] for p in report["parameters"]}
    r, cond = independent(values["packing.Kk"], values["packing.etak"],
                          np.isin(independent_data.TIMES, RELAXATION))
    found = report["correlations"]["matrix"][0][1]
    assert math.atanh(found) == pytest.approx(math.atanh(r), abs=0.02) and r > 0.99
    assert report["condition_number"] == pytest.approx(cond, rel=0.05)
    for entry, other in zip(report["parameters"], ("packing.etak", "packing.Kk")):
        assert entry["identified"] is False and entry["interval_trusted"] is False, entry
        assert entry["degenerate_with"] == [other] and entry["interval"] == "linearised"
        assert entry["not_identified_because"].startswith(
            f"its correlation with {other} is 0.99"), entry
        assert "beyond +-0.99: these data determine a combination of the two, not each" in \
            entry["not_identified_because"]
    (pair,) = [w for w in err.splitlines() if "nearly degenerate" in w]
    assert "neither is identified, their values and intervals are not to be trusted" in pair
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--force",
                           *[a for s in CELLS for a in ("--set", s)], "-o", workdir / "r.yaml")
    assert status == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("packing.Kk: not identified by these data (its correlation with "
                               "packing.etak is 0.99"), lines[0]
    assert lines[0].endswith("linearised), not to be trusted") and " left at " in lines[0]
    header = (workdir / "r.yaml").read_text().split("\ncell:")[0]
    assert "packing.etak: not identified by these data" in header


def test_a_well_posed_fit_marks_nothing(workdir, capsys):
    """The whole cycle of Kelvin-Voigt data: both fields identified, their
    intervals trusted, no warning of degeneracy or of the condition number
    (1.3, far below the limit 14.1)."""
    data = independent_data.write(workdir / "kv.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 4)
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--json",
                           "--intervals", "linearised",
                           *[a for s in CELLS for a in ("--set", s)], "-o", workdir / "kv.yaml")
    assert status == 0, err
    report = json.loads(out)
    assert all(p["identified"] and p["interval_trusted"] and p["degenerate_with"] == []
               for p in report["parameters"])
    assert report["condition_number"] < 2 and "condition number" not in err
    assert report["condition_limit"] == pytest.approx(math.sqrt(199))


def test_the_condition_limit_is_that_of_a_pair_at_0_99_and_bounds_every_pair():
    """sqrt((1 + 0.99) / (1 - 0.99)) = sqrt(199) = 14.107; two unit columns
    at cosine 0.99 have it as condition number and correlate at -0.99. On
    random Jacobians of 2 to 5 columns (some nearly dependent), no pair of
    fields correlates beyond correlation_bound(condition number), and for
    two columns the bound is their correlation."""
    assert fit.CONDITION_LIMIT == pytest.approx(14.10674, abs=1e-5)
    assert correlation_bound(fit.CONDITION_LIMIT) == pytest.approx(fit.DEGENERATE, rel=1e-12)
    c = 0.99
    jac = np.array([[1.0, c], [0.0, math.sqrt(1 - c**2)], [0.0, 0.0]])
    cov = np.linalg.inv(jac.T @ jac)
    assert condition_number(jac) == pytest.approx(fit.CONDITION_LIMIT, rel=1e-10)
    assert correlations(cov)[0, 1] == pytest.approx(-c, rel=1e-10)
    rng = np.random.default_rng(3)
    for trial in range(300):
        p = 2 + trial % 4
        jac = rng.normal(size=(12, p)) * rng.uniform(0.1, 10, p)
        jac[:, -1] += rng.uniform(0, 30) * jac[:, 0]  # nearly dependent, now and then
        r = correlations(np.linalg.inv(jac.T @ jac))
        largest = np.max(np.abs(r - np.eye(p)))
        bound = correlation_bound(condition_number(jac))
        assert largest <= bound + 1e-9, (trial, largest, bound)
        if p == 2:
            assert largest == pytest.approx(bound, rel=1e-8)


def _result(jac: np.ndarray, paths: list[str]) -> fit.FitResult:
    """A joint fit's result made from a Jacobian alone: covariance
    (J^T J)^-1, its correlations, condition number, weakest combination."""
    cov = np.linalg.inv(jac.T @ jac)
    estimates = [fit.Estimate(path, "1", 1.0, 0.1, (0.8, 1.2), "linearised") for path in paths]
    return fit.FitResult(None, "joint", np.zeros(len(paths)), estimates, np.zeros(1), 10, [],
                         correlations(cov), condition_number(jac),
                         weakest=weakest_combination(jac))


def test_a_condition_number_alone_is_warned_of_naming_the_weak_combination():
    """Three fields whose J^T J, before scaling, has eigenvalues 0.004, 0.05
    and 2.946 (eigenvectors (1, -1, 0), (1, 1, -2), (1, 1, 1), normalised):
    every pair correlates below 0.99 (largest 0.946) but the condition
    number is 27, beyond 14.1: one warning naming the weakest combination,
    the smallest eigenvector as numpy's eigh finds it (0.71 a.x - 0.71
    b.y), and only the fields in it; the fields stay identified. A
    degenerate pair is warned of as such instead, both fields marked."""
    rows = np.array([[1, -1, 0] / np.sqrt(2), [1, 1, -2] / np.sqrt(6), [1, 1, 1] / np.sqrt(3)])
    jac = np.diag(np.sqrt([0.004, 0.05, 2.946])) @ rows * np.array([2.0, 0.5, 7.0])
    paths = ["a.x", "b.y", "c.z"]
    result = _result(jac, paths)
    assert 0.9 < np.max(np.abs(result.correlations - np.eye(3))) < fit.DEGENERATE
    unit = jac / np.linalg.norm(jac, axis=0)
    values, vectors = np.linalg.eigh(unit.T @ unit)
    assert result.condition == pytest.approx(math.sqrt(values[-1] / values[0]), rel=1e-8)
    assert 20 < result.condition < 30  # about sqrt(2.946 / 0.004): the columns nearly unit
    # eigh's vector up to its sign; a.x and b.y are as large: the first positive
    assert abs(result.weakest @ vectors[:, 0]) == pytest.approx(1.0, abs=1e-12)
    assert result.weakest[0] > 0 > result.weakest[1]
    (line,) = fit.degeneracy_warnings(result)
    assert line.startswith(f"the condition number {result.condition:.3g} exceeds 14.1 (that of "
                           "two fields correlated at 0.99): these data hardly determine the "
                           "combination "), line
    assert "the combination 0.71 a.x - 0.71 b.y (each field in units of its effect" in line
    assert "c.z" not in line and ": a.x, b.y are poorly told apart" in line
    assert all(e.identified for e in fit.mark_degenerate(result))
    e = np.eye(3)
    pair = _result(np.column_stack([e[0], e[0] * 0.999 + e[1] * math.sqrt(1 - 0.999**2)]),
                   paths[:2])
    (line,) = fit.degeneracy_warnings(pair)
    assert line.startswith("a.x and b.y are nearly degenerate: their correlation is -0.999")
    assert [m.identified for m in fit.mark_degenerate(pair)] == [False, False]


def test_a_profile_that_does_not_close_leaves_its_field_not_identified(workdir, monkeypatch):
    """A profile end that reaches its limit of model runs (here lowered to
    2) no longer stops the fit (exit 1): that end is open, and the field is
    not identified, 'its profile likelihood does not rise to the 95 %
    level'. Both fields so: nothing is determined (NotDetermined)."""
    import porolines.intervals

    monkeypatch.setattr(porolines.intervals, "PROFILE_RUNS", 2)
    data = independent_data.write(workdir / "kv.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 4)
    problem = fit.problem([workdir / "q16.yaml"], [data], CELLS, list(fit.DEFAULT_FIELDS))
    told = []
    with pytest.raises(fit.NotDetermined) as raised:
        fit.fit(problem, "joint", "profile", on_progress=lambda *a: told.append(a))
    for e in raised.value.result.estimates:
        assert not e.identified and e.interval_method == "profile"
        assert "its profile likelihood does not rise to the 95 % level below " in e.why, e.why
        assert "within 2 model runs (flat or one-sided there)" in e.why
        assert math.isinf(e.interval[0]) or e.interval[0] == 0
    # the profile ends told as they end, against a limit that counts them
    runs, _, limits = zip(*told)
    fitted = [n for n, limit in zip(runs, limits) if limit == 200]
    profiles = [(n, limit) for n, limit in zip(runs, limits) if limit != 200]
    assert profiles and {limit for _, limit in profiles} == {fitted[-1] + 4 * 2}
    assert runs[-1] == raised.value.result.model_runs and list(runs) == sorted(runs)


def test_profile_intervals_tell_their_progress(workdir):
    """--intervals profile: the runs told rise to the fit's count, past
    the fit's own limit (200) to one that adds 100 for each of the 4 ends."""
    data = independent_data.write(workdir / "kv.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 4)
    problem = fit.problem([workdir / "q16.yaml"], [data], CELLS, list(fit.DEFAULT_FIELDS))
    told = []
    result = fit.fit(problem, "joint", "profile", on_progress=lambda *a: told.append(a))
    runs, best, limits = zip(*told)
    own = max(n for n, limit in zip(runs, limits) if limit == 200)
    assert set(limits) == {200, own + 400} and runs[-1] == result.model_runs > own
    assert all(b >= best[-1] for b in best) and list(runs) == sorted(runs)
    assert all(e.identified and e.interval_method == "profile" for e in result.estimates)


def test_a_field_that_changes_nothing_is_held_and_the_others_fitted(workdir, capsys):
    """Hysteretic data of the injection only (t < 135 s, 1 % noise): the
    unloading viscosity acts only as the packing relaxes, so the model's
    areas do not change with it (once exit 1): it is held at its start and
    marked not identified; K k and eta k are fitted, their intervals
    covering the truth (1.2e-4, 4e-4); exit 0. Fitted alone, nothing is
    determined: exit 2."""
    times = independent_data.TIMES[independent_data.TIMES < 135]
    clean = independent_data.areas(1.2e-4, 4e-4, 0.4, times=times)
    data = independent_data.write(workdir / "inj.csv", clean, 0.01, 3, times)
    sets = [*CELLS, "law.name=hysteretic", "law.parameters.unloading=0.7",
            "packing.Kk=1.4e-4 Pa*m^2", "packing.etak=3e-4 Pa*s*m^2"]
    args = ["fit", workdir / "q16.yaml", "--data", data, *[a for s in sets for a in ("--set", s)],
            "-o", workdir / "i.yaml"]
    status, out, err = run(capsys, *args, "--fit", "packing.Kk,packing.etak,"
                           "law.parameters.unloading", "--json")
    assert status == 0, err
    report = json.loads(out)
    kk, etak, unloading = report["parameters"]
    for entry, truth in ((kk, 1.2e-4), (etak, 4e-4)):
        assert entry["identified"] and entry["interval_95"][0] < truth < entry["interval_95"][1]
    assert unloading["identified"] is False and unloading["value"] == 0.7
    assert unloading["standard_error"] is None and unloading["interval_95"] == [0.0, None]
    assert unloading["not_identified_because"] == ("the model's areas at the measured times do "
                                                   "not change with it")
    assert report["correlations"]["matrix"][0][2] is None and report["correlations"]["matrix"][0][1]
    assert "warning: law.parameters.unloading is not identified by these data: the model's " \
           "areas at the measured times do not change with it" in err
    from porolines.casefile import load_case

    assert load_case(workdir / "i.yaml").law.parameters["unloading"] == 0.7  # held
    status, out, err = run(capsys, *args, "--fit", "law.parameters.unloading", "--force")
    assert status == 2 and out == "", err
    assert err.strip().splitlines()[-1] == (
        f"porolines: {data}: nothing is determined by these data: law.parameters.unloading: the "
        "model's areas at the measured times do not change with it; fit fewer fields, or give "
        "data that constrain them; nothing written")
