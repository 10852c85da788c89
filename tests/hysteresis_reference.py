"""An independent reference for the hysteretic law: Lagrangian nodes, an
explicit one-step integrator and the exact loading/unloading switch. It shares
no code with porolines; only numpy and scipy.

Dimensionless throughout: r in units of the outer radius b, t in T_pe, the
stress in K, the rate of phi in 1 / T_pe. The law is

    sigma_i = f(phi_i) + beta_i Dphi_i/Dt,
    beta_i = beta              while Dphi_i/Dt < 0 (compaction),
             unloading * beta  while Dphi_i/Dt > 0 (dilation),

with no smoothing.

Discretisation: the one of tests/lagrangian.py (and its code). Node
j starts at R_j (R_0 = a0, R_M = 1) and moves with the solid; the unknowns
are q_j = r_j^2, j = 0 .. M-1 (the rim node stays at 1). Cell i, between
nodes i and i+1, keeps its solid volume, so phi_i = 1 - (R_{i+1}^2 - R_i^2)
/ (q_{i+1} - q_i): the solid volume is conserved exactly, and the material
rate of cell i is the time derivative of phi_i,

    Dphi_i/Dt = (1 - phi_i) / V_i (w_{i+1} - w_i),   V_i = (q_{i+1} - q_i) / 2,

where w_j = r_j v_s(r_j) = alpha + m_j (sigma_j - sigma_{j-1}) at node j,
m_j = r_j / (distance from the area centre of the cell before), sigma_{-1} =
0 at the wall, w_M = 0 at the rim, and dq_j/dt = 2 w_j. Given each cell's
branch, the stresses solve one tridiagonal linear system.

The switch. A cell's branch is a flag (True: dilation) held fixed while
DOP853 takes a step, so the right-hand side is smooth inside a step. After
each step the rates are checked, on the step's branches, at ``samples``
points of the step's dense output. At the first point where some cells'
rates have passed zero against their branch by more than their band (below),
the first time in the step at which one of those cells' rates is past zero
is found by bisection on the dense output (to round-off in t); the step is
cut there, those of the cells whose rate is then past zero flip branch, and
DOP853 restarts from that time. The viscous stress vanishes at zero rate on
both branches, so the state and its derivative are continuous across a
switch and nothing else is re-initialised. No cell can stay at the kink in
exact arithmetic: with the other cells' branches fixed, the sign of a cell's
rate does not depend on its own viscosity, since the map from stresses to
V_i / (1 - phi_i) times the rates is a symmetric negative definite discrete
Laplacian. At the start of each phase (where alpha jumps and so do the
rates) the branches come from an active-set iteration: solve with the
branches fixed, flip the cells whose rate has passed zero by more than their
band, repeat until none is left (3 sweeps at the start of relaxation).

Rates at round-off. The rate of a cell is a difference of nearby w_j over
the cell's volume, so its sign is meaningless once |rate| is below the
rounding error of that difference. This happens to the cells next to the
wall, whose rate vanishes with their width: on a grid graded too finely
(e.g. 3200 cells with nodes graded as s^2) the wall cell's computed rate is
exactly 0.0 or of random sign, and switching on it makes the integration
chatter without end. So a cell's switch is triggered only once its rate has
passed zero against its branch by more than its band

    threshold + ROUNDOFF * [eps (1 - phi_i) / V_i (s_i + s_{i+1}) + delta f_i / beta_i],
    s_j = alpha + m_j (|sigma_j| + |sigma_{j-1}|)   (s_M = 0),
    delta f_i = |f(phi_i + eps (1 - phi_i) (q_i + q_{i+1}) / (2 V_i)) - f(phi_i)|,

the second term being an estimate of the rounding error of the computed rate
(eps the machine epsilon): its first part from the difference of the w_j,
its second from the rounding of phi_i, a difference of the q_j, through the
elastic stress (that part dominates once a packing with f'(0) > 0 has
relaxed to phi ~ 1e-14, where every rate is noise). The switch itself is
then placed where the rate crossed zero or, if it did so before the step (a
rate that lingered inside its band), where it left the band: placing it at
the step's start instead lets a cell whose rate is at round-off on both
branches flip back and forth there for ever. A cell whose rate never
leaves its band stays on its branch, which changes its stress by at most
|1 - unloading| * beta times the band. ``threshold`` (in 1 / T_pe, default
0) widens the band, to show what a band does; threshold = 0 is the exact
switch up to round-off.
"""

from typing import NamedTuple

