"""Hertzian elasticity, f(phi) = phi |phi|^(1/2) (paper eq. B7)."""

import numpy as np

from porolines import StressLaw, hookimpl


class Hertz(StressLaw):
    """Elastic stress of a packing of Hertzian spheres: f = phi |phi|^(1/2)."""

    name = "hertz"

    def elastic(self, phi):
        return phi * np.sqrt(np.abs(phi))

    def elastic_inverse(self, sigma):
        return np.sign(sigma) * np.abs(sigma) ** (2.0 / 3.0)


@hookimpl
def porolines_register_laws(register):
    register(Hertz)
