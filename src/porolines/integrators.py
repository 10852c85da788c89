"""The integrators a run can use, in one table.

Each entry of :data:`INTEGRATORS` names the module and class of an
integrator (a :class:`porolines.phases.PhaseRunner` that defines
``_march``) and the rule that says where it applies. ``numerics.integrator``
chooses one by name, or ``auto`` takes the first, in table order, whose
rule prefers it. Adding an integrator is one module and one line here.

The classes are imported only when a run starts
(:func:`porolines.phases.integrate`): choosing and validating a case need
neither SUNDIALS nor scipy.
"""

import importlib
from dataclasses import dataclass
from typing import Callable


# below it the reduced system is stiff (see the README, Speed)
BETA_EXPLICIT = 1e-2
# above it the wall cells are so thin that IDA wins: at N = 467, alpha = 0.038,
# beta = 1.85 (6.6 T_pe), explicit / IDA took 0.77 / 1.53 s at stretching 3.25,
# 3.60 / 3.37 s at 3.5 and 59 / 15 s at 4 (15649 / 7167 steps)
STRETCHING_EXPLICIT = 3.25


def _explicit_problem(law, beta: float, permeability=None) -> str | None:
    """Why the explicit integrator cannot run ``law`` at viscosity ``beta``, or None."""
    if not (law.rate_dependent and law.linear_in_rate):
        return f"law '{law.name}' has no viscosity linear in the rate"
    if beta <= 0:
        return "there is no viscosity (beta = 0): the system is stiff"
    return None


def _compiled_problem(law, beta: float, permeability=None) -> str | None:
    """Why the compiled integrator cannot run ``law`` at viscosity ``beta``
    with ``permeability`` (a permeability law, or None: constant), or None."""
    problem = _explicit_problem(law, beta)
    if problem:
        return problem
    names = ["elastic_kernel", "viscosity_kernel"] + (
        ["switching_kernel"] if law.active_switches else [])
    kernels = [getattr(law, name, None) for name in names]
    if any(kernel is None or kernel() is None for kernel in kernels):
        return f"law '{law.name}' has no compiled form ({', '.join(names)})"
    if permeability is not None and not permeability.constant and \
            getattr(permeability, "relative_kernel", lambda: None)() is None:
        return (f"permeability law '{permeability.name}' has no compiled form "
                "(relative_kernel)")
    return None


@dataclass(frozen=True)
class Entry:
    """One integrator: where its class lives, its time error per unit of
    rtol (measured on the paper's cases: what numerics.accuracy allows for
    it, porolines.accuracy), why it cannot run a case (``problem(law,
    beta)`` -> a reason, or None), and whether ``auto`` prefers it for a
    case it can run (``preferred(beta, stretching)``); ``problem(law, beta,
    permeability)``, the permeability law (or None: constant)."""

    module: str
    cls: str
    time_error: float
    problem: Callable = lambda law, beta, permeability=None: None
    preferred: Callable = lambda beta, stretching: True

    def load(self) -> type:
        return getattr(importlib.import_module(self.module, __package__), self.cls)


def _explicit_preferred(beta: float, stretching: float) -> bool:
    """Whether ``auto`` takes DOP853 on the reduced ODE over IDA."""
    return beta >= BETA_EXPLICIT and stretching <= STRETCHING_EXPLICIT


INTEGRATORS = {
    # DOP853 on the reduced ODE compiled whole (porolines.compiled): the same
    # steps as "explicit", for laws with a compiled form (porolines.lawkernels)
    "compiled": Entry(".compiled", "CompiledIntegrator", 0.6, _compiled_problem,
                      _explicit_preferred),
    # RK45 so compiled (not chosen by auto): fewer right-hand sides than DOP853
    # where the grid's error allows a loose rtol; its time error is about rtol
    "compiled-rk45": Entry(".compiled", "CompiledRK45Integrator", 2.0, _compiled_problem,
                           lambda beta, stretching: False),
    # DOP853 on the reduced ODE (a viscosity linear in the rate, beta > 0);
    # time error 0.05-0.6 rtol (q16, hysteretic, sphere, N = 64-800)
    "explicit": Entry(".explicit", "ExplicitIntegrator", 0.6, _explicit_problem,
                      _explicit_preferred),
    # RK45 on the same ODE (not chosen by auto); its time error is about rtol
    "rk45": Entry(".explicit", "RK45Integrator", 2.0, _explicit_problem,
                  lambda beta, stretching: False),
    # SUNDIALS IDA on the DAE (every law); time error 0.5-1.8 rtol (Kelvin-Voigt,
    # Hertz, a held pressure; N = 64)
    "ida": Entry(".ida", "IDAIntegrator", 2.0),
}
CHOICES = ("auto", *INTEGRATORS)


def choose(choice: str, law, beta: float, stretching: float, permeability=None) -> str:
    """The integrator ``numerics.integrator`` names for ``law`` at
    viscosity ``beta`` on a grid of ``stretching`` with ``permeability``
    (the permeability law, or None: constant): ``choice`` itself, or for
    ``auto`` the first entry of :data:`INTEGRATORS` that can run it and
    prefers it. ValueError if ``choice`` cannot run it, saying why."""
    if choice != "auto":
        problem = INTEGRATORS[choice].problem(law, beta, permeability)
        if problem:
            able = ["auto"] + [name for name, entry in INTEGRATORS.items()
                               if name != choice
                               and entry.problem(law, beta, permeability) is None]
            raise ValueError(f"{choice} cannot be used: {problem} (use {' or '.join(able)})")
        return choice
    return next(name for name, entry in INTEGRATORS.items()
                if entry.problem(law, beta, permeability) is None
                and entry.preferred(beta, stretching))
