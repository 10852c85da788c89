"""Linear elasticity, f(phi) = phi."""

import numpy as np

from porolines import StressLaw, hookimpl, law_kernel


@law_kernel
def linear_elastic(phi, params, out):
    """f = phi, compiled (porolines.lawkernels)."""
    out[:] = phi


class Linear(StressLaw):
    """Linear elastic stress, f = phi (drained bulk modulus K)."""

    name = "linear"

    def elastic(self, phi):
        return np.asarray(phi, dtype=float)

    def elastic_kernel(self):
        return linear_elastic, np.empty(0)

    def elastic_inverse(self, sigma):
        return np.asarray(sigma, dtype=float)


@hookimpl
def porolines_register_laws(register):
    register(Linear)
