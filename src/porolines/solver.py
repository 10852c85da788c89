"""Integrating the semi-discrete model through a schedule of phases with IDA.

One IDA object serves the whole run. Each phase sets alpha and restarts IDA
from the state where the previous phase ended: a and phi carry over
unchanged; the stresses, which are algebraic, and all rates are made
consistent first (:mod:`porolines.consistent`). The loop advances one
internal step at a time, so that steps are counted and capped per output
interval; outputs at user times are interpolated by IDA, independent of its
steps.
"""

import ctypes
import math
import os
import time as clock
import warnings
from dataclasses import dataclass
from typing import Protocol

os.environ.setdefault("OMP_NUM_THREADS", "1")  # bundled OpenMP busy-waits on few cores

import numpy as np  # noqa: E402
import sksundae  # noqa: E402

from .case import PhaseSpec  # noqa: E402
from .consistent import InconsistentState, consistent_state  # noqa: E402
from .errors import PorolinesError, SolverError  # noqa: E402
from .jacobian import GroupedJacobian  # noqa: E402
from .limits import limit_events, steady_warnings  # noqa: E402
from .residual import Discretisation  # noqa: E402
from .restart import Resume  # noqa: E402
from .solution import PhaseRecord  # noqa: E402

EVENTS = ("steady", "closed")  # phase-ending events; then the two limits
LIMITS = ("limit: zero porosity", "limit: rim")  # their reasons, as the phase records say
INTERRUPTED = "interrupted"
ROOT_RETURN = 2  # IDA_ROOT_RETURN


class _Failure(PorolinesError):
    """A failure inside a phase, at a known time; ``reason`` as in
    :data:`porolines.solution.REASONS`."""

    def __init__(self, time, cause, reason="failed"):
        super().__init__(cause)
        self.time, self.cause, self.reason = time, cause, reason


class _Events:
    """IDA event functions: |da/dt| - tol and (a - a0)/a0 - fraction, each
    switched off (held at +1) in phases that do not end on it; then the
    physical limits, always on (:func:`porolines.limits.limit_events`); then,
    for a law with kinks, one per switching function and cell, which rises
    through zero when that cell's branch no longer holds
    (:meth:`Discretisation.branch_margins`)."""

    ENDS = len(EVENTS) + 2  # the events that end a phase

    def __init__(self, disc: Discretisation, steady_tolerance: float, closed_fraction: float,
                 porosity: float | None, rtol: float, atol: float):
        self.disc, self.tol, self.frac = disc, steady_tolerance, closed_fraction
        self.porosity, self.rtol, self.atol = porosity, rtol, atol
        self.active = (False, False)
        switches = 0 if disc.branch is None else disc.branch.size
        self.count = self.ENDS + switches
        self.direction = [-1] * self.ENDS + [1] * switches
        self.terminal = [True] * self.count

    def __call__(self, t, y, yp, events):
        a0 = self.disc.a0
        a = float(self.disc.radius(y))
        da_dt = float(self.disc.radius_rate(a, yp[-1]))
        events[0] = abs(da_dt) - self.tol if self.active[0] else 1.0
        events[1] = (a - a0) / a0 - self.frac if self.active[1] else 1.0
        events[2], events[3] = limit_events(self.disc, self.porosity, y)
        if self.count > self.ENDS:
            events[self.ENDS:] = self.disc.branch_margins(y, self.rtol, self.atol).ravel()

    def fired(self) -> np.ndarray:
        """Which events the latest root return found (IDAGetRootInfo), and
        forget the record: scikit-sundae keeps every root and converts the
        whole list at every step."""
        found = self._i[-1] != 0
        for record in (self._i, self._t, self._y, self._yp):
            record.clear()
        return found


@dataclass
class _Counters:
    """What the solver did, for the statistics of a run."""

    steps: int = 0
    residual_calls: int = 0
    switches: int = 0  # branch changes of a law with kinks, located in time
    last_time: float = 0.0  # of the latest residual call
    last_output: float = 0.0  # time of the latest output


class Sink(Protocol):
    """Where the outputs of a run go (porolines.solution.Recording,
    porolines.results.ResultWriter)."""

    def output(self, t, index, y, yp, alpha, kappa, branch) -> None: ...

    def phase_ended(self, record: PhaseRecord) -> None: ...


