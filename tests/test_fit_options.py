"""porolines fit --noise and --max-runs (issue 25): a noise given in any
units of area replaces the one estimated from the data in the lack-of-fit
test; a limit of model runs stops a fit with one line; bad values are one
line, exit 2, before any run."""

import json

import pytest

import independent_data

from helpers import run

SETS = ["schedule.cycles=1", "numerics.cells=40", "packing.Kk=1.4e-4 Pa*m^2",
        "packing.etak=3e-4 Pa*s*m^2"]


@pytest.fixture
def data(workdir):
    """Kelvin-Voigt areas of one q16 cycle from the independent solver,
    with noise of 1 % of the largest area (8.76 mm^2)."""
    clean = independent_data.areas(1.2e-4, 4e-4)
    return independent_data.write(workdir / "kv.csv", clean, 0.01, 5)


def _fit(capsys, workdir, data, *extra):
    return run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--intervals", "linearised",
               "-o", workdir / "kv_fitted.yaml", *[a for s in SETS for a in ("--set", s)], *extra)


def test_a_given_noise_replaces_the_estimate(workdir, capsys, data):
    """--noise '0.02 cm^2' is 2 mm^2 (1 cm = 10 mm): the rms of a good fit,
    about 8.8 mm^2, is then 4.4 times it, lack of fit; without --noise the
    fit is not flagged."""
    status, out, err = _fit(capsys, workdir, data, "--json", "--noise", "0.02 cm^2")
    assert status == 0, err
    check = json.loads(out)["fit_check"]
    assert check["noise"] == pytest.approx(2.0, rel=1e-12) and check["noise_estimator"] == "given"
    assert check["rms_over_noise"] == pytest.approx(check["rms"] / 2.0, rel=1e-12)
    assert check["rms_too_large"] and 3.5 < check["rms_over_noise"] < 5.5
    assert "times the noise given, 2 mm^2" in err
    assert "\r" not in err and "model runs, best rms" not in err  # no terminal: no progress
    status, out, err = _fit(capsys, workdir, data, "--json", "--force")
    assert status == 0 and json.loads(out)["lack_of_fit"] is False, err


def test_a_fit_stops_at_the_runs_given(workdir, capsys, data):
    """--max-runs 5: less than the 32 a fit of two fields takes; one line,
    exit 1, no fitted case written."""
    before = set(workdir.iterdir())
    status, out, err = _fit(capsys, workdir, data, "--max-runs", "5")
    assert status == 1 and out == "", err
    assert err.strip().splitlines()[-1].startswith(
        "porolines: the fit stopped at its limit of 5 model runs without converging"), err
    assert set(workdir.iterdir()) == before


BAD = {
    "bare noise": (["--noise", "3"], "kv.csv: --noise: '3' is not a quantity"),
    "noise of a length": (["--noise", "3 mm"], "kv.csv: --noise: '3 mm' has dimension [length], "
                          "expected [length] ** 2 (e.g. '3 mm^2')"),
    "negative noise": (["--noise", "-3 mm^2"], "kv.csv: --noise '-3 mm^2': the noise must be "
                       "positive"),
    "zero noise": (["--noise", "0 mm^2"], "must be positive"),
    "no runs": (["--max-runs", "0"], "q16.yaml: --max-runs '0': give a whole number of model "
                "runs, 1 or more (default 200)"),
    "fractional runs": (["--max-runs", "2.5"], "--max-runs '2.5': give a whole number"),
    "word for runs": (["--max-runs", "many"], "--max-runs 'many': give a whole number"),
    "comparison's noise": (["--compare-laws", "kelvin-voigt,hysteretic", "--noise", "1 mL"],
                           "expected [length] ** 2"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_noise_and_run_limits_are_one_line_exit_2(workdir, capsys, data, name):
    extra, message = BAD[name]
    before = set(workdir.iterdir())
    status, out, err = _fit(capsys, workdir, data, *extra)
    assert status == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert message in err, err
    assert set(workdir.iterdir()) == before


def test_the_progress_line_bounds_the_time_left():
    """10 runs in 4 s of a limit of 200: at most 190 x 0.4 s = 76 s, said
    '1 min'; 0.002 m^2 is 2000 mm^2."""
    from types import SimpleNamespace

    from porolines.fit import FitProgress

    times = iter([100.0, 104.0])
    problem = SimpleNamespace(measure=("area", "m^2"))
    line = FitProgress(problem, clock=lambda: next(times)).line(10, 2e-3, 200)
    assert line == "fit: 10 model runs, best rms 2e+03 mm^2; at most 1 min left (limit 200 runs)"


def test_a_fit_reports_its_runs_and_best_rms_as_it_goes(workdir, data):
    """The runs told rise to the fit's own count; the best rms never rises
    and ends at the fitted rms; a terminal-less command line shows none."""
    from porolines import fit

    problem = fit.problem([workdir / "q16.yaml"], [data], SETS, list(fit.DEFAULT_FIELDS))
    told = []
    result = fit.fit(problem, intervals="linearised",
                     on_progress=lambda runs, rms, limit: told.append((runs, rms, limit)))
    runs, best, limits = zip(*told)
    assert list(runs) == sorted(set(runs)) and runs[-1] == result.model_runs
    assert all(b <= a for a, b in zip(best, best[1:])) and set(limits) == {200}
    assert best[-1] == pytest.approx(result.rms, rel=1e-12)
