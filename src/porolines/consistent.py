"""Consistent states for starting and restarting IDA.

The stresses are algebraic unknowns, and their equations involve only the
state y (the material rate Dphi/Dt comes from the stresses themselves), never
y'. So at a phase start, with the porosity volumes and the area carried over
unchanged, the stresses solve a tridiagonal nonlinear system on their own;
y' of the area and the cells then follows explicitly, since their equations
are y' + (terms in y and the area's rate). Solving this here with a damped
Newton method is more robust than IDA's own initial-condition search for laws
with a kink (the hysteretic viscosity), and a law that fails at the start
fails here, in Python, with a clear message.
"""

import numpy as np
from scipy.linalg import solve_banded

from .errors import PorolinesError
from .residual import Discretisation

class InconsistentState(PorolinesError):
    """No stresses satisfy the stress equations at this state."""


def stress_residual(disc: Discretisation, y: np.ndarray) -> np.ndarray:
    """The stress rows of F at state y (shape (..., 2N + 1)) -> (..., N)."""
    res = np.empty(y.shape)
    disc.residual(0.0, y, np.zeros(y.shape), res)
    return res[..., 1:-1:2]


def consistent_state(disc: Discretisation, y: np.ndarray, rtol: float, atol: float,
                     max_iterations: int = 50):
    """(y, y') with the stresses of y solved for and y' consistent.

    Only the stresses of ``y`` change; the porosity volumes and the area are
    kept exactly. Newton stops when its step is below 1e-3 of the error
    weights rtol |sigma| + atol in the RMS norm (IDA's own initial-condition
    test is 0.0033); the residual norm is no guide, since the stress system
    is stiff (its Jacobian spans beta / dr^2 near the wall to 1).
    Raises :class:`InconsistentState` if Newton fails."""
    y = np.array(y, dtype=float)
    f = stress_residual(disc, y)
    for _ in range(max_iterations):
        step = solve_banded((1, 1), disc.stress_jacobian(y), -f)
        weights = rtol * np.abs(y[1:-1:2] + step) + atol
        if np.sqrt(np.mean((step / weights) ** 2)) <= 1e-3:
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
            raise InconsistentState("no stresses satisfy the stress law here "
                                    "(Newton's method stalled)")
        y, f = trial, f_trial
    else:
        raise InconsistentState(f"no consistent stresses after {max_iterations} Newton iterations")
    # y' of the area is explicit, then y' of the cells given the area's rate
    yp = np.zeros_like(y)
    res = np.empty_like(y)
    disc.residual(0.0, y, yp, res)
    yp[-1] = -res[-1]
    disc.residual(0.0, y, yp, res)
    yp[0:-1:2] = -res[0:-1:2]
    return y, yp
