"""The semi-analytic steady state (paper eqs. B14-B17), for any elastic law
and any permeability law, in any geometry (d = 1, 2, 3).

At steady state the solid is at rest, v_s = alpha / r^(d-1) + (k/k0) sigma_r
= 0, so the stress solves d(sigma)/dr = -alpha / (r^(d-1) k(phi)/k0) from
sigma(a) = 0, with phi = f^-1(sigma); for constant permeability sigma =
-alpha g(r; a), g = r - a, ln(r/a), 1/a - 1/r (:meth:`Geometry.potential`).
The cavity radius solves

    a_ss^d = a0^d + d I(a_ss),   I(r) = -integral_r^1 s^(d-1) phi_ss(s) ds,

by Brent's method; I by adaptive quadrature (constant permeability: the
(r - a)^(2/3) behaviour at the wall is integrable and handled by QUADPACK),
or integrated with sigma by an adaptive Runge-Kutta method.

A piston under a load P (MODEL.md, Mechanical driving) comes to rest with
no flow, alpha = 0: the stress is uniform, sigma = -P, so is phi = phi_P =
f^-1(-P), and solid volume gives the wall's position in closed form,

    a_ss^d = (a0^d - phi_P) / (1 - phi_P)

(:func:`steady_under_load`), whatever the permeability and the piston.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from .errors import SteadyStateError
from .geometry import CYLINDRICAL, Geometry
from .laws import PermeabilityLaw, StressLaw


@dataclass(frozen=True)
class SteadyState:
    """The steady solution for one injection rate (dimensionless).

    ``cavity_radius`` is a_ss; the methods take radii r in [a_ss, 1] (any
    array shape) and return fields of the same shape. ``load``: the load
    P/K on a piston at rest (then alpha = 0 and sigma = -P).
    """

    alpha: float
    cavity_radius: float
    law: StressLaw
    permeability: PermeabilityLaw | None = None
    geometry: Geometry = CYLINDRICAL
    _profile: object = field(default=None, repr=False)  # dense sigma(r), I(r)
    load: float = 0.0

    def stress(self, r):
        r = np.asarray(r, dtype=float)
        if self._profile is None:
            return -self.load - self.alpha * self.geometry.potential(r, self.cavity_radius)
        return self._profile(r)[0]

    def phi(self, r):
        return self.law.elastic_inverse(self.stress(r))

    def pressure(self, r):
        """Fluid pressure p = sigma - sigma(1) (p(1) = 0), units of K."""
        return self.stress(r) - self.stress(1.0)

    def integral(self, r):
        """I(r) = -integral_r^1 s^(d-1) phi_ss(s) ds, any shape of r in [a_ss, 1].

        For constant permeability, by one cumulative quadrature: adaptive
        quadrature over each interval between consecutive radii, summed from
        the rim, so that a profile costs about one integral, not one each."""
        r = np.asarray(r, dtype=float)
        if self._profile is not None:
            return self._profile(r)[1] - self._profile(1.0)[1]
        points, where = np.unique(np.append(r.ravel(), 1.0), return_inverse=True)
        pieces = [_integral(self.law, self.alpha, self.cavity_radius, lo, self.geometry, hi,
                            self.load)
                  for lo, hi in zip(points[:-1], points[1:])]
        beyond = np.append(np.cumsum(pieces[::-1])[::-1], 0.0)  # I at each point
        return beyond[where[:-1]].reshape(r.shape)

    def displacement(self, r):
        """Radial displacement u, r^d - (r - u)^d = d I(r) (eq. B11)."""
        r = np.asarray(r, dtype=float)
        return self.geometry.displacement(r, self.integral(r))

    @property
    def size(self) -> float:
        """The cavity's measure in this geometry (:meth:`Geometry.size`)."""
        return float(self.geometry.size(self.cavity_radius))


def _integral(law: StressLaw, alpha: float, a: float, r: float,
              geometry: Geometry = CYLINDRICAL, upper: float = 1.0, load: float = 0.0) -> float:
    """I(r) for constant permeability and cavity radius a (the integral to
    ``upper`` instead of the rim, if given; ``load``: a piston's, at rest)."""
    def integrand(s):
        sigma = -load - alpha * geometry.potential(s, a)
        return -geometry.area_factor(s) * float(law.elastic_inverse(np.array([sigma]))[0])

    value, _ = quad(integrand, r, upper, epsabs=1e-15, epsrel=1e-13, limit=200)
    return value


