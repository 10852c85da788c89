"""The compiled arithmetic of the reduced model (:mod:`porolines.reduced`)
and of the DAE's fields (:mod:`porolines.residual`).

Two numba kernels bracket the law's Python calls in every right-hand side
(they fill arrays the caller gives: allocating and returning arrays costs
more than the arithmetic on small grids):

1. :func:`porosity` turns states z = (x_1 .. x_N, A) into the cavity
   radius, the face radii, the cell volumes and the porosity changes at
   the cells and the interior faces, which the law needs;
2. the law gives f(phi) and its viscosity B(phi) (and a permeability law
   k/k0), as Python/numpy plugins, once per call, with arrays;
3. :func:`rates` builds the tridiagonal system (I - diag(B) R) sigma =
   f + B c of the stresses, solves it, and gives the rates of x and A from
   the cell balances and the wall condition.

For the DAE (IDA's residual and Jacobian, and the fields of every
output), :func:`dae_geometry` and :func:`dae_fluxes` turn states y = (x_i,
sigma_i, ..., A), their stresses given, into the same geometry, the
discrete stress gradient, the fluxes and the rates; the law's stress is
then taken in Python (any law, also one not linear in the rate). For a
law linear in the rate with compiled kernels (or an elastic one, B = 0),
IDA's residual is :func:`dae_residual`: :func:`dae_prepare` (the
geometry), the law's kernels (f, B, k/k0) through numba's C wrappers of
their code, then :func:`dae_rows` (the injection rate, the fluxes and the
residual's rows), on the arrays of one buffer (:func:`dae_fields`); its
stress block :func:`dae_stress_band_at`. IDA calls them as native code
(:func:`dae_native_residual`, :func:`dae_native_jacobian`, and
:func:`dae_native_events` for the end events), Python through their
compiled code (:func:`dae_entries`). Both forms share :func:`conductance` and
:func:`volume_rates`; the DAE's, compiled and in Python, share
:func:`injection` (the reduced model builds the injection rate into its
stresses' system instead, :func:`rates`).

It also holds, compiled, the rules every integrator shares, called from
the compiled march and from Python alike: :func:`end_events` (what ends
a phase; :func:`dae_end_events` for a DAE state), :func:`switch_margins`
(when a cell leaves its branch) and :func:`error_weights` (the stresses'
tolerance).

The equations are those of :mod:`porolines.residual` (its module docstring
and :meth:`Discretisation.stencil`, :meth:`Discretisation.area_rate`),
written out cell by cell: tests compare the two to round-off, and the
DAE's kernels to the docstring's equations written out in numpy. States come in batches of K, shape (K, N + 1): one
state is a batch of one.

The system is solved without pivoting, by elimination from both ends to
the middle row (:func:`twisted_factor`, :func:`twisted_solve`): with B >= 0
it is strictly diagonally dominant by rows (its diagonal is 1 plus the sum
of the off-diagonal magnitudes), so elimination is stable, and every pivot
is at least 1. A non-finite or
zero pivot, or a law value that is not finite, is reported through the
status returned, and the caller names the culprit.

Compiled with ``cache=True``: only the first run after an install compiles
(a few seconds); later processes load the machine code from __pycache__.
"""

import functools
import math

import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.extending import intrinsic

OK = -1  # status: every value finite
SQRT_EPS = math.sqrt(np.finfo(np.float64).eps)  # difference quotients' relative increment
SCRATCH = 10  # rows of the work array :func:`rates` is given


@njit(cache=True, error_model="numpy")
def porosity(z, a0, d, faces, v0, face_weight, a, r_f, volumes, phi, phi_face):
    """The geometry and porosity of K states z (K, N + 1), filled into
    a (K,), the face radii r_f (K, N + 1), the cell volumes (r_{i+1}^d -
    r_i^d) / d (K, N), phi = v0 x / V (K, N) and phi at the interior faces,
    interpolated linearly in xi (K, N - 1). Returns OK, or the index of a
    state outside the model's domain: not finite, the cavity closed (A <=
    0) or at the rim (a >= 1)."""
    k_states, n = z.shape[0], z.shape[1] - 1
    for k in range(k_states):
        measure = z[k, n]
        ak = radius(measure, a0, d) if measure > 0 else 0.0
        if not (0.0 < ak < 1.0):
            return k
        a[k] = ak
        total = 0.0
        for j in range(n + 1):
            r_f[k, j] = faces[j] + ak * (1.0 - faces[j])
        for i in range(n):
            v = cell_volume(r_f[k, i], r_f[k, i + 1], d)
            volumes[k, i] = v
            phi[k, i] = v0[i] * z[k, i] / v
            total += z[k, i]
        if not math.isfinite(total):
            return k
        for j in range(n - 1):
            phi_face[k, j] = phi[k, j] + face_weight[j] * (phi[k, j + 1] - phi[k, j])
    return OK


@njit(cache=True, error_model="numpy")
def cell_volume(inner, outer, d):
    """(outer^d - inner^d) / d, factored so that a thin cell loses no
    digits (:meth:`porolines.geometry.Geometry.volumes`, compiled)."""
    width = outer - inner
    if d == 1:
        return width
    if d == 2:
        return width * (outer + inner) / 2
    return width * (outer * outer + outer * inner + inner * inner) / 3


@njit(cache=True, error_model="numpy")
def radius(measure, a0, d):
    """The cavity radius a = a0 A^(1/d) of the measure A = (a / a0)^d
    (:meth:`porolines.residual.Kinematics.radius`, compiled; NaN for A < 0)."""
    return a0 * math.sqrt(measure) if d == 2 else a0 * measure ** (1.0 / d)


@njit(cache=True, error_model="numpy")
def radius_rate(a, area_rate, a0, d):
    """da/dt = a0^d A' / (d a^(d-1)) (:meth:`porolines.residual.Kinematics.radius_rate`,
    compiled)."""
    return a0**d * area_rate / (d * _area_factor(a, d))


@njit(cache=True, error_model="numpy")
def _area_factor(r, d):
    """r^(d-1)."""
    if d == 1:
        return 1.0
    if d == 2:
        return r
    return r * r


@njit(cache=True, error_model="numpy")
def conductance(inner, width, d):
    """1 / integral dr / r^(d-1) from inner to inner + width
    (:meth:`porolines.geometry.Geometry.conductance`, compiled)."""
    if d == 1:
        return 1.0 / width
    if d == 2:
        return 1.0 / math.log1p(width / inner)
    return inner * (inner + width) / width


@njit(cache=True, error_model="numpy")
def wall_conductance(a, centres, d):
    """c_0 of an open wall, from r = a to the first centre rho_0, at cavity
    radius a (:meth:`porolines.residual.Kinematics.wall_conductance`,
    compiled; ``centres`` the grid's, in xi)."""
    return conductance(a, (1.0 - a) * centres[0], d)


@njit(cache=True, error_model="numpy")
def rim_conductance(a, centres, d):
    """c_N, from the last centre rho_{N-1} to the rim r = 1, at cavity
    radius a (:func:`porolines.residual.rim_conductance`, compiled)."""
    gap, last = 1.0 - a, centres[centres.size - 1]
    return conductance(a + gap * last, gap * (1.0 - last), d)


