"""Physical limits: zero porosity and the rim, foreseen from the steady
state and enforced in the transient run."""

import numpy as np
import pytest

import porolines
from porolines.case import Case
from porolines.limits import steady_warnings, zero_porosity
from porolines.simulation import Simulation

from helpers import A0


def thin_packing(alpha, **phase):
    """A packing with little porosity to lose (phi_f0 = 0.05)."""
    return Case(dimensionless=dict(a0=A0, beta=5.0, porosity=0.05),
                schedule=dict(phases=[dict(rate=alpha, **phase)]), numerics=dict(output_interval=5.0))


def test_steady_state_foresees_zero_porosity_and_the_largest_rate():
    (message,) = steady_warnings(Simulation(thin_packing(0.01, until=["steady"])))
    assert "alpha = 0.01 would compact the packing to zero porosity at r = 0.723 b" in message
    largest = float(message.rsplit("alpha = ", 1)[1])
    # independent check: at that rate the steady rim porosity is just zero
    law = porolines.create_law("kelvin-voigt", beta=5.0)
    phi_rim = porolines.steady_cavity(law, largest, A0).phi(1.0)
    assert phi_rim == pytest.approx(zero_porosity(0.05), rel=2e-3)
    assert steady_warnings(Simulation(thin_packing(0.9 * largest, until=["steady"]))) == []


def test_transient_run_stops_at_zero_porosity_and_keeps_its_result():
    with pytest.raises(porolines.SolverError, match="zero porosity at r = 0.99") as info:
        porolines.solve(thin_packing(0.01, until=["steady"]))
    partial = info.value.solution
    assert not partial.completed
    assert partial["porosity change"][-1].min() == pytest.approx(zero_porosity(0.05), abs=1e-9)
    assert np.all(partial["porosity change"][:-1].min(axis=1) > zero_porosity(0.05))


def test_cli_warns_before_solving(tmp_path, capsys):
    from porolines import cli

    path = tmp_path / "thin.yaml"
    path.write_text("dimensionless: {a0: 0.0119, beta: 5, porosity: 0.05}\n"
                    "schedule: {phases: [{rate: 0.01, duration: 10}]}\n")
    assert cli.main(["validate", str(path)]) == 0
    assert "warning: alpha = 0.01 would compact the packing to zero porosity" in capsys.readouterr().err


def test_transient_run_stops_when_the_cavity_reaches_the_rim(monkeypatch):
    """The rim guard, moved in to a = 0.1 b so that q16 reaches it."""
    import porolines.limits

    monkeypatch.setattr(porolines.limits, "RIM", 0.1)
    case = Case(dimensionless=dict(a0=A0, beta=5.0),
                schedule=dict(phases=[dict(rate=0.004, duration=90.0)]), numerics=dict(output_interval=1.0))
    with pytest.raises(porolines.SolverError, match="cavity reached the rim") as info:
        porolines.solve(case)
    radius = info.value.solution["cavity radius"]
    assert radius[-1] == pytest.approx(0.1, rel=1e-9) and np.all(radius[:-1] < 0.1)
