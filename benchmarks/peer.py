"""An independent peer of porolines for the work-precision benchmark (issue 22).

What a careful user would write for the radial injection model of MacMinn,
Dufresne & Wettlaufer (PRX 5, 011020, 2015) in its dimensionless form
(lengths in b, times in T_pe, stresses in K; /work/shared/MODEL.md), with
no code shared with porolines: this module imports numpy and scipy only.

Discretisation: Lagrangian nodes that move with the solid. Node j starts at
R_j (R_0 = a0, R_M = 1, graded as R_j = a0 + (1 - a0) (j / M)^p) and sits at
r_j(t); the unknowns are q_j = r_j^d for the nodes 0 .. M-1 (d = 2
cylindrical, 3 spherical; the rim node stays at 1). Cell i, between nodes i
and i+1, keeps its solid: (1 - phi_i) (q_{i+1} - q_i) = Q_{i+1} - Q_i
(Q = R^d), so phi_i = 1 - (Q_{i+1} - Q_i) / (q_{i+1} - q_i) and the solid
volume is conserved exactly, whatever the integrator does.

The solid flux at node j is w_j = r_j^(d-1) v_s(r_j) = alpha + r_j^(d-1)
sigma_r(r_j). The stress of cell i sits at its volume centre c_i = ((q_i +
q_{i+1}) / 2)^(1/d) (and sigma = 0 at the wall r_0 = c_{-1}); between two
centres w is taken as uniform, w_j, so that sigma_j - sigma_{j-1} =
(w_j - alpha) int_{c_{j-1}}^{c_j} dr / r^(d-1) exactly:
w_j = alpha + m_j (sigma_j - sigma_{j-1}), 1 / m_j = ln(c_j / c_{j-1}) (d = 2)
or 1 / c_{j-1} - 1 / c_j (d = 3); w_M = 0 at the rigid rim. Then dq_j/dt =
d w_j. (This quadrature makes the discrete steady state, w = 0, exact at the
centres; against the plain m_j = r_j^(d-1) / (c_j - c_{j-1}) it cuts the
grid error of the steady cavity 2x on uniform nodes and 6x at p = 2, and it
costs one log (d = 2) or one cube root (d = 3) per call, no square root.)
The material rate of cell i is Dphi_i/Dt = (1 - phi_i) d (w_{i+1} - w_i) /
(q_{i+1} - q_i), and the law sigma_i = f(phi_i) + B_i Dphi_i/Dt (Hertz: f =
phi |phi|^(1/2)) is one tridiagonal system for the stresses, solved by one
LAPACK dgtsv per right-hand side.

Hysteresis (B_i = beta while Dphi_i/Dt < 0, unloading * beta while > 0):
an active set on the signs of the rates inside each right-hand side. The
signs of the last call are the first guess; the system is solved with them
fixed, the rates are read off the law as (sigma_i - f_i) / B_i (no flux
difference: the sign of sigma_i - f_i), the signs that disagree are flipped
and the system solved again, until none disagrees (one solve in most calls,
a few where cells switch: 1.07-1.18 solves per call on q16's relaxation). A
rate within round-off of zero (|sigma_i - f_i| under 1e-12 of the largest
|f|) fits either branch and keeps its sign: without that margin the signs of
cells at rest cycle. The stresses so found solve the exact, piecewise
linear law, so the right-hand side is the exact one: continuous and
Lipschitz in q, with kinks where cells switch, which the integrator's step
control meets as it meets any loss of smoothness. Its error converges as
rtol falls (about tenfold per decade: ``python benchmarks/peer.py
--check``), and extrapolated in n it agrees with porolines' IDA, which
locates every switch in time, to about 1e-9 (work_precision.py). Events
were not chosen: every cell switches at its own time, so an event per cell
would restart the integrator about M times per relaxation.

    python benchmarks/peer.py --check    # steady state, solid volume, rtol convergence
"""

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg.lapack import dgtsv

SWEEPS = 100  # the active set's limit (a few are used)
STRETCHING = 2.0  # p of the graded nodes by default (work_precision.py picks the best per case)