@njit(cache=True, error_model="numpy")
def rates(a, r_f, volumes, phi, phi_face, elastic, viscosity, k_faces, k_rim, alpha,
          pressure, velocity, wall, d, a0, one_minus_xi, centres, dxc, v0, sigma, zdot,
          injection, scratch):
    """The stresses and the rates of K states.

    Inputs: the outputs of :func:`porosity`; the law's ``elastic`` f(phi)
    and ``viscosity`` B(phi) (K, N); k/k0 at the interior faces (K, N - 1)
    and in the last cell (K,) (ones for a constant permeability); what is
    held: the injection rate ``alpha``, or the held pressure or load P/K
    (``pressure``, NaN when not held), or a piston's velocity da/dt
    (``velocity``, NaN when not held); the wall: 0 a fluid cavity
    (sigma(a) = 0), 1 an impermeable piston (no conductance at the wall), 2
    a drained piston (sigma(a) = -P); the grid's constants: 1 - xi_j (N +
    1), the cell centres xc_i (N), their spacings xc_{i+1} - xc_i (N - 1)
    and the cell volumes at a0 (N). Each face conducts as
    :func:`conductance` between the centres on either side of it (the wall
    and the rim at the ends).

    Fills sigma (K, N), z' (K, N + 1) and the injection rate of each state
    (K,), with ``scratch`` (SCRATCH, N + 1) for its own work; returns OK,
    or the index of the first state whose law values or stresses are not
    finite (or whose system is singular), or whose viscosity is negative
    somewhere.
    The elimination is most of the cost: its pivots are a chain of
    dependent divisions, two chains of N/2 here, which the processor runs
    side by side (:func:`twisted_factor`). A drained piston moved at a held
    velocity solves twice (the load P that moves it so is linear in the
    stresses)."""
    k_states, n = phi.shape
    s_f = scratch[0]  # r^(d-1) at the faces (N + 1)
    rm = scratch[1]  # the faces' conductances (N + 1)
    bc = scratch[2, :n]
    low, up = scratch[3, :n], scratch[4, :n]  # row i: -low_i in column i - 1, -up_i in i + 1
    inv_pivot = scratch[5, :n]
    rhs = scratch[6, :n]
    solved = scratch[7, :n]
    unit = scratch[8, :n]  # the stresses per unit load, at a drained piston moved at a velocity
    rv = scratch[9]  # s_j v_j at the faces (N + 1)
    held_pressure = not math.isnan(pressure)
    held_velocity = not math.isnan(velocity)
    free_load = held_velocity and wall == 2  # P follows from the velocity
    dirichlet_rim = held_pressure or free_load
    for k in range(k_states):
        ak, gap = a[k], 1.0 - a[k]
        for j in range(n + 1):
            s_f[j] = _area_factor(r_f[k, j], d)
        # rm_j: s_j v_j = alpha + rm_j (sigma_j - sigma_{j-1}) (Discretisation.stencil)
        rm[0] = 0.0 if wall == 1 else wall_conductance(ak, centres, d)
        for j in range(1, n):
            rm[j] = conductance(ak + gap * centres[j - 1], gap * dxc[j - 1], d) * k_faces[k, j - 1]
        rm[n] = k_rim[k] * rim_conductance(ak, centres, d) if dirichlet_rim else 0.0
        load = pressure if held_pressure else 0.0
        if held_pressure:
            start = rm[n] * pressure  # alpha at sigma = 0
        elif held_velocity:
            start = 0.0 if free_load else s_f[0] * velocity
        else:
            start = alpha
        total = 0.0  # not finite if any law value or stress is not
        for i in range(n):
            b = viscosity[k, i]
            if b < 0.0:  # no viscosity is negative (and the elimination needs it so)
                return k
            total += elastic[k, i] + b
            bc[i] = b * (1.0 - phi[k, i]) / volumes[k, i]
            rhs[i] = elastic[k, i]
        rhs[n - 1] -= bc[n - 1] * start  # B c times the rate at sigma = 0
        if wall == 2:  # the wall's stress -P in the first cell's flux
            rhs[0] -= bc[0] * rm[0] * load
        for i in range(n):  # the system (I - diag(B) R) sigma = f + B c
            low[i], up[i] = bc[i] * rm[i], bc[i] * rm[i + 1]
        twisted_factor(low, up, inv_pivot)
        twisted_solve(low, up, inv_pivot, rhs, solved)
        for i in range(n):
            sigma[k, i] = solved[i]
            total += solved[i]
        if free_load:  # the stresses per unit load, by the same elimination
            rhs[:] = 0.0
            rhs[0] = -low[0]  # P in the wall's flux and at the rim
            rhs[n - 1] -= bc[n - 1] * rm[n]
            twisted_solve(low, up, inv_pivot, rhs, unit)
            # s(a) V = alpha + rm_0 (sigma_0 + P), alpha = rm_N (P + sigma_{N-1})
            load = ((s_f[0] * velocity - rm[n] * sigma[k, n - 1] - rm[0] * sigma[k, 0])
                    / (rm[n] * (1.0 + unit[n - 1]) + rm[0] * (1.0 + unit[0])))
            for i in range(n):
                sigma[k, i] += load * unit[i]
                total += load * unit[i]
        if not math.isfinite(total):
            return k
        rate = rm[n] * (load + sigma[k, n - 1]) if dirichlet_rim else start
        injection[k] = rate
        wall_stress = -load if wall == 2 else 0.0
        rv[0] = rate + rm[0] * (sigma[k, 0] - wall_stress)
        for j in range(1, n):
            rv[j] = rate + rm[j] * (sigma[k, j] - sigma[k, j - 1])
        rv[n] = 0.0
        # the wall moves with the solid there: a' = v_s(a)
        volume_rates(rv[0], rv[0] / s_f[0], s_f, one_minus_xi, phi_face[k], rv, v0, zdot[k])
        zdot[k, n] = d * rv[0] / a0**d
    return OK


@njit(cache=True, error_model="numpy")
def volume_rates(h_wall, wall_speed, s_f, one_minus_xi, phi_face, rv, v0, out):
    """dx_i/dt of one state into out[:N], from the cell balances: the
    volume h_j face j sweeps plus the solid through it, h_j = s_j w_j + (1
    - phi_j) (s_j v_j - s_j w_j), with w_j = a' (1 - xi_j) (``wall_speed``
    a'), s_j = r_j^(d-1) (``s_f`` (N + 1)) and s_j v_j ``rv`` (N + 1);
    h_0 = ``h_wall`` (the wall is material) and h_N = 0 (the rim neither
    moves nor lets solid through); dx_i/dt = (h_{i+1} - h_i) / V_i(a0).
    The one place of this rule, for the reduced model (:func:`rates`) and
    the DAE (:func:`dae_fluxes`)."""
    n = v0.size
    h_before = h_wall
    for j in range(1, n + 1):
        if j < n:
            sweep = s_f[j] * wall_speed * one_minus_xi[j]
            h = sweep + (1.0 - phi_face[j - 1]) * (rv[j] - sweep)
        else:
            h = 0.0
        out[j - 1] = (h - h_before) / v0[j - 1]
        h_before = h