import numpy as np
from scipy.integrate import DOP853
from scipy.optimize import brentq

from lagrangian import nodes_at, reference_nodes

ROUNDOFF = 16
"""Safety factor on the rounding error of a cell's rate (see above)."""


def hertz(phi):
    """Hertzian elastic stress f(phi) = phi |phi|^(1/2), in units of K."""
    return phi * np.sqrt(np.abs(phi))


class Model:
    """The discrete model on ``cells`` Lagrangian cells.

    ``a0`` is the port radius (units of b), ``beta`` the loading viscosity
    ratio eta k / (mu b^2), ``unloading`` the dilation over compaction
    viscosity, ``elastic`` the elastic law f(phi) (vectorised, units of K).
    """

    def __init__(self, cells: int, a0: float, beta: float, unloading: float, elastic=hertz):
        self.nodes = reference_nodes(cells, a0)
        self.initial_area = np.diff(self.nodes**2)  # R_{i+1}^2 - R_i^2, shape (M,)
        self.beta, self.unloading, self.elastic = beta, unloading, elastic

    def state(self, q: np.ndarray, dilating: np.ndarray, alpha: float):
        """Node fluxes w = r v_s, shape (M,) for nodes 0 .. M-1, cell rates
        Dphi/Dt (1 / T_pe), shape (M,), and the rates' rounding errors (M,),
        at node positions q = r^2 (M,), with each cell's branch ``dilating``
        (bool, M) and injection rate ``alpha``."""
        viscosity = np.where(dilating, self.unloading * self.beta, self.beta)
        n = nodes_at(q, self.initial_area, self.elastic, viscosity, alpha)
        r, volumes, phi, sigma, elastic, m, w = n
        previous = np.concatenate([[0.0], sigma[:-1]])  # sigma_{j-1}
        rate = (1 - phi) / volumes * np.diff(np.append(w, 0.0))
        eps = np.finfo(float).eps
        size = alpha + m * (np.abs(sigma) + np.abs(previous))  # s_j
        shift = np.abs(np.array(self.elastic(phi + eps * (1 - phi) * (r[1:] ** 2 + r[:-1] ** 2)
                                             / (2 * volumes)), dtype=float) - elastic)  # delta f_i
        noise = ROUNDOFF * (eps * (1 - phi) / volumes * (size + np.append(size[1:], 0.0)) + shift / viscosity)
        return w, rate, noise

    def velocity(self, q, dilating, alpha):
        """dq/dt = 2 w, shape (M,)."""
        return 2 * self.state(q, dilating, alpha)[0]

    def against(self, q, dilating, alpha, threshold):
        """Per cell, bool shape (M,) each: whether the rate is past zero
        against the branch, and whether it is past by more than the band
        (``threshold`` plus the rate's rounding error)."""
        _, rate, noise = self.state(q, dilating, alpha)
        excess = np.where(dilating, -rate, rate)
        return excess > 0, excess > threshold + noise

    def active_set(self, q, dilating, alpha, threshold):
        """The branches consistent with the rates at q, found from the guess
        ``dilating`` by flipping the cells past their band until none is."""
        for _ in range(q.size + 1):
            flip = self.against(q, dilating, alpha, threshold)[1]
            if not flip.any():
                return dilating
            dilating = dilating ^ flip
        raise RuntimeError("active-set iteration did not settle")


class Trajectory(NamedTuple):
    """A solution: ``segments`` [(t_start, t_end, dense q(t)), ...] in time
    order covering the phases; ``switches`` one row (t, cell, to_dilation)
    per branch switch, shape (S, 3), in time order: those at a phase start
    (t = its start, from the active set) and those located in time."""

    segments: list
    switches: np.ndarray

    def q(self, t: float) -> np.ndarray:
        """Node positions q = r^2 at time t, shape (M,)."""
        ends = [end for _, end, _ in self.segments]
        start, end, dense = self.segments[min(np.searchsorted(ends, t), len(ends) - 1)]
        return dense(np.clip(t, start, end))

    def radius(self, times) -> np.ndarray:
        """Cavity radius a = r_0 at ``times`` (T_pe), shape (len(times),)."""
        return np.array([np.sqrt(self.q(t)[0]) for t in times])


