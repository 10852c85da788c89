"""scipy's DOP853 (and RK45), compiled: a phase of the reduced model
marched with no Python call per step or right-hand side.

:func:`march` is scipy.integrate's ``DOP853`` (Dormand-Prince 8(5,3):
its coefficients, read from the scipy class; its step-size control,
initial step, error norm and 7th-order dense output, step for step as in
scipy's ``RungeKutta._step_impl``, ``DOP853._estimate_error_norm``,
``select_initial_step`` and ``Dop853DenseOutput``) written out in numba,
or, given :data:`RK45_TABLEAU`, scipy's ``RK45`` (Dormand-Prince 5(4),
6 right-hand sides a step and a free 4th-order dense output, which it
keeps in DOP853's form so that one :func:`dense_at` serves both),
with the right-hand side of :class:`porolines.reduced.ReducedModel`
(:mod:`porolines.kernel`'s two kernels around the law's compiled kernels,
:mod:`porolines.lawkernels`). Given the same state it takes the same steps
as scipy's DOP853 on the same right-hand side, to round-off
(tests/test_compiled.py).

It marches until the phase's end, an end event crossed in a step, a full
output buffer, a budget of steps (so that the caller can look for an
interrupt), or a failure, and returns why in ``counts[STATUS]``. The
outputs at the given times inside the steps are filled from the dense
output. Everything it keeps between calls (the state, its derivative, the
step size, the last step's dense output) is in the arrays it is given,
so a call continues where the last one stopped.

numba's cache (``cache=True``) checks only this file's stamp, not the
files of the compiled functions it calls and builds in (a documented
limit of numba): a march built on an older :mod:`porolines.kernel` would
be loaded after that file changed, by a ``git pull`` that changes
kernel.py alone, say. So this file records the digest of kernel.py it was
built against (:data:`KERNEL_SOURCE`; tests/test_compiled.py holds it
equal, and changing it changes this file's stamp), and where the two
differ its functions are compiled afresh in every process instead of
loaded from the cache.
"""

import contextlib
import functools
import hashlib
import math
import warnings
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.core.errors import NumbaExperimentalFeatureWarning
from scipy.integrate import DOP853, RK45

from . import kernel

# sha256 of porolines/kernel.py, whose functions the march builds in (see the
# module docstring): update it with kernel.py
KERNEL_SOURCE = "cd53778a50b9d89acba477c525c16aeb5dab3261d92def9dd1fca55fdf31eb59"


def kernel_digest() -> str:
    """sha256 of porolines/kernel.py as it is now (hex; empty if it has no
    source file)."""
    path = Path(kernel.__file__)
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.suffix == ".py" else ""


CACHE = kernel_digest() == KERNEL_SOURCE  # else compiled afresh: never a stale march
if not CACHE:
    warnings.warn("porolines/kernel.py is not the file porolines.dop853.KERNEL_SOURCE records: "
                  "the compiled integrator is compiled afresh in this process (25-30 s), not "
                  "loaded from numba's cache (set KERNEL_SOURCE to its digest, "
                  "porolines.dop853.kernel_digest(), with a change to kernel.py)", stacklevel=2)

# what counts[STATUS] says
FINISHED, BUDGET, FULL, EVENT, TOO_SMALL, LAW, STALLED, NO_RATE = range(8)
# counts: why it returned, steps and right-hand sides of this call, outputs
# filled, steps since the last output, 1 at a fresh start (f and the first
# step to be found), 1 while the last step's dense output has outputs left
STATUS, STEPS, CALLS, FILLED, SINCE, FRESH, PENDING = range(7)
# clock: t, the last step's start, |h| for the next step, t_bound, the
# phase's end (outputs only before it), the last step's h
T, T_OLD, H_ABS, T_BOUND, T_END, H = range(6)
# constants: the grid's and the held values (porolines.kernel.rates), rtol,
# the end events' settings (porolines.kernel.end_events), step budgets
# (and the stresses' atol, for the switches' margins; 1 where k/k0 varies)
(A0, D, WALL, ALPHA, PRESSURE, VELOCITY, RTOL, STEADY_TOL, STEADY_ON, CLOSED_FRAC,
 CLOSED_ON, PHI_ZERO, RIM, BUDGET_STEPS, MAX_SINCE, ATOL, PERMEABLE) = range(17)
