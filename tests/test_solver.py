"""The transient solver against independent values: the semi-analytic steady
state, the solid-volume identity, grid convergence, and the physics of
relaxation and phase switches."""

import math

import numpy as np
import pytest

import porolines

from helpers import A0, ALPHA, dimensionless_case, errors_against_lagrangian, q16_phases

STEADY_CASES = [
    ("hertz", 0.0, None),
    ("kelvin-voigt", 5.0, None),
    ("linear", 0.0, None),
    ("kelvin-voigt", 5.0, {"elastic": "linear"}),
]


@pytest.mark.parametrize("law, beta, parameters", STEADY_CASES)
def test_long_injection_reaches_semi_analytic_steady_state(law, beta, parameters):
    case = dimensionless_case(
        [dict(rate=ALPHA, until=["steady"])], beta=beta, law=law, law_parameters=parameters,
        events=dict(steady_tolerance=1e-9), output_interval=50.0,
    )
    sol = porolines.solve(case)
    a_ss = porolines.steady_state(case, ALPHA).cavity_radius
    # measured 4.3e-7 (hertz) to 9.2e-7 (kelvin-voigt): the grid's -0.067/N^2 and
    # what the steady tolerance leaves (7e-8 before the faces' conductances, issue 22)
    assert sol["cavity radius"][-1] == pytest.approx(a_ss, rel=1e-6)
    # and the whole profile: phi against f^-1(-alpha ln(r/a_ss)) at the cell centres
    ss = porolines.steady_state(case, ALPHA)
    r, phi = sol["r"][-1], sol["porosity change"][-1]
    assert np.max(np.abs(phi - ss.phi(r))) < 2e-3 * np.max(np.abs(phi))


def test_steady_outputs_match_the_closed_forms():
    """Displacement, pressure and solid velocity at the steady state of the
    transient run: p = -alpha ln r (constant k, p(1) = 0), u from eq. B11 by
    quadrature (porolines.steady_state), v_s = 0. Measured: p 2e-8 relative
    (the steady flux is uniform between centres, where the faces'
    conductances are exact), u 6.3e-6 relative (at the first cell: the
    porosity of a cell is its mean, the stress its centre's)."""
    case = dimensionless_case([dict(rate=ALPHA, until=["steady"])], law="hertz",
                              events=dict(steady_tolerance=1e-10), output_interval=50.0)
    sol = porolines.solve(case)
    ss = porolines.steady_state(case, ALPHA)
    r = sol["r"][-1]
    pressure = -ALPHA * np.log(r)
    assert np.max(np.abs(sol["pressure"][-1] - pressure)) < 5e-6 * np.max(pressure)
    assert sol["injection pressure"][-1] == pytest.approx(-ALPHA * np.log(ss.cavity_radius), rel=5e-6)
    u = ss.displacement(r)
    assert np.max(np.abs(sol["displacement"][-1] - u)) < 1e-5 * np.max(np.abs(u))
    assert np.max(np.abs(sol["solid velocity"][-1])) < 1e-6 * ALPHA / ss.cavity_radius


def solid_volume(sol, k):
    """sum_i (1 - phi_i) V_i and sum_i phi_i V_i of output k."""
    r = sol["r faces"][k]
    volumes = (r[1:] ** 2 - r[:-1] ** 2) / 2
    return np.sum((1 - sol["porosity change"][k]) * volumes), np.sum(sol["porosity change"][k] * volumes)


def test_solid_volume_is_conserved_to_round_off(q16_solution):
    sol = q16_solution
    exact = (1 - A0**2) / 2
    drift = [abs(solid_volume(sol, k)[0] / exact - 1) for k in range(len(sol))]
    assert max(drift) <= 1e-13  # the issue asks for 1e-10; measured 2e-16
    # the same identity read as a^2 - a0^2 = -2 sum phi_i V_i, at peak injection
    k = int(np.argmax(sol["cavity radius"]))
    a = sol["cavity radius"][k]
    assert a**2 - A0**2 == pytest.approx(-2 * solid_volume(sol, k)[1], rel=1e-9)
    assert a > 10 * A0  # a real deformation, not a trivially conserved rest state


def test_q16_has_three_cycles_of_opening_and_closing(q16_solution):
    sol = q16_solution
    t, a, phase = sol["time"], sol["cavity radius"], sol.phase
    assert len(sol.phase_names) == 6 and sol.phase_names[1] == "relaxation 1"
    for k in range(3):
        inj = phase == 2 * k
        assert a[inj].max() > 0.15  # close to a_ss = 0.1708 after 90 T_pe
    assert t[-1] == pytest.approx(540.0)


