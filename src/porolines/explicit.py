"""Explicit integrators for laws linear in the rate with beta > 0: scipy's
one-step methods on the reduced ODE of :mod:`porolines.reduced`, DOP853
(Dormand-Prince, order 8 with a 5th/3rd-order error estimate and
7th-order dense output) by default, RK45 as ``rk45``.

With a viscosity the reduced system is not stiff, and a high-order
one-step method takes far fewer steps than IDA's BDF on the DAE (q16 at
N = 400: about 60 against 930), restarts for free at phase switches and
at the switches of a law with kinks (no history to rebuild), and locates
events on its dense output. Outputs come from the dense output: to a sink
that takes them on demand (``defer``: porolines.solve's Recording) only
as the ODE's state, their stresses solved for all at once when first
needed (:meth:`ExplicitIntegrator.resolve`); to any other sink (a result
file) as the DAE state with its stresses solved for, so that the readers
and restarts see what they see from IDA. ``numerics.integrator`` names
the choice (:mod:`porolines.integrators`).
"""

from typing import TYPE_CHECKING

import numpy as np
from scipy.integrate import DOP853, RK45
from scipy.optimize import brentq

from .consistent import InconsistentState, settled
from .errors import PorolinesError
from .reduced import ReducedModel
from .phases import Events, Failure, PhaseRunner

if TYPE_CHECKING:  # annotations only: the case imports the integrators' table
    from .case import PhaseSpec


