"""The interface between the core and the constitutive laws.

The core never names a law. It asks a *stress law* for the effective stress
from the porosity change and its material rate, and for the inverse of the
elastic part (the steady state needs it); it asks a *permeability law* for
k(phi)/k0. Laws are plugins, registered through :mod:`porolines.hookspecs`.

Everything here is dimensionless and vectorised over cells: ``phi`` is the
normalised porosity change (<= 0 in compaction), ``rate`` its material rate
Dphi/Dt in 1/T_pe, stresses are in units of the bulk modulus K, and arrays
are 1-D, one value per cell.
"""

from typing import Annotated, ClassVar

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationInfo

from .errors import LawError
from .lawkernels import law_kernel


class NoParameters(BaseModel):
    """Parameters of a law that has none."""

    model_config = ConfigDict(extra="forbid")


class Law:
    """What every law has: a unique ``name``, a pydantic ``Parameters`` model
    (``extra="forbid"``), and the validated parameters as ``self.parameters``.
    ``origin`` (built-in, package, file) is set on each instance by
    :func:`porolines.plugins.create_law`."""

    name: ClassVar[str]
    Parameters: ClassVar[type[BaseModel]] = NoParameters
    origin: str = "unregistered"

    def responsible(self, method: str, phi: np.ndarray) -> "Law":
        """The law whose code gave a bad value of ``method`` at ``phi`` (1-D),
        to name in the message: this one (a law built on another says which)."""
        return self


