"""Tests of tests/piston_reference.py, the independent solver for a piston
driving the packing, against closed forms: Terzaghi's consolidation (single
and double drainage), the constant-rate loading of the linear theory, steady
states, the solid volume, a time rescaling by the permeability, and its own
second-order convergence in the grid. None of them runs porolines."""

import numpy as np
import pytest

from piston_reference import (CONTROLS, PISTONS, constant_rate_load, jacobian_structure,
                              kelvin_voigt_degree, piston_fields, piston_nodes, piston_rates,
                              solve_piston, solve_piston_phases, sparse_jacobian, steady_strain,
                              steady_wall, terzaghi_degree)


def linear(phi):
    return phi


def hertz(phi):
    return phi * np.sqrt(np.abs(phi))


def hertz_inverse(sigma):
    return np.sign(sigma) * np.abs(sigma) ** (2 / 3)


# ------------------------------------------------------------------ closed forms

def test_terzaghi_degree_is_the_series_at_every_time():
    """The two forms (Fourier for T_v >= 0.25, erfc below) agree with a
    4000-term Fourier series, which converges everywhere above 1e-4, and
    with the limits U ~ 2 sqrt(T_v / pi) and U -> 1."""
    Tv = np.geomspace(1e-4, 3.0, 300)
    assert np.max(np.abs(terzaghi_degree(Tv) - terzaghi_degree(Tv, terms=4000))) < 1e-12
    small = np.array([1e-10, 1e-8, 1e-6])
    assert np.allclose(terzaghi_degree(small), 2 * np.sqrt(small / np.pi), rtol=1e-12, atol=0)
    assert terzaghi_degree(0.0) == 0.0
    assert abs(terzaghi_degree(30.0) - 1) < 1e-15
    assert np.all(np.diff(terzaghi_degree(Tv)) > 0)
    # a short series is visibly wrong at small T_v: the check above can fail
    assert abs(terzaghi_degree(1e-3, terms=3) - terzaghi_degree(1e-3)) > 0.01


def test_kelvin_voigt_degree():
    """Its limits: U(0) = 0 (phi is continuous at the step), U -> 1; as beta
    -> 0 it tends to Terzaghi; its remainder series has converged."""
    t = np.geomspace(1e-3, 5.0, 40)
    for beta in (0.1, 1.0):
        assert kelvin_voigt_degree(0.0, beta, 0.9) == 0.0
        assert abs(kelvin_voigt_degree(60.0, beta, 0.9) - 1) < 1e-12
        assert np.max(np.abs(kelvin_voigt_degree(t, beta, 0.9)
                             - kelvin_voigt_degree(t, beta, 0.9, terms=200000))) < 1e-13
    near = kelvin_voigt_degree(t[t > 0.1], 1e-6, 0.9)
    assert np.max(np.abs(near - terzaghi_degree(t[t > 0.1] / 0.81))) < 1e-5
    # the viscosity slows the start: U(t) < U_terzaghi(t)
    assert np.all(kelvin_voigt_degree(t, 1.0, 0.9) < terzaghi_degree(t / 0.81))


def test_constant_rate_load_solves_its_diffusion_problem():
    """P(t) from the series: P(0) = 0, P ~ 2 V sqrt(t / pi) at small t
    (semi-infinite, flux V), and P - V t / L -> V L / 3 at large t."""
    V, a0 = 1e-3, 0.1
    L = 1 - a0
    N = 200000  # the tail left out at t = 0 is 2 L / (pi^2 (N + 1/2)) to O(N^-3)
    tail = V * 2 * L / (np.pi**2 * (N + 0.5))
    assert abs(constant_rate_load(0.0, V, a0, terms=N) - tail) < 1e-12 * V
    t = np.array([1e-6, 1e-5])
    assert np.allclose(constant_rate_load(t, V, a0), 2 * V * np.sqrt(t / np.pi), rtol=2e-3)
    assert abs(constant_rate_load(50.0, V, a0) - V * (50 / L + L / 3)) < 1e-14


# ------------------------------------------------------------------ Terzaghi

def terzaghi_departure(P, piston="impermeable", drainage=1.0):
    """max over t of |U - U_Terzaghi| for a planar, linear, elastic packing
    under the load P (a0 = 0.1), and the converged-grid U."""
    a0 = 0.1
    L = 1 - a0
    times = np.geomspace(1e-4, 3.0, 60)
    sol = solve_piston(1, a0, linear, 0.0, P, times, piston=piston, cells=50, richardson=True)
    U = (sol.a - a0) / (steady_wall(1, a0, -P) - a0)
    return np.max(np.abs(U - terzaghi_degree(times / (L / drainage) ** 2)))


