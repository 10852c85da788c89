"""A plugin law with a kink: a dashpot that stiffens in fast compaction.

    sigma = f(phi) + beta Dphi/Dt                                 (Dphi/Dt >= -r_c)
    sigma = f(phi) + beta Dphi/Dt + extra * beta (Dphi/Dt + r_c)   (Dphi/Dt <  -r_c)

The viscous stress is continuous at the threshold rate -r_c, where its slope
jumps from beta to (1 + extra) beta. The law declares one switching
function, -(Dphi/Dt + r_c), positive in fast compaction; porolines holds
each cell's branch fixed while it integrates and locates the moment a cell
crosses the threshold, so the kink is exact. Used by
docs/writing-a-stress-law.md and tested in tests/test_viscous_laws.py.
"""

import numpy as np
from pydantic import Field

from porolines import hookimpl
from porolines.laws import SpringAndDashpot, SpringParameters


class ThresholdParameters(SpringParameters):
    elastic: str = "hertz"
    threshold: float = Field(gt=0, description="compaction rate r_c past which the dashpot stiffens, 1/T_pe")
    extra: float = Field(ge=0, description="added viscosity past the threshold, in units of beta")


class ThresholdDashpot(SpringAndDashpot):
    name = "threshold-dashpot"
    Parameters = ThresholdParameters
    switches = 1

    def switching(self, phi, rate):
        return -(rate + self.parameters.threshold)[None, :]  # > 0: compacting fast

    def viscous(self, phi, rate, branch):
        fast = branch[0]
        excess = np.where(fast, rate + self.parameters.threshold, 0.0)
        return self.beta * (rate + self.parameters.extra * excess)


@hookimpl
def porolines_register_laws(register):
    register(ThresholdDashpot)
