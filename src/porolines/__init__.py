"""porolines: fluid-driven deformation of a soft porous packing.

Solves the radial injection model of MacMinn, Dufresne & Wettlaufer
(Phys. Rev. X 5, 011020, 2015) on a Landau-mapped finite-volume grid with
SUNDIALS IDA. Start with :func:`solve` and :func:`steady_state`.
"""

from importlib.metadata import version as _version

from .case import Case
from .errors import LawError, PorolinesError, SolverError
from .laws import StressLaw
from .plugins import create_law, hookimpl, laws
from .solution import Solution
from .solver import solve
from .steady import SteadyState, steady_cavity

__version__ = _version("porolines")


def steady_state(case: Case, rate: float) -> SteadyState:
    """The semi-analytic steady state of ``case`` at injection ``rate``
    (m^3/s for a physical case, alpha for a dimensionless one)."""
    params = case.parameters()
    law = create_law(case.law.name, case.law.parameters, params.beta)
    return steady_cavity(law, case.alpha(rate), params.a0)


__all__ = [
    "Case", "LawError", "PorolinesError", "SolverError", "Solution", "SteadyState",
    "StressLaw", "create_law", "hookimpl", "laws", "solve", "steady_state",
]
