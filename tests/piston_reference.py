"""An independent reference solver for MECHANICAL driving: a rigid piston at
r = a(t) in place of the fluid cavity (MODEL.md, "Mechanical driving: a
piston at the wall"). For the tests only; it shares no code with porolines
(the constitutive law comes in as plain callables and numbers).

Dimensionless throughout: r in units of b, t in T_pe, stresses in K; d = 1,
2, 3 (planar, cylindrical, spherical), s(r) = r^(d-1).

Discretisation: the one of tests/lagrangian.py. The nodes move with the
solid. Node j starts at R_j (R_0 = a0, R_M = 1) and sits at r_j(t), q_j =
r_j^d; the unknowns are the displacements y_j = q_j - R_j^d of the nodes 0
.. M-1 (node 0 is the piston, the rim node M stays at 1, y_M = 0). Between
two nodes the solid keeps its volume, so the porosity change of cell i is
phi_i = 1 - V_i(0) / V_i = (y_{i+1} - y_i) / (q_{i+1} - q_i), V_i = (q_{i+1}
- q_i) / d: the solid volume a^d - a0^d = d * integral_a^1 s (-phi) dr
holds to round-off at every time. (Computing phi from the displacements, not
as 1 - V_i(0) / V_i, keeps its relative precision in thin cells and small
strains; so does integrating y rather than q: rtol is relative to the
motion.)

Fluxes at the nodes, w_j = s_j v_j (solid velocity times s):

    w_j = alpha + m_j (sigma_j - sigma_{j-1}),  m_j = kappa_j s_j / (c_j - c_{j-1}),

with sigma_i the stress of cell i placed at its volume centre c_i = ((q_i +
q_{i+1}) / 2)^(1/d), alpha the total (fluid + solid) flux, uniform, and
kappa = k/k0 (1 unless given) at the face. At the two ends the missing cell
is the boundary itself, at distance c_0 - a and 1 - c_{M-1}:

- rim (node M), rigid and drained: w_M = 0 and p(1) = 0, so the rim stress
  sigma_b = sigma(1) = -P (the total stress p - sigma is uniform and equals P
  at the piston); hence alpha + m_M (-P - sigma_{M-1}) = 0;
- piston (node 0), w_0 = s(a) da/dt:
  * "impermeable": no relative Darcy flux, d(sigma)/dr(a) = 0, so w_0 =
    alpha (the swept volume is the total flux);
  * "drained" (porous platen): p(a) = 0, so sigma(a) = -P as at the rim and
    w_0 = alpha + m_0 (sigma_0 + P); alpha is free.

Controls: "load" holds P (a(t) is an unknown), "velocity" holds V = da/dt
(w_0 = s(a) V; P is an output, the rim's -sigma(1) from the same discrete
rim flux). Under velocity control the piston's rate is set to s(a) V
exactly rather than recomputed as alpha + m_0 (...): the recomputed value
carries round-off that, differenced, puts noise in the Jacobian's first row
and stalls BDF (a 100-fold slow-down, drained piston at rest).

Nothing here stops the piston from pulling: P < 0 (velocity control,
retracting faster than the packing relaxes) puts the contact in tension,
which a cohesionless packing cannot carry; the model (and this solver) let
the solid follow the piston regardless.

Use:

    from piston_reference import solve_piston, solve_piston_phases
    hertz = lambda phi: phi * np.sqrt(np.abs(phi))
    sol = solve_piston(2, 0.1, hertz, 5.0, 0.05, times)          # load 0.05 K
    sol = solve_piston_phases(2, 0.1, hertz, 5.0,
                              [("load", 0.05, 100.0), ("load", 0.0, 100.0)], times,
                              piston="drained")
    sol.a, sol.load, sol.phi                                      # (n,), (n,), (n, M)

Law: Kelvin-Voigt, sigma = f(phi) + beta Dphi/Dt with the material rate
Dphi/Dt = (1 - phi_i) (w_{i+1} - w_i) / V_i (exact for the Lagrangian cell);
beta = 0 is the elastic law. At a fixed state the cell stresses solve one
tridiagonal system whose right-hand side is affine in (alpha, P); the rim
equation and the control close it with a 2 x 2 system.

Time integration by scipy's solve_ivp: BDF with a sparse finite-difference
Jacobian (banded plus a few dense columns) for beta = 0, which is stiff;
DOP853 otherwise (beta > 0 is not stiff once the stresses are eliminated:
the rates' eigenvalues are bounded by about f'/beta).
"""

