"""Kelvin-Voigt: any elastic law plus a linear viscous stress beta Dphi/Dt."""

import numpy as np
from pydantic import Field

from porolines import hookimpl
from porolines.laws import ELASTIC, SpringAndDashpot, SpringParameters, constant_viscosity


class KelvinVoigtParameters(SpringParameters):
    elastic: str = Field(default="hertz", description=ELASTIC)


class KelvinVoigt(SpringAndDashpot):
    """sigma = f(phi) + beta Dphi/Dt: the paper's law (eq. B7) with f Hertzian."""

    name = "kelvin-voigt"
    Parameters = KelvinVoigtParameters

    def viscosity(self, phi):
        return np.full_like(phi, self.beta)

    def viscosity_kernel(self):
        return constant_viscosity, np.array([self.beta])


@hookimpl
def porolines_register_laws(register):
    register(KelvinVoigt)
