"""The integrators a run can use, in one table, and the run itself.

Each entry of :data:`INTEGRATORS` names the module and class of an
integrator (a :class:`porolines.phases.PhaseRunner` that defines
``_march``) and the rule that says where it applies. ``numerics.integrator``
chooses one by name, or ``auto`` takes the first, in table order, whose
rule prefers it. Adding an integrator is one module and one line here.

The classes, and the phase loop, are imported only when a run starts:
choosing and validating a case need neither SUNDIALS nor scipy.
"""

import importlib
import time as clock
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from .errors import PorolinesError, SolverError

if TYPE_CHECKING:  # annotations only: the case imports this table
    from .restart import Resume

# below it the reduced system is stiff (see the README, Speed)
BETA_EXPLICIT = 1e-2
# above it the wall cells are so thin that IDA wins: at N = 467, alpha = 0.038,
# beta = 1.85 (6.6 T_pe), explicit / IDA took 0.77 / 1.53 s at stretching 3.25,
# 3.60 / 3.37 s at 3.5 and 59 / 15 s at 4 (15649 / 7167 steps)
STRETCHING_EXPLICIT = 3.25


def _explicit_problem(law, beta: float) -> str | None:
    """Why the explicit integrator cannot run ``law`` at viscosity ``beta``, or None."""
    if not (law.rate_dependent and law.linear_in_rate):
        return f"law '{law.name}' has no viscosity linear in the rate"
    if beta <= 0:
        return "there is no viscosity (beta = 0): the system is stiff"
    return None


@dataclass(frozen=True)
class Entry:
    """One integrator: where its class lives, why it cannot run a case
    (``problem(law, beta)`` -> a reason, or None), and whether ``auto``
    prefers it for a case it can run (``preferred(beta, stretching)``)."""

    module: str
    cls: str
    summary: str
    problem: Callable = lambda law, beta: None
    preferred: Callable = lambda beta, stretching: True

    def load(self) -> type:
        return getattr(importlib.import_module(self.module, __package__), self.cls)


INTEGRATORS = {
    "explicit": Entry(".explicit", "ExplicitIntegrator",
                      "DOP853 on the reduced ODE (a viscosity linear in the rate, beta > 0)",
                      _explicit_problem,
                      lambda beta, stretching: beta >= BETA_EXPLICIT
                      and stretching <= STRETCHING_EXPLICIT),
    "rk45": Entry(".explicit", "RK45Integrator",
                  "RK45 on the reduced ODE (as explicit; not chosen by auto)",
                  _explicit_problem, lambda beta, stretching: False),
    "ida": Entry(".ida", "IDAIntegrator", "SUNDIALS IDA on the DAE (every law)"),
}
CHOICES = ("auto", *INTEGRATORS)


def choose(choice: str, law, beta: float, stretching: float = 1.5) -> str:
    """The integrator ``numerics.integrator`` names for ``law`` at
    viscosity ``beta`` on a grid of ``stretching``: ``choice`` itself, or
    for ``auto`` the first entry of :data:`INTEGRATORS` that can run it and
    prefers it. ValueError if ``choice`` cannot run it, saying why."""
    if choice != "auto":
        problem = INTEGRATORS[choice].problem(law, beta)
        if problem:
            others = " or ".join(name for name in CHOICES if name != choice)
            raise ValueError(f"{choice} cannot be used: {problem} (use {others})")
        return choice
    return next(name for name, entry in INTEGRATORS.items()
                if entry.problem(law, beta) is None and entry.preferred(beta, stretching))


def integrate(sim, sink, progress=None, resume: "Resume | None" = None, stop=None) -> dict:
    """Run the schedule of a :class:`porolines.simulation.Simulation` with
    its integrator (``sim.integrator``), sending its outputs and phase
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
    from .phases import INTERRUPTED, Failure
    from .solution import PhaseRecord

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
    error = SolverError(phase, time, sim.law.name, message, None, reason,
                        sim.scales.format("time", time, 6))
    error.stats = stats
    raise error from cause