from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_banded
from scipy.sparse import csc_matrix
from scipy.special import erfc


# ---------------------------------------------------------------- closed forms

def terzaghi_degree(Tv, terms: int | None = None):
    """Terzaghi's degree of consolidation U(T_v) = 1 - sum_m 2/M^2
    exp(-M^2 T_v), M = (2m+1) pi/2, for T_v >= 0 (a number or an array, the
    same shape back). With ``terms`` None the result is accurate to
    round-off at every T_v: the Fourier series (12 terms) for T_v >= 0.25 and
    the small-time form U = 2 sqrt(T_v) [1/sqrt(pi) + 2 sum_n (-1)^n
    ierfc(n / sqrt(T_v))] (8 terms) below; with ``terms`` given, that many
    terms of the Fourier series everywhere."""
    Tv = np.asarray(Tv, dtype=float)
    if np.any(Tv < 0):
        raise ValueError("T_v must be >= 0")

    def fourier(T, n):
        M = (2 * np.arange(n) + 1) * np.pi / 2
        return 1 - np.sum(2 / M**2 * np.exp(-np.multiply.outer(T, M**2)), axis=-1)

    if terms is not None:
        return fourier(Tv, terms)
    out = np.empty_like(Tv)
    big = Tv >= 0.25
    out[big] = fourier(Tv[big], 12)
    small = Tv[~big]
    root = np.sqrt(small)
    n = np.arange(1, 9)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = n[None, :] / root[:, None]  # (k, 8)
        ierfc = np.exp(-x**2) / np.sqrt(np.pi) - x * erfc(x)
    ierfc = np.where(np.isfinite(ierfc), ierfc, 0.0)
    out[~big] = 2 * root * (1 / np.sqrt(np.pi) + 2 * np.sum((-1.0) ** n * ierfc, axis=-1))
    return out[()] if out.ndim == 0 else out


def kelvin_voigt_degree(t, beta: float, length: float, terms: int = 20000):
    """Terzaghi's degree of consolidation for a linear Kelvin-Voigt skeleton,
    sigma = phi + beta phi_t (small strain, k = k0): U(t) = 1 - sum_m 2/M^2
    exp(-lambda_m t), lambda_m = k^2 / (1 + beta k^2), k = M / length, M =
    (2m+1) pi/2; the drainage ``length`` is 1 - a0 for one drained end, (1 -
    a0) / 2 for two. (Each mode of sigma + P decays as exp(-lambda t); phi is
    continuous at the step, phi(0+) = 0, so the modes of phi keep Terzaghi's
    weights 2/M^2.) The weights sum to 1 and lambda -> 1/beta, so the series
    is summed as exp(-t/beta) plus a remainder whose terms fall as M^-4 (the
    tail past ``terms`` is below 1e-12 for t / beta^2 <~ 10 and the default).
    beta = 0 is :func:`terzaghi_degree`. ``t`` a number or an array (T_pe)."""
    t = np.asarray(t, dtype=float)
    if beta == 0:
        return terzaghi_degree(t / length**2)
    M = (2 * np.arange(terms) + 1) * np.pi / 2
    k2 = (M / length) ** 2
    lam = k2 / (1 + beta * k2)
    tt = t[..., None]
    remainder = np.sum(2 / M**2 * (np.exp(-lam * tt) - np.exp(-tt / beta)), axis=-1)
    return 1 - np.exp(-t / beta) - remainder