class PhaseRunner:
    """What every integrator of the schedule does: phase by phase, from a
    consistent state, outputs and phase records to the sink, the events that
    end a phase, the physical limits. Subclasses march a phase in time
    (:meth:`_march`): :class:`Integrator` (IDA on the DAE) and
    :class:`porolines.explicit.ExplicitIntegrator`."""

    def __init__(self, sim, sink: Sink, progress=None, stop=None):
        self.sim, self.params, self.sink = sim, sim.parameters, sink
        self.disc = disc = sim.discretisation()
        self.progress, self.stop = progress, stop
        self.numerics = sim.case.numerics
        self.recorder = _Counters()
        events = sim.case.events
        self.events = _Events(disc, events.steady_tolerance, events.closed_fraction,
                              sim.scales.porosity, self.numerics.rtol, self.numerics.atol)

    def run(self, interval: float, resume: Resume | None = None) -> None:
        """All phases in turn (or those from ``resume`` on); outputs every
        ``interval`` (T_pe) and at every phase start and end, and a
        :class:`PhaseRecord` per phase, to the sink. Raises
        :class:`_Failure`, or the law's error, with the phase index in
        ``self.current`` and its start in ``self.started``."""
        y, yp = self.disc.initial_state()
        t, first, within = 0.0, 0, False
        if resume is not None:
            first, t, y, within = resume.index, resume.time, np.array(resume.y), resume.within
            if resume.branch is not None:
                self.disc.branch = np.array(resume.branch, bool)
        for index in range(first, len(self.params.phases)):
            phase = self.params.phases[index]
            self.current = index
            self.started = resume.start if within else t
            t, y, yp, reason = self._phase(index, phase, t, y, interval, within)
            self.sink.phase_ended(PhaseRecord(phase.name, self.started, t, reason))
            if self.progress is not None:  # the phase's end, as far as it got
                self.progress(index, phase, t - self.started)
            within = False

    def output(self, t, y, yp, index) -> None:
        """Send one output to the sink, with what a restart or a reader needs."""
        kappa = None
        if self.disc.permeability is not None:
            f = self.disc.state(y, yp)
            faces, rim = self.disc.kappa(f.phi_face, f.phi)
            kappa = np.append(faces, rim)
        self.sink.output(t, index, y, yp, float(self.disc.injection_rate(y)), kappa,
                         self.disc.branch)
        self.recorder.last_output = t

    def _ended_at_start(self, t, y, yp) -> str | None:
        """The end event of the phase that holds at its start, if any (IDA
        only finds crossings, so a phase that starts steady or closed would
        run on)."""
        values = np.empty(self.events.count)
        self.events(t, y, yp, values)
        held = np.flatnonzero(values[: len(EVENTS)] <= 0)
        return EVENTS[held[0]] if held.size else None

    def _check_limits(self, t, y):
        """Raise :class:`_Failure` if the state has reached a physical limit."""
        porosity_left, rim_left = limit_events(self.disc, self.events.porosity, y)
        if porosity_left <= 1e-9:
            f = self.disc.state(y, np.zeros_like(y))
            where = self.sim.scales.format("length", f.r_centres[int(np.argmin(f.phi))])
            held = "rate" if self.disc.pressure is None else "pressure"
            foreseen = (" (as 'porolines validate' warns: its steady state does too)"
                        if steady_warnings(self.sim) else "")
            raise _Failure(t, f"the packing reached zero porosity at r = {where}: the {held} "
                              f"is more than it bears{foreseen}", LIMITS[0])
        if rim_left <= 1e-9:
            raise _Failure(t, "the cavity reached the rim of the cell", LIMITS[1])

    def _consistent(self, t, y, where: str):
        """(y, y') made consistent at time t, or :class:`_Failure`."""
        try:
            return consistent_state(self.disc, y, self.numerics.rtol, self.numerics.atol)
        except InconsistentState as exc:
            raise _Failure(t, f"{where}, {exc}") from None

    def _phase(self, index: int, phase: PhaseSpec, t0: float, y, interval: float,
               within: bool = False):
        """Integrate phase ``index`` from (t0, y), its start, or (``within``)
        a time inside it already output; return its end state and why it ended."""
        self.disc.alpha, self.disc.pressure = phase.alpha, phase.pressure
        self.events.active = tuple(name in phase.until for name in EVENTS)
        y, yp = self._consistent(t0, y, "at the start of the phase" if not within
                                 else "where the run continues")
        if not within:
            self.output(t0, y, yp, index)
            self._check_limits(t0, y)
            held = self._ended_at_start(t0, y, yp)
            if held:
                return t0, y, yp, held
        if self.started + phase.duration <= t0:  # too short to tell from its start
            self.output(t0, y, yp, index)
            return t0, y, yp, "duration"
        return self._march(index, phase, t0, y, yp, interval)

    def _march(self, index: int, phase: PhaseSpec, t0: float, y, yp, interval: float):
        """Integrate phase ``index`` in time from the consistent (t0, y, y');
        return its end state and why it ended."""
        raise NotImplementedError

    def _end(self, index: int, t, y, yp, reason: str):
        """A phase's end at (t, y, y'): its last output, the physical limits
        checked; the end state and why the phase ended."""
        self.output(t, y, yp, index)
        self._check_limits(t, y)
        return t, y, yp, reason

    def _flip(self, fired) -> None:
        """Flip the branches of the cells in ``fired`` (switching functions
        that crossed zero, flat); the stress is continuous across a switch."""
        fired = fired.reshape(self.disc.branch.shape)
        self.disc.branch = self.disc.branch ^ fired
        self.recorder.switches += int(fired.sum())

    def close(self):
        """Free what the integrator holds (nothing here)."""

    @property
    def jacobian_evaluations(self) -> int:
        return 0


