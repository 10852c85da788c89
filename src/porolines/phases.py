"""The phase loop that every integrator shares.

A run is a schedule of phases. :class:`PhaseRunner` takes it phase by
phase: it sets the phase's rate or pressure, makes the state consistent,
sends an output at the phase's start, lets the integrator march the phase
(:meth:`PhaseRunner._march`, the one method an integrator defines), and
records why the phase ended: its duration, an end event (steady, closed),
a physical limit, an interrupt or a failure. It knows no integrator: they
are listed in :mod:`porolines.integrators`.
"""

import time as clock
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from . import limits
from .consistent import InconsistentState, consistent_state
from .errors import PorolinesError, SolverError
from .integrators import INTEGRATORS
from .limits import steady_warnings, zero_porosity
from .residual import Discretisation
from .solution import PhaseRecord

if TYPE_CHECKING:  # annotations only: the case imports the integrators' table
    from .case import PhaseSpec
    from .restart import Resume

EVENTS = ("steady", "closed")  # phase-ending events; then the two limits
LIMITS = ("limit: zero porosity", "limit: rim")  # their reasons, as the phase records say
INTERRUPTED = "interrupted"


class Failure(PorolinesError):
    """A failure inside a phase, at a known time (T_pe); ``reason`` as in
    :data:`porolines.solution.REASONS`."""

    def __init__(self, time: float, cause: str, reason: str = "failed"):
        super().__init__(cause)
        self.time, self.cause, self.reason = time, cause, reason


class Events:
    """The event functions of a run: |da/dt| - tol and (a - a0)/a0 -
    fraction, each switched off (held at +1) in phases that do not end on
    it; then the physical limits, always on: the least porosity above zero
    porosity and the radius below the rim's limit
    (:func:`porolines.kernel.end_events`, the one place of these rules);
    then, for a law with kinks, one per switching function and cell, which
    rises through zero when that cell's branch no longer holds
    (:meth:`Discretisation.branch_margins`). Called as IDA's event
    function, (t, y, y', values) -> None."""

    ENDS = len(EVENTS) + len(LIMITS)  # the events that end a phase

    def __init__(self, disc: Discretisation, steady_tolerance: float, closed_fraction: float,
                 porosity: float | None, rtol: float, atol: float):
        self.disc, self.tol, self.frac = disc, float(steady_tolerance), float(closed_fraction)
        self.rtol, self.atol = rtol, atol
        self.phi_zero = np.nan if porosity is None else float(zero_porosity(porosity))
        from .kernel import dae_end_events_entry  # numba: only where a run starts

        self._end_events = dae_end_events_entry()
        g = disc.constants
        self._grid = (float(disc.a0), int(disc.d), np.ascontiguousarray(g.faces, dtype=float),
                      np.ascontiguousarray(g.v0, dtype=float), porosity is not None)
        self.active = (False, False)
        switches = 0 if disc.branch is None else disc.branch.size
        self.count = self.ENDS + switches
        self.direction = [-1] * self.ENDS + [1] * switches
        self.terminal = [True] * self.count

    def __call__(self, t, y, yp, events):
        if not (events.dtype == np.float64 and events.flags.c_contiguous
                and events.size == self.count):
            raise ValueError(f"the events go into a contiguous float64 array of {self.count}")
        steady, closed = self.active
        self._end_events(np.ascontiguousarray(y, dtype=float), float(yp[-1]), *self._grid,
                         self.tol, steady, self.frac, closed, self.phi_zero, limits.RIM,
                         events if self.count == self.ENDS else events[:self.ENDS])
        if self.count > self.ENDS:
            events[self.ENDS:] = self.disc.branch_margins(y, self.rtol, self.atol).ravel()

    def parameters(self) -> np.ndarray:
        """What the end events take beyond the state, as IDA's native root
        function reads them (:func:`porolines.kernel.dae_native_events`,
        :data:`porolines.kernel.EVENT_PARAMETERS`): for this phase, which
        :attr:`active` sets."""
        from . import kernel

        values = np.empty(kernel.EVENT_PARAMETERS)
        steady, closed = self.active
        values[kernel.EVENT_TOLERANCE], values[kernel.EVENT_STEADY_ON] = self.tol, steady
        values[kernel.EVENT_FRACTION], values[kernel.EVENT_CLOSED_ON] = self.frac, closed
        values[kernel.EVENT_PHI_ZERO], values[kernel.EVENT_RIM] = self.phi_zero, limits.RIM
        values[kernel.EVENT_POROSITY_KNOWN] = self._grid[4]
        return values

    @staticmethod
    def reason(fired: np.ndarray) -> str | None:
        """Why a phase ends when the events ``fired`` (bool, one per event):
        the first end event or limit among them, or None (switches only)."""
        ends = np.flatnonzero(fired[:Events.ENDS])
        return (*EVENTS, *LIMITS)[int(ends[0])] if ends.size else None