def constant_rate_load(t, V: float, a0: float, terms: int | None = None):
    """The load P(t) (units of K) on an impermeable piston driven at the
    constant velocity V from rest, in the small-strain planar limit (d = 1,
    linear law f = phi, beta = 0, k = k0): phi_t = phi_yy on 0 < y < L = 1 -
    a0, phi_y(0) = 0, phi_y(L) = -V (the rim's Darcy flux is the swept
    volume), phi(y, 0) = 0, and P = -phi(L):

        P(t) = V [t / L + L / 3 - sum_n 2 L / (n pi)^2 exp(-(n pi / L)^2 t)].

    ``t`` a number or an array (T_pe); the series is cut where its terms
    fall below 1e-18 (``terms`` overrides)."""
    t = np.asarray(t, dtype=float)
    L = 1 - a0
    if terms is None:
        tmin = max(float(np.min(t)), 1e-12) if t.size else 1.0
        terms = int(np.ceil(L * np.sqrt(42.0 / tmin) / np.pi)) + 2
    k = np.arange(1, terms + 1) * np.pi / L
    series = np.sum(2 / (L * k**2) * np.exp(-np.multiply.outer(t, k**2)), axis=-1)
    return V * (t / L + L / 3 - series)


def steady_wall(d: int, a0: float, phi: float) -> float:
    """The wall a at rest with a uniform porosity change phi (solid volume:
    a^d = a0^d + (-phi) (1 - a^d))."""
    return ((a0**d - phi) / (1 - phi)) ** (1 / d)


def steady_strain(d: int, a0: float, a: float) -> float:
    """The uniform porosity change of a packing at rest between a and 1
    (inverse of :func:`steady_wall`)."""
    return -(a**d - a0**d) / (1 - a**d)


# ---------------------------------------------------------------- discretisation

def piston_nodes(cells: int, a0: float, stretching: float = -0.9) -> np.ndarray:
    """Initial node radii R_0 = a0 ... R_M = 1, shape (cells + 1,), R_j = a0
    + (1 - a0) x_j. stretching > 0: x_j = (j / M)^stretching, fine at the
    piston for stretching > 1 (the grid of tests/lagrangian.py); stretching
    < 0: fine at both ends, x_j = (1 - w) j / M + w (1 - cos(pi j / M)) / 2
    with w = |stretching| <= 1 (the end cells are about (1 - w) / M + w
    (pi / M)^2 / 4 wide). The default -0.9 suits the piston: the drained rim
    (and a drained piston) carry the steep layers after a step in the load,
    and its end cells stay wide enough (0.1 / M) for round-off not to limit
    the time steps (at w = 1 and M = 800 it does). Grids at M and 2M are
    nested for every stretching."""
    x = np.linspace(0.0, 1.0, cells + 1)
    if stretching < 0:
        w = min(-stretching, 1.0)
        x = (1 - w) * x + w * (1 - np.cos(np.pi * x)) / 2
    else:
        x = x**stretching
    return a0 + (1 - a0) * x


class PistonFields(NamedTuple):
    """The discrete fields at one state. ``r`` (M + 1,) node radii, piston
    first, rim last; ``volumes``, ``phi``, ``sigma`` (M,) per cell (sigma in
    K, including the viscous stress); ``w`` (M + 1,) = s_j v_j at the nodes
    (w_M = 0); ``alpha`` the total flux (per unit s, b/T_pe); ``load`` P =
    -sigma(1) (K); ``wall_stress`` sigma(a) (K) (extrapolated with zero
    gradient for the impermeable piston, -P for the drained one);
    ``wall_pressure`` p(a) = P + sigma(a) (K); ``velocity`` da/dt (b/T_pe)."""

    r: np.ndarray
    volumes: np.ndarray
    phi: np.ndarray
    sigma: np.ndarray
    w: np.ndarray
    alpha: float
    load: float
    wall_stress: float
    wall_pressure: float
    velocity: float


