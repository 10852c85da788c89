"""The compiled integrators: DOP853 (or RK45) on the reduced ODE with no
Python in their steps, for laws that have a compiled form
(:mod:`porolines.lawkernels`).

It is :class:`porolines.explicit.ExplicitIntegrator` (the same method,
tolerances, phases, events, outputs on demand and restarts) with its step
loop in numba (:func:`porolines.dop853.march`): Python sees a phase once
per batch of steps (:data:`BUDGET_STEPS`; every step where it has a
``stop()`` to ask), per full output buffer, and where an end event
crosses zero, which it
locates as the explicit integrator does, by Brent's method on the step's
dense output. ``numerics.integrator: compiled``; ``auto`` takes it
wherever it applies (:mod:`porolines.integrators`).
``numerics.integrator: compiled-rk45`` is :class:`CompiledRK45Integrator`,
scipy's RK45 so compiled (as ``rk45`` is scipy's RK45 on the Python
right-hand side): 6 right-hand sides a step against DOP853's 12 and 3 for
its dense output, and a larger time error at a given rtol.
"""

from typing import TYPE_CHECKING

import numpy as np
from scipy.integrate import RK45

from . import dop853, kernel, lawkernels, limits
from .errors import PorolinesError
from .explicit import ExplicitIntegrator
from .phases import Failure

if TYPE_CHECKING:  # annotations only: the case imports the integrators' table
    from .case import PhaseSpec

BUFFER = 512  # outputs filled per call of the march
# steps per call: where the run has a stop() to ask (porolines.phases.integrate),
# it is asked after every step, as every integrator does; else an interrupt
# (Ctrl-C) is heard within this many steps
BUDGET_STEPS = 200


class _Dense:
    """The dense output of one step, as scipy's: ``dense(t)`` (N + 1,) for
    a time, (N + 1, K) for K times."""

    def __init__(self, F: np.ndarray, z_old: np.ndarray, t_old: float, h: float):
        self.F, self.z_old, self.t_old, self.h = F.copy(), z_old.copy(), t_old, h

    def __call__(self, t):
        times = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((times.size, self.z_old.size))
        for k, time in enumerate(times):
            dop853.dense_at(self.F, self.z_old, self.t_old, self.h, float(time), out[k])
        return out[0] if np.ndim(t) == 0 else out.T


