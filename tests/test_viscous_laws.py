"""The rate-dependent laws beyond Kelvin-Voigt: the exact loading/unloading
switch (``hysteretic``), the stress-dependent viscosity, and laws with kinks
in general (docs/threshold_dashpot.py), against independent solvers of the
same model (tests/lagrangian.py, tests/hysteresis_reference.py)."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import porolines
from porolines.case import Case
from porolines.studies import relaxation_cycles

from helpers import A0, ALPHA, dimensionless_case, q16_phases, run

DOCS = Path(__file__).resolve().parent.parent / "docs"


def same_solution(a, b):
    """Every variable of two solutions is identical, bit for bit."""
    assert a.names == b.names
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_hysteretic_tends_to_kelvin_voigt_as_unloading_tends_to_1():
    """At unloading = 1 the law skips its switch and is Kelvin-Voigt bit for
    bit. Near 1 it switches (an unloading of 1 +- 1e-3 changes the stress by
    more than the tolerance) and must still tend to Kelvin-Voigt: injection
    identical, and the cavity in relaxation off by a change linear in
    unloading - 1 (measured: the final radius is 0.464 to 0.467 (u - 1)
    wider, relatively, at u - 1 = -1e-2, -1e-3, 1e-3, 1e-2)."""
    kv = porolines.solve(dimensionless_case(q16_phases(), beta=5.0))

    def hysteretic(unloading):
        return porolines.solve(dimensionless_case(q16_phases(), beta=5.0, law="hysteretic",
                                                  law_parameters={"unloading": unloading}))

    same_solution(hysteretic(1.0), kv)
    injection, slopes = kv.phase == 0, []
    for change in (-1e-2, -1e-3, 1e-3, 1e-2):
        hy = hysteretic(1 + change)
        np.testing.assert_array_equal(hy["cavity radius"][injection], kv["cavity radius"][injection])
        slopes.append((hy["cavity radius"][-1] / kv["cavity radius"][-1] - 1) / change)
    assert 0.455 < min(slopes) and max(slopes) < 0.475, slopes


def test_stress_dependent_viscosity_with_exponent_0_is_kelvin_voigt_bit_for_bit():
    kv = porolines.solve(dimensionless_case(q16_phases(), beta=5.0))
    sd = porolines.solve(dimensionless_case(q16_phases(), beta=5.0, law="stress-dependent",
                                            law_parameters={"exponent": 0.0, "sigma_ref": 1e-3}))
    same_solution(sd, kv)


def test_stress_dependent_viscosity_converges_to_an_independent_lagrangian_solution():
    """eta = eta k (1 + |f(phi)| / sigma_ref)^m with sigma_ref = 0.002 K and
    m = 1 (the viscosity grows up to 4.5 times near the wall): a(t) against
    tests/lagrangian.py given that viscosity as a function of phi, written
    here again. Measured: the viscosity changes a(t) by 24 %; errors 2.7e-6
    (N = 200), 6.8e-7 (400), 1.7e-7 (800)."""
    import lagrangian

    sigma_ref, m, beta = 0.002, 1.0, 5.0
    hertz = porolines.create_law("hertz")

    def viscosity(phi):
        return beta * (1 + np.abs(phi) ** 1.5 / sigma_ref) ** m

    phases, times = [(ALPHA, 90.0), (0.0, 40.0)], [10.0, 30.0, 90.0, 120.0, 130.0]
    coarse, fine = (lagrangian.cavity_radius(n, A0, hertz.elastic, viscosity, phases, times)
                    for n in (400, 800))
    reference = (4 * fine - coarse) / 3
    kv = lagrangian.cavity_radius(400, A0, hertz.elastic, beta, phases, times)
    assert np.max(np.abs(coarse / kv - 1)) > 0.01  # the stress dependence matters
    errors = []
    for cells in (200, 400):
        case = dimensionless_case([dict(rate=a, duration=d) for a, d in phases], beta=beta,
                                  law="stress-dependent",
                                  law_parameters={"sigma_ref": sigma_ref, "exponent": m},
                                  output_interval=10.0, cells=cells, rtol=1e-9, atol=1e-12)
        sol = porolines.solve(case)
        t, a = sol["time"], sol["cavity radius"]
        keep = sol.distinct
        errors.append(np.max(np.abs(np.interp(times, t[keep], a[keep]) / reference - 1)))
    assert errors[1] < 1.5e-6, errors
    assert 1.8 < math.log2(errors[0] / errors[1]) < 2.2, errors


@pytest.mark.parametrize("unloading, integrator", [(0.2, "explicit"), (0.5, "explicit"), (0.2, "ida")])
def test_the_exact_switch_converges_to_an_independent_solution(unloading, integrator):
    """The hysteretic law against tests/hysteresis_reference.py (Lagrangian
    nodes, DOP853 with each cell's branch held within a step and every
    switch located on the dense output), Richardson-extrapolated from 400
    and 800 nodes: the half-time, the final area and a(t) in relaxation
    converge at second order. Measured (unloading 0.2, N = 200 / 400):
    half-time 2.9e-6 / 7.3e-7, final area 1.8e-5 / 4.4e-6, a(t) 6.7e-6 / 1.7e-6."""
    import hysteresis_reference as reference

    times = [95.0, 100.0, 120.0, 200.0]
    coarse, fine = (reference.relaxation_summary(m, A0, 5.0, unloading, ALPHA, 90.0, 180.0)
                    for m in (400, 800))
    half = (4 * fine.half_time - coarse.half_time) / 3
    final = (4 * fine.final_area - coarse.final_area) / 3
    a_coarse, a_fine = (reference.cavity_radius(m, A0, 5.0, unloading, [(ALPHA, 90.0), (0.0, 180.0)],
                                                times) for m in (400, 800))
    a_reference = (4 * a_fine - a_coarse) / 3
    errors = []
    for cells in (200, 400):
        sol = porolines.solve(dimensionless_case(
            q16_phases(90.0, 180.0), beta=5.0, law="hysteretic",
            law_parameters={"unloading": unloading}, cells=cells, rtol=1e-9, atol=1e-12,
            output_interval=1.0, integrator=integrator))
        (cycle,) = relaxation_cycles(sol, math.pi * A0**2)
        keep = sol.distinct
        a = np.interp(times, sol["time"][keep], sol["cavity radius"][keep])
        errors.append([abs(cycle.half_time / half - 1), abs(cycle.final_area / final - 1),
                       np.max(np.abs(a / a_reference - 1))])
    errors = np.array(errors)
    assert np.all(errors[1] < [2e-6, 1e-5, 3e-6]), errors
    orders = np.log2(errors[0] / errors[1])
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


@settings(max_examples=8, deadline=None)
@given(st.floats(0.03, 3.0), st.floats(0.03, 3.0))
def test_a_lower_unloading_viscosity_never_relaxes_more_slowly(u1, u2):
    """At every output the cavity of the lower unloading viscosity is no
    larger (to the integration tolerance): injection is the same, and the
    packing dilates faster in relaxation."""
    low, high = sorted((u1, u2))
    radii = [porolines.solve(dimensionless_case(
        q16_phases(20.0, 40.0), beta=5.0, law="hysteretic", law_parameters={"unloading": u},
        cells=50, output_interval=1.0))["cavity radius"] for u in (low, high)]
    assert np.all(radii[0] <= radii[1] * (1 + 1e-6))


def test_many_switches_solve_without_step_collapse():
    """20 phases alternating alpha and alpha / 2 every 6.7 T_pe (16 and 8
    mL/min every 10 s in q16), then relaxation: the cells near the wall
    switch branch at every change of rate. Measured (N = 400): 1362 steps and
    43 located switches against 811 steps for Kelvin-Voigt."""
    phases = [dict(rate=ALPHA / (1 + k % 2), duration=20 / 3) for k in range(20)]
    phases.append(dict(rate=0.0, duration=60.0))

    def steps(law, parameters=None):
        case = dimensionless_case(phases, beta=5.0, law=law, law_parameters=parameters,
                                  output_interval=1.0)
        return porolines.solve(case).stats

    kv, hy = steps("kelvin-voigt"), steps("hysteretic", {"unloading": 0.2})
    assert hy["switches"] > 20
    assert hy["steps"] < 3 * kv["steps"], (hy["steps"], kv["steps"])


def threshold_case(threshold, extra, **numerics):
    return Case(plugins=[str(DOCS / "threshold_dashpot.py")], dimensionless=dict(a0=A0, beta=5.0),
                law=dict(name="threshold-dashpot", parameters=dict(threshold=threshold, extra=extra)),
                schedule=dict(phases=q16_phases(30.0, 30.0)),
                numerics=dict(output_interval=1.0, **numerics))


def test_the_kink_example_switches_exactly():
    """docs/threshold_dashpot.py: past a compaction rate of 1e-4 / T_pe the
    dashpot is 4 times stiffer. Its switches are located, and the answer is
    the same at rtol 1e-6 and 1e-8 (measured: within 3e-6), as it is not for
    a switch left to the integrator."""
    loose, tight = (porolines.solve(threshold_case(1e-4, 3.0, rtol=rtol)) for rtol in (1e-6, 1e-8))
    assert loose.stats["switches"] > 10
    np.testing.assert_allclose(loose["cavity radius"], tight["cavity radius"], rtol=1e-5)
    kv = porolines.solve(dimensionless_case(q16_phases(30.0, 30.0), beta=5.0, output_interval=1.0))
    assert np.max(np.abs(loose["cavity radius"] / kv["cavity radius"] - 1)) > 0.1


@pytest.mark.parametrize("field, value, message", [
    ("unloading", 0, "greater than 0"), ("unloading", -0.5, "greater than 0"),
    ("unloading", ".inf", "finite"), ("unloading", ".nan", "finite"),
])
def test_bad_unloading_is_one_line_naming_the_field(workdir, capsys, field, value, message):
    case = workdir / "relaxation_unloading_0.2.yaml"
    status, out, err = run(capsys, "validate", case, "--set", f"law.parameters.{field}={value}")
    assert status == 2 and not out
    assert err.count("\n") == 1 and "relaxation_unloading_0.2.yaml: law:" in err
    assert field in err and message in err, err


@pytest.mark.parametrize("value, message", [
    (0, "greater than 0"), (-1, "greater than 0"), (".inf", "finite"),
    ("20 Pa", "'20 Pa' is a pressure, but this case gives no bulk modulus (packing.bulk_modulus)"),
    ("20 mm", "has dimension [length]"),
])
def test_bad_sigma_ref_is_one_line_naming_the_field(workdir, capsys, value, message):
    """q16 gives K k, not K: sigma_ref is a number there, in units of K."""
    case = workdir / "q16.yaml"
    status, out, err = run(capsys, "validate", case, "--set", "law.name=stress-dependent",
                           "--set", f"law.parameters.sigma_ref={value}")
    assert status == 2 and not out
    assert err.count("\n") == 1 and "sigma_ref" in err and message in err, err


@pytest.mark.parametrize("given", ["20 Pa", "0.02 kPa", "1e-2", 0.01])
def test_sigma_ref_with_units_is_divided_by_the_bulk_modulus(workdir, given):
    """cases/pressure.yaml gives K = 2 kPa: sigma_ref 20 Pa is 0.01 K, the
    law made from it the same as from the bare number 0.01 (in units of K,
    as YAML's string '1e-2' too); a pint quantity from Python as well; a
    negative pressure is refused as a negative number would be."""
    from porolines.casefile import load_case
    from porolines.materials import materials
    from porolines.units import UNITS

    def law(value):
        case = load_case(workdir / "pressure.yaml", ["law.name=stress-dependent"])
        data = case.model_dump() | {"law": {"name": "stress-dependent",
                                            "parameters": {"sigma_ref": value}}}
        return materials(Case.model_validate(data, context={"physical": None}))[0]

    assert law(given).parameters.sigma_ref == pytest.approx(0.01, rel=1e-15)
    assert law(UNITS.Quantity(20, "Pa")).parameters.sigma_ref == pytest.approx(0.01, rel=1e-15)
    phi = np.linspace(-0.05, 0, 7)
    np.testing.assert_allclose(law(given).viscosity(phi), law(0.01).viscosity(phi), rtol=1e-15)
    assert not np.allclose(law(given).viscosity(phi), law(20.0).viscosity(phi))
    with pytest.raises(porolines.LawError, match="greater than 0"):
        law("-20 Pa")
