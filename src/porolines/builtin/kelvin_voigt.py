"""Kelvin-Voigt: any elastic law plus a linear viscous stress beta Dphi/Dt."""

import numpy as np

from porolines import hookimpl
from porolines.laws import SpringAndDashpot, SpringParameters


class KelvinVoigtParameters(SpringParameters):
    elastic: str = "hertz"
    """Name of the registered law that gives the elastic part f(phi)."""


class KelvinVoigt(SpringAndDashpot):
    """sigma = f(phi) + beta Dphi/Dt: the paper's law (eq. B7) with f Hertzian."""

    name = "kelvin-voigt"
    Parameters = KelvinVoigtParameters

    def viscosity(self, phi):
        return np.full_like(phi, self.beta)


@hookimpl
def porolines_register_laws(register):
    register(KelvinVoigt)