class StressLaw(Law):
    """Base class of stress laws: sigma = elastic(phi) + viscous(phi, rate).

    Subclasses must define :meth:`elastic` (increasing, f(0) = 0). A law with
    a rate-dependent part sets ``rate_dependent = True``, overrides :meth:`viscous`,
    and receives the case's dimensionless viscosity
    ``beta = eta k / (mu b^2)``. :meth:`elastic_inverse` falls back to a
    numerical inverse; override it with an analytic one where you have it.

    A law with kinks (a stress that is smooth except where some function of
    phi and the rate changes sign, as a loading/unloading switch) declares
    ``switches = K > 0`` and defines :meth:`switching`, whose K values per
    cell pick the branch. The core then calls ``viscous(phi, rate, branch)``
    with ``branch[k]`` true where switching function k is positive, holds
    each cell's branch fixed while it integrates, and locates every sign
    change in time, so that each branch is smooth and the kink is exact.
    The stress must be continuous across a switch.
    """

    rate_dependent: ClassVar[bool] = False
    switches: ClassVar[int] = 0

    def __init__(self, parameters: BaseModel, beta: float = 0.0):
        self.parameters = parameters
        self.beta = beta

    def elastic(self, phi: np.ndarray) -> np.ndarray:
        """Elastic stress f(phi), shape of ``phi``."""
        raise NotImplementedError(f"law '{self.name}' does not define elastic(phi)")

    def viscous(self, phi: np.ndarray, rate: np.ndarray, branch: np.ndarray | None = None
                ) -> np.ndarray:
        """Rate-dependent stress from phi and Dphi/Dt, shape of ``phi``.
        ``branch`` (bool, shape (switches, n)) is given to laws with
        switches only. By default :meth:`viscosity` times the rate if the
        law defines it, else zero."""
        if not self.linear_in_rate:
            return np.zeros_like(phi)
        return (self.viscosity(phi) if branch is None else self.viscosity(phi, branch)) * rate

    def viscosity(self, phi: np.ndarray, branch: np.ndarray | None = None) -> np.ndarray:
        """For a viscous stress linear in the rate, its coefficient B
        (viscous = B Dphi/Dt, units of K T_pe, shape of ``phi``; ``branch``
        as in :meth:`viscous`). Define it instead of :meth:`viscous` where
        it applies: the core then gets the rate from a stress exactly."""
        raise NotImplementedError(f"law '{self.name}' has no viscosity linear in the rate")

    @property
    def active_switches(self) -> int:
        """How many switching functions the core follows: ``switches`` for a
        rate-dependent law, none for an elastic one."""
        return self.switches if self.rate_dependent else 0

    @property
    def linear_in_rate(self) -> bool:
        """Whether the viscous stress is :meth:`viscosity` times the rate."""
        return type(self).viscosity is not StressLaw.viscosity

    def switching(self, phi: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """The switching functions, shape (switches, n): branch k of a cell
        holds where value k is positive. Continuous in phi and the rate."""
        raise NotImplementedError(f"law '{self.name}' declares {self.switches} switches "
                                  "but does not define switching(phi, rate)")

    def stress(self, phi: np.ndarray, rate: np.ndarray, branch: np.ndarray | None = None
               ) -> np.ndarray:
        """The effective stress the core uses: elastic plus viscous."""
        if not self.rate_dependent:
            return self.elastic(phi)
        if branch is None:
            return self.elastic(phi) + self.viscous(phi, rate)
        return self.elastic(phi) + self.viscous(phi, rate, branch)

    def elastic_inverse(self, sigma: np.ndarray) -> np.ndarray:
        """The phi with f(phi) = sigma, by vectorised bisection unless overridden.

        f must be increasing; the bracket grows until it holds sigma."""
        sigma = np.asarray(sigma, dtype=float)
        lo, hi = np.full(sigma.shape, -1.0), np.full(sigma.shape, 1.0)
        for _ in range(60):
            low = self.elastic(lo) > sigma
            high = self.elastic(hi) < sigma
            if not (low.any() or high.any()):
                break
            lo, hi = np.where(low, 2 * lo, lo), np.where(high, 2 * hi, hi)
        for _ in range(200):
            mid = (lo + hi) / 2
            below = self.elastic(mid) < sigma
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
            if np.all(hi - lo <= 4 * np.finfo(float).eps * np.maximum(np.abs(mid), 1e-300)):
                break
        return (lo + hi) / 2


def evaluate(method, *args, expected: tuple) -> np.ndarray:
    """``method(*args)``, a stress law's bound method, checked to be an
    array of shape ``expected``: a :class:`LawError` naming the law
    responsible (:meth:`StressLaw.responsible`) and its origin if it raises
    or returns anything else."""
    law = method.__self__
    try:
        values = method(*args)
    except LawError:
        raise
    except Exception as exc:  # a plugin's bug: name the law
        law = law.responsible(method.__name__, args[0])
        raise LawError(f"law '{law.name}' ({law.origin}) raised {type(exc).__name__}: "
                       f"{exc}") from exc
    if getattr(values, "shape", None) != expected:
        law = law.responsible(method.__name__, args[0])
        raise LawError(f"law '{law.name}' ({law.origin}) returned {method.__name__} of shape "
                       f"{getattr(values, 'shape', type(values).__name__)}, expected {expected}")
    return values


def _stress_in_bulk_modulus(value, info: ValidationInfo):
    """A stress parameter as a number in units of K: a number as it is, a
    pressure with units ('20 Pa') divided by the case's bulk modulus
    (validation context ``bulk_modulus``, Pa); ValueError if the case has none."""
    from .units import UNITS, to_si  # pint, only where a law is made

    if isinstance(value, str):
        try:  # YAML reads 1e-3 (no dot) as a string
            return float(value)
        except ValueError:
            pass
    elif not isinstance(value, UNITS.Quantity):
        return value
    pascals = to_si(value, "Pa", "20 Pa")
    modulus = (info.context or {}).get("bulk_modulus")
    if modulus is None:
        raise ValueError(f"'{value}' is a pressure, but this case gives no bulk modulus "
                         "(packing.bulk_modulus) to divide it by: give a number, in units of K")
    return pascals / modulus


# a law parameter that is a stress: a number in units of K, or a pressure
# with units in a case that gives K (converted when the law is made)
Stress = Annotated[float, BeforeValidator(_stress_in_bulk_modulus)]

ELASTIC = "Name of the registered law that gives the elastic part f(phi)."


class SpringParameters(BaseModel):
    """Parameters of a law built on another law's elastic part."""

    model_config = ConfigDict(extra="forbid")

    elastic: str = Field(description=ELASTIC)
    elastic_parameters: dict = Field(default={}, description="Parameters of that elastic law.")


class SpringAndDashpot(StressLaw):
    """A rate-dependent law whose elastic part is another registered law,
    named by the ``elastic`` parameter (see :class:`SpringParameters`).
    Subclasses define only :meth:`viscosity` (a viscous stress linear in the
    rate) or :meth:`viscous`."""

    Parameters: ClassVar[type[BaseModel]] = SpringParameters
    rate_dependent: ClassVar[bool] = True

    def __init__(self, parameters: BaseModel, beta: float, spring: StressLaw):
        super().__init__(parameters, beta)
        self.spring = spring  # the elastic law, made by porolines.plugins.create_law

    def elastic(self, phi):
        return self.spring.elastic(phi)

    def elastic_inverse(self, sigma):
        return self.spring.elastic_inverse(sigma)

    def elastic_kernel(self):
        """The spring's compiled elastic part, if it has one (porolines.lawkernels)."""
        found = getattr(self.spring, "elastic_kernel", None)
        return None if found is None else found()

    def responsible(self, method, phi):
        """The spring (or the law inside it) for the elastic part, and for a
        stress whose elastic part fails at ``phi``; else this law."""
        if method in ("elastic", "elastic_inverse") or (method == "stress" and
                                                          self._spring_fails(phi)):
            return self.spring.responsible("elastic", phi)
        return self

    def _spring_fails(self, phi) -> bool:
        """Whether the spring raises or gives a non-finite stress at ``phi``."""
        try:
            return not np.all(np.isfinite(self.spring.elastic(phi)))
        except Exception:  # the spring's own bug
            return True


@law_kernel
def constant_viscosity(phi, f, branch, params, out):
    """B = params[0] in every cell, compiled (porolines.lawkernels): the
    viscosity kernel of a law whose viscosity is beta."""
    out[:] = params[0]


class PermeabilityLaw(Law):
    """Base class of permeability laws: k(phi) / k0, with k(0) / k0 = 1.

    ``porosity`` is the packing's relaxed porosity phi_f0 (``None`` in a
    dimensionless case that does not give it). A law whose value is 1
    everywhere sets ``constant = True``: the core then skips it entirely.
    """

    constant: ClassVar[bool] = False

    def __init__(self, parameters: BaseModel, porosity: float | None = None):
        self.parameters = parameters
        self.porosity = porosity

    def relative(self, phi: np.ndarray) -> np.ndarray:
        """k(phi) / k0, shape of ``phi``."""
        raise NotImplementedError(f"permeability law '{self.name}' does not define relative(phi)")
