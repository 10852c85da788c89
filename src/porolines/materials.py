"""The laws of a case: its stress law and permeability law, created
through the plugins (the case's single-file plugins loaded first, relative
to its file), the stress law's elastic part checked over the range the case
reaches (:mod:`porolines.lawcheck`). The case itself (:mod:`porolines.case`)
is data; :class:`porolines.simulation.Simulation` holds what this makes.
"""

from .errors import LawError
from .lawcheck import check_elastic
from .limits import reachable_stress
from .plugins import create_law, create_permeability, load_file


def materials(case, params=None):
    """(stress law, permeability law) of ``case`` (a :class:`porolines.case.Case`;
    ``params``: its :meth:`~porolines.case.Case.parameters`, if made already).
    Raises :class:`LawError` with ``section`` the case section it belongs
    to ("plugins", "law" or "permeability")."""
    params = case.parameters() if params is None else params
    section = "plugins"
    try:
        for path in case.plugins:
            load_file(case.directory / path)
        section = "law"
        porosity = params.scales.porosity
        law = create_law(case.law.name, case.law.parameters, params.beta,
                         params.scales.stress)
        check_elastic(law, reachable_stress(params), porosity)
        section = "permeability"
        permeability = create_permeability(case.permeability.name, case.permeability.parameters,
                                           porosity)
        if not permeability.constant:  # over the stresses a lower permeability adds
            section = "law"
            check_elastic(law, reachable_stress(params, law, permeability), porosity)
    except LawError as exc:
        exc.section = section
        raise
    return law, permeability