def test_impermeable_piston_is_terzaghi_consolidation():
    """Single drainage (through the rim), drainage length 1 - a0: the
    large-deformation model departs from Terzaghi at O(P), about 0.62 P
    (measured 6.18e-5, 6.18e-4, 6.16e-3 at P = 1e-4, 1e-3, 1e-2)."""
    departures = np.array([terzaghi_departure(P) for P in (1e-4, 1e-3, 1e-2)])
    assert departures[0] < 1e-4
    ratios = departures[1:] / departures[:-1]
    assert np.all((ratios > 9) & (ratios < 11)), ratios
    assert np.ptp(departures / [1e-4, 1e-3, 1e-2]) < 0.01  # one O(P) coefficient


def test_drained_piston_is_double_drainage():
    """A porous piston drains the packing at both ends: Terzaghi with the
    drainage length (1 - a0) / 2, so T_v = 4 t / (1 - a0)^2."""
    departures = np.array([terzaghi_departure(P, "drained", 2.0) for P in (1e-4, 1e-3)])
    assert departures[0] < 1e-4
    assert 9 < departures[1] / departures[0] < 11
    # and not single drainage: the check can tell the two apart
    assert terzaghi_departure(1e-4, "drained", 1.0) > 0.1


@pytest.mark.parametrize("piston, length", [("impermeable", 0.9), ("drained", 0.45)])
def test_kelvin_voigt_consolidation(piston, length):
    """A linear Kelvin-Voigt skeleton (beta = 0.5): the same O(P) departure
    from its small-strain series (measured 0.36 P impermeable, 0.29 P
    drained)."""
    a0, beta = 0.1, 0.5
    times = np.geomspace(1e-3, 5.0, 50)
    departures = []
    for P in (1e-4, 1e-3):
        sol = solve_piston(1, a0, linear, beta, P, times, piston=piston, cells=50,
                           richardson=True)
        U = (sol.a - a0) / (steady_wall(1, a0, -P) - a0)
        departures.append(np.max(np.abs(U - kelvin_voigt_degree(times, beta, length))))
    assert departures[0] < 5e-5
    assert 9 < departures[1] / departures[0] < 11


def test_constant_velocity_matches_the_linear_theory():
    """Wall-velocity control, impermeable piston, planar linear elastic: the
    load P(t) on the piston departs from the small-strain series at O(V)
    (measured 6.6e-5 relative at V = 1e-4), and a(t) = a0 + V t."""
    a0 = 0.1
    times = np.geomspace(1e-2, 1.0, 30)
    errors = []
    for V in (1e-4, 1e-3):
        sol = solve_piston(1, a0, linear, 0.0, V, times, control="velocity", cells=50,
                           richardson=True)
        assert np.max(np.abs(sol.a - a0 - V * times)) < 1e-14
        assert np.allclose(sol.velocity, V, rtol=1e-12, atol=0)
        errors.append(np.max(np.abs(sol.load / constant_rate_load(times, V, a0) - 1)))
    assert errors[0] < 2e-4
    assert 8 < errors[1] / errors[0] < 12


# ------------------------------------------------------------------ steady states

@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("piston", PISTONS)
@pytest.mark.parametrize("law, inverse, beta", [(linear, linear, 0.0), (hertz, hertz_inverse, 1.0)],
                         ids=["elastic-linear", "kelvin-voigt-hertz"])
def test_steady_state_under_load(d, piston, law, inverse, beta):
    """At rest under the load P: sigma = -P uniform, phi = f^-1(-P) uniform,
    and a_inf^d = (a0^d - phi) / (1 - phi); after unloading, back to a0."""
    a0, P = 0.2, 0.05
    phi = inverse(-P)
    sol = solve_piston_phases(d, a0, law, beta, [("load", P, 60.0), ("load", 0.0, 100.0)],
                              [60.0, 160.0], piston=piston, cells=40)
    assert abs(sol.a[0] - steady_wall(d, a0, phi)) < 1e-10
    assert np.max(np.abs(sol.phi[0] - phi)) < 1e-8
    assert np.all(sol.load == [P, 0.0])
    assert abs(sol.wall_pressure[0]) < 1e-8  # the fluid's pressure has gone
    unloaded = 1e-10 if beta == 0 else 3e-2  # Hertz unloads slowly: f'(0) = 0
    assert abs(sol.a[1] - a0) < unloaded


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("piston", PISTONS)
@pytest.mark.parametrize("law, beta", [(linear, 0.0), (hertz, 1.0)],
                         ids=["elastic-linear", "kelvin-voigt-hertz"])
