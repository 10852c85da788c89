"""The hooks a porolines plugin implements.

A plugin is a module (or any object) whose functions are decorated with
``porolines.hookimpl``. porolines' own laws are the modules of
``porolines.builtin``, registered by import (``plugins.BUILTIN_PLUGINS``);
an installed package's plugin is found through the ``porolines``
entry-point group; and a single file named in a case (``plugins:
[my_law.py]``) is loaded from its path (:mod:`porolines.plugins`).
"""

import pluggy

hookspec = pluggy.HookspecMarker("porolines")


@hookspec
def porolines_register_laws(register):
    """Register stress laws: call ``register(LawClass)`` once per law.

    ``LawClass`` subclasses :class:`porolines.laws.StressLaw`, with a unique
    ``name`` and a pydantic ``Parameters`` model. The core calls, with 1-D
    float arrays of one value per cell (dimensionless: phi the normalised
    porosity change, rate = Dphi/Dt in 1/T_pe, stresses in units of K):

    - ``stress(phi, rate) -> sigma`` in every residual evaluation;
    - ``elastic_inverse(sigma) -> phi`` for the steady state;

    both must return arrays of the shape of their arguments.
    """


@hookspec
def porolines_register_permeabilities(register):
    """Register permeability laws: call ``register(LawClass)`` once per law.

    ``LawClass`` subclasses :class:`porolines.laws.PermeabilityLaw`; its
    ``relative(phi) -> k / k0`` takes and returns 1-D arrays (one value per
    cell face), with value 1 at phi = 0.
    """