PISTONS = ("impermeable", "drained")
CONTROLS = ("load", "velocity")


def piston_fields(y: np.ndarray, start: np.ndarray, elastic, viscosity, d: int,
                  piston: str, control: str, value: float, kappa=None) -> PistonFields:
    """The fields at node displacements y = r^d - R^d (M,) (nodes 0 .. M-1;
    the rim's, 0, is implied) from the initial positions ``start`` = R^d
    (M + 1,), R_0 = a0, R_M = 1. ``elastic`` f(phi) (M,) -> (M,);
    ``viscosity`` beta, a number, an array (M,) or a function of phi (M,) ->
    (M,); ``piston`` "impermeable" or "drained"; ``control``
    "load" (``value`` = P, in K) or "velocity" (``value`` = da/dt, b/T_pe);
    ``kappa`` None (k = k0), a number, or a function of phi (M,) -> (M,)."""
    if piston not in PISTONS:
        raise ValueError(f"piston must be one of {PISTONS}, not {piston!r}")
    if control not in CONTROLS:
        raise ValueError(f"control must be one of {CONTROLS}, not {control!r}")
    M = y.size
    ys = np.append(y, 0.0)
    qs = start + ys
    with np.errstate(invalid="ignore"):  # an implicit method's trial state may be unphysical
        r = qs ** (1 / d)
        centres = ((qs[1:] + qs[:-1]) / 2) ** (1 / d)
    dq = np.diff(start) + np.diff(ys)
    volumes = dq / d
    phi = np.diff(ys) / dq
    s = r ** (d - 1)
    spacing = np.concatenate([[centres[0] - r[0]], np.diff(centres), [1.0 - centres[-1]]])
    if kappa is None:
        k_face = 1.0
    elif callable(kappa):
        # the mean of the two cells at a face; at an end, linear from the two last cells
        k_cell = np.asarray(kappa(phi), dtype=float)
        slope = np.diff(k_cell[[0, 1, -2, -1]])[[0, 2]] / np.diff(centres[[0, 1, -2, -1]])[[0, 2]]
        wall = k_cell[0] - slope[0] * (centres[0] - r[0])
        rim = k_cell[-1] + slope[1] * (1 - centres[-1])
        k_face = np.concatenate([[wall], (k_cell[1:] + k_cell[:-1]) / 2, [rim]])
    else:
        k_face = float(kappa)
    m = k_face * s / spacing  # (M + 1,), node j between cells j-1 and j
    m0 = m[0] if piston == "drained" else 0.0
    beta = viscosity(phi) if callable(viscosity) else viscosity
    c = np.broadcast_to(np.asarray(beta, dtype=float) * (1 - phi) / volumes, (M,))
    # sigma_i - c_i (w_{i+1} - w_i) = f_i with w_0 = alpha + m0 (sigma_0 + P), w_M = 0
    bands = np.zeros((3, M))
    bands[1] = 1 + c * (m[1:] + m[:-1])
    bands[1, 0] = 1 + c[0] * (m[1] + m0)
    bands[1, -1] = 1 + c[-1] * m[-2]  # w_M = 0: no m_M term
    bands[0, 1:] = -c[:-1] * m[1:-1]
    bands[2, :-1] = -c[1:] * m[1:-1]
    rhs = np.zeros((M, 3))
    rhs[:, 0] = elastic(phi)
    rhs[-1, 1] = -c[-1]  # coefficient of alpha
    rhs[0, 2] = -c[0] * m0  # coefficient of P
    if np.any(c):  # sigma = S0 + alpha Sa + P SP
        S = solve_banded((1, 1), bands, rhs, check_finite=False)
    else:  # elastic: sigma = f(phi)
        S = rhs
    # rim: alpha - m_M P - m_M sigma_{M-1} = 0
    mM = m[-1]
    A = np.array([[1 - mM * S[-1, 1], -mM - mM * S[-1, 2]], [0.0, 0.0]])
    b = np.array([mM * S[-1, 0], 0.0])
    if control == "load":
        A[1] = [0.0, 1.0]
        b[1] = value
    else:  # w_0 = alpha + m0 (sigma_0 + P) = s(a) V
        A[1] = [1 + m0 * S[0, 1], m0 * (S[0, 2] + 1)]
        b[1] = s[0] * value - m0 * S[0, 0]
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    alpha = (b[0] * A[1, 1] - A[0, 1] * b[1]) / det
    # a held load exactly as held (Cramer's rule gives A00 P / A00, off by round-off)
    load = value if control == "load" else (A[0, 0] * b[1] - A[1, 0] * b[0]) / det
    sigma = S[:, 0] + alpha * S[:, 1] + load * S[:, 2]
    w = np.empty(M + 1)
    # under velocity control w_0 = s(a) V holds by construction; set it exactly
    w[0] = alpha + m0 * (sigma[0] + load) if control == "load" else s[0] * value
    w[1:-1] = alpha + m[1:-1] * np.diff(sigma)
    w[-1] = 0.0
    wall_stress = -load if piston == "drained" else sigma[0]
    return PistonFields(r, volumes, phi, sigma, w, float(alpha), float(load), float(wall_stress),
                        float(load + wall_stress), float(w[0] / s[0]))


