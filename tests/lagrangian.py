"""An independent solver of the model, for the tests: Lagrangian nodes and an
ODE integrator, nothing shared with porolines' discretisation but the law.

Nodes move with the solid. Node j starts at R_j (R_0 = a0, R_M = 1, graded
as porolines' grid) and sits at r_j(t); the unknowns are q_j = r_j^d for the
nodes 0 .. M-1 (the rim node stays at 1), in d = 1, 2, 3 dimensions (planar,
cylindrical, spherical). Between two nodes the solid keeps its volume, so
the porosity change of cell i is phi_i = 1 - V_i(0) / V_i, V_i = (r_{i+1}^d -
r_i^d) / d, and the solid volume is conserved exactly.

For a Kelvin-Voigt law, sigma = f(phi) + beta Dphi/Dt (beta a number, or a
function of phi for a viscosity that depends on the state) with the material rate
Dphi/Dt = (1 - phi) (1/s) d(s v_s)/dr, s = r^(d-1), and the solid velocity
s v_s = alpha + s d(sigma)/dr (with sigma(a) = 0 at the wall and s v_s = 0
at the rim): the stresses solve one tridiagonal linear system, and
dq_j/dt = d s_j v_j. The stress gradient at a node uses the stresses at the
cells' volume centres, ((r_i^d + r_{i+1}^d) / 2)^(1/d); porolines uses the
centres of its Landau grid instead, so the two agree only as M, N grow.

Under a held injection pressure P the rim is a Dirichlet boundary, sigma(1)
= -P, with s v_s = 0 there still: the rate alpha = m_M (P + sigma_{M-1})
follows from the stress of the last cell, m_M = 1 / (1 - its centre).
"""

from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_banded


def reference_nodes(cells: int, a0: float, stretching: float = 1.5) -> np.ndarray:
    """Initial node radii R_0 = a0 ... R_M = 1, shape (cells + 1,)."""
    return a0 + (1 - a0) * np.linspace(0.0, 1.0, cells + 1) ** stretching


class Nodes(NamedTuple):
    """The discrete fields at node positions q = r^d (nodes 0 .. M-1):
    ``r`` (M + 1,) the node radii, the rim last; ``volumes``, ``phi``,
    ``sigma``, ``elastic`` = f(phi) (M,) per cell; ``m`` (M,) with
    s_j v_j = alpha + m_j (sigma_j - sigma_{j-1}) (sigma_{-1} = 0); ``w``
    (M,) = s_j v_j, the solid flux at the nodes (0 at the rim)."""

    r: np.ndarray
    volumes: np.ndarray
    phi: np.ndarray
    sigma: np.ndarray
    elastic: np.ndarray
    m: np.ndarray
    w: np.ndarray


def nodes_at(q: np.ndarray, initial_area: np.ndarray, elastic, viscosity, alpha: float,
             d: int = 2, pressure: float | None = None) -> Nodes:
    """The fields at node positions q (M,); ``initial_area`` is R_{i+1}^d -
    R_i^d (M,), ``elastic`` is f(phi), ``viscosity`` a number, an array (M,)
    of one per cell, or a function of phi (M,) -> (M,). With ``pressure``
    P held, ``alpha`` is ignored and follows from the stresses."""
    qs = np.append(q, 1.0)
    r = qs ** (1 / d)
    volumes = np.diff(qs) / d
    phi = 1 - initial_area / (d * volumes)
    centres = ((qs[1:] + qs[:-1]) / 2) ** (1 / d)
    spacing = np.concatenate([[centres[0] - r[0]], np.diff(centres)])  # node j to the centre before
    m = r[:-1] ** (d - 1) / spacing
    viscosity = viscosity(phi) if callable(viscosity) else viscosity
    c = viscosity * (1 - phi) / volumes  # sigma_i = f(phi_i) + c_i (r_{i+1} v_{i+1} - r_i v_i)
    bands = np.zeros((3, q.size))
    bands[1] = 1 + c * (np.append(m[1:], 0.0) + m)
    bands[0, 1:] = -c[:-1] * m[1:]
    bands[2, :-1] = -c[1:] * m[1:]
    f = np.array(elastic(phi), dtype=float)
    rhs = f.copy()
    if pressure is None:
        rhs[-1] -= c[-1] * alpha  # r v_s = 0 at the rim
    else:  # alpha = rim (P + sigma_{M-1})
        rim = 1 / (1 - centres[-1])
        bands[1, -1] += c[-1] * rim
        rhs[-1] -= c[-1] * rim * pressure
    sigma = solve_banded((1, 1), bands, rhs)
    if pressure is not None:
        alpha = rim * (pressure + sigma[-1])
    w = alpha + m * np.diff(np.concatenate([[0.0], sigma]))
    return Nodes(r, volumes, phi, sigma, f, m, w)


def node_rates(t: float, q: np.ndarray, initial_area: np.ndarray, elastic, beta, alpha: float,
               d: int = 2, pressure: float | None = None):
    """dq/dt = d s v_s, shape (M,), for node positions q = r^d of nodes 0 ..
    M-1 (see :func:`nodes_at`; ``beta`` the viscosity)."""
    return d * nodes_at(q, initial_area, elastic, beta, alpha, d, pressure).w


def cavity_radius(cells: int, a0: float, elastic, beta, phases, times, d: int = 2) -> np.ndarray:
    """a(t) at ``times`` (increasing, T_pe) through ``phases`` [(alpha,
    duration), ...] in d dimensions, integrated by LSODA at rtol 1e-10; a
    phase ("pressure", P, duration) holds the pressure P instead."""
    nodes = reference_nodes(cells, a0)
    initial_area = np.diff(nodes**d)
    q, start, radii = nodes[:-1] ** d, 0.0, []
    for phase in phases:
        if phase[0] == "pressure":
            (_, pressure, duration), alpha = phase, 0.0
        else:
            (alpha, duration), pressure = phase, None
        end = start + duration
        inside = [t for t in times if start < t <= end]
        sol = solve_ivp(node_rates, (start, end), q, method="LSODA", rtol=1e-10, atol=1e-14,
                        t_eval=sorted(set(inside) | {end}),
                        args=(initial_area, elastic, beta, alpha, d, pressure))
        if not sol.success:
            raise RuntimeError(sol.message)
        radii.extend(sol.y[0, :len(inside)] ** (1 / d))
        q, start = sol.y[:, -1], end
    return np.array(radii)
