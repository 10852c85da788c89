"""Pressure-controlled injection: a phase holds p(a) - p(b) and the rate
follows, checked against the closed-form steady state, the independent
Lagrangian solver under the same rim condition, and conservation."""

import json
import math

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

import porolines
from porolines.casefile import load_case
from porolines.geometry import GEOMETRIES

from helpers import A0, ALPHA, dimensionless_case, errors_against_lagrangian, run

P = 0.02  # P/K: compaction of a few percent, as at 16 mL/min


def test_steady_state_under_pressure_in_closed_form():
    """Linear law, constant k, the paper's cell: P = alpha ln(1/a) and
    a^2 = a0^2 + 2 alpha (-ln(a)/2 - (1 - a^2)/4), solved here by hand."""
    def cavity(a):
        alpha = P / math.log(1 / a)
        return a**2 - A0**2 - 2 * alpha * (-math.log(a) / 2 - (1 - a**2) / 4)

    a = brentq(cavity, A0 * (1 + 1e-9), 0.9, xtol=1e-15)
    ss = porolines.steady_under_pressure(porolines.create_law("linear"), P, A0)
    assert ss.cavity_radius == pytest.approx(a, rel=1e-10)
    assert ss.alpha == pytest.approx(P / math.log(1 / a), rel=1e-10)
    assert -ss.stress(1.0) == pytest.approx(P, rel=1e-12)


@pytest.mark.parametrize("integrator, beta", [("compiled", 5.0), ("explicit", 5.0), ("ida", 5.0),
                                              ("ida", 0.0)])
def test_a_held_pressure_reaches_its_steady_state_and_conserves_the_solid(integrator, beta):
    case = dimensionless_case([dict(pressure=P, until=["steady"]), dict(rate=0.0, duration=30.0)],
                              beta=beta, integrator=integrator, output_interval=5.0,
                              events={"steady_tolerance": 1e-9})
    sol = porolines.solve(case)
    steady = porolines.Simulation(case).steady_states[0]
    held = sol.phase == 0
    assert sol.phases[0].reason == "steady"
    # the pressure is held at every output, and the rate found is recorded
    np.testing.assert_allclose(sol["injection pressure"][held], P, rtol=1e-12)
    end = np.flatnonzero(held)[-1]
    assert sol["cavity radius"][end] == pytest.approx(steady.cavity_radius, rel=2e-6)
    assert sol["injection rate"][end] == pytest.approx(steady.alpha, rel=1e-4)
    assert np.all(sol["injection rate"][~held] == 0)
    state = sol.history.state(sol.kinematics, slice(None))
    solid = (1 - state.a**2) / 2 - np.sum(state.phi * state.volumes, axis=-1)
    assert np.ptp(solid) < 1e-15


@pytest.mark.parametrize("geometry", ["cylindrical", "spherical"])
def test_pressure_controlled_transient_converges_to_the_lagrangian_solver(geometry):
    """a(t) under a held pressure, then at rate 0, against tests/lagrangian.py
    with the same rim condition (sigma(1) = -P, v_s(1) = 0), Richardson-
    extrapolated from 400 and 800 nodes: second order. Measured (N = 100 /
    200): cylindrical 1.07e-5 / 2.67e-6, spherical 6.2e-6 / 1.5e-6."""
    errors = errors_against_lagrangian(
        [("pressure", P, 40.0), (0.0, 30.0)], [2.0, 10.0, 40.0, 45.0, 70.0], 0.05,
        lambda cells: dimensionless_case(
            [dict(pressure=P, duration=40.0), dict(rate=0.0, duration=30.0)], beta=5.0,
            geometry=geometry, a0=0.05, cells=cells, rtol=1e-9, atol=1e-12, output_interval=1.0),
        d=GEOMETRIES[geometry].dimension)
    assert errors[1] < 4e-6, errors
    assert 1.8 < math.log2(errors[0] / errors[1]) < 2.3, errors