def piston_rates(t, y, start, elastic, viscosity, d, piston, control, value, kappa=None):
    """dy/dt = dq/dt = d w (M,) at node displacements y (see
    :func:`piston_fields`)."""
    return d * piston_fields(y, start, elastic, viscosity, d, piston, control, value,
                             kappa).w[:-1]


def jacobian_structure(cells: int, piston: str = "impermeable", control: str = "load",
                       kappa=None) -> tuple[int, list[int]]:
    """Where d(dq/dt)/dq (cells, cells) can be nonzero for an elastic law:
    (band width, dense columns). The flux at node j depends on the nodes
    j-1 .. j+1 (width 1; 2 with a phi-dependent kappa, which is averaged
    over two cells at a face and extrapolated from two at an end), and
    through alpha and P on the nodes that the rim equation and the control
    read: the last node (and the one before with a phi-dependent kappa); under
    velocity control the first (impermeable) or the first two (drained; three
    with a phi-dependent kappa)."""
    M = cells
    variable = callable(kappa)
    dense = {M - 1} | ({M - 2} if variable else set())
    if control == "velocity":
        dense |= {0} if piston == "impermeable" else ({0, 1, 2} if variable else {0, 1})
    return (2 if variable else 1), sorted(c for c in dense if 0 <= c < M)


def sparse_jacobian(t, y, f0, fun, width: int, dense: list[int], scale: np.ndarray):
    """A finite-difference Jacobian of fun(t, y) (M,) at y with the structure
    of :func:`jacobian_structure`, as a CSC matrix (M, M): the banded columns
    in 2 width + 1 groups, each dense column on its own. ``f0`` = fun(t, y);
    ``scale`` (M,) the step of each column (a small fraction of the cells
    beside the node: a step relative to r^d would swamp a thin cell)."""
    M = y.size
    rows, cols, vals = [], [], []
    dense_set = set(dense)
    for g in range(2 * width + 1):
        group = np.array([c for c in range(g, M, 2 * width + 1) if c not in dense_set], dtype=int)
        if group.size == 0:
            continue
        step = np.zeros(M)
        step[group] = scale[group]
        df = fun(t, y + step) - f0
        for k in range(-width, width + 1):
            r = group + k
            keep = (r >= 0) & (r < M)
            rows.append(r[keep])
            cols.append(group[keep])
            vals.append(df[r[keep]] / scale[group[keep]])
    for c in dense:
        step = np.zeros(M)
        step[c] = scale[c]
        df = (fun(t, y + step) - f0) / scale[c]
        rows.append(np.arange(M))
        cols.append(np.full(M, c))
        vals.append(df)
    J = csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(M, M))
    return J


