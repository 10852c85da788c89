"""The hooks a porolines plugin can implement.

A plugin is a module (or object) with functions decorated by
``porolines.hookimpl``; it is found through the ``porolines`` entry-point
group, the same path the built-in laws in ``plugins/`` take.
"""

import pluggy

hookspec = pluggy.HookspecMarker("porolines")


@hookspec
def porolines_register_laws(register):
    """Register stress laws.

    Call ``register(LawClass)`` once per law. ``LawClass`` subclasses
    :class:`porolines.laws.StressLaw`: it has a unique ``name``, a pydantic
    ``Parameters`` model, and vectorised methods over cells (arrays of shape
    ``(N,)``, dimensionless: porosity change phi, its material rate
    Dphi/Dt in 1/T_pe, stress in units of the bulk modulus K):

    - ``elastic(phi) -> sigma``, the elastic part f(phi);
    - ``elastic_inverse(sigma) -> phi``, its inverse (for the steady state);
    - ``stress(phi, rate) -> sigma``, the whole effective stress.
    """