def pressure_case(workdir, packing=None, phase=None):
    data = yaml.safe_load((workdir / "q16.yaml").read_text())
    data["packing"] = packing or {"porosity": 0.4, "bulk_modulus": "2 kPa",
                                  "permeability": "4.4e-8 m^2", "etak": "6.65e-4 Pa*s*m^2"}
    data["schedule"] = {"phases": [phase or {"pressure": "40 Pa", "duration": "60 s"},
                                   {"rate": "0 mL/min", "duration": "30 s"}]}
    data["numerics"] = {"cells": 100}
    path = workdir / "pressure.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_steady_json_gives_the_rate_and_cavity_of_a_pressure_phase(workdir, capsys):
    path = pressure_case(workdir)
    status, out, err = run(capsys, "steady", path, "--json")
    assert status == 0, err
    (phase,) = json.loads(out)["phases"]
    case = load_case(path)
    ss = porolines.Simulation(case).steady_states[0]
    assert phase["control"] == "pressure" and phase["pressure_Pa"] == pytest.approx(40.0)
    assert phase["rate_m3_s"] == pytest.approx(ss.alpha * case.scales().rate, rel=1e-12)
    assert phase["cavity_radius_m"] == pytest.approx(ss.cavity_radius * 0.10525, rel=1e-12)
    assert phase["cavity_area_m2"] == pytest.approx(math.pi * phase["cavity_radius_m"]**2)


@pytest.mark.parametrize("packing, phase, message", [
    ({"porosity": 0.4, "Kk": "8.86e-5 Pa*m^2"}, None, "packing.bulk_modulus: Value error, a phase that holds"),
    (None, {"pressure": "40 Pa", "rate": "16 mL/min", "duration": "60 s"},
     "exactly one of 'rate' and 'pressure'"),
    (None, {"duration": "60 s"}, "exactly one of 'rate' and 'pressure'"),
    (None, {"pressure": "40 mL/min", "duration": "60 s"}, "expected [mass]"),
])
def test_bad_pressure_input_is_one_line_exit_2(workdir, capsys, packing, phase, message):
    path = pressure_case(workdir, packing, phase)
    status, out, err = run(capsys, "validate", path)
    assert status == 2 and message in err and str(path) in err, err
    assert len(err.strip().splitlines()) == 1


def test_a_pressure_beyond_what_the_packing_bears_is_warned(workdir, capsys):
    """At steady state sigma(b) = -P, so a Hertzian packing of porosity 0.4
    bears P < K |f(phi_zero)| = 2 kPa (2/3)^(3/2) = 1089 Pa."""
    path = pressure_case(workdir, phase={"pressure": "2 kPa", "duration": "60 s"})
    status, out, err = run(capsys, "validate", path)
    assert status == 0
    assert "2000 Pa would compact the packing to zero porosity at the rim" in err
    assert f"bears is about {2000 * (2 / 3) ** 1.5:.4g} Pa" in err
    status, out, err = run(capsys, "run", path)  # and a run stops there, saying what was held
    assert status == 1
    assert "zero porosity at r = " in err and "the pressure is more than it bears (as " \
        "'porolines validate' warns: its steady state does too)" in err


def test_a_pressure_case_runs_and_records_its_rate(workdir, capsys):
    """The shipped example, on a coarse grid: the file records the rate
    found (m^3/s), and the pressure held at every output of the phase. The
    rate grows as the cavity opens (the drop ln(b/a) shrinks) toward the
    steady 15.86 mL/min."""
    from porolines import results

    path = workdir / "pressure.yaml"
    status, out, err = run(capsys, "run", path, "--set", "numerics.cells=100")
    assert status == 0, err
    sol, _ = results.read(path.with_suffix(".h5"))
    held = sol.phase == 0
    assert sol.units("injection rate") == "m^3/s"
    np.testing.assert_allclose(sol["injection pressure"][held], 14.0, rtol=1e-10)
    rate = sol["injection rate"][held]
    assert np.all(np.diff(rate) > 0) and 0.99 * 15.86 < rate[-1] * 6e7 < 15.86


def test_a_held_pressure_of_zero_draws_fluid_back_and_the_summary_says_so(workdir, capsys):
    """cases/pressure.yaml relaxing at 0 Pa instead of 0 mL/min: the
    cavity pushes fluid back out through the port, the injection rate is
    negative throughout the relaxation, most so as it starts (measured:
    -1.57 mL/min at N = 100), and the summary says so in one line under that
    phase; the shipped case (a held rate of 0) has no such line."""
    from porolines import results

    path = workdir / "pressure.yaml"
    status, out, err = run(capsys, "run", path, "--set", "numerics.cells=100", "--no-plots")
    assert status == 0 and "negative" not in out, err
    zero = "schedule.phases.1={name: relaxation, pressure: 0 Pa, duration: 135 s}"
    status, out, err = run(capsys, "run", path, "--set", "numerics.cells=100", "--set", zero,
                           "--no-plots", "--force")
    assert status == 0, err
    sol, _ = results.read(path.with_suffix(".h5"))
    rate = sol["injection rate"][sol.phase_slice(1)] * 6e7  # mL/min
    assert np.all(rate < 0) and np.argmin(rate) == 0 and -1.6 < rate[0] < -1.5
    lines = out.splitlines()
    where = lines.index("  relaxation: 135 to 270 s, ended by duration")
    assert lines[where + 1] == (f"    injection rate negative, down to {rate[0]:.3g} mL/min at "
                                "t = 135 s: fluid drawn back through the port")
    assert sum("negative" in line for line in lines) == 1