def steady_profile(law: StressLaw, permeability: PermeabilityLaw, alpha: float, a: float,
             geometry: Geometry = CYLINDRICAL):
    """sigma(r) and K(r) = integral_a^r s^(d-1) phi ds, so that I(r) = K(r) - K(1)."""
    def rhs(r, z):
        phi = law.elastic_inverse(np.array([z[0]]))
        mobility = permeability.relative(phi)[0]
        s = geometry.area_factor(r)
        return [-alpha / (s * mobility), s * phi[0]]

    sol = solve_ivp(rhs, (a, 1.0), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-16,
                    dense_output=True)
    if not sol.success:
        raise SteadyStateError(f"steady-state profile failed at alpha = {alpha:g}: {sol.message}")
    return sol.sol


def steady_cavity(law: StressLaw, alpha: float, a0: float,
                  permeability: PermeabilityLaw | None = None,
                  geometry: Geometry = CYLINDRICAL) -> SteadyState:
    """Solve a^d = a0^d + d I(a) for the steady cavity radius at rate alpha."""
    if permeability is not None and permeability.constant:
        permeability = None
    if alpha == 0:
        return SteadyState(alpha, a0, law, permeability, geometry)
    d = geometry.dimension

    def mismatch(a):
        if permeability is None:
            return a**d - a0**d - d * _integral(law, alpha, a, a, geometry)
        try:
            return a**d - a0**d + d * steady_profile(law, permeability, alpha, a, geometry)(1.0)[1]
        except SteadyStateError:  # k -> 0 before the rim: the packing collapses, I(a) -> inf
            return -1.0

    upper = 1 - 1e-12
    if not mismatch(upper) > 0:
        raise SteadyStateError(f"no steady cavity inside the cell at alpha = {alpha:g}")
    a_ss = brentq(mismatch, a0, upper, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    profile = None if permeability is None else steady_profile(law, permeability, alpha, a_ss, geometry)
    return SteadyState(alpha, a_ss, law, permeability, geometry, profile)


def steady_under_pressure(law: StressLaw, pressure: float, a0: float,
                          permeability: PermeabilityLaw | None = None,
                          geometry: Geometry = CYLINDRICAL) -> SteadyState:
    """The steady state at injection pressure P = p(a) - p(b) = -sigma(1)
    (units of K): the rate alpha at which the steady stress at the rim is
    -P, by Brent's method on alpha (for constant permeability in the
    paper's cell, P = alpha ln(1/a_ss) with a_ss(alpha) the cavity)."""
    if pressure == 0:
        return steady_cavity(law, 0.0, a0, permeability, geometry)

    def mismatch(alpha):
        return -float(steady_cavity(law, alpha, a0, permeability, geometry).stress(1.0)) - pressure

    # a first guess: with constant k, a_ss >= a0 gives P(alpha) <= alpha g(1; a0);
    # a permeability that falls with compaction raises P(alpha), so bracket both ways
    low = pressure / float(geometry.potential(1.0, a0))
    try:
        below = mismatch(low)
        for _ in range(200):
            if below <= 0:
                break
            low /= 2
            below = mismatch(low)
        high = 2 * low
        above = mismatch(high)
        for _ in range(200):
            if above >= 0:
                break
            low, high = high, 2 * high
            below, above = above, mismatch(high)
    except SteadyStateError:
        raise SteadyStateError(f"no steady cavity inside the cell at pressure {pressure:g} K "
                               "(the cavity would reach the rim)") from None
    if not below <= 0 <= above:
        raise SteadyStateError(f"no steady rate found for the pressure {pressure:g} K")
    alpha = brentq(mismatch, low, high, xtol=1e-15 * high, rtol=4 * np.finfo(float).eps)
    return steady_cavity(law, alpha, a0, permeability, geometry)


def steady_under_load(law: StressLaw, load: float, a0: float,
                      permeability: PermeabilityLaw | None = None,
                      geometry: Geometry = CYLINDRICAL) -> SteadyState:
    """The rest state of a piston under load P (units of K): sigma = -P
    everywhere, phi_P = f^-1(-P), a_ss^d = (a0^d - phi_P) / (1 - phi_P)
    (the module docstring). SteadyStateError if phi_P is not finite or the
    wall would reach the rim."""
    d = geometry.dimension
    phi = float(law.elastic_inverse(np.array([-float(load)]))[0])
    if not np.isfinite(phi) or phi <= -1:
        raise SteadyStateError(f"law '{law.name}' gives no strain for the load {load:g} K")
    measure = (a0**d - phi) / (1 - phi)
    if not measure < 1:
        raise SteadyStateError(f"under the load {load:g} K the piston would reach the rim")
    if permeability is not None and permeability.constant:
        permeability = None
    return SteadyState(0.0, float(measure ** (1 / d)), law, permeability, geometry, load=float(load))
