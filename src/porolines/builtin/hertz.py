"""Hertzian elasticity, f(phi) = phi |phi|^(1/2) (paper eq. B7)."""

import numpy as np

from porolines import StressLaw, hookimpl, law_kernel


@law_kernel
def hertz_elastic(phi, params, out):
    """f = phi |phi|^(1/2), compiled (porolines.lawkernels)."""
    for i in range(phi.size):
        out[i] = phi[i] * np.sqrt(np.abs(phi[i]))


class Hertz(StressLaw):
    """Elastic stress of a packing of Hertzian spheres: f = phi |phi|^(1/2)."""

    name = "hertz"

    def elastic(self, phi):
        return phi * np.sqrt(np.abs(phi))

    def elastic_kernel(self):
        return hertz_elastic, np.empty(0)

    def elastic_inverse(self, sigma):
        return np.sign(sigma) * np.abs(sigma) ** (2.0 / 3.0)


@hookimpl
def porolines_register_laws(register):
    register(Hertz)