def test_relaxation_closes_monotonically_and_phi_returns_to_zero():
    case = dimensionless_case(q16_phases(90.0, 600.0), beta=5.0, output_interval=2.0)
    sol = porolines.solve(case)
    relax = sol.phase == 1
    a = sol["cavity radius"][relax]
    assert np.all(np.diff(a) < 0)
    assert a[-1] < a[0] and a[-1] > A0
    # halfway closed well before the end, and phi almost back to zero
    assert a[-1] - A0 < 0.1 * (a[0] - A0)
    phi = np.abs(sol["porosity change"][relax])
    assert phi[-1].max() < 0.1 * phi[0].max()


def test_phase_switches_keep_a_and_phi_continuous(q16_solution):
    sol = q16_solution
    t = sol["time"]
    switches = np.flatnonzero(np.diff(sol.phase) != 0)
    assert switches.size == 5
    for k in switches:
        assert t[k] == t[k + 1]
        assert sol["cavity radius"][k + 1] == sol["cavity radius"][k]
        np.testing.assert_array_equal(sol["porosity change"][k + 1], sol["porosity change"][k])
    # while the stress jumps: stopping injection removes the drag at once
    k = switches[0]
    assert sol["injection pressure"][k] > 0.5 * ALPHA * math.log(1 / 0.2)
    assert abs(sol["injection pressure"][k + 1]) < 0.2 * sol["injection pressure"][k]


def test_outputs_at_user_times_independent_of_steps(q16_solution):
    t = q16_solution["time"]
    grid_times = t[np.isclose(t % 1.0, 0.0) | np.isclose(t % 1.0, 1.0)]
    np.testing.assert_allclose(np.unique(grid_times), np.arange(0.0, 541.0), atol=1e-9)


def crossing_time(t, y, level):
    """Where y first falls through level after its peak, by cubic interpolation."""
    peak = int(np.argmax(y))
    k = peak + int(np.flatnonzero(y[peak:] < level)[0])
    from scipy.interpolate import CubicSpline
    from scipy.optimize import brentq
    window = slice(max(k - 3, 0), k + 3)
    spline = CubicSpline(t[window], y[window] - level)
    return brentq(spline, t[k - 1], t[k])


def test_closed_event_ends_relaxation_at_the_crossing_time():
    fraction = 3.0  # a = 4 a0, reached about 175 T_pe after injection stops
    closing = [dict(rate=ALPHA, duration=30.0), dict(rate=0.0, until=["closed"])]
    events = dict(closed_fraction=fraction)
    reference = porolines.solve(dimensionless_case(
        q16_phases(30.0, 400.0), beta=5.0, output_interval=0.5, cells=100))
    # the same grid for both, so only the event location differs
    ended = porolines.solve(dimensionless_case(closing, beta=5.0, events=events,
                                               output_interval=5.0, cells=100))
    t_ref = crossing_time(reference["time"], reference["cavity radius"] / A0 - 1, fraction)
    assert ended["time"][-1] == pytest.approx(t_ref, rel=1e-5)
    assert ended["cavity radius"][-1] / A0 - 1 == pytest.approx(fraction, rel=1e-6)


def test_steady_event_ends_injection_when_da_dt_falls_below_tolerance():
    tol = 1e-4
    case = dimensionless_case([dict(rate=ALPHA, until=["steady"])], beta=5.0,
                              events=dict(steady_tolerance=tol), output_interval=1.0)
    sol = porolines.solve(case)
    v = sol["cavity velocity"]
    assert v[-1] == pytest.approx(tol, rel=1e-4)
    assert np.all(v[1:-1] > tol)


def observed_orders(values):
    """log2 of successive difference ratios for grids doubling in N."""
    d = np.abs(np.diff(values, axis=0))
    return np.log2(d[:-1] / d[1:])