def initial_nodes(cells: int, a0: float, stretching: float = STRETCHING) -> np.ndarray:
    """R_0 = a0 ... R_M = 1, graded towards the wall, shape (cells + 1,)."""
    return a0 + (1 - a0) * np.linspace(0.0, 1.0, cells + 1) ** stretching


class Peer:
    """The node ODE dq/dt = rhs(t, q) for ``cells`` cells in d dimensions.

    ``beta`` the viscosity ratio (> 0, or 0: the elastic case, Hertz alone,
    whose stresses are f(phi) at the nodes); ``unloading`` None for Kelvin-Voigt,
    else the hysteretic law's ratio u (viscosity u beta while dilating).
    Set ``alpha`` (the injection rate) before calling; ``calls`` counts the
    right-hand sides and ``solves`` the tridiagonal solves."""

    def __init__(self, cells: int, a0: float, beta: float, d: int = 2, unloading=None,
                 stretching: float = STRETCHING):
        if d not in (2, 3):
            raise ValueError("d is 2 (cylindrical) or 3 (spherical)")
        if not beta >= 0 or (beta == 0 and unloading is not None):
            raise ValueError("beta must be positive, or 0 (the elastic case) without unloading")
        m = self.cells = cells
        self.d, self.a0, self.beta, self.alpha = d, a0, float(beta), 0.0
        self.unloading = None if unloading is None else float(unloading)
        self.R = initial_nodes(cells, a0, stretching)
        self.Q = self.R**d
        self.area0 = np.diff(self.Q)  # Q_{i+1} - Q_i: d times the solid volume of cell i
        self.dbeta_area0 = d * self.beta * self.area0
        self.calls = self.solves = 0
        e = np.empty
        self.qs = e(m + 1)
        self.qs[m] = 1.0
        self.dq, self.phi, self.f = e(m), e(m), e(m)
        self.cen = e(m + 1)
        self.k, self.kb, self.dd, self.b, self.w, self.tmp = (e(m) for _ in range(6))
        self.dl, self.du = e(m - 1), e(m - 1)
        self.mm = np.zeros(m + 1)  # m_j, and m_M = 0 (w_M = 0 at the rim)
        self.sig = np.zeros(m + 1)  # sigma_{-1} = 0, then sigma_0 .. sigma_{M-1}
        self.factor = np.ones(m)  # B_i / beta: 1 compacting, u dilating
        self.dilating = np.zeros(m, dtype=bool)

    def initial(self) -> np.ndarray:
        return self.Q[:-1].copy()

    def radius(self, q0):
        return q0 ** (1.0 / self.d)

    def _fields(self, q):
        """phi, f(phi), m and (1 - phi) d beta / dq at q."""
        m, d = self.cells, self.d
        qs, dq, phi, f, k, cen = self.qs, self.dq, self.phi, self.f, self.k, self.cen
        qs[:m] = q
        np.subtract(qs[1:], qs[:-1], out=dq)
        np.divide(self.area0, dq, out=phi)  # 1 - phi
        np.divide(phi, dq, out=k)  # (1 - phi) / dq
        k *= d * self.beta
        np.subtract(1.0, phi, out=phi)
        np.abs(phi, out=f)
        np.sqrt(f, out=f)
        f *= phi  # Hertz: phi |phi|^(1/2)
        cen[0] = q[0]  # the wall, then the cells' volume centres, as r^d
        np.add(qs[1:], qs[:-1], out=cen[1:])
        cen[1:] *= 0.5
        mm, tmp = self.mm[:m], self.tmp
        if d == 2:  # 1 / m_j = int dr / r = ln(c_j / c_{j-1}) = ln(C_j / C_{j-1}) / 2
            np.log(cen, out=cen)
            np.subtract(cen[1:], cen[:-1], out=tmp)
            np.divide(2.0, tmp, out=mm)
        else:  # 1 / m_j = int dr / r^2 = 1 / c_{j-1} - 1 / c_j
            np.cbrt(cen, out=cen)
            np.divide(1.0, cen, out=cen)
            np.subtract(cen[:-1], cen[1:], out=tmp)
            np.divide(1.0, tmp, out=mm)

    def _solve(self):
        """The stresses at the current coefficients and self.factor: one dgtsv."""
        mm, k, dd, dl, du, b = self.mm, self.kb, self.dd, self.dl, self.du, self.b
        if self.unloading is None:
            k = self.k
        else:
            np.multiply(self.k, self.factor, out=k)
        np.add(mm[1:], mm[:-1], out=dd)
        dd *= k
        dd += 1.0
        np.multiply(k[1:], mm[1:-1], out=dl)
        np.negative(dl, out=dl)
        np.multiply(k[:-1], mm[1:-1], out=du)
        np.negative(du, out=du)
        b[:] = self.f
        b[-1] -= k[-1] * self.alpha
        _, _, _, x, info = dgtsv(dl, dd, du, b, 1, 1, 1, 1)
        self.solves += 1
        if info != 0:
            raise np.linalg.LinAlgError(f"dgtsv: info {info}")
        self.sig[1:] = x

    def stresses(self, q) -> np.ndarray:
        """sigma_i at q (after the active set, for the hysteretic law; f(phi_i)
        itself in the elastic case, beta = 0)."""
        self._fields(q)
        if self.beta == 0:
            self.sig[1:] = self.f
            return self.sig[1:]
        self._solve()
        if self.unloading is not None:
            u, sig, f = self.unloading, self.sig[1:], self.f
            # rates within round-off of 0 (|sigma - f| below tol) fit either branch
            tol = 1e-12 * (np.max(np.abs(f)) + abs(self.alpha))
            for _ in range(SWEEPS):
                wrong = np.flatnonzero(np.where(self.dilating, sig < f - tol, sig > f + tol))
                if wrong.size == 0:
                    break
                self.dilating[wrong] = ~self.dilating[wrong]
                self.factor[wrong] = np.where(self.dilating[wrong], u, 1.0)
                self._solve()
            else:
                raise RuntimeError(f"active set: no convergence in {SWEEPS} sweeps")
        return self.sig[1:]

    def __call__(self, t, q):
        self.calls += 1
        if not (q[0] > 0 and np.all(np.isfinite(q))):
            return np.full_like(q, np.nan)  # a trial stage out of the domain: a rejected step
        self.stresses(q)
        w, sig = self.w, self.sig
        np.subtract(sig[1:], sig[:-1], out=w)
        w *= self.mm[:-1]
        w += self.alpha
        w *= self.d
        return w.copy()

    def sparsity(self):
        """The pattern of d(rhs)/dq in the elastic case (beta = 0): dq_j/dt =
        d w_j depends on q_{j-1}, q_j and q_{j+1} only (through sigma_{j-1},
        sigma_j and m_j), so it is tridiagonal; with beta > 0 the stresses
        solve a system that couples every node, and it is dense (None)."""
        if self.beta > 0:
            return None
        from scipy.sparse import diags

        m = self.cells
        return diags([np.ones(m - 1), np.ones(m), np.ones(m - 1)], [-1, 0, 1])

    def rates(self, q) -> np.ndarray:
        """Dphi_i/Dt at q, from the law: (sigma_i - f_i) / B_i (beta > 0)."""
        if self.beta == 0:
            raise ValueError("the elastic case's rates do not follow from its stresses")
        sig = self.stresses(q)
        return (sig - self.f) / (self.beta * self.factor)

    def solid_volume(self, q) -> float:
        """d times integral_a^1 (1 - phi) r^(d-1) dr = sum_i (1 - phi_i) dq_i
        (equal to 1 - a0^d by construction: what a check of it tests is that
        phi and the nodes are consistent, to round-off)."""
        dq = np.diff(np.append(q, 1.0))
        phi = 1 - self.area0 / dq
        return float(np.sum((1 - phi) * dq))


