"""A case's pieces, built once, and what runs on them.

:class:`Simulation` plays the part of PyBaMM's ``Simulation``: from a
validated :class:`porolines.case.Case` it makes the dimensionless
parameters, the laws and the grid once; the command line, the studies and
the fits all work through it.
"""

from functools import cached_property

from .case import Case
from .grid import Grid
from .residual import Discretisation
from .solution import Solution
from .steady import SteadyState, steady_cavity


class Simulation:
    """Everything a run of ``case`` needs.

    Attributes: ``case``; ``parameters`` (:class:`porolines.case.Parameters`);
    ``scales`` (:class:`porolines.scales.Scales`); ``law`` and
    ``permeability`` (the laws, made through the plugins).
    """

    def __init__(self, case: Case):
        self.case = case
        self.parameters = case.parameters()
        self.scales = self.parameters.scales
        self.law, self.permeability = case.materials()

    @cached_property
    def rates(self) -> list[float]:
        """The distinct injection rates of the schedule (> 0), in the order
        they first appear, as given: m^3/s, or alpha in a dimensionless case."""
        return list(dict.fromkeys(p.rate for p in self.case.schedule.phases if p.rate > 0))

    def alpha(self, rate: float) -> float:
        """The dimensionless rate of an injection rate given as the case gives them."""
        return self.case.alpha(rate)

    def steady_state(self, rate: float) -> SteadyState:
        """The semi-analytic steady state at injection ``rate`` (as given)."""
        return steady_cavity(self.law, self.alpha(rate), self.parameters.a0, self.permeability)

    @cached_property
    def steady_states(self) -> list[SteadyState]:
        """The steady state of each of :attr:`rates`."""
        return [self.steady_state(rate) for rate in self.rates]

    def discretisation(self) -> Discretisation:
        """A new discretisation of the model on the case's grid (a solve
        changes its injection rate and branches as it goes)."""
        n = self.case.numerics
        return Discretisation(Grid.graded(n.cells, n.stretching), self.law, self.parameters.a0,
                              permeability=self.permeability)

    def solve(self, progress=None) -> Solution:
        """The transient run of the schedule (see :func:`porolines.solver.integrate`)."""
        from .solver import integrate  # imports SUNDIALS: only when solving

        return integrate(self, progress)