class PistonSolution(NamedTuple):
    """``times`` (n,) T_pe; ``a`` (n,) wall radius (b); ``load`` (n,) P =
    -sigma(1) (K); ``alpha`` (n,) total flux; ``velocity`` (n,) da/dt;
    ``wall_pressure`` (n,) p(a) (K); ``r`` (n, M + 1) node radii; ``phi``
    (n, M) cell porosity changes; ``solid`` (n,) the solid-volume defect
    a^d - a0^d - d sum_i V_i (-phi_i) (round-off). At a time on the boundary
    between two phases the values are those at the end of the earlier phase
    (P, alpha and the rates may jump there; a and phi do not). ``evaluations`` the
    right-hand-side evaluations, summed over the phases."""

    times: np.ndarray
    a: np.ndarray
    load: np.ndarray
    alpha: np.ndarray
    velocity: np.ndarray
    wall_pressure: np.ndarray
    r: np.ndarray
    phi: np.ndarray
    solid: np.ndarray
    evaluations: int


def solve_piston_phases(d: int, a0: float, elastic, viscosity, phases, times, *,
                        piston: str = "impermeable", cells: int = 200, stretching: float = -0.9,
                        nodes: np.ndarray | None = None, rtol: float = 1e-10,
                        atol: float = 1e-12, kappa=None, method: str | None = None,
                        richardson: bool = False) -> PistonSolution:
    """Integrate through ``phases`` [(control, value, duration), ...],
    control "load" (value P, K) or "velocity" (value da/dt, b/T_pe),
    duration in T_pe, each phase continuing from the end of the previous one
    (load then unload: [("load", P, T1), ("load", 0.0, T2)]); report at
    ``times`` (increasing, within [0, total duration]; 0 gives the initial
    state). The packing starts at rest, phi = 0, with the piston at a0.

    ``elastic`` f(phi) and ``viscosity`` beta (a number, an array (cells,),
    or a function of phi) as :func:`piston_fields`; ``kappa`` k/k0 (None =
    1, a number or a function of phi). ``cells`` M and ``stretching`` make
    the grid (:func:`piston_nodes`); ``nodes`` (M + 1,) gives it instead.

    ``method`` any solve_ivp method. By default BDF with a sparse
    finite-difference Jacobian (:func:`jacobian_structure`) when the
    viscosity is the number 0 (stiff), DOP853 otherwise. rtol and atol apply
    to the displacements r_j^d - R_j^d; atol much below 1e-12 meets the
    round-off of the stiff rates (a node perturbed by one ulp moves its
    rate by ~ eps / h^2) and stalls BDF near rest.

    ``richardson`` True solves on ``cells`` and on 2 ``cells`` (nested
    grids) and returns (4 X_2M - X_M) / 3 for the series a, load, alpha,
    velocity and wall_pressure (the scheme is second order in the grid, so
    this cancels the leading error), the fields r, phi and solid of the fine
    solve, and the evaluations of both.

    Cost and accuracy (measured, 2 cores shared): Kelvin-Voigt (beta = 1,
    cylindrical, load 0.2): a(t) changes by 3e-7 relative from M = 200 to
    400 (ratio 4.00 per doubling), 0.1 s; with richardson at M = 100, 1e-10.
    Elastic, linear law: 0.5 to 1 s at M = 100 to 400; the step load's
    singular rim layer limits a(t) at t <~ 0.01 to 1e-5 relative at M = 400
    (richardson: 1e-7). Elastic Hertz law (f'(0) = 0, a compaction front)
    is the slow case: 1 to 4 s at M = 100, up to ~15 s at M = 400 with
    velocity control."""
    if richardson:
        if nodes is not None:
            raise ValueError("richardson needs the generated grid (cells, stretching), not nodes")
        options = dict(piston=piston, stretching=stretching, rtol=rtol, atol=atol, kappa=kappa,
                       method=method)
        coarse, fine = (solve_piston_phases(d, a0, elastic, viscosity, phases, times, cells=m,
                                            **options) for m in (cells, 2 * cells))
        series = {key: (4 * getattr(fine, key) - getattr(coarse, key)) / 3
                  for key in ("a", "load", "alpha", "velocity", "wall_pressure")}
        return fine._replace(evaluations=coarse.evaluations + fine.evaluations, **series)
    if nodes is None:
        nodes = piston_nodes(cells, a0, stretching)
    nodes = np.asarray(nodes, dtype=float)
    if not (np.isclose(nodes[0], a0) and nodes[-1] == 1.0 and np.all(np.diff(nodes) > 0)):
        raise ValueError("nodes must increase from a0 to 1")
    M = nodes.size - 1
    start_q = nodes**d
    elastic_only = not callable(viscosity) and np.all(np.asarray(viscosity) == 0)
    if method is None:
        method = "BDF" if elastic_only else "DOP853"
    times = np.asarray(times, dtype=float)
    if np.any(np.diff(times) < 0):
        raise ValueError("times must increase")
    y = np.zeros(M)
    start, states, controls, evaluations = 0.0, [], [], 0
    if times.size and times[0] < 0:
        raise ValueError("times must be >= 0")
    first = phases[0]
    for t in times[times == 0.0]:
        states.append(y.copy())
        controls.append((first[0], first[1]))
    for control, value, duration in phases:
        end = start + duration
        inside = times[(times > start) & (times <= end)]
        t_eval = np.union1d(inside, [end])
        args = (start_q, elastic, viscosity, d, piston, control, value, kappa)
        options = {}
        if method in ("BDF", "Radau") and elastic_only:
            width, dense = jacobian_structure(M, piston, control, kappa)
            volumes_q = np.diff(start_q)
            scale = 1e-7 * np.minimum(volumes_q, np.append(np.inf, volumes_q[:-1]))

            def jac(t, y, *extra, width=width, dense=dense, scale=scale):
                def fun(t, y):
                    return piston_rates(t, y, *extra)
                return sparse_jacobian(t, y, fun(t, y), fun, width, dense, scale)

            options["jac"] = jac
        sol = solve_ivp(piston_rates, (start, end), y, method=method, rtol=rtol, atol=atol,
                        t_eval=t_eval, args=args, **options)
        if not sol.success:
            raise RuntimeError(sol.message)
        evaluations += sol.nfev
        for k in range(inside.size):
            states.append(sol.y[:, k])
            controls.append((control, value))
        y, start = sol.y[:, -1], end
    if times.size and times[-1] > start * (1 + 1e-12):
        raise ValueError("times run past the last phase")
    out = {key: [] for key in ("a", "load", "alpha", "velocity", "wall_pressure", "r", "phi",
                               "solid")}
    for yk, (control, value) in zip(states, controls):
        f = piston_fields(yk, start_q, elastic, viscosity, d, piston, control, value, kappa)
        out["a"].append(f.r[0])
        out["load"].append(f.load)
        out["alpha"].append(f.alpha)
        out["velocity"].append(f.velocity)
        out["wall_pressure"].append(f.wall_pressure)
        out["r"].append(f.r)
        out["phi"].append(f.phi)
        out["solid"].append(f.r[0] ** d - a0**d - np.sum(np.diff(f.r**d) * -f.phi))
    return PistonSolution(times, *(np.array(out[key]) for key in out), evaluations)


def solve_piston(d: int, a0: float, elastic, viscosity, value: float, times, *,
                 piston: str = "impermeable", control: str = "load", **options) -> PistonSolution:
    """One phase from rest: ``control`` "load" holds P = ``value`` (K) or
    "velocity" holds da/dt = ``value`` (b/T_pe) from t = 0 to times[-1]
    (T_pe). Options as :func:`solve_piston_phases`."""
    times = np.asarray(times, dtype=float)
    return solve_piston_phases(d, a0, elastic, viscosity, [(control, value, float(times[-1]))],
                               times, piston=piston, **options)