def implicit_options(peer: Peer, method: str) -> dict:
    """What an implicit method is told of a banded Jacobian (the elastic
    case, :meth:`Peer.sparsity`): its pattern for BDF and Radau, which then
    find it by grouped differences, its bands for LSODA; nothing otherwise."""
    pattern = peer.sparsity()
    if pattern is None:
        return {}
    if method in ("BDF", "Radau"):
        return dict(jac_sparsity=pattern)
    return dict(lband=1, uband=1) if method == "LSODA" else {}


def solve(peer: Peer, phases, times, method: str = "DOP853", rtol: float = 1e-6,
          atol: float | None = None):
    """a(t) at ``times`` (T_pe, increasing; a time on a phase's end counts in
    that phase) through ``phases`` [(alpha, duration), ...], phase by phase
    with solve_ivp. Returns (a at times, the final q); peer.calls counts
    the right-hand sides."""
    times = np.asarray(times, dtype=float)
    atol = rtol * 1e-3 if atol is None else atol
    q, start, out, done = peer.initial(), 0.0, np.empty(times.size), 0
    for alpha, duration in phases:
        end = start + duration
        peer.alpha = alpha
        upto = int(np.searchsorted(times, end * (1 + 1e-12), side="right"))
        inside = times[done:upto]
        t_eval = inside if inside.size and inside[-1] == end else np.append(inside, end)
        t_eval = np.clip(t_eval, start, end)
        sol = solve_ivp(peer, (start, end), q, method=method, rtol=rtol, atol=atol, t_eval=t_eval,
                        **implicit_options(peer, method))
        if not sol.success:
            raise RuntimeError(f"{method}: {sol.message}")
        if not np.all(np.isfinite(sol.y[:, -1])):  # LSODA can step onto a state out of the domain
            raise RuntimeError(f"{method}: a state that is not finite at t = {end:g}")
        out[done:upto] = peer.radius(sol.y[0, :inside.size])
        q, start, done = sol.y[:, -1], end, upto
    return out, q


