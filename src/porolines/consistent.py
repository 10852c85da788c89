"""Consistent states for starting and restarting IDA.

The stresses are algebraic unknowns, and their equations involve only the
state y (the material rate Dphi/Dt comes from the stresses themselves), never
y'. So at a phase start, with the porosity volumes and the area carried over
unchanged, the stresses solve a tridiagonal nonlinear system on their own;
y' of the area and the cells then follows explicitly, since their equations
are y' + (terms in y and the area's rate). Solving this here with a damped
Newton method is more robust than IDA's own initial-condition search, and a
law that fails at the start fails here, in Python, with a clear message.

For a law with kinks the branch of each cell is part of the solution: with
the branches fixed the stress equations are smooth; an active-set iteration
(solve, flip the branch of each cell whose switching function has the
other sign where that changes its stress by more than the tolerance, see
:meth:`Discretisation.branch_margins`, repeat until no branch changes)
finds the branches and stresses that agree. For a viscosity that switches with the sign of the
rate the equations are monotone and piecewise linear in the stresses, with
a unique solution, and the iteration settles in a few sweeps.
"""

import numpy as np
from .errors import PorolinesError
from .residual import Discretisation

NEWTON_TOLERANCE = 1e-3  # of the error weights rtol |sigma| + atol


class InconsistentState(PorolinesError):
    """No stresses satisfy the stress equations at this state."""


def stress_residual(disc: Discretisation, y: np.ndarray) -> np.ndarray:
    """The stress rows of F at state y (shape (..., 2N + 1)) -> (..., N)."""
    res = np.empty(y.shape)
    disc.residual(0.0, y, np.zeros(y.shape), res)
    return res[..., 1:-1:2]


def consistent_state(disc: Discretisation, y: np.ndarray, rtol: float, atol: float):
    """(y, y') with the stresses of y solved for and y' consistent.

    Only the stresses of ``y`` (and, for a law with kinks, the branches in
    ``disc.branch``) change; the porosity volumes and the area are kept
    exactly. Raises :class:`InconsistentState` if no stresses satisfy the
    law, or if the branches do not settle."""
    y = settled(disc, lambda y: _solve_stresses(disc, y, rtol, atol),
                np.array(y, dtype=float), rtol, atol)
    # y' of the area is explicit, then y' of the cells given the area's rate
    yp = np.zeros_like(y)
    res = np.empty_like(y)
    disc.residual(0.0, y, yp, res)
    yp[-1] = -res[-1]
    disc.residual(0.0, y, yp, res)
    yp[0:-1:2] = -res[0:-1:2]
    return y, yp


def settled(disc: Discretisation, solve, y: np.ndarray, rtol: float, atol: float):
    """The active-set iteration of a law with kinks (see the module
    docstring): ``solve(y)``, y with its stresses solved for on the
    branches ``disc.branch`` holds, then the branch of each cell leaving it
    flipped, until none does; y solved (once, for a law without kinks).
    InconsistentState if the branches do not settle."""
    y = solve(y)
    sweeps = 0
    while disc.branch is not None:
        leaving = disc.branch_margins(y, rtol, atol) > 0
        if not leaving.any():
            break
        sweeps += 1
        if sweeps > disc.grid.cells + 5:
            raise InconsistentState(f"the branches of law '{disc.law.name}' did not settle "
                                    f"after {sweeps - 1} sweeps")
        disc.branch = disc.branch ^ leaving
        y = solve(y)
    return y


def _solve_stresses(disc: Discretisation, y: np.ndarray, rtol: float, atol: float,
                    max_iterations: int = 50) -> np.ndarray:
    """y with its stresses solved for on the current branches, by damped Newton.

    Newton stops when its step is below ``NEWTON_TOLERANCE`` of the error
    weights rtol |sigma| + atol in the RMS norm (IDA's own initial-condition
    test is 0.0033); the residual norm is no guide, since the stress system
    is stiff (its Jacobian spans beta / dr^2 near the wall to 1). Where no
    step lowers the residual any more, a step already within the weights
    (RMS norm 1: a tolerance near round-off, rtol 1e-10) is taken as done."""
    from .kernel import error_weights  # numba: only where a run starts

    f = stress_residual(disc, y)
    for _ in range(max_iterations):
        step = disc.stress_step(y, -f)
        weights = error_weights(y[1:-1:2] + step, rtol, atol)
        size = np.sqrt(np.mean((step / weights) ** 2))
        if size <= NEWTON_TOLERANCE:
            y[1:-1:2] += step
            break
        norm = np.linalg.norm(f)
        for damping in 0.5 ** np.arange(30):  # backtracking line search
            trial = y.copy()
            trial[1:-1:2] += damping * step
            f_trial = stress_residual(disc, trial)
            if np.linalg.norm(f_trial) < norm:
                break
        else:
            if size <= 1:  # at round-off (rtol near 1e-10): the step is within the tolerance
                y[1:-1:2] += step
                break
            raise InconsistentState("no stresses satisfy the stress law here "
                                    "(Newton's method stalled)")
        y, f = trial, f_trial
    else:
        raise InconsistentState(f"no consistent stresses after {max_iterations} Newton iterations")
    return y
