"""The semi-analytic steady state (paper eqs. B14-B17), for any elastic law.

At steady state the flux is uniform, so sigma = -alpha ln(r / a_ss) and
phi_ss = f^-1(sigma). The cavity radius solves

    a_ss^2 = a0^2 + 2 I(a_ss),   I(r) = -integral_r^1 s phi_ss(s) ds,

which is found by Brent's method with the integral by adaptive quadrature
(the integrand's (r - a)^(2/3) behaviour at the wall is integrable and
handled by QUADPACK's endpoint treatment).
"""

from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq

from .laws import StressLaw


@dataclass(frozen=True)
class SteadyState:
    """The steady solution for one injection rate (dimensionless).

    ``cavity_radius`` is a_ss; the methods take radii r in [a_ss, 1] (any
    array shape) and return fields of the same shape.
    """

    alpha: float
    a0: float
    cavity_radius: float
    law: StressLaw

    def stress(self, r):
        return -self.alpha * np.log(np.asarray(r, dtype=float) / self.cavity_radius)

    def phi(self, r):
        return self.law.elastic_inverse(self.stress(r))

    def pressure(self, r):
        """Fluid pressure p = sigma - sigma(1) (p(1) = 0), units of K."""
        return -self.alpha * np.log(np.asarray(r, dtype=float))

    def displacement(self, r):
        """Radial displacement u = r - sqrt(r^2 - 2 I(r)) (eq. B11)."""
        r = np.asarray(r, dtype=float)
        integral = np.vectorize(lambda s: _integral(self.law, self.alpha, self.cavity_radius, s))(r)
        return r - np.sqrt(r**2 - 2 * integral)

    @property
    def cavity_area(self) -> float:
        return np.pi * self.cavity_radius**2


def _integral(law: StressLaw, alpha: float, a: float, r: float) -> float:
    """I(r) = -integral_r^1 s phi_ss(s) ds for the cavity radius a."""
    def integrand(s):
        return -s * float(law.elastic_inverse(np.array(-alpha * np.log(s / a))))

    value, _ = quad(integrand, r, 1.0, epsabs=1e-15, epsrel=1e-13, limit=200)
    return value


def steady_cavity(law: StressLaw, alpha: float, a0: float) -> SteadyState:
    """Solve a^2 = a0^2 + 2 I(a) for the steady cavity radius at rate alpha."""
    if alpha == 0:
        return SteadyState(alpha, a0, a0, law)

    def mismatch(a):
        return a**2 - a0**2 - 2 * _integral(law, alpha, a, a)

    upper = 1 - 1e-12
    if mismatch(upper) <= 0:
        raise ValueError(f"no steady cavity inside the cell at alpha = {alpha:g}")
    a_ss = brentq(mismatch, a0, upper, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return SteadyState(alpha, a0, a_ss, law)