@pytest.mark.parametrize("law, beta", [("kelvin-voigt", 5.0), ("hertz", 0.0)])
def test_second_order_convergence_in_injection_and_relaxation(law, beta):
    """a(t) at t = 30 (injection) and 120 (relaxation) for N = 50 ... 800.

    Measured orders (stretching 1.5): 1.97-1.99 for Kelvin-Voigt (beta = 5),
    1.99-2.01 for Hertz (beta = 0), in both phases (README, "Convergence")."""
    values = []
    for n in (50, 100, 200, 400, 800):
        case = dimensionless_case(q16_phases(90.0, 40.0), beta=beta, law=law, cells=n,
                                  rtol=1e-10, atol=1e-13, output_interval=30.0,
                                  max_steps_per_output=50000)
        sol = porolines.solve(case)
        t = sol["time"]
        values.append([sol["cavity radius"][np.flatnonzero(np.isclose(t, tk))[0]] for tk in (30.0, 120.0)])
    orders = observed_orders(np.array(values))
    assert np.all(orders[-2:] > 1.8), orders
    assert np.all(orders[-2:] < 2.3), orders


def test_a_phase_whose_end_event_already_holds_ends_at_once():
    """Relaxing a packing at rest until closed: it is closed from the start."""
    phases = [dict(rate=0.0, until=["closed"]), dict(rate=ALPHA, duration=10.0)]
    sol = porolines.solve(dimensionless_case(phases, beta=5.0, output_interval=1.0))
    first = sol.phase == 0
    assert np.all(sol["time"][first] == 0.0)
    assert sol["time"][-1] == pytest.approx(10.0)


@pytest.mark.parametrize("integrator", ["explicit", "compiled-rk45", "ida"])
def test_transient_converges_to_an_independent_lagrangian_solution(integrator):
    """a(t) through injection and relaxation against tests/lagrangian.py
    (nodes moving with the solid, LSODA), Richardson-extrapolated from 400
    and 800 cells; porolines' error must fall at second order to it.
    Measured: 1.95e-6 (N = 200), 4.9e-7 (400), 1.2e-7 (800), with each
    integrator (IDA on the DAE, DOP853 or the compiled RK45 on the reduced
    ODE)."""
    phases = [(ALPHA, 90.0), (0.0, 40.0)]
    errors = errors_against_lagrangian(
        phases, [10.0, 30.0, 90.0, 120.0, 130.0], A0,
        lambda cells: dimensionless_case([dict(rate=a, duration=d) for a, d in phases], beta=5.0,
                                         output_interval=10.0, cells=cells, rtol=1e-9,
                                         atol=1e-12, integrator=integrator),
        cells=(200, 400))
    assert errors[1] < 1e-6
    assert 1.8 < math.log2(errors[0] / errors[1]) < 2.2


@pytest.mark.parametrize("law, beta, numerics, chosen", [
    ("kelvin-voigt", 5.0, {}, "compiled"),
    ("kelvin-voigt", 5.0, {"integrator": "explicit"}, "explicit"),
    ("hertz", 0.0, {}, "ida"),  # no viscosity: stiff
    ("kelvin-voigt", 1e-3, {}, "ida"),  # beta below BETA_EXPLICIT: stiff
    ("kelvin-voigt", 5.0, {"stretching": 4.0}, "ida"),  # wall cells too thin
    ("kelvin-voigt", 5.0, {"integrator": "ida"}, "ida"),
    ("hertz", 0.0, {"integrator": "ida"}, "ida"),
])
def test_auto_picks_the_integrator_and_the_run_says_which(law, beta, numerics, chosen):
    case = dimensionless_case(q16_phases(5.0, 5.0), beta=beta, law=law, cells=50,
                              output_interval=5.0, **numerics)
    assert porolines.solve(case).stats["integrator"] == chosen


def test_explicit_cannot_be_asked_for_a_law_without_viscosity(workdir, capsys):
    from helpers import run

    status, _, err = run(capsys, "validate", workdir / "q16.yaml", "--set",
                         "numerics.integrator=explicit", "--set", "packing.etak=0 Pa*s*m^2")
    assert status == 2 and "numerics.integrator: explicit cannot be used" in err
    assert "(use auto or ida)" in err  # only the integrators that can run it
    for law, beta in (("hertz", 0.0), ("kelvin-voigt", 0.0)):  # a case built in Python too
        case = dimensionless_case(q16_phases(5.0, 5.0), beta=beta, law=law, cells=20,
                                  integrator="explicit")
        with pytest.raises(porolines.PorolinesError, match="numerics.integrator: explicit cannot be used"):
            porolines.solve(case)