@njit(cache=True, error_model="numpy")
def dae_geometry(y, a0, d, faces, v0, face_weight, a, r_f, volumes, phi, phi_face):
    """The geometry and porosity of K states y (K, 2N + 1) of the DAE
    (:mod:`porolines.residual`: x_i at 2i, sigma_i at 2i + 1, A at 2N),
    as :func:`porosity` gives them for the reduced model's: a (K,), r_f (K,
    N + 1), volumes (K, N), phi (K, N) and phi at the interior faces (K,
    N - 1). No domain check: a state outside it (A < 0, a trial of IDA's
    Newton iteration) gives NaN, as numpy would."""
    n = v0.size
    for k in range(y.shape[0]):
        ak = radius(y[k, 2 * n], a0, d)
        a[k] = ak
        for j in range(n + 1):
            r_f[k, j] = faces[j] + ak * (1.0 - faces[j])
        for i in range(n):
            v = cell_volume(r_f[k, i], r_f[k, i + 1], d)
            volumes[k, i] = v
            phi[k, i] = v0[i] * y[k, 2 * i] / v
        for j in range(n - 1):
            phi_face[k, j] = phi[k, j] + face_weight[j] * (phi[k, j + 1] - phi[k, j])


@njit(cache=True, error_model="numpy")
def dae_fluxes(y, area_rate, alpha, k_faces, k_rim, a0, d, wall, one_minus_xi, centres, dxc, v0,
               a, r_f, volumes, phi, phi_face, da_dt, conductances, gradient, rv, dx_dt, rate,
               scratch):
    """The discrete stress gradient, the fluxes and the rates of K states y
    (K, 2N + 1) of the DAE with area rates A' (K,), injection rates alpha
    (K,) and k/k0 at the interior faces (K, N - 1) and in the last cell
    (K,), after :func:`dae_geometry` (a, r_f, volumes, phi, phi_face);
    ``scratch`` (N + 1,) for its own work.

    Fills da/dt (K,); the faces' conductances c_j (K, N) (the wall's from r
    = a, 0 at an impermeable piston: ``wall`` coded as for :func:`rates`);
    the gradient dsigma/dr at the faces (K, N + 1), c_j (sigma_j -
    sigma_{j-1}) / s_j with sigma_{-1} the wall's stress (0, or at a
    drained piston the rim's, sigma_{N-1} - alpha / c_N), and -alpha /
    (k/k0) at the rim; s_j v_j = alpha + s_j (k/k0)_j dsigma/dr (K, N + 1),
    0 at the rim; dx_i/dt from the cell balances (K, N; the wall moving at
    da/dt: :func:`volume_rates`); and the material rates Dphi_i/Dt = (1 -
    phi_i) (s_{i+1} v_{i+1} - s_i v_i) / V_i (K, N). The equations of
    :mod:`porolines.residual`'s docstring, cell by cell."""
    n = v0.size
    s_f = scratch  # r^(d-1) at the faces
    for k in range(y.shape[0]):
        ak, gap, alpha_k = a[k], 1.0 - a[k], alpha[k]
        for j in range(n + 1):
            s_f[j] = _area_factor(r_f[k, j], d)
        da_dt[k] = radius_rate(ak, area_rate[k], a0, d)
        conductances[k, 0] = 0.0 if wall == 1 else wall_conductance(ak, centres, d)
        for j in range(1, n):
            conductances[k, j] = conductance(ak + gap * centres[j - 1], gap * dxc[j - 1], d)
        wall_stress = 0.0
        if wall == 2:
            wall_stress = y[k, 2 * n - 1] - alpha_k / rim_conductance(ak, centres, d)
        g = conductances[k, 0] / s_f[0] * (y[k, 1] - wall_stress)
        gradient[k, 0] = g
        rv[k, 0] = alpha_k + s_f[0] * g  # k = k0 at the wall
        for j in range(1, n):
            g = conductances[k, j] / s_f[j] * (y[k, 2 * j + 1] - y[k, 2 * j - 1])
            gradient[k, j] = g
            rv[k, j] = alpha_k + s_f[j] * (g * k_faces[k, j - 1])
        gradient[k, n] = -alpha_k / k_rim[k]
        rv[k, n] = 0.0  # the rigid rim
        for i in range(n):
            rate[k, i] = (1.0 - phi[k, i]) * (rv[k, i + 1] - rv[k, i]) / volumes[k, i]
        volume_rates(s_f[0] * da_dt[k], da_dt[k], s_f, one_minus_xi, phi_face[k], rv[k], v0,
                     dx_dt[k])


@njit(cache=True, error_model="numpy")
def injection(y, a, k_rim, d, wall, centres, alpha, pressure, velocity):
    """The injection rate alpha of one state y (2N + 1,) of the DAE, its
    cavity radius ``a`` and k/k0 in its last cell ``k_rim``, under what a
    phase holds (NaN where not held; ``wall`` coded as for :func:`rates`):
    a held wall velocity V gives s(a) V at a fluid cavity or an impermeable
    piston, and at a drained one the alpha of the load P for which s(a) V
    = alpha + c_0 (sigma_0 + P) with alpha = c_N (P + sigma_{N-1}) (k = k0
    there); a held pressure or load P gives (k/k0) c_N (P + sigma_{N-1}),
    the rate at which the rim's stress is -P; else the rate ``alpha``.
    The one place of this rule for the DAE (:mod:`porolines.residual`'s
    docstring), for IDA's compiled residual and
    :meth:`porolines.residual.Discretisation.injection_rate`."""
    n = centres.size
    rim = rim_conductance(a, centres, d)
    if velocity == velocity:
        swept = _area_factor(a, d) * velocity
        if wall != 2:
            return swept
        wall_mobility = wall_conductance(a, centres, d)
        load = (swept - rim * y[2 * n - 1] - wall_mobility * y[1]) / (rim + wall_mobility)
        return rim * (load + y[2 * n - 1])
    if pressure == pressure:
        return k_rim * rim * (pressure + y[2 * n - 1])
    return alpha


@njit(cache=True, error_model="numpy")
def injections(y, a, k_rim, d, wall, centres, alpha, pressure, velocity, out):
    """:func:`injection` of K states y (K, 2N + 1), radii a (K,) and k/k0
    k_rim (K,), into out (K,)."""
    for k in range(y.shape[0]):
        out[k] = injection(y[k], a[k], k_rim[k], d, wall, centres, alpha, pressure, velocity)


# what IDA's compiled residual is given as constants: the port radius, the
# dimension, the wall's code, what the phase holds (alpha, P, V: NaN where not held)
DAE_A0, DAE_D, DAE_WALL, DAE_ALPHA, DAE_PRESSURE, DAE_VELOCITY = range(6)
DAE_CONSTANTS = 6


@njit(cache=True, error_model="numpy")
def dae_sizes(k, n):
    """The sizes of the arrays of :func:`dae_fields`, in their order."""
    face, cell, inner = k * (n + 1), k * n, k * (n - 1)
    return (face, face, face, cell, cell, cell, cell, cell, cell, cell, inner, inner,
            k, k, k, k, k, k, n + 1)


