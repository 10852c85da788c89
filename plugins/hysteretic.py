"""Kelvin-Voigt with one viscosity for loading and another for unloading.

The paper's model relaxes more slowly than the experiment, since "the amount
of viscous dissipation due to rearrangement is likely different during
relaxation than during cavity expansion" (Sec. V). Here the viscosity is
beta (the case's eta k) while the packing compacts (Dphi/Dt < 0) and
``unloading`` times beta while it dilates (Dphi/Dt > 0). The switch is
smoothed over rates of about ``width`` w, so that Newton's method keeps
converging:

    sigma_v(r) = beta [u r + (1 - u) m(r)],  m(r) = r (r <= 0),  w tanh(r / w) (r > 0)

with u = ``unloading``. In compaction this is exactly beta r (Kelvin-Voigt);
d(sigma_v)/dr = beta [u + (1 - u) sech^2(r / w)] stays between u beta and
beta, so the stress is increasing in the rate (a tanh switch of the
viscosity itself is not, for u below about 0.2, and Newton then fails), and
m is twice differentiable at 0. Past the switch, unloading stresses carry an
offset (1 - u) beta w: keep w small against the stresses divided by beta.
With w below about 1e-5 IDA's Newton iteration stalls on the switch.
"""

import numpy as np
from pydantic import Field

from porolines import hookimpl
from porolines.laws import SpringAndDashpot, SpringParameters


class HystereticParameters(SpringParameters):
    elastic: str = "hertz"
    """Name of the registered law that gives the elastic part f(phi)."""
    unloading: float = Field(default=1.0, gt=0)
    """Unloading over loading viscosity, dimensionless (1: Kelvin-Voigt)."""
    width: float = Field(default=1e-4, gt=0)
    """Rate |Dphi/Dt| over which the viscosity switches, in 1/T_pe."""


class Hysteretic(SpringAndDashpot):
    """sigma = f(phi) + beta(Dphi/Dt) Dphi/Dt, loading and unloading viscosities."""

    name = "hysteretic"
    Parameters = HystereticParameters

    def viscous(self, phi, rate):
        u, w = self.parameters.unloading, self.parameters.width
        switched = np.where(rate > 0, w * np.tanh(rate / w), rate)
        return self.beta * (u * rate + (1 - u) * switched)


@hookimpl
def porolines_register_laws(register):
    register(Hysteretic)
