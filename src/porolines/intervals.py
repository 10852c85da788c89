"""Standard errors and 95 % intervals of fitted fields.

Near the optimum an estimator is a linear map L (shape (P, M)) of the
residuals: for the joint least-squares fit L = J^+ (the pseudo-inverse of
the Jacobian J, shape (M, P)); for the sequential fit L is the composition
of its two stages (:func:`sequential_map`). With s^2 = RSS / (M - P) the
residual variance, the linearised covariance of x is s^2 L L^T, and the
linearised 95 % interval of x_k is x_k +- t se_k, with t Student's
quantile for M - P degrees of freedom, mapped to the value through the
field's coordinate (a log-space interval is asymmetric in the value).

The linearisation is checked: in a linear model the sum of squares rises
by exactly t^2 s^2 at x + d_k, d_k = t C e_k / sqrt(C_kk) (the interval's
end with the other fields at their conditional best). Where the model's
rise there differs from t^2 s^2 by more than ``LINEAR_TOLERANCE`` in its
square root (the interval's half-width would be off by about as much),
the interval of x_k comes from the profile likelihood instead: the x_k at
which the sum of squares minimised over the other fields has risen by
t^2 s^2 (the likelihood-ratio interval, F(1, M - P) = t^2).
"""

import math

import numpy as np
from scipy.optimize import brentq
from scipy.special import stdtrit

from .errors import PorolinesError
from .executor import Executor
from .fields import FieldOverflow
from .leastsq import Model, RunLimit, minimise

LEVEL = 0.95
LINEAR_TOLERANCE = 0.1
PROFILE_XTOL = 0.01  # of the linearised standard error: how closely a profile end is found
EXPANSIONS = 6  # doublings of the search for a profile end before it is called unbounded
PROFILE_RUNS = 100  # model runs (per experiment) that one end of a profile interval may take


def joint_map(jac: np.ndarray) -> np.ndarray:
    """L of the joint fit: the pseudo-inverse of ``jac`` (M, P), shape (P, M)."""
    return np.linalg.pinv(jac)


def sequential_map(jac: np.ndarray, first_rows: np.ndarray, first: list[int],
                   pinned: int) -> np.ndarray:
    """L of a two-stage fit: stage one fits the fields ``first`` to the
    residuals ``first_rows`` (mask (M,)) and keeps only field ``pinned``
    (an index in ``first``'s fields); stage two fits every other field to
    all residuals with ``pinned`` held. Shape (P, M)."""
    m, p = jac.shape
    stage_one = np.linalg.pinv(jac[first_rows][:, first])[first.index(pinned)]
    a = np.zeros(m)
    a[first_rows] = stage_one
    rest = [j for j in range(p) if j != pinned]
    L = np.zeros((p, m))
    L[pinned] = a
    if rest:
        B = np.linalg.pinv(jac[:, rest])
        L[rest] = B - np.outer(B @ jac[:, pinned], a)
    return L


def correlations(cov: np.ndarray) -> np.ndarray:
    """The correlation matrix (P, P) of a covariance ``cov`` (P, P): cov_ij /
    sqrt(cov_ii cov_jj); NaN in the rows and columns of a variance that is
    zero or not finite."""
    sd = np.sqrt(np.diag(cov))
    with np.errstate(divide="ignore", invalid="ignore"):
        found = cov / np.outer(sd, sd)
    bad = ~np.isfinite(sd) | (sd == 0)
    found[bad, :] = np.nan
    found[:, bad] = np.nan
    return found


def condition_number(jac: np.ndarray) -> float:
    """The condition number of the Jacobian ``jac`` (M, P) with its columns
    scaled to unit length: 1 for fields whose effects on the residuals are
    orthogonal, large when a combination of fields hardly changes them. The
    scaling makes it independent of the fields' units and coordinates; for
    two fields it is sqrt((1 + |r|) / (1 - |r|)), r their correlation in a
    joint fit. inf for a column of zeros."""
    norms = np.linalg.norm(jac, axis=0)
    if not np.all(norms > 0):
        return math.inf
    return float(np.linalg.cond(jac / norms))


def weakest_combination(jac: np.ndarray) -> np.ndarray | None:
    """The combination of fields the data determine least: the right
    singular vector (shape (P,), unit length, its largest component
    positive, the first of them where two are as large to round-off) of
    the smallest singular value of ``jac`` (M, P) with its columns scaled
    to unit length, whose ratio to the largest is the
    :func:`condition_number`. Component k is the change of field k in
    units of the change that moves the residuals by one unit: along it the
    fit's sum of squares rises least. None for a column of zeros."""
    norms = np.linalg.norm(jac, axis=0)
    if not np.all(norms > 0):
        return None
    vector = np.linalg.svd(jac / norms, full_matrices=False)[2][-1]
    size = np.abs(vector)
    first = np.flatnonzero(size >= size.max() - 1e-9)[0]
    return vector if vector[first] > 0 else -vector


def correlation_bound(condition: float) -> float:
    """The largest correlation in size that two fields of a joint fit can
    have when the column-scaled Jacobian's condition number is
    ``condition`` (kappa): (kappa^2 - 1) / (kappa^2 + 1), reached by two
    fields alone (kappa = sqrt((1 + |r|) / (1 - |r|))). With G = J^T J of
    the scaled columns, the covariance is proportional to G^-1, whose
    eigenvalues span a ratio kappa^2, and so does any 2 x 2 principal block
    of it: a correlation r there needs (1 + |r|) / (1 - |r|) <= kappa^2."""
    if not math.isfinite(condition):
        return 1.0
    return (condition**2 - 1) / (condition**2 + 1)