@njit(cache=True, error_model="numpy")
def dae_fields(work, k, n):
    """The arrays of IDA's compiled residual for k states of n cells, as
    views of one buffer ``work`` (:func:`dae_work`): r_f, rv, the gradient
    (k, n + 1); the volumes, phi, the conductances, dx/dt, the rates, f, B
    (k, n); phi and k/k0 at the interior faces (k, n - 1); then a, da/dt,
    alpha, A', k/k0 in the last cells, phi there (k,); a scratch row (n +
    1,). The one place of their layout (Python takes its views of them
    from here, for the law's kernels)."""
    sizes = dae_sizes(k, n)
    s = np.zeros(len(sizes) + 1, dtype=np.int64)
    for i in range(len(sizes)):
        s[i + 1] = s[i] + sizes[i]
    face, cell, inner = (k, n + 1), (k, n), (k, n - 1)
    w = work
    return ((w[s[0]:s[1]].reshape(face), w[s[1]:s[2]].reshape(face),
             w[s[2]:s[3]].reshape(face), w[s[3]:s[4]].reshape(cell), w[s[4]:s[5]].reshape(cell),
             w[s[5]:s[6]].reshape(cell), w[s[6]:s[7]].reshape(cell), w[s[7]:s[8]].reshape(cell),
             w[s[8]:s[9]].reshape(cell), w[s[9]:s[10]].reshape(cell),
             w[s[10]:s[11]].reshape(inner), w[s[11]:s[12]].reshape(inner)),
            (w[s[12]:s[13]], w[s[13]:s[14]], w[s[14]:s[15]], w[s[15]:s[16]], w[s[16]:s[17]],
             w[s[17]:s[18]], w[s[18]:s[19]]))


def dae_work(states: int, cells: int) -> tuple[np.ndarray, tuple]:
    """The buffer of IDA's compiled residual for ``states`` states of
    ``cells`` cells, and its arrays (:func:`dae_fields`); k/k0 is 1 until a
    permeability law fills it."""
    work = np.empty(sum(dae_sizes(states, cells)))
    fields = dae_fields(work, states, cells)
    fields[0][11][:] = 1.0  # k/k0 at the interior faces
    fields[1][4][:] = 1.0  # and in the last cells
    return work, fields


@njit(cache=True, error_model="numpy")
def dae_grid(grid):
    """The grid's constants (faces, v0, face weights, 1 - xi, centres,
    their spacings) of a buffer (6, N + 1) (:func:`dae_grid_buffer`)."""
    n = grid.shape[1] - 1
    return (grid[0], grid[1, :n], grid[2, :n - 1], grid[3], grid[4, :n], grid[5, :n - 1])


def dae_grid_buffer(faces, v0, face_weight, one_minus_xi, centres, spacings) -> np.ndarray:
    """The grid's constants in one buffer (6, N + 1), row by row, each row
    from its start (:func:`dae_grid` reads them)."""
    grid = np.zeros((6, faces.size))
    for row, values in enumerate((faces, v0, face_weight, one_minus_xi, centres, spacings)):
        grid[row, :values.size] = values
    return grid


@njit(cache=True, error_model="numpy")
def dae_prepare(y, c, grid, work):
    """The first half of IDA's compiled residual (:func:`dae_rows`): the
    geometry and porosity of K states y (K, 2N + 1) (:func:`dae_geometry`),
    and phi in their last cells, into ``work`` (:func:`dae_fields`), which
    the law needs. ``c``: :data:`DAE_CONSTANTS`; ``grid``: the grid's
    constants (:func:`dae_grid`)."""
    faces, v0, face_weight, _, _, _ = dae_grid(grid)
    n, k = v0.size, y.shape[0]
    (r_f, _, _, volumes, phi, _, _, _, _, _, phi_face, _), (a, _, _, _, _, phi_last, _) = \
        dae_fields(work, k, n)
    dae_geometry(y, c[DAE_A0], int(c[DAE_D]), faces, v0, face_weight, a, r_f, volumes, phi,
                 phi_face)
    for i in range(k):
        phi_last[i] = phi[i, n - 1]


@njit(cache=True, error_model="numpy")
def dae_rows(y, yp, c, grid, work, res):
    """The second half of IDA's compiled residual: F(t, y, y') of K states
    (K, 2N + 1) into res (K, 2N + 1), for a law whose stress is f(phi) +
    B(phi) Dphi/Dt, after :func:`dae_prepare` and the law's kernels, which
    filled f and B (K, N), and k/k0 at the interior faces (K, N - 1) and in
    the last cells (K,) (1 for a constant permeability) in ``work``: the
    injection rate (:func:`injection`), the fluxes and rates
    (:func:`dae_fluxes`) and the rows of
    :meth:`porolines.residual.Discretisation.residual`. Returns OK, or the
    index of a state where k/k0 is not positive or the stress is not
    finite (the caller's Python form names the culprit)."""
    _, v0, _, one_minus_xi, centres, spacings = dae_grid(grid)
    n, a0, d, wall = v0.size, c[DAE_A0], int(c[DAE_D]), int(c[DAE_WALL])
    (r_f, rv, gradient, volumes, phi, conductances, dx_dt, rate, f, b, phi_face,
     k_faces), (a, da_dt, alpha, area_rate, k_rim, _, scratch) = dae_fields(work, y.shape[0], n)
    for k in range(y.shape[0]):
        for j in range(n - 1):
            if not k_faces[k, j] > 0.0:
                return k
        alpha[k] = injection(y[k], a[k], k_rim[k], d, wall, centres, c[DAE_ALPHA],
                             c[DAE_PRESSURE], c[DAE_VELOCITY])
        area_rate[k] = yp[k, 2 * n]
    dae_fluxes(y, area_rate, alpha, k_faces, k_rim, a0, d, wall, one_minus_xi, centres, spacings,
               v0, a, r_f, volumes, phi, phi_face, da_dt, conductances, gradient, rv, dx_dt,
               rate, scratch)
    for k in range(y.shape[0]):
        for i in range(n):
            sigma = f[k, i] + b[k, i] * rate[k, i]
            if not math.isfinite(sigma):
                return k
            res[k, 2 * i] = yp[k, 2 * i] - dx_dt[k, i]
            res[k, 2 * i + 1] = y[k, 2 * i + 1] - sigma
        res[k, 2 * n] = yp[k, 2 * n] - d * rv[k, 0] / a0**d
    return OK


@njit(cache=True, error_model="numpy")
def dae_stress_band(c, grid, work, ab):
    """d(stress rows)/d(sigma) of one state, after :func:`dae_rows` on it
    (``work`` of one state), into ab (3, N) in banded storage (row 0:
    entry (i, i + 1) at column i + 1; row 1: the diagonal; row 2: entry
    (i + 1, i) at column i): I - diag(B) R, exact, R the tridiagonal map
    from the stresses to the material rates, rate_i = C_i (m_{i+1}
    (sigma_{i+1} - sigma_i) - m_i (sigma_i - sigma_{i-1})), C_i = (1 -
    phi_i) / V_i, m_j = (k/k0)_j c_j (m_0 = c_0, the wall's; m_N = (k/k0)
    c_N under a held pressure or load, where alpha = m_N (P + sigma_{N-1})
    puts sigma_{N-1} into the last cell's rate, else 0), as
    :meth:`porolines.residual.Discretisation.rate_coupling` gives it. Not
    for a drained piston moved at a velocity, whose load couples the first
    and last cells outside the band (the caller takes the law's methods
    there)."""
    _, v0, _, _, centres, _ = dae_grid(grid)
    n, d = v0.size, int(c[DAE_D])
    (_, _, _, volumes, phi, conductances, _, _, _, b, _, k_faces), (a, _, _, _, k_rim, _, _) = \
        dae_fields(work, 1, n)
    m_rim = 0.0
    if c[DAE_PRESSURE] == c[DAE_PRESSURE]:
        m_rim = k_rim[0] * rim_conductance(a[0], centres, d)
    m_before = conductances[0, 0]
    for i in range(n):
        m_after = conductances[0, i + 1] * k_faces[0, i] if i < n - 1 else m_rim
        scale = b[0, i] * (1.0 - phi[0, i]) / volumes[0, i]
        ab[1, i] = 1.0 + scale * (m_before + m_after)
        if i < n - 1:
            ab[0, i + 1] = -scale * m_after
        if i > 0:
            ab[2, i - 1] = -scale * m_before
        m_before = m_after
    ab[0, 0] = 0.0
    ab[2, n - 1] = 0.0


