"""Kelvin-Voigt with one viscosity for loading and another for unloading.

The paper's model relaxes more slowly than the experiment, since "the amount
of viscous dissipation due to rearrangement is likely different during
relaxation than during cavity expansion" (Sec. V). Here the viscosity is
beta (the case's eta k) while the packing compacts (Dphi/Dt < 0) and
``unloading`` times beta while it dilates (Dphi/Dt > 0):

    sigma = f(phi) + beta_eff Dphi/Dt,   beta_eff = beta (rate < 0), u beta (rate > 0)

with no smoothing. The switch is exact: the law declares the rate as its
switching function, and the core holds each cell's branch fixed while it
integrates and locates the moment a cell's rate changes sign. The viscous
stress vanishes at zero rate on both branches, so the stress is continuous
across the switch.
"""

import numpy as np
from pydantic import Field

from porolines import hookimpl, law_kernel
from porolines.laws import ELASTIC, SpringAndDashpot, SpringParameters, constant_viscosity


class HystereticParameters(SpringParameters):
    elastic: str = Field(default="hertz", description=ELASTIC)
    unloading: float = Field(default=1.0, gt=0, allow_inf_nan=False, description=(
        "Unloading over loading viscosity, dimensionless (1: Kelvin-Voigt)."))


class Hysteretic(SpringAndDashpot):
    """sigma = f(phi) + beta_eff Dphi/Dt: viscosity beta in compaction, unloading * beta in dilation."""

    name = "hysteretic"
    Parameters = HystereticParameters
    switches = 1

    def __init__(self, parameters, beta, spring):
        super().__init__(parameters, beta, spring)
        if parameters.unloading == 1 or beta == 0:
            self.switches = 0  # one viscosity (or none): no kink, exactly Kelvin-Voigt

    def switching(self, phi, rate):
        return rate[None, :]  # branch 0 holds where the packing dilates

    def viscosity(self, phi, branch=None):
        if branch is None:
            return np.full_like(phi, self.beta)
        dilating = branch[0]
        return np.where(dilating, self.parameters.unloading * self.beta, self.beta)

    def viscosity_kernel(self):
        if not self.switches:
            return constant_viscosity, np.array([self.beta])
        return hysteretic_viscosity, np.array([self.beta, self.parameters.unloading])

    def switching_kernel(self):
        return hysteretic_switching, np.empty(0)


@law_kernel
def hysteretic_viscosity(phi, f, branch, params, out):
    """beta, or unloading beta where branch 0 (dilation) holds; params
    (beta, unloading); compiled (porolines.lawkernels)."""
    beta, unloading = params[0], params[1]
    for i in range(phi.size):
        out[i] = unloading * beta if branch[0, i] > 0.5 else beta


@law_kernel
def hysteretic_switching(phi, rate, params, out):
    """The rate: branch 0 holds where the packing dilates."""
    for i in range(phi.size):
        out[0, i] = rate[i]


@hookimpl
def porolines_register_laws(register):
    register(Hysteretic)