class ExplicitIntegrator(PhaseRunner):
    """DOP853 on the reduced ODE, phase by phase (see :class:`PhaseRunner`).
    ``method``: the scipy.integrate one-step method (an ``OdeSolver`` with
    dense output)."""

    method = DOP853

    def __init__(self, sim, sink, progress=None, stop=None):
        super().__init__(sim, sink, progress, stop)
        self.model = ReducedModel(self.disc)
        self.atol = self.absolute_tolerance(self.model.size)
        self.first_step = None  # the last step taken, for the next start
        self._values = np.empty(self.events.count)

    def _rhs(self, t, z):
        """The reduced ODE (NaN outside the model's domain), counted."""
        self.recorder.last_time = t
        self.recorder.residual_calls += 1
        return self.model(t, z)

    def _consistent(self, t, y, where: str):
        """(y, y') with the stresses of y solved for exactly, by the reduced
        model's linear solve; for a law with kinks on the branches the
        active-set iteration of :func:`porolines.consistent.settled` finds
        with them (the same iteration as IDA's start, each solve exact)."""
        z = self.model.z_of(y)
        solved = []  # (y, y') of the last solve: on the branches settled on

        def solve(_):
            solved[:] = self.model.solve(z)
            return solved[0]
        try:
            settled(self.disc, solve, y, self.numerics.rtol, self.numerics.atol)
        except InconsistentState as exc:
            raise Failure(t, f"{where}, {exc}") from None
        return tuple(solved)

    def _solver(self, t, z, t_bound):
        """DOP853 from (t, z), its first step the last one taken (a one-step
        method restarts at full speed), within the time left."""
        first = None if self.first_step is None else min(self.first_step, t_bound - t)
        return self.method(self._rhs, t, z, t_bound, rtol=self.numerics.rtol, atol=self.atol,
                      first_step=first)

    def _events(self, t, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The event values at (t, z) and the DAE state and rates there."""
        y, yp = self.model.solve(z)
        self.events(t, y, yp, self._values)
        return self._values.copy(), y, yp

    def _march(self, index: int, phase: "PhaseSpec", t0: float, y, yp, interval: float):
        """DOP853 through phase ``index`` from the consistent (t0, y, y'),
        its first step chosen afresh (a phase starts with a jump in the
        rates), so that a run continued at a phase start is the same run."""
        self.first_step = None
        t_end = self.started + phase.duration
        t_bound = t_end if np.isfinite(t_end) else t0 + 1e12
        k_out = int(np.floor(t0 / interval + 1e-9)) + 1  # outputs at k * interval
        z = self.model.z_of(y)
        solver = self._solver(t0, z, t_bound)
        before, *_ = self._events(t0, z)
        while True:
            solver.step()
            if solver.status == "failed":
                raise Failure(solver.t, f"{self.method.__name__} failed: {solver.message}")
            self.stepped()
            self.recorder.steps += 1
            self.first_step = solver.step_size
            after, y, yp = self._events(solver.t, solver.y)  # before dense_output: a cached state
            dense, t_old = solver.dense_output(), solver.t_old
            hit = self._first_crossing(dense, t_old, solver.t, before, after)
            k_next = self.due(k_out, solver.t if hit is None else hit[0], t_end, interval)
            if k_next > k_out:
                times = np.arange(k_out, k_next) * interval
                self._emit_all(index, phase, times, dense(times).T)
                k_out = k_next
            if hit is not None:
                t_hit, fired, (values, y, yp) = hit
                reason = Events.reason(fired)
                if reason is None:  # switches of a law with kinks
                    self._flip(fired[Events.ENDS:])
                    z = self.model.z_of(y)
                    solver = self._solver(t_hit, z, t_bound)
                    before, *_ = self._events(t_hit, z)
                    continue
                return self._end(index, t_hit, y, yp, reason)
            if solver.t >= t_end:
                return self._end(index, solver.t, y, yp, "duration")
            before = after
            self.check_stalled(solver.t)

    def _emit_all(self, index: int, phase: "PhaseSpec", times: np.ndarray, z: np.ndarray):
        """The outputs at ``times`` (K,), the ODE's states z (K, N + 1) there:
        on demand where the sink takes them so (:meth:`resolve` completes
        them later, all at once), else each state with its stresses
        solved for."""
        if not hasattr(self.sink, "defer"):
            for t, (y, yp) in zip(times, self._outputs(z)):
                self.emit(index, phase, t, y, yp)
            return
        self.sink.defer(times, index, z, self.disc.branch, self.resolve)
        self.recorder.last_output = times[-1]
        if self.progress is not None:
            for t in times:
                self.progress(index, phase, t - self.started)
        self.recorder.since_output = 0

    def resolve(self, z: np.ndarray, phases: np.ndarray, branches: np.ndarray | None):
        """Outputs made on demand: for states z (K, N + 1) in phases
        ``phases`` (K,) on ``branches`` (K, switches, N) (or None), their DAE
        states y (K, 2N + 1), area rates and injection rates (K,), and k/k0
        (K, N) (None for a constant permeability), solved for in one batch
        per run of outputs with the same phase and branches."""
        disc, count = self.disc, z.shape[0]
        y, area_rate, alpha = np.empty((count, disc.size)), np.empty(count), np.empty(count)
        kappa = None if disc.permeability is None else np.empty((count, disc.grid.cells))
        saved = disc.held, disc.branch
        try:
            start = 0
            while start < count:
                stop = start + 1
                while stop < count and phases[stop] == phases[start] and (
                        branches is None or np.array_equal(branches[stop], branches[start])):
                    stop += 1
                held = self.params.phases[phases[start]]
                disc.hold(held)
                disc.branch = None if branches is None else np.array(branches[start], bool)
                rows = slice(start, stop)
                y[rows], yp = self.model.solve_all(z[rows])
                area_rate[rows], alpha[rows] = yp[:, -1], disc.injection_rate(y[rows])
                if kappa is not None:
                    f = disc.state(y[rows], yp)
                    faces, rim = disc.kappa(f.phi_face, f.phi)
                    kappa[rows] = np.concatenate([faces, rim[:, None]], axis=1)
                start = stop
        finally:
            disc.held, disc.branch = saved
        return y, area_rate, alpha, kappa

    def _outputs(self, z: np.ndarray):
        """The DAE states and rates of the ODE's states z (K, N + 1): their
        stresses in one solve, or, if that fails (a law's error at one of
        them), one by one, so that the outputs before the failing one are
        kept."""
        try:
            return zip(*self.model.solve_all(z))
        except PorolinesError:
            return (self.model.solve(state) for state in z)

    def _event_values(self, z: np.ndarray) -> np.ndarray:
        """The event values at the ODE's state z (N + 1,): what Brent's
        method searches for the crossings."""
        return self._events(None, z)[0]

    def _first_crossing(self, dense, t_old, t_new, before, after):
        """The earliest event that crossed zero in its direction during the
        step (t_old, t_new]: (time, which events, (values, y, y') there), or
        None. The phase-ending events fire falling through zero, the
        switches rising; each crossing is found by Brent's method on the
        dense output, and those within the root's tolerance of the first
        fire together."""
        direction = np.asarray(self.events.direction)
        crossed = np.flatnonzero((direction * before < 0) & (direction * after >= 0))
        if crossed.size == 0:
            return None
        roots = [brentq(lambda t, k=k: self._event_values(dense(t))[k], t_old, t_new,
                        xtol=1e-14 * max(1.0, abs(t_new)), rtol=4 * np.finfo(float).eps)
                 for k in crossed]
        t_hit = min(roots)
        tolerance = 1e-12 * max(1.0, abs(t_hit))
        at = self._events(t_hit, dense(t_hit))
        fired = np.zeros(direction.size, bool)
        fired[[k for k, root in zip(crossed, roots) if root <= t_hit + tolerance]] = True
        return t_hit, fired, at


class RK45Integrator(ExplicitIntegrator):
    """Dormand-Prince 5(4) (scipy's RK45: 6 evaluations a step and a free
    4th-order dense output) on the same reduced ODE: cheaper steps than
    DOP853 (benchmarks/solve_time.py: its floor on q16 is 15 ms against 20),
    but a larger time error at a given rtol (about rtol against 0.05-0.6
    rtol), so it wants a tighter rtol for the same accuracy."""

    method = RK45