@functools.cache
def dae_entries():
    """The compiled code of :func:`dae_residual` and :func:`dae_stress_band_at`
    for their one signature (every array C-contiguous), called without
    numba's dispatch: compiled, or loaded from numba's cache, when IDA
    first needs it."""
    f1, f2, i1 = types.float64[::1], types.float64[:, ::1], types.int64[::1]
    entries = []
    for function, signature in ((dae_residual, types.int64(f2, f2, f1, f2, f1, f2, f1, i1, i1,
                                                           f2)),
                                (dae_stress_band_at, types.int64(f2, f2, f1, f2, f1, f2, f1,
                                                                 i1, i1, f2, f2))):
        function.compile(signature)
        entries.append(function.overloads[signature.args].entry_point)
    return tuple(entries)


# IDA's residual as native code (dae_native_residual): the slots of its
# context, an int64 array IDA hands it as its user data (addresses, sizes)
(NATIVE_ARRAY_POINTER, NATIVE_CELLS, NATIVE_CONSTANTS, NATIVE_GRID, NATIVE_WORK,
 NATIVE_WORK_SIZE, NATIVE_LAWS, NATIVE_PARAMS, NATIVE_PARAMS_SIZES, NATIVE_BRANCH,
 NATIVE_SWITCHES, NATIVE_FALLBACK, NATIVE_CALLS, NATIVE_TIME, NATIVE_EVENTS,
 NATIVE_JACOBIAN, NATIVE_SIGNALS) = range(17)
NATIVE_SLOTS = NATIVE_SIGNALS + 1
# the slots of the native Jacobian's context (dae_native_jacobian), an int64
# array at NATIVE_JACOBIAN: its sizes, then the addresses of its arrays
(JAC_COLOURS, JAC_NONZEROS, JAC_EXACT, JAC_EVALUATIONS, JAC_FALLBACK, JAC_GROUPS, JAC_SCALE,
 JAC_ROWS, JAC_STARTS, JAC_COLUMNS, JAC_ENTRY_GROUP, JAC_POSITIONS, JAC_BAND_ROWS,
 JAC_BAND_COLUMNS, JAC_INCREMENTS, JAC_Y, JAC_YP, JAC_PERTURBED, JAC_WORK, JAC_WORK_SIZE,
 JAC_TABLE, JAC_BAND, JAC_ZEROS, JAC_SCRATCH, JAC_DATA, JAC_INDICES, JAC_POINTERS) = range(27)
JAC_SLOTS = JAC_POINTERS + 1
# the law's kernels in dae_residual's ``laws`` (int64): the addresses of the C
# wrappers of f, B and k/k0 (native_address), and whether k/k0 varies
LAW_ELASTIC, LAW_VISCOSITY, LAW_RELATIVE, LAW_PERMEABLE = range(4)
# the end events' parameters, float64 at NATIVE_EVENTS (dae_native_events)
(EVENT_TOLERANCE, EVENT_STEADY_ON, EVENT_FRACTION, EVENT_CLOSED_ON, EVENT_PHI_ZERO, EVENT_RIM,
 EVENT_POROSITY_KNOWN) = range(7)
EVENT_PARAMETERS = EVENT_POROSITY_KNOWN + 1


@intrinsic
def _pointer(typingctx, address):
    """The int64 ``address`` as a void pointer (at run time: numba's cache
    keeps no address)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], ir.IntType(8).as_pointer())
    return types.voidptr(address), codegen


@intrinsic
def _call_array_pointer(typingctx, address, vector):
    """SUNDIALS' ``N_VGetArrayPointer`` at ``address`` called on an N_Vector:
    its data (a void pointer)."""
    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        function = builder.inttoptr(args[0], ir.FunctionType(pointer, [pointer]).as_pointer())
        return builder.call(function, [args[1]])
    return types.voidptr(address, vector), codegen


@intrinsic
def _call_int(typingctx, address, arguments):
    """A C function returning int at ``address`` called with a tuple of
    numbers and pointers (float64 as double, void pointers as such): IDA's
    callbacks in Python to fall back on (an ``IDAResFn``, an
    ``IDALsJacFn``), Python's ``PyErr_CheckSignals`` (no arguments: 0, or
    -1 where a signal's handler raised)."""
    def codegen(context, builder, signature, args):
        kinds = [context.get_value_type(kind) for kind in signature.args[1]]
        function = ir.FunctionType(ir.IntType(32), kinds)
        values = [builder.extract_value(args[1], i) for i in range(len(kinds))]
        return builder.call(builder.inttoptr(args[0], function.as_pointer()), values)
    return types.int32(address, arguments), codegen


@intrinsic
def _call_law(typingctx, address, arrays):
    """A law's kernel called through numba's C wrapper of its compiled code
    at ``address`` (:func:`native_address`), with a tuple of arrays: each is
    passed as numba's array structure, by value, as that wrapper takes it."""
    def codegen(context, builder, signature, args):
        kinds = [context.get_value_type(kind) for kind in signature.args[1]]
        function = ir.FunctionType(context.get_value_type(types.none), kinds)
        values = [builder.extract_value(args[1], i) for i in range(len(kinds))]
        builder.call(builder.inttoptr(args[0], function.as_pointer()), values)
        return context.get_dummy_value()
    return types.none(address, arrays), codegen


def native_address(dispatcher) -> int:
    """The address of numba's C wrapper of ``dispatcher``'s one compiled
    code (its arguments as numba's structures, by value), which compiled
    code calls directly (:func:`_call_law`)."""
    (result,) = dispatcher.overloads.values()
    return result.library.get_pointer_to_function(result.fndesc.llvm_cfunc_wrapper_name)


