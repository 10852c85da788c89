"""porolines: fluid-driven deformation of a soft porous packing.

Solves the radial injection model of MacMinn, Dufresne & Wettlaufer
(Phys. Rev. X 5, 011020, 2015) on a Landau-mapped finite-volume grid with
SUNDIALS IDA. Start with :func:`solve` and :func:`steady_state`.
"""

from importlib.metadata import version as _version

from .case import Case
from .errors import LawError, PluginError, PorolinesError, SolverError
from .laws import PermeabilityLaw, StressLaw
from .plugins import create_law, create_permeability, hookimpl, laws, permeabilities
from .solution import Solution
from .solver import solve
from .steady import SteadyState, steady_cavity

__version__ = _version("porolines")


def steady_state(case: Case, rate: float) -> SteadyState:
    """The semi-analytic steady state of ``case`` at injection ``rate``
    (m^3/s for a physical case, alpha for a dimensionless one)."""
    law, permeability = case.materials()
    return steady_cavity(law, case.alpha(rate), case.parameters().a0, permeability)


def steady_states(case: Case) -> list[SteadyState]:
    """The semi-analytic steady state for each distinct injection rate of
    the case's schedule, in the order they first appear."""
    law, permeability = case.materials()
    a0 = case.parameters().a0
    rates = list(dict.fromkeys(p.rate for p in case.schedule.phases if p.rate > 0))
    return [steady_cavity(law, case.alpha(q), a0, permeability) for q in rates]


__all__ = [
    "Case", "LawError", "PermeabilityLaw", "PluginError", "PorolinesError", "SolverError",
    "Solution", "SteadyState", "StressLaw", "create_law", "create_permeability", "hookimpl",
    "laws", "permeabilities", "solve", "steady_state", "steady_states",
]
