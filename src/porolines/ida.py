"""SUNDIALS IDA (BDF, orders 1-5) on the DAE of :mod:`porolines.residual`:
every law, including the elastic case (beta = 0, stiff) and laws whose
viscous stress is not linear in the rate.

Each phase restarts IDA from the state where the previous phase ended: a
and phi carry over unchanged; the stresses, which are algebraic, and all
rates are made consistent first (:mod:`porolines.consistent`). IDA is made
through its C API (:mod:`porolines.sundials`) and runs its own loop from
one output time to the next (its ``normal`` mode). For a law linear in
the rate with compiled kernels, or an elastic law with a compiled elastic
kernel (B = 0), its residual and its Jacobian are native
code that IDA calls directly (the Jacobian but at a drained piston moved
at a velocity), and so are its events where they are the end events
alone and the run cannot be asked to stop; else IDA calls Python. It
fails after more than ``numerics.max_steps_per_output`` steps from one
output to the next (IDA's max_num_steps is what is left of them,
counted across the restarts at a law's switches, plus one), and it stops
at the roots of the events, and, in a run that can be asked to stop (the
command's Ctrl-C), of one more that falls when it is
(:class:`Interruptible`), so that the stop is heard within a step;
outputs at user times are interpolated by IDA, independent of its steps,
and IDA counts its steps. Where its C API cannot be
reached, scikit-sundae steps it, one step per call, counted here. The
Jacobian is the exact stress block and grouped difference quotients for
the rest (:mod:`porolines.jacobian`), solved by the sparse direct solver.
"""

import ctypes
import math
import os
import warnings
from typing import TYPE_CHECKING, NamedTuple

os.environ.setdefault("OMP_NUM_THREADS", "1")  # bundled OpenMP busy-waits on few cores

import numpy as np  # noqa: E402
import sksundae  # noqa: E402

from . import lawkernels  # noqa: E402
from . import sundials  # noqa: E402
from .jacobian import GroupedJacobian, NativeJacobian  # noqa: E402
from .phases import Events, Failure, PhaseRunner, Sink  # noqa: E402

if TYPE_CHECKING:  # annotations only: the case imports the integrators' table
    from .case import PhaseSpec

ROOT_RETURN = 2  # IDA_ROOT_RETURN
TOO_MUCH_WORK = -1  # IDA_TOO_MUCH_WORK: max_num_steps taken before the output time


class Step(NamedTuple):
    """Where a call of IDA ended: its time, state (copies), IDA's flag, and
    at a root which events fired (bool, one per event; else None)."""

    t: float
    y: np.ndarray
    yp: np.ndarray
    status: int
    fired: np.ndarray | None


class Interruptible:
    """IDA's event functions for a run that may be asked to stop: the run's
    (:class:`porolines.phases.Events`), then one that falls from 1 to -1
    once ``stop()`` is true, so that IDA, in its own loop from output to
    output, returns at the step where the stop was asked for."""

    # A stop asked for before IDA's first root evaluation after a (re)start
    # would not fall through zero there: IDAIntegrator asks stop() itself
    # before every start and every call of IDA's own loop.

    def __init__(self, events: Events, stop):
        self.events, self.stop = events, stop
        self.count = events.count + 1
        self.direction = [*events.direction, -1]
        self.terminal = [True] * self.count

    def __call__(self, t, y, yp, values):
        self.events(t, y, yp, values[:-1])
        values[-1] = -1.0 if self.stop() else 1.0


