"""Kelvin-Voigt with a viscosity that grows with the local stress.

The paper keeps one viscosity for simplicity, although "the viscosity
should itself be a function of the local volumetric stress" (Sec. V, after
Boyer, Guazzelli & Pouliquen, PRL 107, 188301, 2011, where the viscosity of
a dense suspension grows with the confining pressure). Here

    sigma = f(phi) + beta (1 + |f(phi)| / sigma_ref)^m Dphi/Dt,

with the elastic stress f(phi) as the local stress (so that the viscosity
is known from the state, and the viscous stress stays linear in the rate).
``m = 0`` is Kelvin-Voigt exactly.
"""

import numpy as np
from pydantic import Field

from porolines import hookimpl, law_kernel
from porolines.laws import ELASTIC, SpringAndDashpot, SpringParameters, Stress


class StressDependentParameters(SpringParameters):
    elastic: str = Field(default="hertz", description=ELASTIC)
    sigma_ref: Stress = Field(default=1.0, gt=0, allow_inf_nan=False, description=(
        "Stress at which the viscosity has grown by 2^m: in units of the bulk modulus K, "
        "or a pressure ('20 Pa') in a case that gives K."))
    exponent: float = Field(default=1.0, allow_inf_nan=False, description=(
        "m: the viscosity is beta (1 + |f| / sigma_ref)^m (0: Kelvin-Voigt)."))


class StressDependent(SpringAndDashpot):
    """sigma = f(phi) + beta (1 + |f(phi)|/sigma_ref)^m Dphi/Dt: a viscosity growing with the stress."""

    name = "stress-dependent"
    Parameters = StressDependentParameters

    def viscosity(self, phi):
        p = self.parameters
        return self.beta * (1 + np.abs(self.elastic(phi)) / p.sigma_ref) ** p.exponent

    def viscosity_kernel(self):
        p = self.parameters
        return stress_dependent_viscosity, np.array([self.beta, p.sigma_ref, p.exponent])


@law_kernel
def stress_dependent_viscosity(phi, f, branch, params, out):
    """B = beta (1 + |f| / sigma_ref)^m, params (beta, sigma_ref, m), compiled."""
    beta, sigma_ref, exponent = params[0], params[1], params[2]
    for i in range(phi.size):
        out[i] = beta * (1 + np.abs(f[i]) / sigma_ref) ** exponent


@hookimpl
def porolines_register_laws(register):
    register(StressDependent)
