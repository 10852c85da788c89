"""Planar, cylindrical and spherical cells: the same model in d = 1, 2, 3
dimensions, checked against closed-form steady states, the conservation
identity a^d = a0^d + d integral r^(d-1) (-phi) dr, and the independent
Lagrangian solver (tests/lagrangian.py) in each geometry."""

import math

import numpy as np
import pytest
import yaml

import porolines
from porolines import results
from porolines.casefile import load_case
from porolines.geometry import GEOMETRIES

from helpers import ALPHA, dimensionless_case, errors_against_lagrangian, run

GEOMETRY_NAMES = ("planar", "cylindrical", "spherical")
# a0, alpha per geometry: compactions of a few percent, as in the paper's cell
SETTINGS = {"planar": (0.05, ALPHA), "cylindrical": (0.0119, ALPHA), "spherical": (0.05, 3 * ALPHA)}


def case_in(geometry, phases, **more):
    a0, alpha = SETTINGS[geometry]
    phases = [dict(rate=alpha * p.pop("rate_factor", 1.0), **p) for p in phases]
    return dimensionless_case(phases, geometry=geometry, a0=a0, **more)


def linear_steady_radius(geometry, alpha, a0):
    """The steady cavity of the linear law f(phi) = phi, constant k, in
    closed form: a^d = a0^d + d alpha integral_a^1 r^(d-1) g(r; a) dr."""
    from scipy.optimize import brentq

    def integral(a):  # integral_a^1 r^(d-1) g(r; a) dr by hand
        if geometry == "planar":
            return (1 - a) ** 2 / 2
        if geometry == "cylindrical":
            return -math.log(a) / 2 - (1 - a**2) / 4
        return (1 - a**3) / (3 * a) - (1 - a**2) / 2

    d = GEOMETRIES[geometry].dimension
    return brentq(lambda a: a**d - a0**d - d * alpha * integral(a), a0, 1 - 1e-12, xtol=1e-15)


@pytest.mark.parametrize("geometry", GEOMETRY_NAMES)
def test_steady_cavity_matches_the_closed_form_for_the_linear_law(geometry):
    a0, alpha = SETTINGS[geometry]
    law = porolines.create_law("linear")
    ss = porolines.steady_cavity(law, alpha, a0, geometry=GEOMETRIES[geometry])
    assert ss.cavity_radius == pytest.approx(linear_steady_radius(geometry, alpha, a0), rel=1e-12)
    # the stress profile is -alpha g and the displacement closes the solid's volume
    r = np.linspace(ss.cavity_radius, 1, 7)
    g = {"planar": r - ss.cavity_radius, "cylindrical": np.log(r / ss.cavity_radius),
         "spherical": 1 / ss.cavity_radius - 1 / r}[geometry]
    np.testing.assert_allclose(ss.stress(r), -alpha * g, rtol=1e-14, atol=1e-18)
    assert ss.displacement(ss.cavity_radius) == pytest.approx(ss.cavity_radius - a0, rel=1e-9)


def test_planar_hertz_steady_cavity_in_closed_form():
    """Planar, Hertz, constant k: phi = -(alpha (r - a))^(2/3), so a = a0 +
    (3/5) alpha^(2/3) (1 - a)^(5/3)."""
    a0, alpha = SETTINGS["planar"]
    ss = porolines.steady_cavity(porolines.create_law("hertz"), alpha, a0,
                                 geometry=GEOMETRIES["planar"])
    a = ss.cavity_radius
    assert a == pytest.approx(a0 + 0.6 * alpha ** (2 / 3) * (1 - a) ** (5 / 3), rel=1e-12)


@pytest.mark.parametrize("integrator", ["compiled", "explicit", "ida"])
@pytest.mark.parametrize("geometry", GEOMETRY_NAMES)
def test_solid_volume_is_conserved_to_round_off_in_every_geometry(geometry, integrator):
    """(1 - a^d)/d - sum phi_i V_i, the solid's volume, through injection and
    relaxation, from the stored fields."""
    case = case_in(geometry, [dict(duration=60.0), dict(rate_factor=0.0, duration=60.0)],
                   beta=5.0, cells=100, output_interval=5.0, integrator=integrator)
    sol = porolines.solve(case)
    state = sol.history.state(sol.kinematics, slice(None))
    d = GEOMETRIES[geometry].dimension
    solid = (1 - state.a**d) / d - np.sum(state.phi * state.volumes, axis=-1)
    assert sol["cavity radius"].max() > 1.2 * SETTINGS[geometry][0]  # it did open
    assert np.ptp(solid) < 1e-15


@pytest.mark.parametrize("geometry, permeability", [
    ("planar", "constant"), ("spherical", "constant"), ("spherical", "kozeny-carman"),
    ("planar", "kozeny-carman")])