def test_steady_state_after_a_move(d, piston, law, beta):
    """Velocity V for a time T, then 0: a = a0 + V T, and at rest phi =
    -(a^d - a0^d) / (1 - a^d) uniform with the load P = -f(phi)."""
    a0, V, T = 0.2, 0.2, 1.0
    sol = solve_piston_phases(d, a0, law, beta, [("velocity", V, T), ("velocity", 0.0, 60.0)],
                              [T, T + 60.0], piston=piston, cells=40)
    assert np.allclose(sol.a, a0 + V * T, rtol=1e-9, atol=0)
    phi = steady_strain(d, a0, a0 + V * T)
    assert np.max(np.abs(sol.phi[-1] - phi)) < 1e-8
    assert abs(sol.load[-1] + law(phi)) < 1e-8
    assert sol.load[0] > sol.load[-1] > 0  # the load relaxes while the fluid drains


# ------------------------------------------------------------------ the discretisation

def test_second_order_in_the_grid_and_richardson():
    """Cylindrical Kelvin-Voigt (beta = 1), load 0.2, a0 = 0.1: the change
    of a(t) falls 4x per doubling of the cells (measured 3.99 to 4.00), and
    Richardson's extrapolation is good to about 1e-10."""
    times = np.array([0.01, 0.1, 0.3, 1.0, 3.0])
    runs = np.array([solve_piston(2, 0.1, linear, 1.0, 0.2, times, cells=m).a
                     for m in (25, 50, 100, 200)])
    changes = np.max(np.abs(np.diff(runs, axis=0)), axis=1) / runs[-1, -1]
    ratios = changes[:-1] / changes[1:]
    assert np.all((ratios > 3.9) & (ratios < 4.1)), ratios
    assert changes[-1] < 1e-6  # M = 200 vs 100 (measured 6.7e-7)
    extrapolated = (4 * runs[1:] - runs[:-1]) / 3
    assert np.max(np.abs(extrapolated[-1] - extrapolated[-2])) < 1e-9
    assert np.max(np.abs(extrapolated[-1] - runs[-1])) > 1e-8  # it did extrapolate


def test_elastic_drained_convergence():
    """The stiff branch (elastic, BDF) with a drained piston and both
    controls converges at second order too."""
    times = np.array([0.05, 0.2, 1.0])
    for control, value in (("load", 0.1), ("velocity", 0.1)):
        runs = np.array([solve_piston(3, 0.2, linear, 0.0, value, times, piston="drained",
                                      control=control, cells=m).load
                         if control == "velocity" else
                         solve_piston(3, 0.2, linear, 0.0, value, times, piston="drained",
                                      control=control, cells=m).a
                         for m in (25, 50, 100)])
        changes = np.max(np.abs(np.diff(runs, axis=0)), axis=1)
        assert 3.5 < changes[0] / changes[1] < 4.5, (control, changes)


def test_solid_volume_is_kept_to_round_off():
    """a^d - a0^d = d * integral_a^1 r^(d-1) (-phi) dr through loading and
    unloading (the Lagrangian cells keep their solid: a structural check of
    phi and r as reported)."""
    for d in (1, 2, 3):
        times = np.linspace(0.0, 4.0, 9)
        sol = solve_piston_phases(d, 0.1, hertz, 0.5, [("load", 0.1, 2.0), ("load", 0.0, 2.0)],
                                  times, cells=30)
        assert np.max(np.abs(sol.solid)) < 1e-15
        integral = np.sum(np.diff(sol.r**d, axis=1) * -sol.phi, axis=1)
        assert np.allclose(sol.a**d - 0.1**d, integral, rtol=1e-12, atol=1e-16)
        assert np.all(sol.a[1:] > 0.1)
        # t = 0 is the initial state; t = 2 the end of the loading
        assert abs(sol.a[0] - 0.1) < 1e-16 and np.all(sol.phi[0] == 0) and sol.load[0] == 0.1
        assert sol.load[4] == 0.1 and sol.load[5] == 0.0