class IDAIntegrator(PhaseRunner):
    """IDA on the discretisation of a :class:`porolines.simulation.Simulation`,
    run phase by phase."""

    def __init__(self, sim, sink: Sink, progress=None, stop=None):
        super().__init__(sim, sink, progress, stop)
        disc = self.disc
        law = disc.law  # f + B rate (B = 0 for an elastic law), compiled if it can be
        if law.linear_in_rate or not law.rate_dependent:
            kernels = (lawkernels.stress_kernels if law.rate_dependent else
                       lawkernels.elastic_kernels)(law, self.events.phi_zero)
            relative = lawkernels.checked_relative(disc.permeability, self.events.phi_zero)
            if kernels is not None and relative is not None:
                disc.compile_residual(kernels, relative)
            else:
                disc.law_kernels = kernels
        # the compiled residual, where there is one (Discretisation.compiled_residual),
        # and its native form, which IDA calls directly (sundials.IDA)
        self.compiled = disc.compiled_residual if disc.compiled else None
        self.native = disc.native_residual() if disc.compiled and sundials.available() else None
        self.pattern = disc.sparsity()
        self.jacobian = GroupedJacobian(
            self._residual, self.pattern, disc.column_groups(), self._increment_scale(),
            exact=(disc.stress_jacobian, *disc.stress_block()),
        )
        # IDA's Jacobian as native code, where its residual is (_start says when)
        self.native_jacobian = None if self.native is None else NativeJacobian(
            self.jacobian, self.native)
        self.atol = self.absolute_tolerance(disc.size)
        self.ida, self.stepped_once = None, False  # scikit-sundae's IDA
        self.direct, self.tstop = None, None  # IDA made through its C API; the phase's end
        self.pending, self.ida_time = None, 0.0  # (_start)
        self.ida_events = self.events if stop is None else Interruptible(self.events, stop)

    def _start(self, t, y, yp) -> None:
        """(Re)start IDA at (t, y, y'), a consistent state, with a new IDA
        object: its own (:class:`porolines.sundials.IDA`, through SUNDIALS'
        C API, its residual native code where the law has a compiled form),
        or, where that cannot be made, scikit-sundae's (stepped one step per
        call, :meth:`_one_step_at_a_time`). A new one at every (re)start
        costs 1-2 ms: re-initialising scikit-sundae's (IDAReInit) with the
        sparse solver leaked about 1.3 MB per restart at 12801 unknowns
        (2 MB per phase at N = 6400). Called only where IDA will step next."""
        if self.direct is not None:
            self.direct.close()
            self.direct = None
        if sundials.available():
            self.direct = sundials.IDA(
                t, y, yp, rtol=self.numerics.rtol, atol=self.atol,
                max_order=self.numerics.max_order, algebraic=self.disc.algebraic,
                pattern=self.pattern, residual=self._residual, jacobian=self.jacobian,
                events=self.ida_events, directions=self.ida_events.direction,
                native=self.native, native_events=self._native_events(),
                native_jacobian=self._native_jacobian())
            if self.tstop is not None:
                self.direct.stop_at(self.tstop)
        else:
            self._start_stepped(t, y, yp)
        self.ida_time = t  # where IDA's last step ended
        self.pending = None  # a root found beyond the next output (_one_step_at_a_time)

    def _native_events(self) -> np.ndarray | None:
        """The end events' parameters for IDA's native root function, where
        it serves: a native residual, and a run whose events are the end
        events alone (no switches) and that cannot be asked to stop (a stop
        is heard in Python, between IDA's calls into it); else None."""
        if self.native is None or self.ida_events is not self.events or \
                self.events.count != Events.ENDS:
            return None
        return self.events.parameters()

    def _native_jacobian(self) -> "NativeJacobian | None":
        """IDA's native Jacobian where it serves this phase: where the stress
        block is the compiled one
        (:meth:`porolines.residual.Discretisation.stress_jacobian`), as it is
        but where what is held couples the first and last cells."""
        return None if self.disc.ends_coupled else self.native_jacobian

    def _start_stepped(self, t, y, yp) -> None:
        """:meth:`_start` with scikit-sundae's IDA. Freeing one of its
        sparse-solver IDAs that never completed a step crashes (scikit-sundae
        1.2.0, shared/notes): such a one is re-initialised instead."""
        if self.ida is None or self.stepped_once:
            self._free_stepped()
            with warnings.catch_warnings():  # "custom sparse Jacobian ... ignored": intended
                warnings.simplefilter("ignore", UserWarning)
                self.ida = sksundae.ida.IDA(
                    self._residual, rtol=self.numerics.rtol, atol=self.atol,
                    max_order=self.numerics.max_order, linsolver="sparse",
                    sparsity=self.pattern, jacfn=self.jacobian,
                    algebraic_idx=self.disc.algebraic, eventsfn=self.ida_events,
                    num_events=self.ida_events.count)
            self.stepped_once = False
        self.ida.init_step(t, y, yp)

    def close(self):
        """Free IDA's memory now, not whenever the garbage collector frees
        the cycle its callbacks make with this object (that crashed with
        scikit-sundae's)."""
        if self.direct is not None:
            self.direct.close()
            self.direct = None
        self._free_stepped()

    def _free_stepped(self) -> None:
        """Drop scikit-sundae's IDA. One that never completed a step cannot
        be freed without crashing: it is kept for the life of the process (a
        deliberate leak, after a run that failed at its first step)."""
        if self.ida is not None and not self.stepped_once:
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(self.ida))
        self.ida = None

    @property
    def jacobian_evaluations(self) -> int:
        native = 0 if self.native_jacobian is None else self.native_jacobian.evaluations()
        return self.jacobian.evaluations + native

    def _increment_scale(self) -> np.ndarray:
        """Typical sizes of the unknowns, floors for the DQ increments."""
        scale = np.full(self.disc.size, 1e-3)
        scale[-1] = 1.0
        return scale

    def _residual(self, t, y, yp, res):
        """IDA's residual callback (and the Jacobian's, on a batch): IDA's
        arrays are plain, so the compiled residual takes them unchecked."""
        recorder = self.recorder
        recorder.residual_calls += 1 if y.ndim == 1 else y.shape[0]
        recorder.last_time = t
        if self.compiled is None or not self.compiled(y, yp, res):
            self.disc.residual(t, y, yp, res)

    def _march(self, index: int, phase: "PhaseSpec", t0: float, y, yp, interval: float):
        """IDA through phase ``index`` from the consistent (t0, y, y'), from
        one output time to the next (:meth:`_advance`)."""
        t_end = self.started + phase.duration
        self.tstop = t_end if math.isfinite(t_end) else None
        self._may_step()
        self._start(t0, y, yp)
        k_out = math.floor(t0 / interval + 1e-9) + 1  # outputs at k * interval
        while True:
            output = k_out * interval < t_end  # else on to the phase's end
            step = self._advance(k_out * interval if output else t_end)
            if step.status == ROOT_RETURN:
                # the run's own events (a stop asked for, Interruptible's, has
                # raised already: the stop is asked after every call of IDA)
                fired = step.fired[:self.events.count]
                if not fired.any():
                    continue
                reason = Events.reason(fired)
                if reason is None:  # switches of a law with kinks
                    self._switch(step, fired[Events.ENDS:])
                    continue
                return self._end(index, step.t, step.y, step.yp, reason)
            if not output:
                return self._end(index, step.t, step.y, step.yp, "duration")
            self.emit(index, phase, step.t, step.y, step.yp)
            k_out += 1

    def _advance(self, t: float) -> Step:
        """IDA from where it is to time t, or to the first root of the events
        before it, or a :class:`Failure`: more than
        ``numerics.max_steps_per_output`` steps since the last output
        (counted across restarts), or IDA's own. In IDA's own loop through
        its C API where it can be (:class:`porolines.sundials.IDA`), the
        stop asked for before and after; else through scikit-sundae, one
        step per call (:meth:`_one_step_at_a_time`)."""
        if self.direct is None:
            return self._one_step_at_a_time(t)
        rec, cap = self.recorder, self.numerics.max_steps_per_output
        self._may_step()
        self.direct.limit(cap + 1 - rec.since_output)
        try:
            flag, reached = self.direct.solve(t)
        finally:  # also when a callback raised: those steps were taken
            rec.steps += self.direct.taken
            rec.since_output += self.direct.taken
            if self.direct.native_calls:  # the Python residual counts its own calls
                rec.residual_calls += self.direct.native_calls
                rec.last_time = self.native.time[0]
        self.ida_time = reached
        if flag < 0:
            self._failed(flag, reached)
        self.ask_stop()
        fired = self.direct.fired() if flag == ROOT_RETURN else None
        return Step(reached, self.direct.y.copy(), self.direct.yp.copy(), flag, fired)

    def _may_step(self) -> None:
        """Raise where IDA must not step on: the run asked to stop, or the
        steps since the last output spent (before restarts at switches).
        Asked before a (re)start too, so that no IDA is made that would
        never step (its solver, or scikit-sundae's whole IDA, cannot be
        freed without a crash: it would be kept, a leak)."""
        self.ask_stop()
        self.check_stalled(self.ida_time)

    def _one_step_at_a_time(self, t: float) -> Step:
        """:meth:`_advance` through scikit-sundae's ``step``: one step per
        call, each counted and the stop asked for after each, then IDA's
        interpolation to t. A root that a step finds beyond t is kept
        (:attr:`pending`) until the outputs before it are made, each
        interpolated in that step, as IDA's own loop gives them."""
        if self.pending is not None:
            if self.pending.t <= t:
                root, self.pending = self.pending, None
                return root
            return self._interpolated(t)
        reached = self.ida_time
        while True:
            step = self._step(t, "onestep", self.tstop)
            self.ask_stop()
            if step.t > reached:  # else IDA returned its last step after an output
                self.recorder.steps += 1
                self.recorder.since_output += 1  # as IDA counts them in its own loop
                reached = step.t
            if step.status == ROOT_RETURN or step.t >= t:
                break
            self.check_stalled(step.t)
        self.ida_time = step.t
        if step.status != ROOT_RETURN:
            return self._interpolated(t) if step.t != t else Step(step.t, step.y, step.yp,
                                                                   step.status, None)
        # which events the root return found (IDAGetRootInfo of its last root: the
        # record lives as long as one IDA object, and every root ends a phase or
        # restarts IDA with a new one, a switch, so it stays one root long)
        root = Step(step.t, step.y, step.yp, step.status, np.asarray(step.i_events[-1]) != 0)
        if root.t <= t:
            return root
        self.pending = root
        return self._interpolated(t)

    def _interpolated(self, t: float) -> Step:
        """IDA's state at t inside its last step (scikit-sundae's ``normal``
        step there)."""
        step = self._step(t, "normal")
        return Step(step.t, step.y, step.yp, step.status, None)

    def _failed(self, flag: int, t: float, message: str | None = None):
        """Raise the :class:`Failure` of IDA's flag at time t (``message``:
        scikit-sundae's, else from its table)."""
        if flag == TOO_MUCH_WORK:
            self.stalled(t)
        if message is None:
            from sksundae._cy_ida import IDAMESSAGES

            message = IDAMESSAGES.get(flag, f"flag {flag}")
        raise Failure(t, f"IDA failed: {message}")

    def _step(self, t, method, tstop=None):
        """One call of scikit-sundae's step, its failures turned into :class:`Failure`."""
        try:
            step = self.ida.step(t, method=method, tstop=tstop)
        except KeyError as exc:  # scikit-sundae has no message for some flags
            raise Failure(self.recorder.last_time, f"IDA failed: flag {exc.args[0]}") from None
        if not step.success:
            self._failed(step.status, step.t, step.message)
        self.stepped_once = True
        return step

    def _switch(self, step, fired):
        """A root of the switching functions: flip the branches of the cells
        in ``fired`` and restart IDA there. The stress is continuous across a
        switch, so the state carries over; IDA, which has stepped past the
        root, restarts from it, so that no step mixes two branches."""
        self._flip(fired)
        y, yp = self._consistent(step.t, step.y, "at a switch of the law's branches")
        self._may_step()
        self._start(step.t, y, yp)