def test_long_injection_reaches_the_semi_analytic_steady_state(geometry, permeability):
    """Hertz, beta = 0, until steady; with k(phi) the steady state comes from
    the steady ODE d(sigma)/dr = -alpha / (r^(d-1) k/k0). Measured at N =
    400: the displacement within 3.4e-5 a (spherical, kozeny-carman; at the
    first cell), 1.4e-5 a (spherical), 5e-7 a (planar)."""
    case = case_in(geometry, [dict(until=["steady"])], beta=0.0, law="hertz",
                   events={"steady_tolerance": 1e-9}, permeability=permeability, porosity=0.51)
    sol = porolines.solve(case)
    steady = porolines.Simulation(case).steady_states[0]
    assert sol.phases[0].reason == "steady"
    assert sol["cavity radius"][-1] == pytest.approx(steady.cavity_radius, rel=2e-6)
    # the displacement field against the steady state's (eq. B11 in d dimensions)
    r = sol["r"][-1]
    np.testing.assert_allclose(sol["displacement"][-1], steady.displacement(r), rtol=0,
                               atol=5e-5 * steady.cavity_radius)


@pytest.mark.parametrize("geometry", ["planar", "spherical"])
def test_transient_converges_to_the_independent_lagrangian_solver(geometry):
    """a(t) through injection and relaxation against tests/lagrangian.py in
    d dimensions, Richardson-extrapolated from 400 and 800 nodes; porolines'
    error falls at second order. Measured (N = 100 / 200): planar 4.1e-6 /
    1.0e-6, spherical 3.9e-6 / 9.7e-7."""
    a0, alpha = SETTINGS[geometry]
    errors = errors_against_lagrangian(
        [(alpha, 60.0), (0.0, 40.0)], [5.0, 20.0, 60.0, 70.0, 100.0], a0,
        lambda cells: case_in(geometry, [dict(duration=60.0), dict(rate_factor=0.0, duration=40.0)],
                              beta=5.0, cells=cells, rtol=1e-9, atol=1e-12, output_interval=5.0),
        d=GEOMETRIES[geometry].dimension)
    assert errors[1] < 2e-6, errors
    assert 1.8 < math.log2(errors[0] / errors[1]) < 2.3, errors


PHYSICAL = {
    "spherical": dict(geometry="spherical", outer_radius="5 cm", port_radius="2.5 mm"),
    "planar": dict(geometry="planar", outer_radius="5 cm", port_radius="2.5 mm", area="4 cm^2"),
}


def physical_case(workdir, geometry, **cell):
    data = yaml.safe_load((workdir / "q16.yaml").read_text())
    data["cell"] = {**PHYSICAL[geometry], **cell}
    data["schedule"] = {"phases": [{"rate": "1 mL/min", "duration": "60 s"},
                                   {"rate": "0 mL/min", "duration": "30 s"}]}
    data["numerics"] = {"cells": 100}
    path = workdir / f"{geometry}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("geometry", ["spherical", "planar"])
def test_the_dimensionless_rate_of_each_geometry(workdir, geometry):
    """alpha = mu Q / (4 pi b K k) (spherical), mu Q b / (A K k) (planar)."""
    case = load_case(physical_case(workdir, geometry))
    mu, Kk, b, Q = case.fluid.viscosity, case.packing.modulus_permeability, 0.05, 1e-6 / 60
    expected = mu * Q / (4 * math.pi * b * Kk) if geometry == "spherical" else mu * Q * b / (4e-4 * Kk)
    assert case.parameters().phases[0].alpha == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("geometry, extra, message", [
    ("spherical", {"gap": "1 mm"}, "'gap' is not used by a spherical cell"),
    ("planar", {"area": None}, "a planar cell needs 'area'"),
    ("cylindrical", {"area": "1 cm^2", "gap": "1 mm"}, "'area' is not used by a cylindrical cell"),
])
def test_a_field_the_geometry_does_not_use_is_an_error_naming_it(workdir, capsys, geometry,
                                                                  extra, message):
    cell = {**PHYSICAL.get(geometry, dict(geometry="cylindrical", outer_radius="5 cm",
                                          port_radius="2.5 mm")), **extra}
    cell = {k: v for k, v in cell.items() if v is not None}
    path = physical_case(workdir, "spherical")
    data = yaml.safe_load(path.read_text())
    data["cell"] = cell
    path.write_text(yaml.safe_dump(data))
    status, out, err = run(capsys, "validate", path)
    assert status == 2 and message in err and str(path) in err and len(err.splitlines()) == 1