def test_the_reduced_model_answers_for_the_current_rate_and_branches():
    """The reduced ODE keeps its last state; asked again at the same z after
    the rate, the pressure or the branches changed, it must solve anew."""
    from porolines.grid import Grid
    from porolines.reduced import ReducedModel
    from porolines.residual import Discretisation

    law = porolines.create_law("hysteretic", {"unloading": 0.2}, beta=5.0)
    disc = Discretisation(Grid.graded(20, 1.5), law, A0, ALPHA)
    model = ReducedModel(disc)
    z = model.z_of(disc.initial_state()[0])
    injecting = model(0.0, z).copy()
    disc.alpha = 0.0
    assert np.all(model(0.0, z) == 0) and np.any(injecting != 0)
    disc.alpha, disc.branch = ALPHA, ~disc.branch  # every cell on the unloading branch
    np.testing.assert_array_equal(model(0.0, z), ReducedModel(disc)(0.0, z))
    assert np.all(np.abs(model(0.0, z)) > np.abs(injecting))  # a fifth of the viscosity
    disc.alpha, disc.pressure = float("nan"), 0.01
    assert np.all(np.isfinite(model(0.0, z))) and model(0.0, z)[-1] > 0


@pytest.mark.parametrize("control, geometry", [("rate", "cylindrical"), ("pressure", "cylindrical"),
                                               ("rate", "planar"), ("pressure", "spherical")])
def test_the_reduced_model_solves_a_batch_as_each_state_alone(control, geometry):
    """The outputs of a step are solved together (one call of the compiled
    kernel): each state's stresses and rates are bit for bit those of its
    own solve, with kinks on mixed branches, a permeability that falls
    under compaction, and a held pressure; and they satisfy the DAE's own
    rows, written in numpy (porolines.residual), to round-off."""
    from porolines.geometry import GEOMETRIES
    from porolines.grid import Grid
    from porolines.reduced import ReducedModel
    from porolines.residual import Discretisation

    law = porolines.create_law("hysteretic", {"unloading": 0.2}, beta=5.0)
    permeability = porolines.create_permeability("kozeny-carman", {}, porosity=0.51)
    disc = Discretisation(Grid.graded(30, 1.5), law, A0, ALPHA, permeability=permeability,
                          pressure_control=control == "pressure", geometry=GEOMETRIES[geometry])
    disc.branch[:, ::3] = True
    if control == "pressure":
        disc.alpha, disc.pressure = float("nan"), 0.01
    rng = np.random.default_rng(7)
    z = np.empty((5, 31))
    z[:, :-1] = -0.02 * rng.random((5, 30))  # compacted cells
    z[:, -1] = 1 + 10 * rng.random(5)
    y, yp = ReducedModel(disc).solve_all(z)
    res = np.empty(disc.size)
    for k in range(5):
        alone = ReducedModel(disc).solve(z[k])
        np.testing.assert_array_equal(y[k], alone[0])
        np.testing.assert_array_equal(yp[k], alone[1])
        disc.residual(0.0, y[k], yp[k], res)  # the DAE's own rows: a state of the model
        assert np.max(np.abs(res[1:-1:2])) <= 1e-10 * np.max(np.abs(y[k, 1:-1:2]))
        assert np.max(np.abs(res[0:-1:2])) <= 1e-12 * np.max(np.abs(yp[k, 0:-1:2]))
        assert abs(res[-1]) <= 1e-12 * abs(yp[k, -1])
    assert np.all(y[:, 1:-1:2] != 0) and np.ptp(yp[:, -1]) > 0  # the states differ


def test_outputs_before_a_failing_one_are_kept():
    """The explicit integrator solves a step's outputs together; if a law
    fails at one of them, the outputs before it still come (one by one)
    and the failing one raises, as when they were solved in turn (here a
    state that is not finite: outside the model's domain)."""
    from porolines.explicit import ExplicitIntegrator
    from porolines.solution import Recording

    case = dimensionless_case([dict(rate=ALPHA, duration=1.0)], beta=5.0, cells=20)
    sim = porolines.Simulation(case)
    integrator = ExplicitIntegrator(sim, Recording())
    z = integrator.model.z_of(integrator.disc.initial_state()[0])
    states = {0.1: z, 0.2: z * 1.01, 0.3: np.full_like(z, np.nan)}
    outputs = integrator._outputs(np.array(list(states.values())))
    first, second = next(outputs), next(outputs)
    np.testing.assert_array_equal(first[0], integrator.model.solve(z)[0])
    assert first[0][-1] == 1 and second[0][-1] == pytest.approx(1.01)
    with pytest.raises(porolines.PorolinesError, match="outside the model's domain"):
        next(outputs)