@njit(cache=True, error_model="numpy")
def dae_residual(y, yp, c, grid, work, table, params, sizes, laws, res):
    """IDA's residual compiled whole, for a law whose stress is f(phi) +
    B(phi) Dphi/Dt with compiled kernels: F(t, y, y') of K states (K, 2N +
    1) into res (K, 2N + 1) by :func:`dae_prepare`, the law's kernels (f,
    B, and k/k0 where it varies: ``laws``, :data:`LAW_ELASTIC` ...), called
    through numba's C wrappers of their code (:func:`native_address`) on
    the flat arrays of ``work`` (K N,), then :func:`dae_rows`. ``table``:
    the branches (switches, K N), 1 where held; ``params``: the three
    kernels' params one after the other, their sizes in ``sizes`` (3,).
    Returns :func:`dae_rows`' status. The one sequence of the compiled
    residual, for IDA's native residual and Jacobian
    (:func:`dae_native_residual`, :func:`dae_native_jacobian`) and for
    batches from Python (the Jacobian's there)."""
    k, n = y.shape[0], grid.shape[1] - 1
    dae_prepare(y, c, grid, work)
    (_, _, _, _, phi, _, _, _, f, b, phi_face, k_faces), (_, _, _, _, k_rim, phi_last, _) = \
        dae_fields(work, k, n)
    p_elastic, p_viscosity = params[:sizes[0]], params[sizes[0]:sizes[0] + sizes[1]]
    p_relative = params[sizes[0] + sizes[1]:sizes[0] + sizes[1] + sizes[2]]
    phi_flat, f_flat = phi.reshape(k * n), f.reshape(k * n)
    _call_law(laws[LAW_ELASTIC], (phi_flat, p_elastic, f_flat))
    _call_law(laws[LAW_VISCOSITY], (phi_flat, f_flat, table, p_viscosity, b.reshape(k * n)))
    if laws[LAW_PERMEABLE] != 0:
        _call_law(laws[LAW_RELATIVE], (phi_face.reshape(k * (n - 1)), p_relative,
                                       k_faces.reshape(k * (n - 1))))
        _call_law(laws[LAW_RELATIVE], (phi_last, p_relative, k_rim))
    return dae_rows(y, yp, c, grid, work, res)


@njit(cache=True, error_model="numpy")
def dae_stress_band_at(y, zeros, c, grid, work, table, params, sizes, laws, scratch, ab):
    """The stress block at one state y (1, 2N + 1) into ab (3, N): the
    compiled residual there (:func:`dae_residual`, its rates at y' =
    ``zeros``, its rows into ``scratch``), then :func:`dae_stress_band`;
    the residual's status (ab untouched where it declines). The one
    sequence of the exact stress block, for the Jacobian in Python and the
    native one."""
    status = dae_residual(y, zeros, c, grid, work, table, params, sizes, laws, scratch)
    if status == OK:
        dae_stress_band(c, grid, work, ab)
    return status


@njit(cache=True, error_model="numpy")
def dae_native_residual(t, yy, yp, rr, data):
    """IDA's residual (an ``IDAResFn``) as native code: :func:`dae_residual`
    on the N_Vectors yy, yp and rr (2N + 1). ``data``: its context (int64,
    :data:`NATIVE_SLOTS`: the addresses of ``N_VGetArrayPointer``, the
    constants, the grid, the work buffer of one state, the law's kernels
    (``laws``), their params and sizes, the branch table (switches, N), and
    of IDA's residual in Python). Where :func:`dae_rows` declines (a stress
    not finite, a k/k0 not positive) it returns what the Python residual
    returns there, which names the culprit. Counts its calls (NATIVE_CALLS)
    and keeps the last t (at NATIVE_TIME's address)."""
    context = carray(data, (NATIVE_SLOTS,), dtype=np.int64)
    n = context[NATIVE_CELLS]
    get = context[NATIVE_ARRAY_POINTER]
    y = carray(_call_array_pointer(get, yy), (1, 2 * n + 1), dtype=np.float64)
    y_dot = carray(_call_array_pointer(get, yp), (1, 2 * n + 1), dtype=np.float64)
    res = carray(_call_array_pointer(get, rr), (1, 2 * n + 1), dtype=np.float64)
    sizes = carray(_pointer(context[NATIVE_PARAMS_SIZES]), (3,), dtype=np.int64)
    context[NATIVE_CALLS] += 1
    carray(_pointer(context[NATIVE_TIME]), (1,), dtype=np.float64)[0] = t
    status = dae_residual(
        y, y_dot, carray(_pointer(context[NATIVE_CONSTANTS]), (DAE_CONSTANTS,), dtype=np.float64),
        carray(_pointer(context[NATIVE_GRID]), (6, n + 1), dtype=np.float64),
        carray(_pointer(context[NATIVE_WORK]), (context[NATIVE_WORK_SIZE],), dtype=np.float64),
        carray(_pointer(context[NATIVE_BRANCH]), (context[NATIVE_SWITCHES], n),
               dtype=np.float64),
        carray(_pointer(context[NATIVE_PARAMS]), (sizes[0] + sizes[1] + sizes[2] + 1,),
               dtype=np.float64), sizes,
        carray(_pointer(context[NATIVE_LAWS]), (LAW_PERMEABLE + 1,), dtype=np.int64), res)
    if status == OK:
        return 0
    context[NATIVE_CALLS] -= 1  # the Python residual counts its own call
    return _call_int(context[NATIVE_FALLBACK], (t, yy, yp, rr, data))


@njit(cache=True, error_model="numpy")
def dae_native_events(t, yy, yp, values, data):
    """IDA's root function (an ``IDARootFn``) as native code, for a run
    whose events are the end events alone (:func:`dae_end_events`, into
    ``values`` (4,)): the context of :func:`dae_native_residual`, the
    events' parameters at NATIVE_EVENTS (:data:`EVENT_PARAMETERS`). Called
    at every step, it first has Python run the handlers of the signals
    that came (the function at NATIVE_SIGNALS, ``PyErr_CheckSignals``), so
    that an interrupt is heard within a step: -1 (IDA stops, and the
    handler's exception comes out of IDASolve) where one raised."""
    context = carray(data, (NATIVE_SLOTS,), dtype=np.int64)
    if _call_int(context[NATIVE_SIGNALS], ()) != 0:
        return -1
    n = context[NATIVE_CELLS]
    get = context[NATIVE_ARRAY_POINTER]
    y = carray(_call_array_pointer(get, yy), (2 * n + 1,), dtype=np.float64)
    y_dot = carray(_call_array_pointer(get, yp), (2 * n + 1,), dtype=np.float64)
    out = carray(values, (4,), dtype=np.float64)
    c = carray(_pointer(context[NATIVE_CONSTANTS]), (DAE_CONSTANTS,), dtype=np.float64)
    faces, v0, _, _, _, _ = dae_grid(carray(_pointer(context[NATIVE_GRID]), (6, n + 1),
                                            dtype=np.float64))
    e = carray(_pointer(context[NATIVE_EVENTS]), (EVENT_PARAMETERS,), dtype=np.float64)
    dae_end_events(y, y_dot[2 * n], c[DAE_A0], int(c[DAE_D]), faces, v0,
                   e[EVENT_POROSITY_KNOWN] != 0.0, e[EVENT_TOLERANCE], e[EVENT_STEADY_ON] != 0.0,
                   e[EVENT_FRACTION], e[EVENT_CLOSED_ON] != 0.0, e[EVENT_PHI_ZERO],
                   e[EVENT_RIM], out)
    return 0


@njit(cache=True, error_model="numpy")
def dq_increments(y, scale, inc):
    """The increments of grouped difference quotients at y (n,), into inc:
    sqrt(eps) max(|y_j|, scale_j), made exactly representable as (y_j +
    h) - y_j (scale: the unknowns' typical sizes, floors)."""
    for j in range(y.size):
        h = SQRT_EPS * max(abs(y[j]), scale[j])
        inc[j] = (y[j] + h) - y[j]


@njit(cache=True, error_model="numpy")
def dq_perturb(y, yp, cj, inc, groups, y_out, yp_out):
    """The perturbed states of grouped difference quotients, one per
    colour: y + e and y' + cj e (colours, n), e the increments of the
    columns of that colour (``groups`` (n,): each column's)."""
    for g in range(y_out.shape[0]):
        for j in range(y.size):
            step = inc[j] if groups[j] == g else 0.0
            y_out[g, j] = y[j] + step
            yp_out[g, j] = yp[j] + cj * step