def integrate(model: Model, phases, rtol: float = 1e-10, atol: float | None = None,
              threshold: float = 0.0, samples: int = 4) -> Trajectory:
    """Integrate from rest (phi = 0, a = a0) through ``phases`` [(alpha,
    duration), ...] (durations in T_pe). ``atol`` on q defaults to
    rtol * a0^2; ``threshold`` (1 / T_pe) widens the switching band described
    in the module docstring; the rates are checked at ``samples`` points of
    each step."""
    atol = rtol * model.nodes[0] ** 2 if atol is None else atol
    q = model.nodes[:-1] ** 2
    dilating = np.zeros(q.size, dtype=bool)
    segments, switches, start = [], [], 0.0
    for alpha, duration in phases:
        end = start + duration
        settled = model.active_set(q, dilating, alpha, threshold)
        switches.extend((start, i, settled[i]) for i in np.flatnonzero(settled != dilating))
        dilating, t, step = settled, start, None
        while t < end:
            solver = DOP853(lambda _, y: model.velocity(y, dilating, alpha), t, q, end,
                            rtol=rtol, atol=atol, first_step=None if step is None else min(step, end - t))
            while solver.status == "running":
                t_old = solver.t
                solver.step()
                if solver.status == "failed":
                    raise RuntimeError(solver.message)
                step, dense = solver.step_size, solver.dense_output()
                points = t_old + (solver.t - t_old) * np.arange(1, samples + 1) / samples
                hit = next((p for p in points
                            if model.against(dense(p), dilating, alpha, threshold)[1].any()), None)
                if hit is None:
                    segments.append((t_old, solver.t, dense))
                    continue
                triggered = model.against(dense(hit), dilating, alpha, threshold)[1]
                band = int((triggered & model.against(dense(t_old), dilating, alpha, threshold)[0]).any())

                def crossed(t):  # past zero, or past the band if zero was passed before this step
                    return triggered & model.against(dense(t), dilating, alpha, threshold)[band]

                lo, hi = t_old, (t_old if crossed(t_old).any() else hit)
                while hi - lo > 4 * np.finfo(float).eps * max(abs(hi), 1.0):
                    mid = (lo + hi) / 2
                    lo, hi = (lo, mid) if crossed(mid).any() else (mid, hi)
                if hi > t_old:
                    segments.append((t_old, hi, dense))
                flip = crossed(hi)
                switches.extend((hi, i, not dilating[i]) for i in np.flatnonzero(flip))
                dilating = dilating ^ flip
                t, q = hi, dense(hi)
                break
            else:
                t, q = solver.t, solver.y
        start = end
    return Trajectory(segments, np.array(switches, dtype=float).reshape(-1, 3))


def cavity_radius(cells: int, a0: float, beta: float, unloading: float, phases, times,
                  elastic=hertz, rtol: float = 1e-10, threshold: float = 0.0) -> np.ndarray:
    """a(t) (units of b) at ``times`` (T_pe, within the phases), shape
    (len(times),), from rest through ``phases`` [(alpha, duration), ...]."""
    model = Model(cells, a0, beta, unloading, elastic)
    return integrate(model, phases, rtol=rtol, threshold=threshold).radius(times)


class Relaxation(NamedTuple):
    """``half_time``: T_pe from the end of injection until pi a^2 has fallen
    half way from its value then to pi a0^2; ``end_area``, ``final_area``:
    pi a^2 (units of b^2) at the end of injection and of relaxation;
    ``switches``: rows (t, cell, to_dilation), shape (S, 3), t in T_pe from
    the start of injection (see Trajectory)."""

    half_time: float
    end_area: float
    final_area: float
    switches: np.ndarray


def relaxation_summary(cells: int, a0: float, beta: float, unloading: float, alpha: float,
                       injection: float, relaxation: float, elastic=hertz,
                       rtol: float = 1e-10, threshold: float = 0.0) -> Relaxation:
    """Inject at ``alpha`` for ``injection`` T_pe from rest, then relax
    (alpha = 0) for ``relaxation`` T_pe; see Relaxation for the results."""
    model = Model(cells, a0, beta, unloading, elastic)
    run = integrate(model, [(alpha, injection), (0.0, relaxation)], rtol=rtol, threshold=threshold)
    end_q = run.q(injection)[0]
    half_q = (end_q + a0**2) / 2
    start, end, dense = next(s for s in run.segments if s[0] >= injection and s[2](s[1])[0] <= half_q)
    crossing = brentq(lambda t: dense(t)[0] - half_q, start, end, xtol=1e-13, rtol=1e-15)
    return Relaxation(crossing - injection, np.pi * end_q, np.pi * run.q(injection + relaxation)[0],
                      run.switches)