@pytest.mark.parametrize("law, parameters, permeability", [
    ("kelvin-voigt", None, "constant"), ("hysteretic", {"unloading": 0.2}, "kozeny-carman")])
def test_outputs_made_on_demand_are_those_made_during_the_run(law, parameters, permeability):
    """porolines.solve keeps only (x, A) at each output of the explicit
    integrator and solves for the stresses and rates when first asked; a
    sink that takes complete outputs gets them during the run. The two
    solutions agree bit for bit in every variable, and a solution pickled
    (as a study sends it) carries its outputs complete."""
    import pickle

    from porolines.phases import integrate
    from porolines.solution import Recording

    class Eager:  # a sink with no defer: every output complete
        def __init__(self):
            self.recording = Recording()

        def output(self, *args):
            self.recording.output(*args)

        def phase_ended(self, record):
            self.recording.phase_ended(record)

    case = dimensionless_case(q16_phases(20.0, 20.0), beta=5.0, law=law, law_parameters=parameters,
                              permeability=permeability, porosity=0.51, cells=40,
                              output_interval=0.5, integrator="explicit")
    sim = porolines.Simulation(case)
    lazy = sim.solve()
    assert lazy.history._pending is not None  # nothing solved yet
    sink = Eager()
    stats = integrate(sim, sink)
    eager = sim.finish(sink.recording, stats, True)
    assert lazy.history._pending is not None and eager.history._pending is None
    again = pickle.loads(pickle.dumps(lazy))
    for name in eager.names:
        np.testing.assert_array_equal(lazy[name], eager[name], err_msg=name)
        np.testing.assert_array_equal(again[name], eager[name], err_msg=name)
    if law == "hysteretic":  # the outputs are on both branches
        assert lazy.history.branch.any() and not lazy.history.branch.all()


def test_a_history_whose_outputs_fail_to_resolve_says_so_every_time():
    """Outputs made on demand are solved when first asked for; if that
    fails (a law's error at an output state), asking again fails the same
    way, and the cavity's measure, which needs no solve, still answers."""
    from porolines.solution import History

    calls = []

    def pending():
        calls.append(1)
        raise porolines.LawError("law 'x': returned elastic = nan")

    h = History(None, None, None, None, None, pending, np.array([1.0, 2.0]))
    for _ in range(2):
        with pytest.raises(porolines.LawError, match="returned elastic"):
            h.y
    assert len(calls) == 2 and np.array_equal(h.measure(), [1.0, 2.0])


def test_a_case_with_overrides_pickles_with_its_text():
    import pickle

    from helpers import CASES
    from porolines.casefile import load_case

    case = load_case(CASES / "q16.yaml", ["numerics.cells=40"])
    again = pickle.loads(pickle.dumps(case))
    assert "cells: 40" in again.as_yaml() and again.numerics.cells == 40


@pytest.mark.parametrize("case", [
    dimensionless_case([dict(rate=ALPHA / (1 + k % 2), duration=20 / 3) for k in range(6)]
                       + [dict(rate=0.0, duration=20.0)], beta=5.0, law="hysteretic",
                       law_parameters=dict(unloading=0.2), integrator="ida", cells=40,
                       output_interval=1.0),
    dimensionless_case([dict(rate=ALPHA, duration=20.0), dict(rate=0.0, until=["closed"])],
                       events=dict(closed_fraction=3.0), integrator="ida", cells=40,
                       output_interval=2.5),
    dimensionless_case([dict(pressure=0.05, duration=10.0)], beta=1.0, integrator="ida",
                       cells=40, permeability="kozeny-carman", porosity=0.4),
], ids=["switches", "closed event, elastic", "pressure, permeability"])
def test_ida_through_its_c_api_takes_the_steps_of_ida_through_scikit_sundae(case, monkeypatch):
    """IDA in its own loop from output to output (porolines.sundials, the
    default) and IDA stepped from Python through scikit-sundae, one step
    per call (where the C API cannot be reached): the same steps, roots,
    switches and outputs, and IDA's own step count equals the count of
    the steps taken one by one."""
    direct, stepped = both_ways(monkeypatch, lambda: porolines.solve(case))
    assert direct.stats["steps"] == stepped.stats["steps"] > 50
    assert direct.stats["switches"] == stepped.stats["switches"]
    if case.law.name == "hysteretic":
        assert direct.stats["switches"] >= 2  # located inside the phases
    assert [p.reason for p in direct.phases] == [p.reason for p in stepped.phases]
    np.testing.assert_array_equal(direct["time"], stepped["time"])
    np.testing.assert_allclose(direct["cavity radius"], stepped["cavity radius"],
                               rtol=1e-13, atol=0)


