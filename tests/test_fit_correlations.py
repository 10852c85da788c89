"""porolines fit reports its fields' correlations and the condition number
of its Jacobian, and warns of a nearly degenerate pair (issue 25, goal 3):
checked against the same numbers from the Jacobian of an independent
solver (tests/independent_data.py), on one q16 cycle of Kelvin-Voigt data,
where K k and eta k are well apart, and on its late relaxation alone,
where only a combination of them shows."""

import json
import math

import numpy as np
import pytest

import independent_data
from porolines.intervals import condition_number, correlations

from helpers import run

SETS = ["schedule.cycles=1", "numerics.cells=40", "packing.Kk=1.4e-4 Pa*m^2",
        "packing.etak=3e-4 Pa*s*m^2"]  # the fit's start: 17 % and 25 % off the truth


def test_correlations_and_condition_number_by_hand():
    """Standard deviations 2 and 3 with covariance 3: correlation 0.5. Two
    columns at cosine c: condition number sqrt((1 + c) / (1 - c)), whatever
    their lengths; orthogonal ones, 1; a column of zeros, inf."""
    found = correlations(np.array([[4.0, 3.0], [3.0, 9.0]]))
    assert found == pytest.approx(np.array([[1.0, 0.5], [0.5, 1.0]]), rel=1e-14)
    assert np.isnan(correlations(np.array([[0.0, 0.0], [0.0, 1.0]]))[0]).all()
    c = 0.96
    jac = np.array([[1.0, 7 * c], [0.0, 7 * math.sqrt(1 - c**2)], [0.0, 0.0]])
    assert condition_number(jac) == pytest.approx(math.sqrt((1 + c) / (1 - c)), rel=1e-12)
    assert condition_number(np.diag([1.0, 1e-6])) == pytest.approx(1.0)
    assert condition_number(np.array([[1.0, 0.0], [2.0, 0.0]])) == math.inf


def independent(kk: float, etak: float, keep: np.ndarray) -> tuple[float, float]:
    """The correlation of log K k and log eta k in a least-squares fit of the
    independent solver's areas at the times ``keep`` (a mask of
    independent_data.TIMES), and its Jacobian's condition number (columns
    scaled to unit length): from central differences of step 1e-3 in the
    logs, with the covariance proportional to (J^T J)^-1."""
    h, columns = 1e-3, []
    for dk, de in ((h, 0.0), (0.0, h)):
        up = independent_data.areas(kk * math.exp(dk), etak * math.exp(de))
        down = independent_data.areas(kk * math.exp(-dk), etak * math.exp(-de))
        columns.append((up - down)[keep] / (2 * h))
    jac = np.column_stack(columns)
    inverse = np.linalg.inv(jac.T @ jac)
    unit = jac / np.linalg.norm(jac, axis=0)
    return inverse[0, 1] / math.sqrt(inverse[0, 0] * inverse[1, 1]), float(np.linalg.cond(unit))


def _fit(workdir, capsys, keep: np.ndarray, name: str, *extra):
    """Fit K k and eta k to Kelvin-Voigt data (1 % noise, seed 4) at the
    times ``keep``: (exit status, JSON report or printed lines, stderr)."""
    from porolines.experiments import write_data

    areas = independent_data.noisy(independent_data.areas(1.2e-4, 4e-4), 0.01, 4)
    data = write_data(workdir / f"{name}.csv", independent_data.TIMES[keep], areas[keep],
                      ["SYNTHETIC data from an independent solver, 0.01 noise, seed 4"])
    return run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--intervals", "linearised",
               "-o", workdir / f"{name}.yaml", *[a for s in SETS for a in ("--set", s)], *extra)


def _checked(report: dict, keep: np.ndarray) -> float:
    """The fit's correlation, after checking it and its condition number
    against the independent solver's at the fitted values."""
    values = {p["field"]: p["value"] for p in report["parameters"]}
    r, cond = independent(values["packing.Kk"], values["packing.etak"], keep)
    matrix = report["correlations"]["matrix"]
    assert report["correlations"]["fields"] == ["packing.Kk", "packing.etak"]
    assert matrix[0][0] == pytest.approx(1.0) and matrix[0][1] == matrix[1][0]
    assert math.atanh(matrix[0][1]) == pytest.approx(math.atanh(r), abs=0.02)
    assert report["condition_number"] == pytest.approx(cond, rel=0.02)
    return matrix[0][1]


def test_a_whole_cycle_tells_k_k_from_eta_k(workdir, capsys):
    """The whole cycle: correlation 0.258 and condition number 1.30 (the
    independent solver's, 0.258 and 1.30), no warning; the printed summary
    and the fitted case's header say so."""
    keep = independent_data.TIMES > 0
    status, out, err = _fit(workdir, capsys, keep, "whole", "--json")
    assert status == 0, err
    report = json.loads(out)
    assert 0.2 < _checked(report, keep) < 0.3
    assert "degenerate" not in err and not any("degenerate" in w for w in report["warnings"])
    header = (workdir / "whole.yaml").read_text().splitlines()[:5]
    assert header[4].startswith("# correlations: packing.Kk with packing.etak 0.25"), header
    assert header[4].endswith("; condition number 1.3 (of the Jacobian, columns scaled to unit "
                              "length)")


def test_the_late_relaxation_alone_leaves_them_nearly_degenerate(workdir, capsys):
    """The 35 points after 200 s, where the cavity closes at a rate set by a
    combination of K k and eta k: correlation 0.9995 and condition number
    66, as the independent solver's; the pair is named in a warning, the
    fit exits 0."""
    keep = independent_data.TIMES > 200
    status, out, err = _fit(workdir, capsys, keep, "late")
    assert status == 0, err
    lines = out.splitlines()
    assert lines[2].startswith("correlations: packing.Kk with packing.etak 0.999"), lines
    (warning,) = [w for w in err.splitlines() if "degenerate" in w]
    assert warning.startswith("porolines: warning: packing.Kk and packing.etak are nearly "
                              "degenerate: their correlation is 0.999"), warning
    assert "these data determine a combination of the two, not each" in warning
    status, out, _ = _fit(workdir, capsys, keep, "late", "--json", "--force")
    assert status == 0 and _checked(json.loads(out), keep) > 0.999