@njit(cache=True, error_model="numpy")
def dq_assemble(perturbed, res, entry_group, rows, cols, inc, data):
    """The Jacobian's nonzeros (CSC order) from the perturbed residuals
    (colours, n) and the residual res (n,): (F(y + e)_r - F(y)_r) / e_c for
    entry (r, c), e of the colour of column c (``entry_group``)."""
    for e in range(data.size):
        data[e] = (perturbed[entry_group[e], rows[e]] - res[rows[e]]) / inc[cols[e]]


@njit(cache=True, error_model="numpy")
def dae_native_jacobian(t, cj, yy, yp, rr, matrix, data, tmp1, tmp2, tmp3):
    """IDA's Jacobian (an ``IDALsJacFn``) as native code, where the residual
    is (:func:`dae_native_residual`; ``data`` its context, the Jacobian's
    own at NATIVE_JACOBIAN, :data:`JAC_SLOTS`): grouped difference
    quotients (:func:`dq_increments`, :func:`dq_perturb`, one
    :func:`dae_residual` on the batch of colours, :func:`dq_assemble`),
    then the exact stress block (:func:`dae_stress_band_at` y, where
    JAC_EXACT: the number of its entries), into the sparse matrix's arrays (JAC_DATA, JAC_INDICES,
    JAC_POINTERS: the pattern's rows and column starts). Where the compiled
    residual declines, it returns what the Jacobian in Python returns.
    Counts its evaluations, and its residuals at NATIVE_CALLS."""
    context = carray(data, (NATIVE_SLOTS,), dtype=np.int64)
    jc = carray(_pointer(context[NATIVE_JACOBIAN]), (JAC_SLOTS,), dtype=np.int64)
    n = context[NATIVE_CELLS]
    size, colours, nonzeros = 2 * n + 1, jc[JAC_COLOURS], jc[JAC_NONZEROS]
    get = context[NATIVE_ARRAY_POINTER]
    y = carray(_call_array_pointer(get, yy), (size,), dtype=np.float64)
    y_dot = carray(_call_array_pointer(get, yp), (size,), dtype=np.float64)
    res = carray(_call_array_pointer(get, rr), (size,), dtype=np.float64)
    inc = carray(_pointer(jc[JAC_INCREMENTS]), (size,), dtype=np.float64)
    y_batch = carray(_pointer(jc[JAC_Y]), (colours, size), dtype=np.float64)
    yp_batch = carray(_pointer(jc[JAC_YP]), (colours, size), dtype=np.float64)
    perturbed = carray(_pointer(jc[JAC_PERTURBED]), (colours, size), dtype=np.float64)
    values = carray(_pointer(jc[JAC_DATA]), (nonzeros,), dtype=np.float64)
    rows = carray(_pointer(jc[JAC_ROWS]), (nonzeros,), dtype=np.int32)
    c = carray(_pointer(context[NATIVE_CONSTANTS]), (DAE_CONSTANTS,), dtype=np.float64)
    grid = carray(_pointer(context[NATIVE_GRID]), (6, n + 1), dtype=np.float64)
    sizes = carray(_pointer(context[NATIVE_PARAMS_SIZES]), (3,), dtype=np.int64)
    params = carray(_pointer(context[NATIVE_PARAMS]), (sizes[0] + sizes[1] + sizes[2] + 1,),
                    dtype=np.float64)
    laws = carray(_pointer(context[NATIVE_LAWS]), (LAW_PERMEABLE + 1,), dtype=np.int64)
    switches = context[NATIVE_SWITCHES]
    dq_increments(y, carray(_pointer(jc[JAC_SCALE]), (size,), dtype=np.float64), inc)
    dq_perturb(y, y_dot, cj, inc, carray(_pointer(jc[JAC_GROUPS]), (size,), dtype=np.int64),
               y_batch, yp_batch)
    status = dae_residual(
        y_batch, yp_batch, c, grid,
        carray(_pointer(jc[JAC_WORK]), (jc[JAC_WORK_SIZE],), dtype=np.float64),
        carray(_pointer(jc[JAC_TABLE]), (switches, colours * n), dtype=np.float64),
        params, sizes, laws, perturbed)
    if status == OK:
        dq_assemble(perturbed, res, carray(_pointer(jc[JAC_ENTRY_GROUP]), (nonzeros,),
                                           dtype=np.int64),
                    rows, carray(_pointer(jc[JAC_COLUMNS]), (nonzeros,), dtype=np.int64), inc,
                    values)
    if status == OK and jc[JAC_EXACT] != 0:
        ab = carray(_pointer(jc[JAC_BAND]), (3, n), dtype=np.float64)
        status = dae_stress_band_at(
            y.reshape(1, size), carray(_pointer(jc[JAC_ZEROS]), (1, size), dtype=np.float64),
            c, grid, carray(_pointer(context[NATIVE_WORK]), (context[NATIVE_WORK_SIZE],),
                            dtype=np.float64),
            carray(_pointer(context[NATIVE_BRANCH]), (switches, n), dtype=np.float64),
            params, sizes, laws, carray(_pointer(jc[JAC_SCRATCH]), (1, size), dtype=np.float64),
            ab)
        if status == OK:
            positions = carray(_pointer(jc[JAC_POSITIONS]), (jc[JAC_EXACT],), dtype=np.int64)
            band_rows = carray(_pointer(jc[JAC_BAND_ROWS]), (jc[JAC_EXACT],), dtype=np.int64)
            band_cols = carray(_pointer(jc[JAC_BAND_COLUMNS]), (jc[JAC_EXACT],),
                               dtype=np.int64)
            for p in range(positions.size):
                values[positions[p]] = ab[band_rows[p], band_cols[p]]
    if status != OK:
        return _call_int(jc[JAC_FALLBACK], (t, cj, yy, yp, rr, matrix, data, tmp1, tmp2, tmp3))
    indices = carray(_pointer(jc[JAC_INDICES]), (nonzeros,), dtype=np.int32)
    pointers = carray(_pointer(jc[JAC_POINTERS]), (size + 1,), dtype=np.int32)
    starts = carray(_pointer(jc[JAC_STARTS]), (size + 1,), dtype=np.int32)
    for e in range(nonzeros):
        indices[e] = rows[e]
    for j in range(size + 1):
        pointers[j] = starts[j]
    context[NATIVE_CALLS] += colours
    jc[JAC_EVALUATIONS] += 1
    return 0


@functools.cache
def dae_native_residual_address() -> int:
    """The address of :func:`dae_native_residual`'s C wrapper: int f(double
    t, N_Vector yy, N_Vector yp, N_Vector rr, void *data), as IDA calls it."""
    return _native(dae_native_residual)


@functools.cache
def dae_native_events_address() -> int:
    """The address of :func:`dae_native_events`' C wrapper: int g(double
    t, N_Vector yy, N_Vector yp, double *values, void *data)."""
    return _native(dae_native_events)


@functools.cache
def dae_native_jacobian_address() -> int:
    """The address of :func:`dae_native_jacobian`'s C wrapper: an
    ``IDALsJacFn``, int J(double t, double cj, N_Vector y, yp, r, SUNMatrix
    J, void *data, N_Vector tmp1, tmp2, tmp3)."""
    return _native(dae_native_jacobian, reals=2, pointers=8)


