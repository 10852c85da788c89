"""Kelvin-Voigt with one viscosity for loading and another for unloading.

The paper's model relaxes more slowly than the experiment, since "the amount
of viscous dissipation due to rearrangement is likely different during
relaxation than during cavity expansion" (Sec. V). Here the viscosity is
beta (the case's eta k) while the packing compacts (Dphi/Dt < 0) and
``unloading`` times beta while it dilates (Dphi/Dt > 0). The switch is
smoothed over rates of about ``width`` w so that Newton's method keeps
converging, with min(r, 0) replaced by (r - sqrt(r^2 + w^2) + w) / 2:

    sigma_v(r) = beta [u r + (1 - u) (r - sqrt(r^2 + w^2) + w) / 2],  u = unloading

This keeps sigma_v(0) = 0 and d(sigma_v)/dr between u beta and beta, so the
stress stays increasing in the rate (a tanh switch of the viscosity itself
does not, for u below about 0.2, and Newton then fails). Far from the switch
the viscous stress is offset by (1 - u) beta w / 2: keep w small against the
stresses of interest divided by beta.
"""

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from porolines import StressLaw, create_law, hookimpl


class HystereticParameters(BaseModel):
    model_config = ConfigDict(extra="forbid")

    elastic: str = "hertz"
    """Name of the registered law that gives the elastic part f(phi)."""
    elastic_parameters: dict = {}
    unloading: float = Field(default=1.0, gt=0)
    """Unloading viscosity over loading viscosity (1: Kelvin-Voigt)."""
    width: float = Field(default=1e-7, gt=0)
    """Rate |Dphi/Dt| (1/T_pe) over which the viscosity switches."""


class Hysteretic(StressLaw):
    """sigma = f(phi) + beta(Dphi/Dt) Dphi/Dt, loading and unloading viscosities."""

    name = "hysteretic"
    Parameters = HystereticParameters
    rate_dependent = True

    def __init__(self, parameters, beta=0.0):
        super().__init__(parameters, beta)
        self.spring = create_law(parameters.elastic, parameters.elastic_parameters)

    def elastic(self, phi):
        return self.spring.elastic(phi)

    def elastic_inverse(self, sigma):
        return self.spring.elastic_inverse(sigma)

    def elastic_derivative(self, phi):
        return self.spring.elastic_derivative(phi)

    def viscous(self, phi, rate):
        u, w = self.parameters.unloading, self.parameters.width
        smooth_min = (rate - np.sqrt(rate**2 + w**2) + w) / 2  # ~ min(rate, 0)
        return self.beta * (u * rate + (1 - u) * smooth_min)


@hookimpl
def porolines_register_laws(register):
    register(Hysteretic)