class Integrator(PhaseRunner):
    """IDA on the discretisation of a :class:`porolines.simulation.Simulation`,
    run phase by phase."""

    def __init__(self, sim, sink: Sink, progress=None, stop=None):
        super().__init__(sim, sink, progress, stop)
        disc = self.disc
        self.jacobian = GroupedJacobian(
            self._residual, disc.sparsity(), disc.column_groups(), self._increment_scale(),
            exact=(disc.stress_jacobian, *disc.stress_block()),
        )
        self.atol = np.full(disc.size, self.numerics.atol)
        self.atol[-1] = self.numerics.atol / self.params.a0**self.disc.d
        self.pattern = disc.sparsity()
        self.ida, self.stepped = None, False

    def _start(self, t, y, yp) -> None:
        """(Re)start IDA at (t, y, y'), a consistent state, with a new IDA
        object: re-initialising one (IDAReInit) with the sparse solver leaks
        about 1.3 MB per restart at 12801 unknowns in scikit-sundae 1.2.0 (2
        MB per phase at N = 6400), a new one does not, and costs 1-2 ms. But
        freeing a sparse-solver IDA that never completed a step crashes
        (scikit-sundae 1.2.0, shared/notes): such a one is re-initialised
        instead. Called only where IDA will step next."""
        if self.ida is None or self.stepped:
            self.close()
            with warnings.catch_warnings():  # "custom sparse Jacobian ... ignored": intended
                warnings.simplefilter("ignore", UserWarning)
                self.ida = sksundae.ida.IDA(
                    self._residual, rtol=self.numerics.rtol, atol=self.atol,
                    max_order=self.numerics.max_order, linsolver="sparse",
                    sparsity=self.pattern, jacfn=self.jacobian,
                    algebraic_idx=self.disc.algebraic, eventsfn=self.events,
                    num_events=self.events.count)
            self.stepped = False
        self.ida.init_step(t, y, yp)

    def close(self):
        """Free the IDA memory now: its callbacks refer back to this object,
        and freeing that cycle later from the garbage collector crashed. One
        that never completed a step cannot be freed without crashing: it is
        kept for the life of the process (a deliberate leak, after a run
        that failed at its first step)."""
        if self.ida is not None and not self.stepped:
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(self.ida))
        self.ida = None

    @property
    def jacobian_evaluations(self) -> int:
        return self.jacobian.evaluations

    def _increment_scale(self) -> np.ndarray:
        """Typical sizes of the unknowns, floors for the DQ increments."""
        scale = np.full(self.disc.size, 1e-3)
        scale[-1] = 1.0
        return scale

    def _residual(self, t, y, yp, res):
        self.recorder.residual_calls += 1 if y.ndim == 1 else y.shape[0]
        self.recorder.last_time = t
        self.disc.residual(t, y, yp, res)

    def _march(self, index: int, phase: PhaseSpec, t0: float, y, yp, interval: float):
        """IDA through phase ``index`` from the consistent (t0, y, y')."""
        rec = self.recorder
        self._start(t0, y, yp)
        t_end = self.started + phase.duration
        k_out = math.floor(t0 / interval + 1e-9) + 1  # outputs at k * interval
        steps_since_output = 0
        reached = t0
        horizon = t_end if math.isfinite(t_end) else t0 + 1e12
        while True:
            step = self._step(horizon, "onestep", t_end if math.isfinite(t_end) else None)
            if self.stop is not None and self.stop():
                # here, after a step, where it is safe (and never before an
                # IDA's first step: freeing one that never stepped crashes)
                raise KeyboardInterrupt
            steps_since_output += 1  # every call counts: a stalled IDA must not loop forever
            if step.t > reached:  # else IDA returned its last step after an output
                rec.steps += 1
                reached = step.t
            while k_out * interval < min(step.t, t_end):
                out = self._step(k_out * interval, "normal")
                self.output(out.t, out.y, out.yp, index)
                if self.progress is not None:
                    self.progress(index, phase, out.t - self.started)
                k_out += 1
                steps_since_output = 0
            reason = "duration" if step.t >= t_end else None
            if step.status == ROOT_RETURN:
                fired = self.events.fired()
                if not fired[:self.events.ENDS].any():
                    self._switch(step, fired[self.events.ENDS:])
                    continue
                reason = (*EVENTS, *LIMITS)[int(np.flatnonzero(fired[:self.events.ENDS])[0])]
            if reason is not None:
                return self._end(index, step.t, step.y, step.yp, reason)
            if steps_since_output > self.numerics.max_steps_per_output:
                raise _Failure(step.t, f"more than {self.numerics.max_steps_per_output} steps "
                                       "without reaching the next output time")

    def _step(self, t, method, tstop=None):
        """One call of IDA's step, its failures turned into :class:`_Failure`."""
        try:
            step = self.ida.step(t, method=method, tstop=tstop)
        except KeyError as exc:  # scikit-sundae has no message for some flags
            raise _Failure(self.recorder.last_time, f"IDA failed with flag {exc.args[0]}") from None
        if not step.success:
            raise _Failure(step.t, f"IDA failed: {step.message}")
        self.stepped = True
        return step

    def _switch(self, step, fired):
        """A root of the switching functions: flip the branches of the cells
        in ``fired`` and restart IDA there. The stress is continuous across a
        switch, so the state carries over; IDA, which has stepped past the
        root, restarts from it, so that no step mixes two branches."""
        self._flip(fired)
        y, yp = self._consistent(step.t, step.y, "at a switch of the law's branches")
        self._start(step.t, y, yp)