def both_ways(monkeypatch, run):
    """``run()`` with IDA made through its C API, then through scikit-sundae's
    step (porolines.sundials made unavailable): both results, each
    checked to have gone the way it says."""
    from porolines import sundials

    calls, solve = [0], sundials.IDA.solve

    def counted(self, t):
        calls[0] += 1
        return solve(self, t)

    with monkeypatch.context() as patch:
        patch.setattr(sundials.IDA, "solve", counted)
        direct = run()
        assert calls[0] > 0, "IDA's C API was not used"
        patch.setattr(sundials, "available", lambda: False)
        calls[0] = 0
        stepped = run()
        assert calls[0] == 0
    return direct, stepped


def test_ida_caps_the_steps_between_outputs_across_switches(monkeypatch):
    """max_steps_per_output counts IDA's steps since the last output through
    the restarts at the law's switches: 100 steps, then the error, at the
    same step both ways (the C API's max_num_steps is what is left)."""
    from porolines.errors import SolverError

    law = dict(law="hysteretic", law_parameters=dict(unloading=0.2), integrator="ida",
               cells=40, output_interval=1000.0)
    fast, slow = dict(rate=4 * ALPHA, duration=3), dict(rate=ALPHA / 4, duration=300)
    first = porolines.solve(dimensionless_case([fast], beta=5.0, **law))
    case = dimensionless_case([fast, slow], beta=5.0, max_steps_per_output=100, **law)

    def run():
        with pytest.raises(SolverError, match="more than 100 steps without reaching") as info:
            porolines.solve(case, restart=first)
        return info.value

    direct, stepped = both_ways(monkeypatch, run)
    assert direct.stats["steps"] == stepped.stats["steps"] == 101
    assert direct.stats["switches"] == stepped.stats["switches"] >= 2
    assert direct.time == stepped.time


def test_ida_hears_a_stop_within_a_step(monkeypatch):
    """A stop asked for inside an output interval (here once IDA's events
    have been evaluated beyond t = 20 T_pe, between outputs 45 T_pe apart)
    ends the run within the step where it was asked, both ways; what came
    before is kept."""
    from porolines import phases
    from porolines.errors import SolverError
    from porolines.simulation import Simulation

    case = dimensionless_case(q16_phases(), beta=5.0, integrator="ida", cells=40,
                              output_interval=45.0)
    reached = [0.0]
    events = phases.Events.__call__

    def watched(self, t, y, yp, values):
        reached[0] = max(reached[0], t)
        events(self, t, y, yp, values)

    monkeypatch.setattr(phases.Events, "__call__", watched)

    def run():
        reached[0] = 0.0
        with pytest.raises(SolverError) as info:
            Simulation(case).solve(stop=lambda: reached[0] > 20.0)
        return info.value

    direct, stepped = both_ways(monkeypatch, run)
    assert direct.reason == stepped.reason == "interrupted"
    assert abs(direct.stats["steps"] - stepped.stats["steps"]) <= 1
    assert 20.0 < direct.time < 20.5 and 20.0 < stepped.time < 20.5
    assert list(direct.solution["time"]) == list(stepped.solution["time"]) == [0.0]


def test_ida_counts_the_steps_before_a_law_fails_in_its_residual(monkeypatch):
    """A law's error raised in IDA's residual (in Python: here Kelvin-Voigt's
    compiled form is refused) comes out as the run's error, with IDA's
    steps up to it counted, both ways."""
    from porolines import lawkernels
    from porolines.errors import LawError, SolverError
    from porolines.residual import Discretisation

    case = dimensionless_case(q16_phases(), beta=5.0, integrator="ida", cells=40,
                              output_interval=45.0)
    monkeypatch.setattr(lawkernels, "stress_kernels", lambda law, phi_zero: None)
    residual = Discretisation.residual  # the law's methods, which IDA calls
    calls = [0]

    def failing(self, t, y, yp, res):
        calls[0] += 1
        if calls[0] == 400:
            raise LawError("law 'x' failed here")
        return residual(self, t, y, yp, res)

    monkeypatch.setattr(Discretisation, "residual", failing)

    def run():
        calls[0] = 0
        with pytest.raises(SolverError, match="failed here") as info:
            porolines.solve(case)
        return info.value

    direct, stepped = both_ways(monkeypatch, run)
    assert direct.stats["steps"] == stepped.stats["steps"] > 100
    assert direct.time == stepped.time


