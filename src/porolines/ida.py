"""SUNDIALS IDA (BDF, orders 1-5) on the DAE of :mod:`porolines.residual`:
every law, including the elastic case (beta = 0, stiff) and laws whose
viscous stress is not linear in the rate.

Each phase restarts IDA from the state where the previous phase ended: a
and phi carry over unchanged; the stresses, which are algebraic, and all
rates are made consistent first (:mod:`porolines.consistent`). The loop
advances one internal step at a time, so that steps are counted and capped
per output interval; outputs at user times are interpolated by IDA,
independent of its steps. The Jacobian is the exact stress block and
grouped difference quotients for the rest (:mod:`porolines.jacobian`),
solved by the sparse direct solver.
"""

import ctypes
import math
import os
import warnings
from typing import TYPE_CHECKING

os.environ.setdefault("OMP_NUM_THREADS", "1")  # bundled OpenMP busy-waits on few cores

import numpy as np  # noqa: E402
import sksundae  # noqa: E402

from . import lawkernels  # noqa: E402
from .jacobian import GroupedJacobian  # noqa: E402
from .phases import Events, Failure, PhaseRunner, Sink  # noqa: E402

if TYPE_CHECKING:  # annotations only: the case imports the integrators' table
    from .case import PhaseSpec

ROOT_RETURN = 2  # IDA_ROOT_RETURN


class IDAIntegrator(PhaseRunner):
    """IDA on the discretisation of a :class:`porolines.simulation.Simulation`,
    run phase by phase."""

    def __init__(self, sim, sink: Sink, progress=None, stop=None):
        super().__init__(sim, sink, progress, stop)
        disc = self.disc
        if disc.law.rate_dependent and disc.law.linear_in_rate:  # f + B rate, compiled if it can be
            disc.law_kernels = lawkernels.stress_kernels(disc.law, self.events.phi_zero)
        self.jacobian = GroupedJacobian(
            self._residual, disc.sparsity(), disc.column_groups(), self._increment_scale(),
            exact=(disc.stress_jacobian, *disc.stress_block()),
        )
        self.atol = self.absolute_tolerance(disc.size)
        self.pattern = disc.sparsity()
        self.ida, self.stepped_once = None, False

    def _start(self, t, y, yp) -> None:
        """(Re)start IDA at (t, y, y'), a consistent state, with a new IDA
        object: re-initialising one (IDAReInit) with the sparse solver leaks
        about 1.3 MB per restart at 12801 unknowns in scikit-sundae 1.2.0 (2
        MB per phase at N = 6400), a new one does not, and costs 1-2 ms. But
        freeing a sparse-solver IDA that never completed a step crashes
        (scikit-sundae 1.2.0, shared/notes): such a one is re-initialised
        instead. Called only where IDA will step next."""
        if self.ida is None or self.stepped_once:
            self.close()
            with warnings.catch_warnings():  # "custom sparse Jacobian ... ignored": intended
                warnings.simplefilter("ignore", UserWarning)
                self.ida = sksundae.ida.IDA(
                    self._residual, rtol=self.numerics.rtol, atol=self.atol,
                    max_order=self.numerics.max_order, linsolver="sparse",
                    sparsity=self.pattern, jacfn=self.jacobian,
                    algebraic_idx=self.disc.algebraic, eventsfn=self.events,
                    num_events=self.events.count)
            self.stepped_once = False
        self.ida.init_step(t, y, yp)

    def close(self):
        """Free the IDA memory now: its callbacks refer back to this object,
        and freeing that cycle later from the garbage collector crashed. One
        that never completed a step cannot be freed without crashing: it is
        kept for the life of the process (a deliberate leak, after a run
        that failed at its first step)."""
        if self.ida is not None and not self.stepped_once:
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

    def _march(self, index: int, phase: "PhaseSpec", t0: float, y, yp, interval: float):
        """IDA through phase ``index`` from the consistent (t0, y, y')."""
        self._start(t0, y, yp)
        t_end = self.started + phase.duration
        k_out = math.floor(t0 / interval + 1e-9) + 1  # outputs at k * interval
        reached = t0
        horizon = t_end if math.isfinite(t_end) else t0 + 1e12
        while True:
            step = self._step(horizon, "onestep", t_end if math.isfinite(t_end) else None)
            # here, after a step, where it is safe to stop (never before an
            # IDA's first step: freeing one that never stepped crashes)
            self.stepped()
            if step.t > reached:  # else IDA returned its last step after an output
                self.recorder.steps += 1
                reached = step.t
            for k in range(k_out, self.due(k_out, step.t, t_end, interval)):
                out = self._step(k * interval, "normal")
                self.emit(index, phase, out.t, out.y, out.yp)
                k_out = k + 1
            reason = "duration" if step.t >= t_end else None
            if step.status == ROOT_RETURN:
                fired = self._fired(step)
                reason = Events.reason(fired)
                if reason is None:  # switches of a law with kinks
                    self._switch(step, fired[Events.ENDS:])
                    continue
            if reason is not None:
                return self._end(index, step.t, step.y, step.yp, reason)
            self.check_stalled(step.t)

    @staticmethod
    def _fired(step) -> np.ndarray:
        """Which events a root return of IDA found (IDAGetRootInfo of its
        last root). The record of roots lives as long as one IDA object,
        and every root ends a phase or restarts IDA with a new one (a
        switch), so the record stays one root long."""
        return np.asarray(step.i_events[-1]) != 0

    def _step(self, t, method, tstop=None):
        """One call of IDA's step, its failures turned into :class:`Failure`."""
        try:
            step = self.ida.step(t, method=method, tstop=tstop)
        except KeyError as exc:  # scikit-sundae has no message for some flags
            raise Failure(self.recorder.last_time, f"IDA failed with flag {exc.args[0]}") from None
        if not step.success:
            raise Failure(step.t, f"IDA failed: {step.message}")
        self.stepped_once = True
        return step

    def _switch(self, step, fired):
        """A root of the switching functions: flip the branches of the cells
        in ``fired`` and restart IDA there. The stress is continuous across a
        switch, so the state carries over; IDA, which has stepped past the
        root, restarts from it, so that no step mixes two branches."""
        self._flip(fired)
        y, yp = self._consistent(step.t, step.y, "at a switch of the law's branches")
        self._start(step.t, y, yp)