@pytest.mark.parametrize("integrator", ["explicit", "ida"])
def test_holding_the_pressure_a_rate_reached_continues_the_rate_and_the_state(integrator):
    """A rate phase, then a phase holding the injection pressure it ended
    at: the stresses re-solved under the pressure give back the same rate
    and state at the switch (to the stresses' tolerance), and the rate then
    moves on smoothly."""
    first = dimensionless_case([dict(rate=ALPHA, duration=30.0)], beta=5.0,
                               integrator=integrator, output_interval=1.0)
    reached = porolines.solve(first)["injection pressure"][-1]
    both = dimensionless_case([dict(rate=ALPHA, duration=30.0),
                               dict(pressure=float(reached), duration=10.0)],
                              beta=5.0, integrator=integrator, output_interval=1.0)
    sol = porolines.solve(both)
    end, start = np.flatnonzero(sol.phase == 0)[-1], np.flatnonzero(sol.phase == 1)[0]
    assert sol["time"][end] == sol["time"][start] == pytest.approx(30.0)
    assert sol["injection rate"][start] == pytest.approx(ALPHA, rel=1e-9)  # measured 5e-13
    np.testing.assert_array_equal(sol["cavity radius"][start], sol["cavity radius"][end])
    np.testing.assert_allclose(sol["stress"][start], sol["stress"][end], rtol=1e-6, atol=1e-12)
    rates = sol["injection rate"][sol.phase == 1]
    assert np.all(np.abs(np.diff(rates)) < 0.02 * ALPHA)  # no jump after the switch


@pytest.mark.parametrize("integrator", ["explicit", "ida"])
def test_a_held_pressure_with_a_permeability_that_falls_finds_its_steady_state(integrator):
    """Planar, Kozeny-Carman: the falling permeability raises the rim's
    stress above alpha (1 - a0), so the rate's first guess is too high (it
    once crashed steady and run); the steady state holds -sigma(1) = P, and
    the run reaches it."""
    case = dimensionless_case([dict(pressure=0.004, until=["steady"])], beta=5.0,
                              geometry="planar", a0=0.05, permeability="kozeny-carman",
                              porosity=0.51, events={"steady_tolerance": 1e-10},
                              integrator=integrator)
    steady = porolines.Simulation(case).steady_states[0]
    assert -steady.stress(1.0) == pytest.approx(0.004, rel=1e-12)
    assert steady.alpha < 0.004 / (1 - 0.05)  # below the constant-k guess
    sol = porolines.solve(case)  # 4e-7 short (2e-6 when stopped at |da/dt| < 1e-9)
    assert sol["cavity radius"][-1] == pytest.approx(steady.cavity_radius, rel=1e-6)
    assert sol["injection rate"][-1] == pytest.approx(steady.alpha, rel=1e-4)


def test_steady_json_keys_are_fixed_whatever_the_units(workdir, capsys):
    """The SI keys are there, null, in a dimensionless case (cavity_area_m2;
    cavity_volume_m3 in a spherical cell)."""
    for geometry, key in (("cylindrical", "cavity_area_m2"), ("spherical", "cavity_volume_m3")):
        (workdir / "d.yaml").write_text(f"dimensionless: {{a0: 0.05, beta: 5, geometry: {geometry}}}\n"
                                        "schedule: {phases: [{rate: 0.004, duration: 10}]}\n")
        status, out, err = run(capsys, "steady", workdir / "d.yaml", "--json")
        assert status == 0, err
        (phase,) = json.loads(out)["phases"]
        assert key in phase and phase[key] is None and phase["rate_m3_s"] is None


def test_the_reduced_model_keeps_its_last_state_under_a_held_pressure():
    """Asked twice at the same z under a held pressure (alpha NaN), the
    reduced model answers from its cache, as under a rate."""
    from porolines.reduced import ReducedModel

    case = dimensionless_case([dict(pressure=P, duration=1.0)], beta=5.0, cells=20)
    sim = porolines.Simulation(case)
    disc = sim.discretisation()
    phase = sim.parameters.phases[0]
    disc.alpha, disc.pressure = phase.alpha, phase.pressure
    model = ReducedModel(disc)
    z = model.z_of(disc.initial_state()[0])
    first = model.solve(z)[0]
    np.testing.assert_array_equal(first, model.solve(z)[0])
    assert model.evaluations == 1
