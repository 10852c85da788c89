"""The semi-analytic steady state against closed forms and the paper's
trapezoidal-rule recipe."""

import numpy as np
import pytest
from scipy.optimize import brentq

import porolines
from porolines import steady_cavity

from helpers import A0, ALPHA


def linear_law_cavity(alpha, a0):
    """For f(phi) = phi, I(a) = alpha [ln(1/a)/2 - (1 - a^2)/4] in closed form."""
    def g(a):
        return a**2 - a0**2 - 2 * alpha * (np.log(1 / a) / 2 - (1 - a**2) / 4)
    return brentq(g, a0, 1 - 1e-12, xtol=1e-15)


@pytest.mark.parametrize("alpha", [1e-4, ALPHA, 0.02])
def test_linear_law_matches_closed_form(alpha):
    law = porolines.create_law("linear")
    a_ss = steady_cavity(law, alpha, A0).cavity_radius
    assert a_ss == pytest.approx(linear_law_cavity(alpha, A0), rel=1e-12)


def test_hertz_matches_paper_trapezoid_recipe():
    """Eq. B17 with I(a) by the trapezoidal rule on a very fine graded grid."""
    law = porolines.create_law("hertz")
    a_ss = steady_cavity(law, ALPHA, A0).cavity_radius

    def trapezoid_mismatch(a):
        s = a + (1 - a) * np.linspace(0, 1, 400001) ** 3
        integrand = s * (ALPHA * np.log(s / a)) ** (2 / 3)
        return a**2 - A0**2 - 2 * np.trapezoid(integrand, s)

    assert a_ss == pytest.approx(brentq(trapezoid_mismatch, A0, 0.9, xtol=1e-14), rel=1e-9)


def test_steady_fields_are_consistent():
    """u(a_ss) = a_ss - a0 (the wall started at the port), u(1) = 0, p(1) = 0,
    sigma(a) = 0, and phi = f^-1(sigma) for the Hertzian law."""
    ss = steady_cavity(porolines.create_law("hertz"), ALPHA, A0)
    a = ss.cavity_radius
    assert ss.displacement(a) == pytest.approx(a - A0, rel=1e-10)
    assert ss.displacement(1.0) == pytest.approx(0.0, abs=1e-15)
    assert ss.pressure(1.0) == 0.0 and ss.stress(a) == 0.0
    r = np.linspace(a, 1, 7)
    np.testing.assert_allclose(ss.phi(r), -(ALPHA * np.log(r / a)) ** (2 / 3), rtol=1e-14)


def test_steady_state_of_a_physical_case_uses_its_alpha():
    """16 mL/min in the paper's cell with T_pe = 1.5 s gives alpha = 0.00399."""
    from porolines.case import Case

    b, mu = 0.10525, 0.012
    case = Case(
        cell=dict(outer_radius=b, gap=1.44e-3, port_radius=1.25e-3),
        fluid=dict(viscosity=mu),
        packing=dict(porosity=0.51, Kk=mu * b**2 / 1.5, etak=5 * mu * b**2),
        schedule=dict(phases=[dict(rate=16e-6 / 60, duration=135.0)]),
    )
    assert case.alpha(16e-6 / 60) == pytest.approx(0.0039909, rel=1e-4)
    assert case.parameters().beta == pytest.approx(5.0)
    ss = porolines.steady_state(case, 16e-6 / 60)
    expected = steady_cavity(porolines.create_law("hertz"), case.alpha(16e-6 / 60), 1.25e-3 / b)
    assert ss.cavity_radius == pytest.approx(expected.cavity_radius, rel=1e-14)


def test_the_steady_integral_by_cumulative_quadrature_matches_its_closed_form():
    """Linear law: I(r) = alpha [s^2/2 ln(s/a) - s^2/4]_r^1, at radii in any
    order and with repeats (one cumulative quadrature serves them all)."""
    ss = steady_cavity(porolines.create_law("linear"), ALPHA, A0)
    a = ss.cavity_radius
    r = np.array([[0.9, a, 0.3], [0.3, 1.0, a + 1e-6]])
    closed = ALPHA * ((-0.25 - np.log(a) / 2) - (r**2 / 2 * np.log(r / a) - r**2 / 4))
    np.testing.assert_allclose(ss.integral(r), closed, rtol=1e-12, atol=1e-18)