@dataclass
class Counters:
    """What the solver did, for the statistics of a run."""

    steps: int = 0
    residual_calls: int = 0
    switches: int = 0  # branch changes of a law with kinks, located in time
    last_time: float = 0.0  # of the latest residual call
    last_output: float = 0.0  # time of the latest output
    since_output: int = 0  # steps since the latest output


class Sink(Protocol):
    """Where the outputs of a run go (porolines.solution.Recording,
    porolines.results.ResultWriter). A sink that also has ``defer(times,
    index, z, branch, resolve)`` (the Recording) takes the explicit
    integrators' outputs on demand (:meth:`porolines.explicit.ExplicitIntegrator.resolve`)."""

    def output(self, t, index, y, yp, alpha, kappa, branch) -> None: ...

    def phase_ended(self, record: PhaseRecord) -> None: ...


class PhaseRunner:
    """What every integrator of the schedule does: phase by phase, from a
    consistent state, outputs and phase records to the sink, the events that
    end a phase, the physical limits. An integrator subclasses it and
    defines :meth:`_march`, and is listed by name in
    :data:`porolines.integrators.INTEGRATORS`."""

    def __init__(self, sim, sink: Sink, progress=None, stop=None):
        self.sim, self.params, self.sink = sim, sim.parameters, sink
        self.disc = disc = sim.discretisation()
        self.progress, self.stop = progress, stop
        self.numerics = sim.case.numerics
        self.recorder = Counters()
        events = sim.case.events
        self.events = Events(disc, events.steady_tolerance, events.closed_fraction,
                             sim.scales.porosity, self.numerics.rtol, self.numerics.atol)

    def absolute_tolerance(self, size: int) -> np.ndarray:
        """atol for ``size`` unknowns whose last is the area A = (a/a0)^d:
        ``numerics.atol``, and for A that over a0^d (A is about 1/a0^d times
        the porosities)."""
        atol = np.full(size, self.numerics.atol)
        atol[-1] = self.numerics.atol / self.params.a0**self.disc.d
        return atol

    def run(self, interval: float, resume: "Resume | None" = None) -> None:
        """All phases in turn (or those from ``resume`` on); outputs every
        ``interval`` (T_pe) and at every phase start and end, and a
        :class:`PhaseRecord` per phase, to the sink. Raises
        :class:`Failure`, or the law's error, with the phase index in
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

    @staticmethod
    def due(k_out: int, reached: float, t_end: float, interval: float) -> int:
        """The index after the last output time k * interval (k >= k_out)
        strictly before both ``reached`` and the phase's end ``t_end``."""
        k = k_out
        while k * interval < min(reached, t_end):
            k += 1
        return k

    def emit(self, index: int, phase: "PhaseSpec", t: float, y, yp) -> None:
        """An output at a user time inside phase ``index``, and progress."""
        self.output(t, y, yp, index)
        if self.progress is not None:
            self.progress(index, phase, t - self.started)
        self.recorder.since_output = 0

    def stepped(self) -> None:
        """Count one call of the integrator's step (advancing or not), and
        stop if asked to. Call :meth:`check_stalled` once the step's
        outputs are made."""
        self.ask_stop()
        self.recorder.since_output += 1

    def ask_stop(self) -> None:
        """Stop (KeyboardInterrupt) if the run has been asked to (``stop()``)."""
        if self.stop is not None and self.stop():
            raise KeyboardInterrupt

    def check_stalled(self, t: float) -> None:
        """Fail if more steps than ``numerics.max_steps_per_output`` have
        passed without an output (a stalled integrator must not loop
        forever); the steps that made an output do not count."""
        if self.recorder.since_output > self.numerics.max_steps_per_output:
            self.stalled(t)

    def stalled(self, t: float):
        """Fail at time t: more than ``numerics.max_steps_per_output`` steps
        passed without an output."""
        raise Failure(t, f"more than {self.numerics.max_steps_per_output} steps "
                         "without reaching the next output time")

    def _ended_at_start(self, t, y, yp) -> str | None:
        """At a phase's start, the physical limits checked (:meth:`_check_limits`)
        and the end event of the phase that holds there, if any (the
        integrators find crossings only, so a phase that starts steady or
        closed would run on); one evaluation of the events for both."""
        values = np.empty(self.events.count)
        self.events(t, y, yp, values)
        self._check_limits(t, y, values)
        held = np.flatnonzero(values[: len(EVENTS)] <= 0)
        return EVENTS[held[0]] if held.size else None

    def _check_limits(self, t, y, values=None):
        """Raise :class:`Failure` if the state has reached a physical limit;
        ``values``: the events at (t, y), if evaluated already."""
        if values is None:
            values = np.empty(self.events.count)
            self.events(t, y, np.zeros_like(y), values)
        porosity_left, rim_left = values[len(EVENTS):self.events.ENDS]
        if porosity_left <= 1e-9:
            f = self.disc.state(y, np.zeros_like(y))
            where = self.sim.scales.format("length", f.r_centres[int(np.argmin(f.phi))])
            phase = self.params.phases[self.current]
            held = {"rate": "rate", "pressure": "pressure", "load": "load",
                    "wall_velocity": "piston's travel"}[phase.control]
            foreseen = (" (as 'porolines validate' warns: its steady state does too)"
                        if steady_warnings(self.sim) else "")
            raise Failure(t, f"the packing reached zero porosity at r = {where}: the {held} "
                             f"is more than it bears{foreseen}", LIMITS[0])
        if rim_left <= 1e-9:
            raise Failure(t, "the cavity reached the rim of the cell", LIMITS[1])

    def _consistent(self, t, y, where: str):
        """(y, y') made consistent at time t, or :class:`Failure`."""
        try:
            return consistent_state(self.disc, y, self.numerics.rtol, self.numerics.atol)
        except InconsistentState as exc:
            raise Failure(t, f"{where}, {exc}") from None

    def _phase(self, index: int, phase: "PhaseSpec", t0: float, y, interval: float,
               within: bool = False):
        """Integrate phase ``index`` from (t0, y), its start, or (``within``)
        a time inside it already output; return its end state and why it ended."""
        self.disc.hold(phase)
        self.events.active = tuple(name in phase.until for name in EVENTS)
        y, yp = self._consistent(t0, y, "at the start of the phase" if not within
                                 else "where the run continues")
        if not within:
            self.output(t0, y, yp, index)
            held = self._ended_at_start(t0, y, yp)
            if held:
                return t0, y, yp, held
        if self.started + phase.duration <= t0:  # too short to tell from its start
            self.output(t0, y, yp, index)
            return t0, y, yp, "duration"
        self.recorder.since_output = 0
        return self._march(index, phase, t0, y, yp, interval)

    def _march(self, index: int, phase: "PhaseSpec", t0: float, y, yp, interval: float):
        """Integrate phase ``index`` in time from the consistent (t0, y, y'),
        with outputs at the multiples of ``interval`` (:meth:`emit`); every
        step counted, the stop asked for after each (:meth:`ask_stop`), and
        more than ``numerics.max_steps_per_output`` of them between two
        outputs a failure (:meth:`stalled`; :meth:`stepped` and
        :meth:`check_stalled` do both for an integrator that steps from
        Python); return :meth:`_end` of its end."""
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