class CompiledIntegrator(ExplicitIntegrator):
    """DOP853 on the reduced ODE, compiled (see the module docstring);
    ``tableau``: the method's coefficients (:data:`porolines.dop853.TABLEAU`),
    ``method``: scipy's class of it (for messages)."""

    tableau = dop853.TABLEAU

    def __init__(self, sim, sink, progress=None, stop=None):
        super().__init__(sim, sink, progress, stop)
        disc = self.disc
        compiled, relative = lawkernels.checked_kernels(disc.law, disc.permeability,
                                                        self.events.phi_zero)
        if compiled is None or relative is None:
            raise ValueError(f"law '{disc.law.name}' has no compiled form for this case")
        (elastic, p_elastic), (viscosity, p_viscosity), (switching, p_switching) = compiled
        n = disc.grid.cells
        # the branches held, 1.0 where branch k of a cell holds (disc.branch, kept in step)
        self.branch = np.zeros((0, n) if disc.branch is None else disc.branch.shape)
        self.law = (dop853.first_class(elastic), p_elastic, dop853.first_class(viscosity),
                    p_viscosity, dop853.first_class(switching), p_switching, self.branch,
                    dop853.first_class(relative[0]), relative[1])
        g = disc.constants
        self.grid = tuple(np.ascontiguousarray(x, dtype=float) for x in (
            g.faces, g.v0, g.face_weight, g.one_minus_xi, g.centres, g.spacings))
        self.constants = np.zeros(dop853.CONSTANTS)
        c = self.constants
        c[dop853.A0], c[dop853.D] = disc.a0, disc.d
        c[dop853.WALL], c[dop853.RTOL] = g.wall, self.numerics.rtol
        c[dop853.STEADY_TOL], c[dop853.CLOSED_FRAC] = self.events.tol, self.events.frac
        c[dop853.PHI_ZERO], c[dop853.RIM] = self.events.phi_zero, limits.RIM
        c[dop853.BUDGET_STEPS] = 1 if stop is not None else BUDGET_STEPS
        c[dop853.MAX_SINCE] = self.numerics.max_steps_per_output
        c[dop853.ATOL] = self.events.atol
        c[dop853.PERMEABLE] = disc.permeability is not None
        two = [np.empty((1, m)) for m in (n + 1, n, n, n - 1, n, n)]
        two += [np.ones((1, n - 1)), np.empty((1, n)), np.empty((1, n + 1)),
                np.empty((kernel.SCRATCH, n + 1))]
        self.work = (tuple(two), (np.empty(1), np.ones(1), np.empty(1)))
        size = n + 1
        self.z, self.f, self.z_old = np.empty(size), np.empty(size), np.empty(size)
        self.event_values = np.empty((2, self.events.count))  # before and after a step
        self.K, self.F = np.empty((dop853.K_ROWS, size)), np.empty((7, size))
        self.clock = np.zeros(6)
        self.counts = np.zeros(7, dtype=np.int64)

    def _march(self, index: int, phase: "PhaseSpec", t0: float, y, yp, interval: float):
        """The method (:attr:`tableau`) through phase ``index`` from the
        consistent (t0, y, y'), its first step chosen afresh, in calls of
        :func:`porolines.dop853.march`."""
        c, clock, counts = self.constants, self.clock, self.counts
        c[dop853.ALPHA], c[dop853.PRESSURE], c[dop853.VELOCITY] = self.disc.kernel_held
        c[dop853.STEADY_ON], c[dop853.CLOSED_ON] = self.events.active
        t_end = self.started + phase.duration
        clock[:] = 0.0
        clock[dop853.T], clock[dop853.T_END] = t0, t_end
        clock[dop853.T_BOUND] = t_end if np.isfinite(t_end) else t0 + 1e12
        counts[:] = 0
        counts[dop853.FRESH] = 1
        self._hold_branches()
        self.z[:] = self.model.z_of(y)
        k_out = int(np.floor(t0 / interval + 1e-9)) + 1  # outputs at k * interval
        # the outputs a phase of a duration has left (one more: the last may fall at
        # its end); BUFFER at a time for one that ends on an event only
        left = int((t_end - t0) / interval) + 2 if np.isfinite(t_end) else None
        while True:
            size = BUFFER if left is None else min(BUFFER, max(left, 1))
            times = np.arange(k_out, k_out + size) * interval
            out = np.empty((size, self.z.size))  # the sink keeps it, filled: no copy
            dop853.run(self.tableau, self.law, self.grid, c, self.work, self.z, self.f,
                       self.z_old, self.atol, times, out, self.event_values, self.K, self.F,
                       clock, counts)
            self._count()
            filled = int(counts[dop853.FILLED])
            if left is not None:
                left -= filled
            if filled:  # kept as it is, unless most of it is empty (a call cut short)
                self._emit_all(index, phase, times[:filled],
                               out[:filled] if 2 * filled >= size else out[:filled].copy())
                k_out += filled
            status, t = int(counts[dop853.STATUS]), float(clock[dop853.T])
            if status == dop853.FINISHED:
                y, yp = self.model.solve(self.z)
                return self._end(index, t, y, yp, "duration")
            if status == dop853.EVENT:
                ended, k_out = self._event(index, phase, k_out, t_end, interval)
                if ended is not None:
                    return ended
            elif status == dop853.TOO_SMALL:
                raise Failure(t, f"{self.method.__name__} failed: Required step size is less "
                                 "than spacing between numbers.")
            elif status == dop853.LAW:
                self._law_failed(t)
            elif status == dop853.STALLED:
                self.recorder.since_output = int(counts[dop853.SINCE])
                self.check_stalled(t)
            elif status == dop853.NO_RATE:
                raise Failure(t, f"law '{self.disc.law.name}' has a viscosity that is not "
                                 "positive, so its switches cannot be followed in compiled "
                                 "code (use numerics.integrator: explicit)")
            if self.stop is not None and self.stop():
                raise KeyboardInterrupt

    def _hold_branches(self) -> None:
        """The march's branches as the discretisation holds them."""
        if self.disc.branch is not None:
            self.branch[:] = self.disc.branch

    def _count(self) -> None:
        """Add a call's steps and right-hand sides to the run's counters."""
        counts, rec = self.counts, self.recorder
        rec.steps += int(counts[dop853.STEPS])
        rec.residual_calls += int(counts[dop853.CALLS])
        self.model.calls += int(counts[dop853.CALLS])
        rec.last_time = float(self.clock[dop853.T])

    def _event(self, index, phase, k_out, t_end, interval):
        """An event crossed zero in the last step: locate it on the step's
        dense output and make the outputs before it; at an end event end
        the phase there, at a switch flip the branches and march on from
        there, its first step the last one taken (as the explicit
        integrator does). Returns (the phase's end, as :meth:`_end` gives
        it, or None to march on; the next output's index)."""
        clock, values = self.clock, self.event_values
        t_old, t = float(clock[dop853.T_OLD]), float(clock[dop853.T])
        dense = _Dense(self.F, self.z_old, t_old, clock[dop853.H])
        before, after = values[0].copy(), values[1].copy()
        hit = self._first_crossing(dense, t_old, t, before, after)
        k_next = self.due(k_out, t if hit is None else hit[0], t_end, interval)
        if k_next > k_out:
            times = np.arange(k_out, k_next) * interval
            self._emit_all(index, phase, times, dense(times).T)
            self.counts[dop853.SINCE] = 0
        if hit is None:  # no crossing at Brent's precision: march on
            if t >= clock[dop853.T_BOUND]:
                y, yp = self.model.solve(self.z)
                return self._end(index, t, y, yp, "duration"), k_next
            values[0] = after
            return None, k_next
        t_hit, fired, (_, y, yp) = hit
        reason = self.events.reason(fired)
        if reason is not None:
            return self._end(index, t_hit, y, yp, reason), k_next
        self._flip(fired[self.events.ENDS:])
        self._hold_branches()
        self.z[:] = self.model.z_of(y)
        clock[dop853.T], clock[dop853.H_ABS] = t_hit, min(t - t_old, clock[dop853.T_BOUND] - t_hit)
        self.counts[dop853.FRESH] = 1
        return None, k_next

    def _event_values(self, z: np.ndarray) -> np.ndarray:
        """The event values at the ODE's state z, compiled (the root search
        asks for a few dozen a crossing); by the Python form where the law
        fails there, which names the failure."""
        values = np.empty(self.events.count)
        status = dop853.run_events_at()(self.law, self.grid, self.constants, self.work,
                                        np.ascontiguousarray(z, dtype=float), values,
                                        np.empty(z.size))
        return values if status == dop853.OK else super()._event_values(z)

    def _law_failed(self, t: float) -> None:
        """The law gave a value that is not finite at the state in z_old: the
        Python form names it (raises); if it does not, the two forms differ."""
        self.model(t, self.z_old.copy())
        raise PorolinesError(f"law '{self.disc.law.name}' ({self.disc.law.origin}): its "
                             "compiled form gave a value that is not finite where its Python "
                             "form did not")


class CompiledRK45Integrator(CompiledIntegrator):
    """RK45 (Dormand-Prince 5(4)) on the reduced ODE, compiled: scipy's RK45
    step for step, as :class:`CompiledIntegrator` is scipy's DOP853."""

    tableau = dop853.RK45_TABLEAU
    method = RK45