def _native(function, reals: int = 1, pointers: int = 4) -> int:
    """``function`` (``reals`` float64, then ``pointers`` pointers) -> int32
    compiled (or loaded from numba's cache), and the address of its C
    wrapper."""
    function.compile(types.int32(*[types.float64] * reals, *[types.voidptr] * pointers))
    return native_address(function)


@njit(cache=True, error_model="numpy")
def twisted_factor(low, up, inv_pivot):
    """The pivots of the tridiagonal matrix with rows -low_i, 1 + low_i +
    up_i, -up_i (columns i - 1, i, i + 1; low_0 and up_{N-1} on the
    diagonal only), eliminated from both ends to the middle row m = N // 2
    (a twisted factorisation): the rows above m from the top (d_i = D_i -
    low_i up_{i-1} / d_{i-1}), the rows below from the bottom (e_i = D_i -
    up_i low_{i+1} / e_{i+1}), the two chains of divisions interleaved, and
    row m from both. Fills inv_pivot (N,) with their reciprocals; N >= 3."""
    n = low.size
    mid = n // 2
    inv_pivot[0] = 1.0 / (1.0 + low[0] + up[0])
    inv_pivot[n - 1] = 1.0 / (1.0 + low[n - 1] + up[n - 1])
    for j in range(1, mid):
        inv_pivot[j] = 1.0 / (1.0 + low[j] + up[j] - low[j] * inv_pivot[j - 1] * up[j - 1])
        i = n - 1 - j
        if i > mid:
            inv_pivot[i] = 1.0 / (1.0 + low[i] + up[i] - up[i] * inv_pivot[i + 1] * low[i + 1])
    inv_pivot[mid] = 1.0 / (1.0 + low[mid] + up[mid] - low[mid] * inv_pivot[mid - 1] * up[mid - 1]
                            - up[mid] * inv_pivot[mid + 1] * low[mid + 1])


@njit(cache=True, error_model="numpy")
def twisted_solve(low, up, inv_pivot, rhs, out):
    """The solution of that system (its pivots from :func:`twisted_factor`)
    for ``rhs`` (N,) into ``out`` (N,): the right-hand side eliminated with
    the rows from both ends, the middle unknown solved, then the others
    outwards from it, each pair of chains interleaved."""
    n = low.size
    mid = n // 2
    out[0], out[n - 1] = rhs[0], rhs[n - 1]
    for j in range(1, mid):
        out[j] = rhs[j] + low[j] * inv_pivot[j - 1] * out[j - 1]
        i = n - 1 - j
        if i > mid:
            out[i] = rhs[i] + up[i] * inv_pivot[i + 1] * out[i + 1]
    out[mid] = (rhs[mid] + low[mid] * inv_pivot[mid - 1] * out[mid - 1]
                + up[mid] * inv_pivot[mid + 1] * out[mid + 1]) * inv_pivot[mid]
    for j in range(1, mid + 1):
        i = mid - j
        out[i] = (out[i] + up[i] * out[i + 1]) * inv_pivot[i]
        i = mid + j
        if i < n:
            out[i] = (out[i] + low[i] * out[i - 1]) * inv_pivot[i]


@njit(cache=True, error_model="numpy")
def end_events(a, da_dt, min_phi, a0, steady_tolerance, steady_on, closed_fraction, closed_on,
               phi_zero, rim, values):
    """The values of the events that end a phase (porolines.phases.Events),
    into values (4,), each falling through zero when it fires: |da/dt| - the
    steady tolerance and (a - a0)/a0 - the closed fraction (1 when their
    phase does not end on them), the least porosity change over the cells
    minus phi at zero porosity (1 when the porosity is unknown: phi_zero
    NaN) and rim - a (the limits, always on). The one place of these rules,
    for the DAE's integrators and the compiled one alike."""
    values[0] = abs(da_dt) - steady_tolerance if steady_on else 1.0
    values[1] = (a - a0) / a0 - closed_fraction if closed_on else 1.0
    values[2] = 1.0 if math.isnan(phi_zero) else min_phi - phi_zero
    values[3] = rim - a


@njit(cache=True, error_model="numpy")
def dae_end_events(y, area_rate, a0, d, faces, v0, porosity_known, steady_tolerance, steady_on,
                   closed_fraction, closed_on, phi_zero, rim, values):
    """:func:`end_events` of one state y (2N + 1,) of the DAE with area rate
    A' (``area_rate``): its radius, da/dt and least porosity change
    (:func:`dae_geometry`'s, cell by cell; 1 unless ``porosity_known``:
    without a porosity there is no zero porosity to reach)."""
    n = v0.size
    a = radius(y[2 * n], a0, d)
    da_dt = radius_rate(a, area_rate, a0, d)
    min_phi = 1.0
    if porosity_known:
        min_phi = math.inf
        inner = faces[0] + a * (1.0 - faces[0])
        for i in range(n):
            outer = faces[i + 1] + a * (1.0 - faces[i + 1])
            phi = v0[i] * y[2 * i] / cell_volume(inner, outer, d)
            if phi < min_phi or phi != phi:  # a NaN stays, as numpy's min keeps it
                min_phi = phi
            inner = outer
    end_events(a, da_dt, min_phi, a0, steady_tolerance, steady_on, closed_fraction, closed_on,
               phi_zero, rim, values)


@functools.cache
def dae_end_events_entry():
    """:func:`dae_end_events`' compiled code for its one signature, called
    without numba's dispatch (typing its 14 arguments at every call, once
    per step of IDA, costs more than the arithmetic): y (2N + 1,), A', a0,
    d, faces, v0, whether the porosity is known, the steady tolerance,
    whether it is on, the closed fraction, whether it is on, phi at zero
    porosity, the rim's limit, the values (4,)."""
    f1, real, flag = types.float64[::1], types.float64, types.boolean
    signature = types.void(f1, real, real, types.int64, f1, f1, flag, real, flag, real, flag,
                           real, real, f1)
    dae_end_events.compile(signature)
    return dae_end_events.overloads[signature.args].entry_point


@njit(cache=True, error_model="numpy")
def switch_margins(functions, held, change, sigma, rtol, atol, out):
    """How far each cell is from leaving its branch of one switch, into out
    (N,): positive where the switching function (``functions`` (N,)) has
    the other sign than the cell's branch (``held`` (N,) nonzero where the
    branch the function leaves when it falls through zero holds) AND the
    other branch's stress differs from this one's (``change`` (N,)) by more
    than the stresses' tolerance rtol |sigma| + atol (``sigma`` (N,)), so
    that a rate at round-off, whose sign means nothing and whose branch
    changes the stress by less than the integration error, never switches.
    The one place of this rule, for IDA's root functions
    (porolines.residual.Discretisation.branch_margins), the explicit
    integrator and the compiled one alike."""
    for i in range(out.size):
        leaving = -functions[i] if held[i] != 0 else functions[i]
        out[i] = min(leaving, abs(change[i]) - error_weights(sigma[i], rtol, atol))


@njit(cache=True, error_model="numpy")
def error_weights(sigma, rtol, atol):
    """rtol |sigma| + atol: how much of a stress is below the integration's
    tolerance (the stresses' error weights, as IDA's), for a number or an
    array ``sigma`` (its shape)."""
    return rtol * np.abs(sigma) + atol