def integrate(sim, sink, progress=None, resume: "Resume | None" = None, stop=None) -> dict:
    """Run the schedule of a :class:`porolines.simulation.Simulation` with
    its integrator (``sim.integrator``, an entry of
    :data:`porolines.integrators.INTEGRATORS`), sending its outputs and phase
    records to ``sink``; return the solver's statistics.

    ``progress(index, phase, elapsed)``, if given, is called at every output
    with the phase's index, its :class:`PhaseSpec` and the time (T_pe) since
    it started. ``resume`` continues a run from a point of an earlier one.
    ``stop()``, if given, is asked after every step whether to stop as if
    interrupted (a signal handler that sets a flag: safer than raising
    KeyboardInterrupt from the handler, which can land where Python
    ignores it, as in a garbage-collection callback).
    Raises :class:`SolverError` (with the statistics in ``stats`` and the
    phase that stopped recorded in the sink) if the law or the integrator
    fails, if more than ``numerics.max_steps_per_output`` steps pass
    between two outputs, if a physical limit is reached, or if the run is
    interrupted (Ctrl-C).
    """
    integrator = INTEGRATORS[sim.integrator].load()(sim, sink, progress, stop)
    interval = sim.scales.to_model("time", sim.case.numerics.output_interval)
    started = clock.perf_counter()
    failure = cause = None
    rec = integrator.recorder
    try:
        integrator.run(interval, resume)
    except Failure as exc:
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
    raise SolverError(phase, time, sim.law.name, message, None, reason,
                      sim.scales.format("time", time, 6), stats=stats) from cause
