"""porolines: fluid-driven deformation of a soft porous packing.

Solves the radial injection model of MacMinn, Dufresne & Wettlaufer
(Phys. Rev. X 5, 011020, 2015) on a Landau-mapped finite-volume grid with
SUNDIALS IDA. Start with :func:`solve` and :func:`steady_state`.
"""

__version__ = "0.2.0"  # the one place; pyproject.toml reads it; first, for the modules below

from .case import Case  # noqa: E402
from .errors import LawError, PluginError, PorolinesError, SolverError  # noqa: E402
from .laws import PermeabilityLaw, StressLaw  # noqa: E402
from .plugins import create_law, create_permeability, hookimpl, laws, permeabilities  # noqa: E402
from .simulation import Simulation  # noqa: E402
from .solution import Solution  # noqa: E402
from .steady import SteadyState, steady_cavity, steady_under_pressure  # noqa: E402


def solve(case: Case, progress=None, restart=None) -> Solution:
    """Run the case's schedule, or continue ``restart`` (a Solution or a
    result file's path) with it; see :meth:`Simulation.solve`."""
    return Simulation(case).solve(progress, restart)


def steady_state(case: Case, rate) -> SteadyState:
    """The semi-analytic steady state of ``case`` at injection ``rate``: a
    quantity ('16 mL/min', or a pint quantity) or a number in m^3/s for a
    physical case; alpha for a dimensionless one."""
    from .units import rate_value

    return Simulation(case).steady_state(rate_value(rate, case.physical))


def steady_states(case: Case) -> list[SteadyState]:
    """The semi-analytic steady state for each distinct injection rate of
    the case's schedule, in the order they first appear, then for each
    distinct pressure that its phases hold."""
    return Simulation(case).steady_states


__all__ = [
    "Case", "LawError", "PermeabilityLaw", "PluginError", "PorolinesError", "Simulation",
    "SolverError", "Solution", "SteadyState", "StressLaw", "create_law", "create_permeability",
    "hookimpl", "laws", "permeabilities", "solve", "steady_cavity", "steady_state",
    "steady_states", "steady_under_pressure",
]