def integrate(sim, sink: Sink, progress=None, resume: Resume | None = None, stop=None) -> dict:
    """Run the schedule of a :class:`porolines.simulation.Simulation`,
    sending its outputs and phase records to ``sink``; return the solver's
    statistics.

    ``progress(index, phase, elapsed)``, if given, is called at every output
    with the phase's index, its :class:`PhaseSpec` and the time (T_pe) since
    it started. ``resume`` continues a run from a point of an earlier one.
    ``stop()``, if given, is asked before every step whether to stop as if
    interrupted (a signal handler that sets a flag: safer than raising
    KeyboardInterrupt from the handler, which can land where Python
    ignores it, as in a garbage-collection callback).
    Raises :class:`SolverError` (with the statistics in ``stats`` and the
    phase that stopped recorded in the sink) if the law or IDA fails, if
    more than ``numerics.max_steps_per_output`` steps pass between two
    outputs, if a physical limit is reached, or if the run is interrupted
    (Ctrl-C).
    """
    if sim.integrator == "explicit":
        from .explicit import ExplicitIntegrator as chosen
    else:
        chosen = Integrator
    integrator = chosen(sim, sink, progress, stop)
    interval = sim.case.numerics.output_interval / (sim.scales.time or 1.0)
    started = clock.perf_counter()
    failure = cause = None
    rec = integrator.recorder
    try:
        integrator.run(interval, resume)
    except _Failure as exc:
        failure = exc.time, exc.cause, exc.reason
    except PorolinesError as exc:  # raised by the law inside the residual
        failure, cause = (rec.last_time, str(exc), "failed"), exc
    except KeyboardInterrupt:
        # the time reached: an explicit step's stages can lie before its output
        failure = max(rec.last_time, rec.last_output), INTERRUPTED, "interrupted"
    except Exception as exc:  # a bug (ours or a plugin's): still keep what was computed
        failure, cause = (rec.last_time, f"{type(exc).__name__}: {exc}", "failed"), exc
    # The exception's traceback holds frames that hold the IDA object; it is
    # gone now, so closing frees IDA at once rather than in the collector.
    integrator.close()
    stats = {"solve_time_s": clock.perf_counter() - started, "steps": rec.steps,
             "residual_calls": rec.residual_calls,
             "jacobian_evaluations": integrator.jacobian_evaluations,
             "switches": rec.switches, "cells": integrator.disc.grid.cells,
             "integrator": sim.integrator}
    if failure is None:
        return stats
    time, message, reason = failure
    index = getattr(integrator, "current", 0)
    phase = sim.parameters.phases[index].name
    sink.phase_ended(PhaseRecord(phase, getattr(integrator, "started", 0.0), time, reason))
    error = SolverError(phase, time, sim.law.name, message, None, reason,
                        sim.scales.format("time", time, 6))
    error.stats = stats
    raise error from cause