def test_permeability_rescales_time():
    """k/k0 = kappa uniform is a change of clock: a(t; kappa, beta) =
    a(kappa t; 1, kappa beta), given as a number or as a function of phi."""
    times = np.array([0.05, 0.3, 1.0])
    for beta in (0.0, 0.4):
        reference = solve_piston(2, 0.1, hertz, 2 * beta, 0.05, 2 * times, cells=40)
        for kappa in (2.0, lambda phi: 2.0 + 0 * phi):
            sol = solve_piston(2, 0.1, hertz, beta, 0.05, times, cells=40, kappa=kappa)
            assert np.allclose(sol.a, reference.a, rtol=1e-8, atol=0)
    unscaled = solve_piston(2, 0.1, hertz, 0.4, 0.05, times, cells=40)
    assert np.max(np.abs(unscaled.a - reference.a)) > 1e-3


def test_a_variable_permeability_converges_and_leaves_the_steady_state():
    """k/k0 = exp(5 phi): second order in the grid, the same steady state."""
    kappa = lambda phi: np.exp(5 * phi)  # noqa: E731
    times = np.array([0.1, 0.5, 60.0])
    runs = np.array([solve_piston(2, 0.1, linear, 0.5, 0.1, times, piston="drained",
                                  cells=m, kappa=kappa).a for m in (25, 50, 100)])
    changes = np.max(np.abs(np.diff(runs, axis=0)), axis=1)
    assert 3.7 < changes[0] / changes[1] < 4.3
    assert abs(runs[-1, -1] - steady_wall(2, 0.1, -0.1)) < 1e-9
    constant = solve_piston(2, 0.1, linear, 0.5, 0.1, times[:2], piston="drained", cells=100)
    assert np.max(np.abs(constant.a - runs[-1, :2])) > 1e-3  # kappa did change the transient


def test_the_sparse_jacobian_has_every_dependency():
    """The grouped finite-difference Jacobian that BDF uses equals a dense
    one, for every piston, control and permeability (a dependency left out
    of jacobian_structure would show as an O(1) difference)."""
    rng = np.random.default_rng(3)
    M, a0 = 12, 0.2
    for d in (1, 2, 3):
        start = piston_nodes(M, a0, 1.5) ** d
        step = 1e-7 * np.minimum(np.diff(start), np.append(np.inf, np.diff(start)[:-1]))
        y = 0.02 * rng.standard_normal(M) * np.diff(start)
        for piston in PISTONS:
            for control in CONTROLS:
                for kappa in (None, lambda phi: np.exp(3 * phi)):
                    args = (start, hertz, 0.0, d, piston, control, 0.1, kappa)

                    def fun(t, y, args=args):
                        return piston_rates(t, y, *args)

                    width, dense = jacobian_structure(M, piston, control, kappa)
                    J = sparse_jacobian(0.0, y, fun(0.0, y), fun, width, dense, step).toarray()
                    full = np.column_stack([(fun(0.0, y + h * e) - fun(0.0, y - h * e)) / (2 * h)
                                            for h, e in zip(step, np.eye(M))])
                    assert np.max(np.abs(J - full)) < 1e-4 * np.max(np.abs(full))


def test_fields_follow_the_boundary_conditions():
    """At an arbitrary state: w_M = 0; impermeable piston w_0 = alpha;
    velocity control w_0 = s(a) V; drained piston p(a) = 0; load control
    returns the held load."""
    rng = np.random.default_rng(5)
    M, a0, d = 20, 0.15, 2
    start = piston_nodes(M, a0) ** d
    y = 0.05 * np.abs(rng.standard_normal(M)) * np.diff(start)
    for piston in PISTONS:
        for control, value in (("load", 0.07), ("velocity", 0.03)):
            f = piston_fields(y, start, hertz, 0.7, d, piston, control, value)
            assert f.w[-1] == 0.0
            if piston == "impermeable":
                assert f.w[0] == f.alpha
            else:
                assert f.wall_pressure == 0.0 and f.wall_stress == -f.load
            if control == "load":
                assert f.load == value
            else:
                assert f.velocity == pytest.approx(value, rel=1e-14)
    with pytest.raises(ValueError):
        piston_fields(y, start, hertz, 0.7, d, "leaky", "load", 0.1)
    with pytest.raises(ValueError):
        piston_fields(y, start, hertz, 0.7, d, "drained", "pressure", 0.1)
