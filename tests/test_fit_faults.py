"""porolines fit on data that are not ideal (issue 25): data below the
port's area or not positive, coordinates that overflow, fits that do not
describe their data, fields the data do not determine, and the cap on a
fit's model runs."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from porolines import fit
from porolines.casefile import load_built
from porolines.errors import PorolinesError
from porolines.experiments import read_data, write_data
from porolines.fields import fit_field

from helpers import CASES, run
from test_fit import DOCS, START, THREE, given, independent, one_cycle

TWO = THREE[:2]


def test_the_port_area_refusal_names_file_column_and_value(workdir, capsys):
    """Issue 25's crash: areas 2, 4, 6 mm^2 (the port's is pi a0^2 = 4.909
    mm^2) once ended in an OverflowError from math.exp; now one line, exit 2."""
    (workdir / "ok.csv").write_text("time [s], area [mm^2]\n1, 2\n2, 4\n3, 6\n")
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", workdir / "ok.csv",
                           "--set", "schedule.cycles=1", "--set", "numerics.cells=40")
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert "ok.csv: line 2: column 'area': 2 mm^2 (and 1 more) is at or below the port's area" \
        in err and "(4.909 mm^2" in err and "Overflow" not in err


def test_volumes_not_positive_or_below_the_ports_are_refused(tmp_path, capsys):
    """A spherical cell's data give volumes: refused by line and column too."""
    (tmp_path / "v.csv").write_text("time [s], volume [mL]\n1, 2\n2, -0.5\n3, 4\n")
    with pytest.raises(PorolinesError, match=r"v.csv: line 3: column 'volume': -0.5 mL is not "
                                             "positive"):
        read_data(tmp_path / "v.csv")
    (tmp_path / "s.csv").write_text("time [s], volume [mL]\n1, 1e-4\n2, 2\n3, 4\n")
    with pytest.raises(PorolinesError, match=r"s.csv: line 2: column 'volume': 0.0001 mL is at "
                                             "or below the port's volume"):
        fit.problem([CASES / "sphere.yaml"], [tmp_path / "s.csv"], [], TWO)


def test_a_field_that_runs_off_past_exp_overflow_is_a_failed_fit():
    """from_x raises a PorolinesError (the fit failed), never OverflowError;
    a profile end that gets there is unbounded."""
    from porolines.intervals import profile_end

    field = fit_field(*load_built(CASES / "q16.yaml"), "packing.Kk", "q16.yaml")
    assert field.from_x(700.0) == math.exp(700.0)
    for x in (710.0, 1e308, math.nan):
        with pytest.raises(PorolinesError, match="packing.Kk ran off to exp"):
            field.from_x(x)
    assert fit._value(field, 1e4) == math.inf

    class Runaway:  # a model whose every run has the field beyond the largest number
        class problem:
            bounds = (np.array([-math.inf]), np.array([math.inf]))

        def rss(self, xs):
            return [field.from_x(x[0]) for x in xs]

    ends = [profile_end(Runaway(), np.array([0.0]), np.array([[1e6]]), 0, side, 0.0, 2.0, 1.0)
            for side in (-1, 1)]
    assert ends == [-math.inf, math.inf]


def test_a_misspecified_fit_is_flagged(workdir, capsys):
    """Issue 25's example: Kelvin-Voigt (K k, eta k) fitted to the shipped
    hysteretic data (1 % noise, about 8.7 mm^2): the rms is 3.7 times the
    noise the data show and the residuals' lag-1 autocorrelation 0.94."""
    args = ["fit", workdir / "q16.yaml", "--data", DOCS / "fit_example.csv", "--json",
            "--set", "schedule.cycles=1", "--set", "numerics.cells=40", "-o", workdir / "m.yaml"]
    status, out, err = run(capsys, *args)
    assert status == 0, err
    report = json.loads(out)
    check = report["fit_check"]
    assert report["lack_of_fit"] is True and check["rms_too_large"] and check["residuals_structured"]
    assert 8 < check["noise"] < 11 and check["units"] == "mm^2"
    assert check["rms_over_noise"] > 3 and check["lag1_autocorrelation"] > 0.9
    (line,) = [w for w in err.splitlines() if "lack of fit" in w]
    assert line.startswith("porolines: warning: lack of fit: the model does not describe these "
                           "data: the rms residual, ") and "not to be trusted" in line


