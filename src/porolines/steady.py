"""The semi-analytic steady state (paper eqs. B14-B17), for any elastic law
and any permeability law.

At steady state the solid is at rest, v_s = alpha / r + (k/k0) sigma_r = 0,
so the stress solves d(sigma)/dr = -alpha / (r k(phi)/k0) from sigma(a) = 0,
with phi = f^-1(sigma); for constant permeability sigma = -alpha ln(r / a).
The cavity radius solves

    a_ss^2 = a0^2 + 2 I(a_ss),   I(r) = -integral_r^1 s phi_ss(s) ds,

by Brent's method; I by adaptive quadrature (constant permeability: the
(r - a)^(2/3) behaviour at the wall is integrable and handled by QUADPACK),
or integrated with sigma by an adaptive Runge-Kutta method.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from .errors import SteadyStateError
from .laws import PermeabilityLaw, StressLaw


@dataclass(frozen=True)
class SteadyState:
    """The steady solution for one injection rate (dimensionless).

    ``cavity_radius`` is a_ss; the methods take radii r in [a_ss, 1] (any
    array shape) and return fields of the same shape.
    """

    alpha: float
    cavity_radius: float
    law: StressLaw
    permeability: PermeabilityLaw | None = None
    _profile: object = field(default=None, repr=False)  # dense sigma(r), I(r)

    def stress(self, r):
        r = np.asarray(r, dtype=float)
        if self._profile is None:
            return -self.alpha * np.log(r / self.cavity_radius)
        return self._profile(r)[0]

    def phi(self, r):
        return self.law.elastic_inverse(self.stress(r))

    def pressure(self, r):
        """Fluid pressure p = sigma - sigma(1) (p(1) = 0), units of K."""
        return self.stress(r) - self.stress(1.0)

    def integral(self, r):
        """I(r) = -integral_r^1 s phi_ss(s) ds."""
        r = np.asarray(r, dtype=float)
        if self._profile is None:
            return np.vectorize(lambda s: _integral(self.law, self.alpha, self.cavity_radius, s))(r)
        return self._profile(r)[1] - self._profile(1.0)[1]

    def displacement(self, r):
        """Radial displacement u = r - sqrt(r^2 - 2 I(r)) (eq. B11)."""
        r = np.asarray(r, dtype=float)
        integral = self.integral(r)
        return 2 * integral / (r + np.sqrt(r**2 - 2 * integral))

    @property
    def cavity_area(self) -> float:
        return np.pi * self.cavity_radius**2


def _integral(law: StressLaw, alpha: float, a: float, r: float) -> float:
    """I(r) for constant permeability and cavity radius a."""
    def integrand(s):
        return -s * float(law.elastic_inverse(np.array([-alpha * np.log(s / a)]))[0])

    value, _ = quad(integrand, r, 1.0, epsabs=1e-15, epsrel=1e-13, limit=200)
    return value


def steady_profile(law: StressLaw, permeability: PermeabilityLaw, alpha: float, a: float):
    """sigma(r) and K(r) = integral_a^r s phi ds, so that I(r) = K(r) - K(1)."""
    def rhs(r, z):
        phi = law.elastic_inverse(np.array([z[0]]))
        mobility = permeability.relative(phi)[0]
        return [-alpha / (r * mobility), r * phi[0]]

    sol = solve_ivp(rhs, (a, 1.0), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-16,
                    dense_output=True)
    if not sol.success:
        raise SteadyStateError(f"steady-state profile failed at alpha = {alpha:g}: {sol.message}")
    return sol.sol


def steady_cavity(law: StressLaw, alpha: float, a0: float,
                  permeability: PermeabilityLaw | None = None) -> SteadyState:
    """Solve a^2 = a0^2 + 2 I(a) for the steady cavity radius at rate alpha."""
    if permeability is not None and permeability.constant:
        permeability = None
    if alpha == 0:
        return SteadyState(alpha, a0, law, permeability)

    def mismatch(a):
        if permeability is None:
            return a**2 - a0**2 - 2 * _integral(law, alpha, a, a)
        try:
            return a**2 - a0**2 + 2 * steady_profile(law, permeability, alpha, a)(1.0)[1]
        except SteadyStateError:  # k -> 0 before the rim: the packing collapses, I(a) -> inf
            return -1.0

    upper = 1 - 1e-12
    if not mismatch(upper) > 0:
        raise SteadyStateError(f"no steady cavity inside the cell at alpha = {alpha:g}")
    a_ss = brentq(mismatch, a0, upper, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    profile = None if permeability is None else steady_profile(law, permeability, alpha, a_ss)
    return SteadyState(alpha, a_ss, law, permeability, profile)