def _check():
    """Steady state against the semi-analytic a_ss (computed here by its own
    quadrature: a^d = a0^d + d I(a), I(a) = int_a^1 s^(d-1) [-sigma_ss(s)]^(2/3) ds,
    sigma_ss = -alpha ln(s/a) for d = 2, -alpha (1/a - 1/s) for d = 3),
    solid volume, and the active set's rtol convergence."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    def a_ss(alpha, a0, d):
        def mismatch(a):
            load = (lambda s: np.log(s / a)) if d == 2 else (lambda s: 1 / a - 1 / s)
            integral = quad(lambda s: s ** (d - 1) * (alpha * load(s)) ** (2 / 3), a, 1,
                            epsabs=1e-15, epsrel=1e-13, limit=200)[0]
            return a**d - a0**d - d * integral
        return brentq(mismatch, a0, 1 - 1e-12, xtol=1e-15)

    for d, alpha, a0, u in ((2, 0.004, 1.25 / 105.25, None), (3, 0.0118, 0.05, None),
                            (2, 0.004, 1.25 / 105.25, 0.2)):
        exact = a_ss(alpha, a0, d)
        for cells in (200, 400, 800):
            peer = Peer(cells, a0, 5.0, d, u)
            a, q = solve(peer, [(alpha, 3000.0)], [3000.0], "DOP853", 1e-9)
            law = "" if u is None else f", hysteretic u = {u}"
            print(f"d = {d}{law}, M = {cells}: a(3000 T_pe) = {a[0]:.10f}, a_ss = {exact:.10f}, "
                  f"rel. diff {a[0] / exact - 1:.2e}; solid volume error "
                  f"{peer.solid_volume(q) / (1 - a0**d) - 1:.1e}")
    a0 = 1.25 / 105.25
    phases = [(0.004, 90.0), (0.0, 180.0)]
    times = np.arange(1.0, 270.0 + 1e-9, 1.0)
    previous = None
    for rtol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11):
        peer = Peer(400, a0, 5.0, 2, unloading=0.2)
        a, q = solve(peer, phases, times, "DOP853", rtol)
        change = ("" if previous is None else
                  f", max change from the last {np.max(np.abs(a / previous - 1)):.1e}")
        print(f"hysteretic u = 0.2, M = 400, DOP853 rtol {rtol:.0e}: a(270) = {a[-1]:.12f}, "
              f"{peer.calls} calls, {peer.solves / peer.calls:.3f} solves per call{change}")
        previous = a


if __name__ == "__main__":
    import sys

    if "--check" in sys.argv:
        _check()