def test_a_spherical_run_writes_and_reads_back_its_cavity_volume(workdir, capsys):
    path = physical_case(workdir, "spherical")
    sim = porolines.Simulation(load_case(path))
    sim.solve(output=path.with_suffix(".h5"), steady=results.steady_block(sim))
    sol, attrs = results.read(path.with_suffix(".h5"))
    assert sol.size_name == "cavity volume" and "cavity area" not in sol
    assert sol.units("cavity volume") == "m^3"
    a = sol["cavity radius"]
    np.testing.assert_allclose(sol["cavity volume"], 4 / 3 * math.pi * a**3, rtol=1e-14)
    assert attrs["geometry"] == "spherical" and attrs["steady"]["cavity_volume"].size == 1
    status, out, err = run(capsys, "steady", path, "--json")
    import json

    report = json.loads(out)
    assert report["geometry"] == "spherical" and report["phases"][0]["cavity_volume_m3"] > 0


@pytest.mark.parametrize("geometry", ["planar", "spherical"])
def test_the_exact_switch_in_other_geometries_relaxes_faster_with_less_unloading_viscosity(geometry):
    """The hysteretic law's switches are geometry-blind: with unloading 0.2
    the cavity closes faster than with 1 (Kelvin-Voigt), the solid is
    conserved to round-off, and every cell ends on the unloading branch."""
    finals, d = [], GEOMETRIES[geometry].dimension
    for unloading in (1.0, 0.2):
        case = case_in(geometry, [dict(duration=60.0), dict(rate_factor=0.0, duration=30.0)],
                       beta=5.0, law="hysteretic", law_parameters={"unloading": unloading},
                       cells=100, output_interval=5.0)
        sol = porolines.solve(case)
        state = sol.history.state(sol.kinematics, slice(None))
        solid = (1 - state.a**d) / d - np.sum(state.phi * state.volumes, axis=-1)
        assert np.ptp(solid) < 1e-15
        finals.append(sol["cavity radius"][-1])
        branch = sol.history.branch  # None: unloading 1 has no kink
        assert (branch is not None and bool(branch[-1].all())) == (unloading != 1.0)
    assert finals[1] < finals[0]


@pytest.mark.parametrize("geometry", GEOMETRY_NAMES)
def test_conductance_is_the_integral_of_one_over_r_to_the_d_minus_1(geometry):
    """Geometry.conductance and its compiled copy (kernel.conductance)
    against quadrature of 1 / r^(d-1), on wide and on close radii."""
    from scipy.integrate import quad

    from porolines import kernel

    g = GEOMETRIES[geometry]
    for inner, width in [(0.01, 0.49), (0.2, 0.01), (0.9, 0.1)]:
        integral, _ = quad(lambda r: r ** (1 - g.dimension), inner, inner + width, epsabs=0,
                           epsrel=1e-13)
        assert float(g.conductance(inner, width)) == pytest.approx(1 / integral, rel=1e-12)
        assert kernel.conductance(inner, width, g.dimension) == \
            pytest.approx(float(g.conductance(inner, width)), rel=1e-14)
    # a gap of 1e-12 of the radius: the flux's 1/r^(d-1) is constant across it to 1e-12
    inner, width = 0.3, 3e-13
    assert float(g.conductance(inner, width)) * width == \
        pytest.approx(inner ** (g.dimension - 1), rel=1e-11)


@pytest.mark.parametrize("integrator, beta", [("compiled", 5.0), ("explicit", 5.0), ("ida", 0.0)])
@pytest.mark.parametrize("geometry", GEOMETRY_NAMES)
def test_steady_stresses_at_the_centres_are_exact(geometry, integrator, beta):
    """At a steady state the flux r^(d-1) dsigma/dr = -alpha is uniform, and
    the faces' conductances are exact for a uniform flux: the stresses at
    the cell centres are the closed form -alpha g(rho; a) of the grid's own
    cavity radius a (Geometry.potential), on a coarse grid too, to the
    steady tolerance; the rim's stress (the injection pressure) as well."""
    a0, alpha = SETTINGS[geometry]
    case = case_in(geometry, [dict(until=["steady"])], beta=beta, cells=40,
                   events={"steady_tolerance": 1e-11}, integrator=integrator,
                   rtol=1e-10, atol=1e-13)
    sol = porolines.solve(case)
    state = sol.history.state(sol.kinematics, slice(-1, None))
    g = GEOMETRIES[geometry]
    a, rho = state.a[-1], state.r_centres[-1]
    exact = -alpha * g.potential(rho, a)
    assert sol.phases[0].reason == "steady"
    np.testing.assert_allclose(state.sigma[-1], exact, rtol=0, atol=1e-7 * np.max(-exact))
    pressure = sol["injection pressure"][-1]  # P/K: the case is dimensionless
    assert pressure == pytest.approx(alpha * float(g.potential(1.0, a)), rel=1e-7)