def test_a_well_posed_fit_is_not_flagged(workdir, capsys):
    """Kelvin-Voigt data of the independent solver (1 % noise) fitted with
    Kelvin-Voigt: the rms is about the noise estimated from the data, the
    residuals white."""
    sets = one_cycle(40)
    independent(workdir / "kv.csv", noise=0.01, seed=3)
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", workdir / "kv.csv",
                           "--json", *[a for s in sets + given({k: START[k] for k in TWO})
                                       for a in ("--set", s)], "-o", workdir / "kv.yaml")
    assert status == 0, err
    report = json.loads(out)
    check = report["fit_check"]
    assert report["lack_of_fit"] is False and "lack of fit" not in err, err
    assert 0.8 < check["rms_over_noise"] < 1.3 and abs(check["lag1_autocorrelation"]) < 0.3
    assert 7.5 < check["noise"] < 10  # 1 % of the largest area, 8.76 mm^2
    assert all(p["identified"] for p in report["parameters"])


def test_the_noise_estimate_ignores_a_smooth_signal(tmp_path):
    """Noise-free data (the independent solver's) give a noise estimate far
    below 1 %; on Gaussian
    noise of 1 % of the largest area the estimate is unbiased (mean of ten
    seeds within 7 %, measured 0.997 over 20) and each within 30 % (its
    scatter: 12 %)."""
    from porolines.experiments import experiment, noise_level

    sets = one_cycle(40)
    clean = experiment(CASES / "q16.yaml", sets, independent(tmp_path / "c.csv"))
    sigma = 0.01 * clean.areas.max()
    assert noise_level([clean])[0] < 0.05 * sigma  # 0.2 mm^2 of 10
    ratios = []
    for seed in range(10):
        noisy = independent(tmp_path / "n.csv", noise=0.01, seed=seed)
        item = experiment(CASES / "q16.yaml", sets, noisy)
        estimate, count = noise_level([item])
        assert count == item.times.size - 4  # two fewer than points in each phase
        ratios.append(estimate / sigma)
    assert abs(np.mean(ratios) - 1) < 0.07 and np.all(np.abs(np.array(ratios) - 1) < 0.3), ratios


def _points(tmp_path, name, times):
    """Data at ``times`` from the shipped hysteretic example."""
    t, a, _ = read_data(DOCS / "fit_example.csv")
    keep = [int(np.argmin(abs(t - x))) for x in times]
    return write_data(tmp_path / name, t[keep], a[keep])


def test_no_data_during_injection_is_warned_of_before_the_fit(tmp_path):
    data = _points(tmp_path, "relax.csv", [151, 181, 211, 251])
    problem = fit.problem([CASES / "q16.yaml"], [data], ["schedule.cycles=1"], TWO)
    assert fit.preflight(problem) == [
        f"{data}: no data during injection: packing.Kk is not determined (it sets the approach "
        "to steady state while injecting), expect it not to be identified"]
    eta_only = fit.problem([CASES / "q16.yaml"], [data], ["schedule.cycles=1"], ["packing.etak"])
    assert fit.preflight(eta_only) == []


def test_identification_of_estimates():
    field = fit_field(*load_built(CASES / "q16.yaml"), "packing.Kk", "q16.yaml")  # start 8.862e-5
    unloading = fit_field(*load_built(CASES / "q16.yaml", ["law.name=hysteretic"]),
                          "law.parameters.unloading", "q16.yaml")
    porosity = fit_field(*load_built(CASES / "q16.yaml"), "packing.porosity", "q16.yaml")  # (0, 1)

    def judged(f, value, low, high):
        return fit.identification(fit.Estimate(f.path, f.unit, value, 0.1 * value, (low, high),
                                               "linearised"), f)

    assert judged(field, 1e-4, 0.9e-4, 1.1e-4).identified
    far = judged(field, 0.127, 0.1, 0.15)  # issue 25: about 1400 times the start
    assert not far.identified and "1.43e+03 times above its start" in far.why
    assert "spans more than a factor 10" in judged(field, 1e-4, 1e-6, 1e-3).why
    assert "unbounded" in judged(field, 1e-4, 1e-5, math.inf).why
    assert "runs to its bound 1" in judged(porosity, 0.9, 0.8, porosity.from_x(porosity.x_bounds()[1])).why
    assert judged(unloading, 0.4, 0.38, 0.42).identified  # 2.5 times below its start


def test_a_fit_that_reaches_its_run_limit_stops_with_one_line(workdir, capsys, monkeypatch):
    """At most leastsq.MAX_RUNS model runs per experiment (here lowered to
    5): then one line, exit 1, nothing written."""
    import porolines.leastsq

    monkeypatch.setattr(porolines.leastsq, "MAX_RUNS", 5)
    sets = one_cycle(40)
    independent(workdir / "d.csv", noise=0.01)
    before = set(workdir.iterdir())
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", workdir / "d.csv",
                           *[a for s in sets + given({k: START[k] for k in TWO})
                             for a in ("--set", s)])
    assert status == 1 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("porolines: the fit stopped at its limit of 5 model runs without "
                          "converging"), err
    assert set(workdir.iterdir()) == before