def test_ida_native_residual_falls_back_on_python_where_it_declines(monkeypatch):
    """Where IDA's native residual declines (a stress that is not finite:
    here the law's params made NaN in its context alone, so that it
    declines at every call), the Python residual gives IDA the values: the
    run takes the steps and gives the outputs of IDA stepped through
    scikit-sundae, and the native residual counts none of its calls."""
    from porolines import kernel, residual

    init = residual.NativeResidual.__init__
    made = []

    def declining(self, disc):
        init(self, disc)
        self.nan_params = np.full(self.compiled.params.size, np.nan)
        self.context[kernel.NATIVE_PARAMS] = self.nan_params.ctypes.data
        made.append(self)

    monkeypatch.setattr(residual.NativeResidual, "__init__", declining)
    case = dimensionless_case([dict(rate=ALPHA, duration=20.0)], beta=5.0, integrator="ida",
                              cells=30, output_interval=2.0)
    direct, stepped = both_ways(monkeypatch, lambda: porolines.solve(case))
    assert made and all(native.calls() == 0 for native in made)
    assert direct.stats["steps"] == stepped.stats["steps"] > 20
    assert direct.stats["residual_calls"] == stepped.stats["residual_calls"]
    np.testing.assert_array_equal(direct["cavity radius"], stepped["cavity radius"])


def test_ida_native_callbacks_free_the_solver_and_hear_signals(monkeypatch):
    """Where IDA's callbacks are all native code (the elastic case as
    Kelvin-Voigt at beta = 0, no stop asked for): the Jacobian in Python is never called, yet every IDA frees
    its SuperLU_MT solver (its native Jacobians count as factored); and
    the native root function asks Python for the signals that came at every
    call (here a stand-in for PyErr_CheckSignals that fails at its 30th
    call, as it does where a handler raised): IDA stops there."""
    import ctypes

    from porolines import kernel, residual, sundials
    from porolines.errors import SolverError

    case = dimensionless_case([dict(rate=ALPHA, duration=20.0)], beta=0.0, law_parameters={},
                              integrator="ida", cells=30, output_interval=20.0)  # Kelvin-Voigt
    python_jacobians, freed, close = [0], [], sundials.IDA.close
    jacobian = sundials.IDA._jacobian

    def counted(self, *args):
        python_jacobians[0] += 1
        return jacobian(self, *args)

    def closing(self):
        solver = self._solver
        close(self)
        if solver:
            freed.append(self._factored)

    monkeypatch.setattr(sundials.IDA, "_jacobian", counted)
    monkeypatch.setattr(sundials.IDA, "close", closing)
    solution = porolines.solve(case)
    assert solution.stats["jacobian_evaluations"] > 5 and python_jacobians[0] == 0
    assert freed and all(freed)

    checks = [0]

    @ctypes.CFUNCTYPE(ctypes.c_int)
    def failing():
        checks[0] += 1
        return -1 if checks[0] == 30 else 0

    init = residual.NativeResidual.__init__

    def with_failing(self, disc):
        init(self, disc)
        self.context[kernel.NATIVE_SIGNALS] = ctypes.cast(failing, ctypes.c_void_p).value

    monkeypatch.setattr(residual.NativeResidual, "__init__", with_failing)
    with pytest.raises(SolverError, match="IDA failed: Event-detection"):
        porolines.solve(case)
    assert checks[0] == 30


THREADS = """
import sys, threading
sys.path.insert(0, {tests!r})
import numpy as np
import porolines
from helpers import ALPHA, dimensionless_case

case = dimensionless_case([dict(rate=ALPHA, duration=200.0)], beta=0.0, law_parameters={{}},
                          integrator="ida", cells=400, output_interval=50.0)  # Kelvin-Voigt
alone = porolines.solve(case)["cavity radius"]
found = [None, None]

def solve(k):
    found[k] = porolines.solve(case)["cavity radius"]
threads = [threading.Thread(target=solve, args=(k,)) for k in range(2)]
for thread in threads:
    thread.start()
for thread in threads:
    thread.join()
assert all(np.array_equal(radius, alone) for radius in found), found
print("same")
"""


