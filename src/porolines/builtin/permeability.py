"""Permeability laws: constant (the paper's assumption) and Kozeny-Carman."""

import numpy as np

from porolines import LawError, PermeabilityLaw, hookimpl, law_kernel


class Constant(PermeabilityLaw):
    """k = k0: the paper's assumption, since porosity changes by a few percent."""

    name = "constant"
    constant = True

    def relative(self, phi):
        return np.ones_like(phi, dtype=float)


class KozenyCarman(PermeabilityLaw):
    """k / k0 = [phi_f^3 / (1 - phi_f)^2] / [phi_f0^3 / (1 - phi_f0)^2],
    phi_f = phi_f0 + (1 - phi_f0) phi the porosity. Needs the packing's porosity."""

    name = "kozeny-carman"

    def __init__(self, parameters, porosity=None):
        if porosity is None:
            raise LawError("permeability law 'kozeny-carman' needs the packing's porosity")
        super().__init__(parameters, porosity)

    def relative(self, phi):
        p0 = self.porosity
        pf = p0 + (1 - p0) * phi
        return (pf / p0) ** 3 * ((1 - p0) / (1 - pf)) ** 2

    def relative_kernel(self):
        return kozeny_carman_relative, np.array([self.porosity])


@law_kernel
def kozeny_carman_relative(phi, params, out):
    """k/k0 of Kozeny-Carman, params (phi_f0,); compiled (porolines.lawkernels)."""
    p0 = params[0]
    for i in range(phi.size):
        pf = p0 + (1 - p0) * phi[i]
        out[i] = (pf / p0) ** 3 * ((1 - p0) / (1 - pf)) ** 2


@hookimpl
def porolines_register_permeabilities(register):
    register(Constant)
    register(KozenyCarman)