def quantile(dof: int) -> float:
    """Student's t for a two-sided ``LEVEL`` interval with ``dof`` degrees of
    freedom: the inverse of its distribution function, from scipy.special
    (scipy.stats.t.ppf calls the same function; importing scipy.stats costs
    a fit 0.26 s)."""
    return float(stdtrit(dof, 0.5 + LEVEL / 2))


def linearised(x: np.ndarray, cov: np.ndarray, t: float) -> list[tuple[float, float]]:
    """The linearised intervals of x, one (low, high) per field."""
    se = np.sqrt(np.diag(cov))
    return [(float(v - t * s), float(v + t * s)) for v, s in zip(x, se)]


def check_points(x: np.ndarray, cov: np.ndarray, t: float) -> list[np.ndarray]:
    """x - d_k and x + d_k for each field k (2P points, in that order)."""
    points = []
    for k in range(x.size):
        d = t * cov[:, k] / math.sqrt(cov[k, k])
        points += [x - d, x + d]
    return points


def nonlinear(rises: np.ndarray, target: float, resolved: np.ndarray) -> list[bool]:
    """Per field: whether the rises of the sum of squares at its two check
    points (shape (2P,)) show the linearisation to be poor. Only fields
    whose interval is ``resolved`` (P,) count: an interval narrower than the
    difference step lies within the solver's noise, where no curvature of
    the model can show, and stays linearised."""
    ratio = np.sqrt(np.maximum(rises, 0) / target)
    poor = ~np.isfinite(ratio) | (np.abs(ratio - 1) > LINEAR_TOLERANCE)
    return [bool(resolved[k] and (poor[2 * k] or poor[2 * k + 1]))
            for k in range(rises.size // 2)]


def profile_job(job, on_progress=None):
    """One end of one profile interval, in a worker: (x_k there, model runs,
    None), or (-inf or inf, model runs, why) if it reached its limit of
    PROFILE_RUNS model runs per experiment before the sum of squares had
    risen enough (a profile flat on that side, or one that rises too slowly
    to be found: the data do not bound the field there). An end beyond
    which the model fails (a run, or a field beyond the largest number)
    before the sum of squares has risen enough is unbounded.
    ``on_progress``: the model's (runs, best), where the job runs in this
    process."""
    problem, x, cov, k, side, rss_min, t, s2 = job
    model = Model(problem, Executor(), PROFILE_RUNS * len(problem.experiments), on_progress)
    try:
        end = profile_end(model, x, cov, k, side, rss_min, t, s2)
    except RunLimit:
        field = problem.fields[k]
        start = field.from_x(float(x[k]))
        unit = "" if field.unit == "1" else f" {field.unit}"
        return side * math.inf, model.runs, (
            f"its profile likelihood does not rise to the 95 % level "
            f"{'below' if side < 0 else 'above'} {start:.3g}{unit} within {model.limit} model "
            "runs (flat or one-sided there)")
    except PorolinesError:  # the model fails out there before the sum of squares has risen
        return side * math.inf, model.runs, None
    return end, model.runs, None


def profile_end(model: Model, x: np.ndarray, cov: np.ndarray, k: int, side: int,
                rss_min: float, t: float, s2: float) -> float:
    """The x_k on ``side`` (-1 or +1) of x[k] at which the profile sum of
    squares has risen from ``rss_min`` by t^2 s2; the field's bound if it
    stays below that up to the bound, -inf or inf if it does beyond
    2^EXPANSIONS linearised half-widths."""
    se = math.sqrt(cov[k, k])
    lo, hi = model.problem.bounds
    limit = float(lo[k] if side < 0 else hi[k])
    known = {float(x[k]): -t**2 * s2}  # the optimum itself

    def excess(theta):
        if theta not in known:
            known[theta] = _profile_rss(model, x, cov, k, theta) - rss_min - t**2 * s2
        return known[theta]

    try:
        return _search(excess, x[k], side, t * se, limit, se)
    except FieldOverflow:  # a field ran off beyond the largest number: no end there
        return side * math.inf


def _search(excess, start: float, side: int, width: float, limit: float, se: float) -> float:
    """The root of ``excess`` on ``side`` of ``start``, found by doubling
    ``width`` up to EXPANSIONS times (see :func:`profile_end`)."""
    inner = float(start)
    for _ in range(EXPANSIONS):
        outer = float(start + side * width)
        at_bound = (outer - limit) * side >= 0
        if at_bound:
            outer = limit
        if excess(outer) > 0:
            return float(brentq(excess, inner, outer, xtol=PROFILE_XTOL * se))
        if at_bound:
            return outer
        inner, width = outer, 2 * width
    return side * math.inf


def _profile_rss(model: Model, x: np.ndarray, cov: np.ndarray, k: int, theta: float) -> float:
    """The sum of squares minimised over every field but k, x_k = theta;
    started from the linear prediction of the others."""
    start = x + (theta - x[k]) * cov[:, k] / cov[k, k]
    start[k] = theta
    lo, hi = model.problem.bounds
    start = np.clip(start, lo, hi)
    others = [j for j in range(x.size) if j != k]
    if others:
        start, _ = minimise(model, start, others)
    return float(model.rss([start])[0])