def test_ida_solves_in_two_threads_at_once_as_in_turn():
    """SuperLU_MT, IDA's linear solver, keeps state of its own beyond each
    solver: two of its factorisations at once, in two threads, crash (as
    they did with IDASolve called without the GIL, by hand). IDA is
    called holding the GIL (ctypes' PyDLL), which a thread in the
    factorisation never lets go: two threads' all-native solves at once
    give the outputs of one alone, bit for bit (in a process of its own,
    which a crash would end; with IDASolve through CDLL it crashed in
    each of 5 tries, a race, not a certainty)."""
    import subprocess
    import sys
    from pathlib import Path

    code = THREADS.format(tests=str(Path(__file__).parent))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert (done.returncode, done.stdout) == (0, "same\n"), done.stderr[-2000:]


def test_a_signals_handler_that_raises_stops_an_all_native_ida_run():
    """An interrupt while IDA runs all-native: the native root function
    runs the handler (here SIGALRM's, raising KeyboardInterrupt 0.2 s in,
    of a run of about 1.5 s whose one output is at its end), IDA stops
    within a step, and ctypes (the PyDLL) raises the handler's exception
    as IDASolve returns: the run ends "interrupted", before that output
    (without the native signal check the handler would run only once IDA
    had reached it)."""
    import signal

    from porolines.errors import SolverError

    case = dimensionless_case([dict(rate=ALPHA, duration=400.0)], beta=0.0, law_parameters={},
                              integrator="ida", cells=1600, output_interval=400.0)
    porolines.solve(dimensionless_case([dict(rate=ALPHA, duration=1.0)], beta=0.0,
                                       law_parameters={}, integrator="ida", cells=1600,
                                       output_interval=1.0))  # IDA's code loaded before the alarm

    def handler(signum, frame):
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGALRM, handler)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        with pytest.raises(SolverError) as caught:
            porolines.solve(case)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, before)
    assert caught.value.reason == "interrupted" and caught.value.time < 400.0


def test_ida_caps_the_steps_after_an_output_alike_both_ways(monkeypatch):
    """The cap on the steps between outputs, met after a few outputs of a
    phase (here lowered to 2 once the run has passed t = 10 T_pe): the same
    step and time both ways, each of its steps counted once (IDA's steps
    through the C API, scikit-sundae's calls that advance when stepped)."""
    from porolines import ida
    from porolines.errors import SolverError

    case = dimensionless_case(q16_phases(30.0, 30.0), beta=5.0, integrator="ida", cells=40,
                              output_interval=2.0)
    emit = ida.IDAIntegrator.emit

    def tightening(self, *args):
        emit(self, *args)
        if self.recorder.last_output > 10.0:
            self.numerics = self.numerics.model_copy(update=dict(max_steps_per_output=2))

    monkeypatch.setattr(ida.IDAIntegrator, "emit", tightening)

    def run():
        with pytest.raises(SolverError, match="more than 2 steps without reaching") as info:
            porolines.solve(case)
        return info.value

    direct, stepped = both_ways(monkeypatch, run)
    assert direct.stats["steps"] == stepped.stats["steps"]
    assert direct.time == stepped.time > 10.0
    assert len(direct.solution) == len(stepped.solution) > 6


def test_ida_makes_the_outputs_before_a_root_found_beyond_them(monkeypatch):
    """Outputs 2 T_pe apart and a law that switches inside steps that pass
    them (a run continued from another at a change of rate): both ways
    take the same steps and switches and make every output before each
    root, in IDA's own loop (whose roots stop at the output time) as when
    scikit-sundae steps it (whose step may find a root beyond an output)."""
    law = dict(law="hysteretic", law_parameters=dict(unloading=0.2), integrator="ida",
               cells=40)
    fast, slow = dict(rate=4 * ALPHA, duration=3), dict(rate=ALPHA / 4, duration=300)
    first = porolines.solve(dimensionless_case([fast], beta=5.0, output_interval=1000.0, **law))
    case = dimensionless_case([fast, slow], beta=5.0, output_interval=2.0, **law)
    direct, stepped = both_ways(monkeypatch, lambda: porolines.solve(case, restart=first))
    assert direct.stats["steps"] == stepped.stats["steps"]
    assert direct.stats["switches"] == stepped.stats["switches"] >= 4
    np.testing.assert_array_equal(direct["time"], stepped["time"])
    np.testing.assert_allclose(direct["cavity radius"], stepped["cavity radius"],
                               rtol=1e-12, atol=0)
