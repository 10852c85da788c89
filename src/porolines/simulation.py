"""A case's pieces, built once, and what runs on them.

:class:`Simulation` plays the part of PyBaMM's ``Simulation``: from a
validated :class:`porolines.case.Case` it makes the dimensionless
parameters, the laws and the grid once; the command line, the studies and
the fits all work through it.
"""

import weakref
from functools import cached_property
from pathlib import Path

from .case import Case
from .errors import CaseError, SolverError
from .grid import Grid
from .integrators import choose
from .materials import materials
from .phases import integrate
from .residual import Discretisation, Kinematics
from .solution import Recording, Solution, replay
from .steady import SteadyState, steady_cavity, steady_under_load, steady_under_pressure


class Simulation:
    """Everything a run of ``case`` needs.

    Attributes: ``case``; ``parameters`` (:class:`porolines.case.Parameters`);
    ``scales`` (:class:`porolines.scales.Scales`); ``law`` and
    ``permeability`` (the laws, made through the plugins: ``laws``, the
    pair that checking the case built, see
    :func:`porolines.casefile.check_case`, else built here).
    """

    def __init__(self, case: Case, laws: tuple | None = None):
        self.case = case
        self.parameters = case.parameters()
        self.scales = self.parameters.scales
        self.law, self.permeability = laws or materials(case, self.parameters)
        self._steady = {}  # steady states found, by rate (:meth:`steady_state`)
        if self.law.name != case.law.name:
            raise ValueError(f"the laws given are for law '{self.law.name}', not for this "
                             f"case's '{case.law.name}'")
        try:
            self.integrator = choose(case.numerics.integrator, self.law, self.parameters.beta,
                                     case.numerics.stretching, self.permeability)
        except ValueError as exc:  # a case built in Python: a file's is checked on loading
            raise CaseError([f"numerics.integrator: {exc}"]) from None

    @cached_property
    def rates(self) -> list[float]:
        """The distinct injection rates of the schedule (> 0), in the order
        they first appear, as given: m^3/s, or alpha in a dimensionless case."""
        return list(dict.fromkeys(p.rate for p in self.case.schedule.phases
                                  if p.control == "rate" and p.rate > 0))

    @cached_property
    def pressures(self) -> list[float]:
        """The distinct injection pressures (> 0) that phases hold, in the
        order they first appear, as given: Pa, or P/K in a dimensionless case."""
        return list(dict.fromkeys(p.pressure for p in self.case.schedule.phases
                                  if p.control == "pressure" and p.pressure > 0))

    @cached_property
    def loads(self) -> list[float]:
        """The distinct loads on a piston that phases hold (> 0), in the
        order they first appear, as given: Pa, or P/K in a dimensionless case."""
        return list(dict.fromkeys(p.load for p in self.case.schedule.phases
                                  if p.control == "load" and p.load > 0))

    def alpha(self, rate: float) -> float:
        """The dimensionless rate of an injection rate given as the case gives them."""
        return self.case.alpha(rate)

    def steady_state(self, rate: float) -> SteadyState:
        """The semi-analytic steady state at injection ``rate`` (as given),
        found once for each rate (the checks, the run and its result file
        each ask for it; a quadrature inside Brent's method, 14 ms on q16)."""
        if rate not in self._steady:
            self._steady[rate] = steady_cavity(self.law, self.alpha(rate), self.parameters.a0,
                                               self.permeability, self.parameters.geometry)
        return self._steady[rate]

    def steady_under_pressure(self, pressure: float) -> SteadyState:
        """The semi-analytic steady state at injection ``pressure`` (as given)."""
        return steady_under_pressure(self.law, self.scales.to_model("stress", pressure),
                                     self.parameters.a0,
                                     self.permeability, self.parameters.geometry)

    def steady_under_load(self, load: float) -> SteadyState:
        """The rest state of the piston under ``load`` (as given)."""
        return steady_under_load(self.law, self.scales.to_model("stress", load),
                                 self.parameters.a0, self.permeability, self.parameters.geometry)

    def steady_held(self, control: str, value: float) -> SteadyState | None:
        """The steady state under what a phase holds, ``control`` (as
        :attr:`porolines.case.Phase.control`) at ``value`` (as given): the
        one rule for it. None for a held wall velocity (the piston moves on,
        or, held still, rests wherever it was stopped)."""
        if control == "wall_velocity":
            return None
        return {"rate": self.steady_state, "pressure": self.steady_under_pressure,
                "load": self.steady_under_load}[control](value)

    @cached_property
    def steady_states(self) -> list[SteadyState]:
        """The steady state of each of :attr:`rates`, then of each of
        :attr:`pressures`, then of each of :attr:`loads`."""
        return [self.steady_held(*target) for target in self.steady_targets]

    @property
    def steady_targets(self) -> list[tuple[str, float]]:
        """What each of :attr:`steady_states` holds: (control, value as given)."""
        return ([("rate", r) for r in self.rates] + [("pressure", p) for p in self.pressures]
                + [("load", p) for p in self.loads])

    @property
    def steady_rates(self) -> list[float]:
        """The injection rate of each of :attr:`steady_states`, as the case
        gives rates (m^3/s, or alpha): given, or found for a held pressure."""
        found = [self.scales.from_model("rate", s.alpha)
                 for s in self.steady_states[len(self.rates):]]
        return self.rates + found

    @cached_property
    def grid(self) -> Grid:
        n = self.case.numerics
        return Grid.graded(n.cells, n.stretching)

    def discretisation(self) -> Discretisation:
        """A new discretisation of the model on the case's grid (a solve
        changes its injection rate and branches as it goes)."""
        params = self.parameters
        drained = params.piston == "drained"
        return Discretisation(self.grid, self.law, params.a0, permeability=self.permeability,
                              geometry=params.geometry, piston=params.piston,
                              pressure_control=any(p.pressure is not None or (
                                  drained and p.velocity is not None) for p in params.phases))

    def kinematics(self) -> Kinematics:
        """What the states of this case's runs mean (:class:`Kinematics`)."""
        params = self.parameters
        return Kinematics(self.grid, params.a0, params.geometry, params.piston)

    def solve(self, progress=None, restart=None, output=None, steady=None,
              fields=None, stop=None) -> Solution:
        """The transient run of the schedule (see :func:`porolines.phases.integrate`).

        ``restart``: a :class:`Solution` or the path of a result file (complete
        or partial) of the same physics whose schedule this case's begins
        with, or a :meth:`continuation` of one already checked; the run
        continues it, and its outputs come first.
        ``output``: a result file to stream the outputs to (through its
        partial file, renamed when the run completes; ``steady`` and
        ``fields`` as :class:`porolines.results.ResultWriter` takes them);
        the solution then reads its fields from that file as they are asked
        for. Without it, the solution is kept in memory. ``stop()``: asked
        after every step whether to stop as if interrupted. Raises
        :class:`SolverError` carrying the solution up to the failure.
        """
        if self.case.numerics.accuracy is not None:
            if restart is not None:
                raise CaseError(["numerics.accuracy: a run that continues another keeps its "
                                 "grid: give cells and rtol instead"])
            from .accuracy import solve_to_accuracy

            return solve_to_accuracy(self, Simulation, progress, output, steady, fields, stop)
        from . import results
        from .restart import Continuation

        resume, previous, kept, plan = None, None, [], None
        if restart is not None:
            plan = restart if isinstance(restart, Continuation) else self.continuation(restart)
            previous, resume, kept = plan.previous, plan.resume, plan.kept
        try:
            if plan is not None:
                _reading(plan)  # held since continuation(); taken again for a plan solved again
            sink = Recording() if output is None else results.ResultWriter(
                output, self, steady, fields, continuing=_own_source(Path(output), plan))
            try:
                if previous is not None:
                    replay(previous, sink, kept, [p.name for p in self.parameters.phases])
                stats = integrate(self, sink, progress, resume, stop)
            except SolverError as exc:
                exc.solution = self.finish(sink, exc.stats, False)
                raise
            except BaseException:
                if output is not None:
                    sink.abandon()
                raise
            return self.finish(sink, stats, True)
        finally:
            if plan is not None:
                _done_reading(plan)

    def continuation(self, restart, source: str | None = None):
        """How this case's run continues ``restart`` (a :class:`Solution`, or
        the path of a result file, read lazily): a
        :class:`porolines.restart.Continuation`, or RestartError saying why
        it cannot (``source`` names it in the message: the path, or "the
        solution" by default for a Solution).

        The result file it continues (the path, or the file a Solution read
        lazily reads from) is locked against writers, as ``porolines run
        --restart`` locks it (the shared lock of its output, see
        :func:`porolines.files.acquire`: other runs may read it too), from
        now until the end of the :meth:`solve` that continues it (or until
        the continuation is dropped): :class:`porolines.files.Busy` (one
        line, the command line's exit 2) if another process writes it, or a
        writer of this process does; while it is held, a solve of this
        process that would write it is refused, but the one continuing it."""
        from . import results
        from .restart import Continuation, resume_point

        if isinstance(restart, Solution):
            previous, where = restart, source or "the solution"
            hold = SourceHold(_file_of(previous), where)
        else:
            where = source or str(restart)
            hold = SourceHold(Path(restart), where)  # before it is read
        try:
            if not isinstance(restart, Solution):
                previous = results.read(Path(restart), lazy=True)[0]
            resume, kept = resume_point(self, previous, where)
        except BaseException:
            hold.release()
            raise
        plan = Continuation(previous, resume, kept, hold)  # released by solve, or with the plan
        weakref.finalize(plan, hold.release)
        return plan

    def finish(self, sink, stats: dict, completed: bool) -> Solution:
        """The solution a sink (a Recording, or a ResultWriter of this
        simulation) has gathered, its file finished if it has one."""
        if isinstance(sink, Recording):
            return sink.solution(self.kinematics(), self.scales,
                                 [p.name for p in self.parameters.phases],
                                 [p.rate for p in self.parameters.phases], stats, completed,
                                 self.case.as_yaml(), [p.control for p in self.parameters.phases])
        from . import results

        return results.read(sink.finish(completed, stats), lazy=True)[0]