CONSTANTS = 17
EVENTS = 4  # end events: steady, closed, zero porosity, rim (porolines.phases.Events)
# then one per switch and cell (porolines.residual.Discretisation.branch_margins)

# the coefficients, given to the kernels as arguments (numba does not cache
# functions that read global arrays): A (12, 12), B (12,), E3 and E5 (13,),
# D (4, 16), A_EXTRA (3, 16), C (12,) (the stages' times, for messages only:
# the model is autonomous), and the order of the error estimate (1,)
TABLEAU = tuple(np.ascontiguousarray(x, dtype=float) for x in (
    DOP853.A, DOP853.B, DOP853.E3, DOP853.E5, DOP853.D, DOP853.A_EXTRA, DOP853.C,
    [DOP853.error_estimator_order]))
# RK45's in the same places: A (6, 6), B (6,), E (7,), no E5 (its error is
# E's alone), P (7, 4) (the dense output's), no extra stages, C (6,), order;
# the empty E5 and A_EXTRA are what select RK45's error norm and dense output
RK45_TABLEAU = tuple(np.ascontiguousarray(x, dtype=float) for x in (
    RK45.A, RK45.B, RK45.E, np.empty(0), RK45.P, np.empty((0, 16)), RK45.C,
    [RK45.error_estimator_order]))
K_ROWS = 16  # rows of K: DOP853's 12 stages, f_new and its dense output's 3 (RK45 uses 7)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0  # scipy.integrate._ivp.rk
OK = kernel.OK
_DOMAIN = -2  # a state outside the model's domain (its derivative NaN)


@contextlib.contextmanager
def _first_class():
    """The law's kernels are first-class functions, a numba feature it calls
    experimental and warns of wherever their types are made or compiled:
    what lets this module be compiled once, for every law. Those warnings
    are silenced here only, not for the rest of the process."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        yield


_F1, _F2, _I1 = types.float64[::1], types.float64[:, ::1], types.int64[::1]
with _first_class():
    _ELASTIC = types.FunctionType(types.void(_F1, _F1, _F1))
    _VISCOSITY = types.FunctionType(types.void(_F1, _F1, _F2, _F1, _F1))
    _SWITCHING = types.FunctionType(types.void(_F1, _F1, _F1, _F2))
    # the law: its kernels and their params, the branches (switches, N) held,
    # and the permeability law's k/k0 and its params (porolines.lawkernels)
    _LAW = types.Tuple((_ELASTIC, _F1, _VISCOSITY, _F1, _SWITCHING, _F1, _F2, _ELASTIC, _F1))
_GRID = types.UniTuple(_F1, 6)  # faces, v0, face weights, 1 - xi, centres, their spacings
_WORK = types.Tuple((types.UniTuple(_F2, 10), types.UniTuple(_F1, 3)))
_TABLEAU = types.Tuple((_F2, _F1, _F1, _F1, _F2, _F2, _F1, _F1))


@njit(cache=CACHE, error_model="numpy")
def rhs(z, law, grid, c, work, out):
    """z' of one state z (N + 1,) into ``out``: OK, the domain's code (out
    NaN), or the law's (a value not finite: the caller finds which)."""
    elastic, p_elastic, viscosity, p_viscosity, _, _, branch, relative, p_relative = law
    faces, v0, face_weight, one_minus_xi, centres, spacings = grid
    (r_f, volumes, phi, phi_face, f, b, k_faces, sigma, zdot, scratch), (a, k_rim, injection) = work
    d = int(c[D])
    if kernel.porosity(z.reshape((1, z.size)), c[A0], d, faces, v0, face_weight, a, r_f,
                       volumes, phi, phi_face) != OK:
        out[:] = np.nan
        return _DOMAIN
    elastic(phi[0], p_elastic, f[0])
    viscosity(phi[0], f[0], branch, p_viscosity, b[0])
    if c[PERMEABLE] != 0.0:  # k/k0 at the interior faces and in the last cell
        relative(phi_face[0], p_relative, k_faces[0])
        relative(phi[0, phi.shape[1] - 1:], p_relative, k_rim)
        for j in range(k_faces.shape[1]):
            if not k_faces[0, j] > 0.0:  # the law's check names it (Discretisation.kappa)
                out[:] = np.nan
                return LAW
    if kernel.rates(a, r_f, volumes, phi, phi_face, f, b, k_faces, k_rim, c[ALPHA],
                    c[PRESSURE], c[VELOCITY], int(c[WALL]), d, c[A0], one_minus_xi, centres,
                    spacings, v0, sigma, zdot, injection, scratch) != OK:
        out[:] = np.nan
        return LAW
    out[:] = zdot[0]
    return OK


