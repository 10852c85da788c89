"""Checks of a stress law's elastic part f(phi), made when a case's laws
are created (so by ``validate``, ``run`` and every Python solve), over the
porosity changes and stresses the case can reach (:func:`porolines.limits.
reachable_stress`): f(0) = 0, f increasing (porolines' convention:
compaction, phi < 0, is a compressive stress, sigma < 0), and an
``elastic_inverse`` the law defines that inverts ``elastic`` to 1e-8.

A law that breaks one of these would give a plausible steady state and fail
part-way through a run, far from its cause; the check names the law that
computes f (for a spring-and-dashpot law, the spring) and its origin.
"""

import numpy as np

from .errors import LawError
from .laws import SpringAndDashpot, StressLaw, evaluate
from .limits import zero_porosity
from .once import once

INVERSE_TOLERANCE = 1e-8  # |f(f^-1(sigma)) - sigma| / |sigma|
ZERO_TOLERANCE = 1e-12  # |f(0)|, units of K
SAMPLES = 4001  # porosity changes checked, uniform on the range, and as many near 0


def elastic_law(law: StressLaw) -> StressLaw:
    """The law that computes ``law``'s elastic part: itself, or its spring."""
    return elastic_law(law.spring) if isinstance(law, SpringAndDashpot) else law


def phi_range(f, stress: float, porosity: float | None) -> float:
    """The most negative phi the case reaches: where f falls to -``stress``
    (K units), bracketed by doubling from 1e-6 and then bisected (or where f
    stops being finite, if that comes first: the check then reports it);
    never below zero porosity (phi_f0 known) or -1."""
    floor = -1.0 if porosity is None else zero_porosity(porosity)
    phi = -1e-6
    while phi > floor and f(np.array([phi]))[0] > -stress:
        phi *= 2
    if phi <= floor:
        return floor
    low, high = phi, phi / 2  # f(low) <= -stress (or not finite) < f(high)
    for _ in range(60):
        middle = (low + high) / 2
        reached = not f(np.array([middle]))[0] > -stress  # a NaN ends the range too
        low, high = (middle, high) if reached else (low, middle)
    return low


def check_elastic(law: StressLaw, stress: float, porosity: float | None) -> None:
    """Raise :class:`LawError` (one line naming the law and its origin) if
    the elastic part of ``law`` is not zero at phi = 0, not increasing, or
    not inverted by its ``elastic_inverse`` to :data:`INVERSE_TOLERANCE`,
    for stresses down to -``stress`` (units of K) and phi above zero
    porosity (``porosity``: phi_f0, None if unknown)."""
    spring = elastic_law(law)  # checked once over a range (a fit's runs, a study's)
    once(spring, (stress, porosity), lambda: _check(spring, stress, porosity))


def _check(spring: StressLaw, stress: float, porosity: float | None) -> None:
    """:func:`check_elastic` of the law that computes the elastic part."""
    said = f"elastic law '{spring.name}' ({spring.origin})"

    def f(phi):
        return evaluate(spring.elastic, phi, expected=phi.shape)
    at_zero = f(np.zeros(1))[0]
    if not abs(at_zero) <= ZERO_TOLERANCE:
        raise LawError(f"{said}: f(0) = {at_zero:.6g}, expected 0 (no stress without "
                       "compaction)")
    low = phi_range(f, stress, porosity)
    phi = np.unique(np.concatenate([np.linspace(low, 0.0, SAMPLES),
                                    low * np.geomspace(1e-9, 1.0, SAMPLES)]))
    sigma = f(phi)
    if not np.all(np.isfinite(sigma)):
        bad = np.flatnonzero(~np.isfinite(sigma))[-1]  # the nearest to phi = 0
        raise LawError(f"{said}: f({phi[bad]:.6g}) = {sigma[bad]}, within the range the "
                       f"case reaches (phi from {low:.4g} to 0)")
    falls = np.flatnonzero(np.diff(sigma) < -1e-14 * np.abs(sigma).max())
    if falls.size or not sigma[0] < 0:
        i, j = (falls[0], falls[-1] + 1) if falls.size else (0, phi.size - 1)
        raise LawError(f"{said} is not increasing: f({phi[i]:.4g}) = {sigma[i] + 0:.4g} >= "
                       f"f({phi[j]:.4g}) = {sigma[j] + 0:.4g}; porolines needs f increasing "
                       "with f(0) = 0 (compaction, phi < 0, gives a stress sigma < 0)")
    if type(spring).elastic_inverse is StressLaw.elastic_inverse:
        return  # the bisection of the base class inverts f to round-off
    back = f(evaluate(spring.elastic_inverse, sigma, expected=sigma.shape))
    error = np.abs(back - sigma) / np.maximum(np.abs(sigma), ZERO_TOLERANCE)
    if not np.all(error <= INVERSE_TOLERANCE):
        k = int(np.nanargmax(np.where(np.isfinite(error), error, np.inf)))
        raise LawError(f"{said}: elastic_inverse does not invert elastic: f(f^-1(sigma)) is "
                       f"{error[k]:.2g} off sigma = {sigma[k]:.6g} relatively (phi = "
                       f"{phi[k]:.6g}; needed to {INVERSE_TOLERANCE:g})")