class SourceHold:
    """A continuation's hold of the shared lock of the result file ``path``
    it continues (``where`` names it; None: a solution in memory, nothing
    to lock). :meth:`release` gives it back, :meth:`take` takes it again."""

    def __init__(self, path: Path | None, where: str):
        self.path, self.where, self.key, self.held = path, where, None, False
        self.take()

    def take(self) -> None:
        from . import files, results

        if self.path is None or self.held:
            return
        output = results.output_of(self.path)
        if results.writing(output):
            raise files.Busy(f"{self.where}: a writer of this process is writing it; continue "
                             "from it once it has ended")
        self.key = files.acquire(output, shared=True,
                                 busy=f"continue from {self.where} once it has ended")
        self.lock, self.held = files.lock_path(output), True
        files.continuing(output, 1)
        self.output = output

    def release(self) -> None:
        from . import files

        if not self.held:
            return
        self.held = False
        files.continuing(self.output, -1)
        files.release(self.key)


def _file_of(solution: Solution) -> Path | None:
    """The result file a solution read lazily reads its states from (None
    for one in memory)."""
    history = getattr(solution, "history", None)
    if history is None:  # no outputs: resume_point says so
        return None
    name = getattr(getattr(history.y, "file", None), "filename", None)
    return None if name is None else Path(name)


def _reading(plan) -> None:
    """The lock of the result ``plan`` continues, held (taken again if a
    solve has given it back); a plan made otherwise than by
    :meth:`Simulation.continuation` gets its hold here."""
    if plan.hold is None:
        plan.hold = SourceHold(_file_of(plan.previous), "the solution")
        weakref.finalize(plan, plan.hold.release)
    plan.hold.take()


def _done_reading(plan) -> None:
    """The lock of the result ``plan`` continues, given back."""
    if plan.hold is not None:
        plan.hold.release()


def _own_source(output: Path, plan) -> bool:
    """Whether ``plan`` (or None) is a continuation of this process that
    reads the result ``output``: its solve may write there (the writer's
    check, :class:`porolines.results.ResultWriter`'s ``continuing``)."""
    from . import files

    hold = None if plan is None else plan.hold
    return hold is not None and hold.held and hold.lock == files.lock_path(output)