@njit(cache=CACHE, error_model="numpy")
def _rms(x, scale):
    """scipy's norm(x / scale): the root mean square."""
    total = 0.0
    for i in range(x.size):
        total += (x[i] / scale[i]) ** 2
    return math.sqrt(total / x.size)


@njit(cache=CACHE, error_model="numpy")
def _initial_step(z, f, t, t_bound, rtol, atol, law, grid, c, work, y1, f1, order):
    """scipy's select_initial_step (for an error estimate of ``order``: 7
    DOP853's, 4 RK45's; no max_step); its one right-hand side at y1, f1
    (work arrays); (|h|, status)."""
    length = abs(t_bound - t)
    if length == 0.0:
        return 0.0, OK
    scale = atol + np.abs(z) * rtol
    d0, d1 = _rms(z, scale), _rms(f, scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, length)
    y1[:] = z + h0 * f
    status = rhs(y1, law, grid, c, work, f1)
    if status == LAW:
        return 0.0, status
    d2 = _rms(f1 - f, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
    return min(100 * h0, h1, length), OK


@njit(cache=CACHE, error_model="numpy")
def _error_norm(K, h, scale, e3, e5, sums):
    """DOP853's error estimate (scipy's _estimate_error_norm): the 5th-order
    error weighted by the 3rd's, RMS over the unknowns; RK45's (no e5):
    the RMS of h K^T E / scale. (Row by row, each row of K read in order;
    ``sums`` (2, N + 1) a work array.)"""
    n = scale.size
    sums[:, :] = 0.0
    if e5.size == 0:
        s = sums[0]
        for j in range(e3.size):
            w = e3[j]
            for i in range(n):
                s[i] += K[j, i] * w
        total = 0.0
        for i in range(n):
            total += (s[i] * h / scale[i]) ** 2
        return math.sqrt(total / n)
    s5, s3 = sums[0], sums[1]
    for j in range(e5.size):
        w5, w3 = e5[j], e3[j]
        for i in range(n):
            s5[i] += K[j, i] * w5
            s3[i] += K[j, i] * w3
    norm5, norm3 = 0.0, 0.0
    for i in range(n):
        norm5 += (s5[i] / scale[i]) ** 2
        norm3 += (s3[i] / scale[i]) ** 2
    if norm5 == 0.0 and norm3 == 0.0:
        return 0.0
    return abs(h) * norm5 / math.sqrt((norm5 + 0.01 * norm3) * n)


@njit(cache=CACHE, error_model="numpy")
def _stage(K, s, a, z, h, ys):
    """ys = z + h sum_j<s a_j K_j (scipy: y + np.dot(K[:s].T, a[:s]) * h),
    the rows of K summed in order, each read in order."""
    n = z.size
    ys[:] = 0.0
    for j in range(s):
        w = a[j]
        for i in range(n):
            ys[i] += K[j, i] * w
    for i in range(n):
        ys[i] = z[i] + ys[i] * h


@njit(cache=CACHE, error_model="numpy")
def _dense(K, F, z_old, z, f, h, law, grid, c, work, ys, tableau):
    """The dense output of the step from z_old to z into F (7, N + 1), for
    :func:`dense_at`: DOP853's of 7th order (scipy's
    DOP853._dense_output_impl: its three extra stages into K[13:16], K[0]
    the derivative at z_old, f at z), or RK45's of 4th order (scipy's
    RkDenseOutput, z_old + h K^T P (x, x^2, x^3, x^4)) written in DOP853's
    form; the number of right-hand sides it took."""
    d_matrix, a_extra = tableau[4], tableau[5]
    n = z.size
    if a_extra.shape[0] == 0:
        _dense_rk45(K, F, h, d_matrix)
        return 0
    for e in range(a_extra.shape[0]):
        s = tableau[1].size + 1 + e
        _stage(K, s, a_extra[e], z_old, h, ys)
        rhs(ys, law, grid, c, work, K[s])
    for i in range(n):
        delta = z[i] - z_old[i]
        F[0, i] = delta
        F[1, i] = h * K[0, i] - delta
        F[2, i] = 2 * delta - h * (f[i] + K[0, i])
    for r in range(4):
        F[3 + r, :] = 0.0
        for j in range(16):
            w = d_matrix[r, j]
            for i in range(n):
                F[3 + r, i] += w * K[j, i]
        for i in range(n):
            F[3 + r, i] *= h
    return a_extra.shape[0]


@njit(cache=CACHE, error_model="numpy")
def _dense_rk45(K, F, h, p):
    """RK45's dense output, y = z_old + sum_k c_k x^k with c_k = h (K^T
    P)_k (k = 1 .. 4), into F in DOP853's nested form x (F0 + (1 - x) (F1 +
    x (F2 + (1 - x) F3))) (F4..F6 zero): F0 = c1 + c2 + c3 + c4, F1 = -(c2
    + c3 + c4), F2 = -(c3 + 2 c4), F3 = c4."""
    n = F.shape[1]
    coefficients = np.zeros((4, n))
    for k in range(4):
        for j in range(p.shape[0]):
            w = p[j, k]
            for i in range(n):
                coefficients[k, i] += K[j, i] * w
    F[:, :] = 0.0
    for i in range(n):
        c1, c2, c3, c4 = (h * coefficients[0, i], h * coefficients[1, i],
                          h * coefficients[2, i], h * coefficients[3, i])
        F[0, i] = c1 + c2 + c3 + c4
        F[1, i] = -(c2 + c3 + c4)
        F[2, i] = -(c3 + 2.0 * c4)
        F[3, i] = c4


@njit(cache=CACHE, error_model="numpy")
def dense_at(F, z_old, t_old, h, t, out):
    """The dense output of a step (t_old, t_old + h] at time t into out
    (scipy's Dop853DenseOutput; ``out`` must not be ``z_old``)."""
    x = (t - t_old) / h
    rows, n = F.shape[0], z_old.size
    out[:] = 0.0
    for r in range(rows - 1, -1, -1):  # row by row, so that each loop is a vector one
        factor = x if (rows - 1 - r) % 2 == 0 else 1 - x
        for i in range(n):
            out[i] = (out[i] + F[r, i]) * factor
    for i in range(n):
        out[i] += z_old[i]


@njit(cache=CACHE, error_model="numpy")
def _events(law, c, work, z, values, other, b_other):
    """The event values at the state of the last right-hand side (z) into
    values (EVENTS + switches N,): the end events from its radius, area
    rate and porosities (porolines.kernel.end_events), then each switch's
    margins (porolines.kernel.switch_margins; the rate the law's,
    (sigma - f) / B); ``other`` (switches, N) and
    ``b_other`` (N,) are work arrays. False if a viscosity is not positive
    where a switch needs the law's rate."""
    (_, _, phi, _, f, b, _, sigma, zdot, _), (a, _, _) = work
    d = int(c[D])
    area_rate = zdot[0, z.size - 1]
    radius = a[0]
    da_dt = c[A0] ** d * area_rate / (d * radius ** (d - 1))
    kernel.end_events(radius, da_dt, np.min(phi[0]), c[A0], c[STEADY_TOL],
                      c[STEADY_ON] != 0.0, c[CLOSED_FRAC], c[CLOSED_ON] != 0.0,
                      c[PHI_ZERO], c[RIM], values)
    _, _, viscosity, p_viscosity, switching, p_switching, branch, _, _ = law
    switches, n = branch.shape[0], branch.shape[1]
    if switches == 0:
        return True
    rate = np.empty(n)
    for i in range(n):
        if not b[0, i] > 0.0:
            return False
        rate[i] = (sigma[0, i] - f[0, i]) / b[0, i]
    functions = np.empty((switches, n))
    switching(phi[0], rate, p_switching, functions)
    change = np.empty(n)
    for k in range(switches):
        other[:, :] = branch
        for i in range(n):
            other[k, i] = 1.0 - branch[k, i]
        viscosity(phi[0], f[0], other, p_viscosity, b_other)
        for i in range(n):
            change[i] = (b_other[i] - b[0, i]) * rate[i]
        kernel.switch_margins(functions[k], branch[k], change, sigma[0], c[RTOL], c[ATOL],
                              values[EVENTS + k * n:EVENTS + (k + 1) * n])
    return True


@njit(cache=CACHE, error_model="numpy")
def _fill(F, z_old, clock, times, out, counts):
    """The outputs of the last step that are still due, from its dense
    output, into out[counts[FILLED]:], while they fit; PENDING says
    whether some are left."""
    h, t_old = clock[H], clock[T_OLD]
    limit = min(clock[T], clock[T_END])
    k = counts[FILLED]
    while k < times.size and times[k] < limit:
        dense_at(F, z_old, t_old, h, times[k], out[k])
        k += 1
    made = k - counts[FILLED]
    counts[FILLED] = k
    if made > 0:
        counts[SINCE] = 0
    counts[PENDING] = 1 if k == times.size else 0  # the buffer full: maybe more are due


def march(tableau, law, grid, c, work, z, f, z_old, atol, times, out, events, K, F, clock,
          counts):
    """DOP853 (or RK45: ``tableau``) on the reduced model from (clock[T], z)
    with derivative f, until the phase ends (FINISHED), an end event crosses zero, falling, or
    a switch's margin rising, in a step (EVENT: the step is taken, its
    dense output in F and z_old, the event values before and after it in
    events[0] and events[1]), the output buffer is full (FULL),
    BUDGET_STEPS steps are taken (BUDGET), the step size underflows
    (TOO_SMALL), the law gives a value that is not finite (LAW: the state
    in z_old, its stage's time in clock[T]), MAX_SINCE steps pass without
    an output (STALLED), or a law with switches has a viscosity that is
    not positive (NO_RATE: its rate is not known from its stress).

    Shapes: z, f, z_old, atol (N + 1,); times (M,), the output times,
    ascending (their states fill out (M, N + 1) from counts[FILLED]);
    events (2, EVENTS + switches N); K (K_ROWS, N + 1) and F (7, N + 1), the stages and
    the dense output; clock and counts as the module's names say. ``tableau``:
    :data:`TABLEAU` (DOP853) or :data:`RK45_TABLEAU` (RK45); ``c``: the
    constants (CONSTANTS,); ``work``: the right-hand side's arrays, one
    state each."""
    rtol = c[RTOL]
    a_matrix, b, e3, e5 = tableau[0], tableau[1], tableau[2], tableau[3]
    stages, order = b.size, tableau[7][0]
    exponent = -1.0 / (order + 1)
    # the rows of F the outputs read: RK45's quartic fills the first 4 (and a
    # zero fifth, for the nesting's parity: :func:`_dense_rk45`)
    dense = F[:5] if tableau[5].shape[0] == 0 else F
    n = z.size
    counts[STEPS], counts[CALLS], counts[FILLED] = 0, 0, 0
    ys = np.empty(n)
    y_new = np.empty(n)
    scale, sums = np.empty(n), np.empty((2, n))
    branch = law[6]
    other, b_other = np.empty_like(branch), np.empty(n - 1)
    if counts[PENDING] != 0:  # the last step's outputs that did not fit
        _fill(dense, z_old, clock, times, out, counts)
        if counts[PENDING] != 0:
            counts[STATUS] = FULL
            return
    if counts[FRESH] != 0:  # scipy's RungeKutta.__init__
        status = rhs(z, law, grid, c, work, f)
        counts[CALLS] += 1
        if status == LAW:
            z_old[:] = z
            counts[STATUS] = LAW
            return
        if not _events(law, c, work, z, events[0], other, b_other):
            counts[STATUS] = NO_RATE
            return
        if clock[H_ABS] <= 0.0:
            h_abs, status = _initial_step(z, f, clock[T], clock[T_BOUND], rtol, atol, law,
                                          grid, c, work, ys, y_new, order)
            counts[CALLS] += 1
            if status == LAW:
                z_old[:] = ys
                counts[STATUS] = LAW
                return
            clock[H_ABS] = h_abs
        counts[FRESH] = 0
    while True:
        t = clock[T]
        if t >= clock[T_BOUND]:
            counts[STATUS] = FINISHED
            return
        if counts[STEPS] >= c[BUDGET_STEPS]:
            counts[STATUS] = BUDGET
            return
        # scipy's RungeKutta._step_impl (max_step infinite, direction +1)
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        h_abs = max(clock[H_ABS], min_step)
        rejected = False
        while True:
            if h_abs < min_step:
                counts[STATUS] = TOO_SMALL
                return
            t_new = min(t + h_abs, clock[T_BOUND])
            h = t_new - t
            h_abs = abs(h)
            K[0] = f
            failed = False
            for s in range(1, stages + 1):  # scipy's rk_step: the stages, then y_new
                target = ys if s < stages else y_new
                _stage(K, s, a_matrix[s] if s < stages else b, z, h, target)
                counts[CALLS] += 1
                if rhs(target, law, grid, c, work, K[s]) == LAW:
                    failed = True
                    break
            if failed:  # the state and time of the failing stage
                z_old[:] = ys if s < stages else y_new
                clock[T] = t + (tableau[6][s] if s < stages else 1.0) * h
                counts[STATUS] = LAW
                return
            for i in range(n):
                scale[i] = atol[i] + max(abs(z[i]), abs(y_new[i])) * rtol
            error = _error_norm(K, h, scale, e3, e5, sums)
            if error < 1:
                factor = MAX_FACTOR if error == 0 else min(MAX_FACTOR,
                                                           SAFETY * error ** exponent)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            # a NaN error (a stage outside the domain) shrinks the step as scipy does
            h_abs *= max(MIN_FACTOR, SAFETY * error ** exponent) if error == error \
                else MIN_FACTOR
            rejected = True
        z_old[:] = z
        z[:] = y_new
        f[:] = K[stages]
        clock[T_OLD], clock[T], clock[H_ABS], clock[H] = t, t_new, h_abs, h
        counts[STEPS] += 1
        counts[SINCE] += 1
        if not _events(law, c, work, z, events[1], other, b_other):
            counts[STATUS] = NO_RATE
            return
        crossed = False
        for e in range(events.shape[1]):  # the ends fall through zero, the switches rise
            if e < EVENTS and events[0, e] > 0 and events[1, e] <= 0:
                crossed = True
            elif e >= EVENTS and events[0, e] < 0 and events[1, e] >= 0:
                crossed = True
        due = counts[FILLED] < times.size and times[counts[FILLED]] < min(t_new, clock[T_END])
        if crossed or due:
            counts[CALLS] += _dense(K, F, z_old, z, f, h, law, grid, c, work, ys, tableau)
        if crossed:  # the caller locates the crossing and makes its outputs
            counts[STATUS] = EVENT
            return
        events[0] = events[1]
        if due:
            _fill(dense, z_old, clock, times, out, counts)
            if counts[PENDING] != 0:
                counts[STATUS] = FULL
                return
        if counts[SINCE] > c[MAX_SINCE]:
            counts[STATUS] = STALLED
            return


@njit(cache=CACHE, error_model="numpy")
def events_at(law, grid, c, work, z, values, scratch):
    """The event values at state z (N + 1,) into values, as :func:`march`
    finds them at a step's end (``scratch`` (N + 1,) takes z'); OK, or the
    status that kept them from being computed (LAW, NO_RATE, or the
    domain's)."""
    status = rhs(z, law, grid, c, work, scratch)
    if status != OK:
        return status
    branch = law[6]
    if not _events(law, c, work, z, values, np.empty_like(branch), np.empty(z.size - 1)):
        return NO_RATE
    return OK


@functools.cache
def first_class(kernel):
    """A law kernel (a numba dispatcher compiled for one signature,
    :mod:`porolines.lawkernels`) as numba's first-class function object
    of its compiled code: given to :data:`run`, it is passed by address,
    where a dispatcher is looked up and typed again at every call. One per
    kernel, made once."""
    from numba.core.types.function_type import CompileResultWAP

    (result,) = kernel.overloads.values()
    with _first_class():
        return CompileResultWAP(result)


# :func:`march`'s compiled code, called without numba's dispatch: the
# arguments' types are those of its one signature (typing them at every call
# cost 130 us against 15 us for this entry, on two cores, 16 arguments); it
# runs without the GIL, so that other threads run meanwhile (a law's kernels
# are native code too)
with _first_class():
    march = njit(types.void(_TABLEAU, _LAW, _GRID, _F1, _WORK, _F1, _F1, _F1, _F1, _F1, _F2,
                            _F2, _F2, _F2, _F1, _I1), cache=CACHE, error_model="numpy",
                 nogil=True)(march)
(_compiled,) = march.overloads.values()
run = _compiled.entry_point


@functools.cache
def run_events_at():
    """:func:`events_at`'s compiled code, as :data:`run` is :func:`march`'s:
    compiled (or loaded from numba's cache, 0.1-0.2 s) when a run first
    needs it, at an event that crosses zero."""
    signature = types.int64(_LAW, _GRID, _F1, _WORK, _F1, _F1, _F1)
    with _first_class():
        events_at.compile(signature)
    return events_at.overloads[signature.args].entry_point
