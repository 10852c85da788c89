"""numerics.accuracy: porolines chooses the grid and tolerance, and reports
its estimated error of a(t); checked against solvers that share no code
with porolines (tests/lagrangian.py, tests/hysteresis_reference.py)."""

import numpy as np
import pytest

import porolines
from helpers import A0, ALPHA, dimensionless_case

PHASES = [(ALPHA, 40.0), (0.0, 30.0)]
TIMES = np.arange(1.0, 70.0, 1.0)


def reference(law: str, d: int) -> np.ndarray:
    """a(t) at TIMES from the independent solver of ``law``, Richardson-
    extrapolated from 400 and 800 nodes (converged to about 1e-8)."""
    if law == "hysteretic":
        import hysteresis_reference as ref

        coarse, fine = (ref.cavity_radius(m, A0, 5.0, 0.2, PHASES, TIMES, rtol=1e-11)
                        for m in (400, 800))
    else:
        import lagrangian

        elastic = porolines.create_law("hertz").elastic
        coarse, fine = (lagrangian.cavity_radius(m, A0, elastic, 5.0, PHASES, TIMES, d)
                        for m in (400, 800))
    return (4 * fine - coarse) / 3


def run(law: str, d: int, accuracy: float):
    geometry = {2: "cylindrical", 3: "spherical"}[d]
    case = dimensionless_case([dict(rate=a, duration=t) for a, t in PHASES], beta=5.0, law=law,
                              law_parameters={"unloading": 0.2} if law == "hysteretic" else None,
                              geometry=geometry, output_interval=1.0, accuracy=accuracy)
    sol = porolines.solve(case)
    keep = sol.distinct
    return np.interp(TIMES, sol["time"][keep], sol["cavity radius"][keep]), sol.stats


@pytest.mark.parametrize("law, d", [("kelvin-voigt", 2), ("kelvin-voigt", 3), ("hysteretic", 2)])
def test_the_requested_accuracy_is_met_and_the_estimate_is_honest(law, d):
    """At 1e-5 the true error of a(t) against the independent solver is at
    most the accuracy asked for, and the estimate is within a factor 3 of
    it (measured: 1.03 - 1.1 on q16, the hysteretic case and a sphere)."""
    a_ref = reference(law, d)
    a, stats = run(law, d, 1e-5)
    true = np.max(np.abs(a / a_ref - 1))
    assert stats["accuracy_met"] and stats["estimated_error"] <= 1e-5
    assert true <= 1e-5
    assert 1 / 3 <= stats["estimated_error"] / true <= 3, (stats["estimated_error"], true)
    assert stats["cells"] == 2 * stats["accuracy_half_cells"]


def test_an_accuracy_run_records_the_grid_it_ran_on(tmp_path):
    """The result's case text is that of the run that became the result
    (its cells and rtol), so that a run continued from it is the same run."""
    import yaml

    from helpers import CASES
    from porolines.casefile import load_case

    text = (CASES / "q16.yaml").read_text().replace("  cells: 400\n", "").replace(
        "  rtol: 1.0e-6\n", "  accuracy: 1.0e-3\n").replace("cycles: 3", "cycles: 1")
    path = tmp_path / "q.yaml"
    path.write_text(text)
    sol = porolines.solve(load_case(path))
    numerics = yaml.safe_load(sol.case)["numerics"]
    assert numerics["cells"] == sol.stats["cells"] == sol.kinematics.grid.cells
    assert numerics["rtol"] == pytest.approx(1e-3 / 20) and numerics["accuracy"] is None


def test_accuracy_replaces_cells_and_rtol(workdir, capsys):
    """A case gives the accuracy or the grid, not both: a one-line error."""
    from helpers import run as cli

    status, _, err = cli(capsys, "validate", workdir / "q16.yaml", "--set",
                         "numerics.accuracy=1e-6")
    assert status == 2 and "'accuracy' chooses cells and rtol: remove cells and rtol" in err
    assert len(err.strip().splitlines()) == 1
