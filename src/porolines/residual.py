"""The semi-discrete model: conservative finite volumes on the Landau grid.

Unknowns, interleaved per cell so that the Jacobian is banded apart from one
dense column (``2N + 1`` in all)::

    y[2i]     x_i   = phi_i V_i / V_i(a0)   porosity change volume of cell i,
                                           scaled to be about phi_i
    y[2i + 1] s_i   = sigma_i               effective stress of cell i (algebraic)
    y[2N]     A     = a^2 / a0^2            cavity area, relative to the port

Equations (dimensionless; r in units of b, t in units of T_pe):

- cell i, solid volume S_i = V_i - phi_i V_i:
  dS_i/dt = G_i - G_{i+1}, with G_j = r_j (1 - phi_j)(v_j - w_j) the solid
  flux through face j moving at w_j = a'(1 - xi_j). G_0 = 0 (the wall is a
  material surface) and G_N = 0 (rigid rim).
- stress: sigma_i = law.stress(phi_i, Dphi_i/Dt), with the material rate from
  solid incompressibility, Dphi/Dt = (1 - phi) (1/r) d(r v_s)/dr, taken over
  the cell: (1 - phi_i) (r_{i+1} v_{i+1} - r_i v_i) / V_i.
- wall: dA/dt = 2 a v_0 / a0^2, v_0 = alpha / a + g_0 (kinematic condition).

Every term uses one discrete stress gradient g_j at the faces: g_0 = sigma_0
/ (rho_0 - a) against sigma(a) = 0 at the wall, centred differences inside,
and g_N = -alpha at the rim. Because the unknowns are cell volumes and the
area, the solid volume sum_i S_i = (1 - a^2)/2 - sum_i phi_i V_i is a linear
function of y, and the cell rows sum to its rate exactly: BDF with Newton
keeps it to round-off whatever the Newton tolerance.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .errors import LawError
from .grid import Grid
from .laws import StressLaw


@dataclass
class Fields:
    """Discrete fields of one state; all arrays dimensionless.

    Shapes: ``(N,)`` at cell centres, ``(N + 1,)`` at faces.
    """

    a: float
    da_dt: float
    r_faces: np.ndarray
    r_centres: np.ndarray
    volumes: np.ndarray
    phi: np.ndarray
    sigma: np.ndarray
    gradient: np.ndarray  # d(sigma)/dr at faces
    velocity: np.ndarray  # solid velocity v_s at faces


@dataclass
class Discretisation:
    """The residual F(t, y, y') = 0 of the model on a grid, for one law.

    ``alpha`` (the dimensionless injection rate) is the only parameter that
    changes between phases; set it and restart the integrator.
    """

    grid: Grid
    law: StressLaw
    a0: float
    alpha: float = 0.0
    v0: np.ndarray = field(init=False)

    def __post_init__(self):
        self.v0 = self.grid.volumes(self.a0)

    @property
    def size(self) -> int:
        return 2 * self.grid.cells + 1

    @property
    def algebraic(self) -> np.ndarray:
        """Indices of the algebraic unknowns (the stresses)."""
        return np.arange(1, 2 * self.grid.cells, 2)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """y, y' at rest (phi = 0, a = a0); IDA makes sigma and y' consistent."""
        y = np.zeros(self.size)
        y[-1] = 1.0
        return y, np.zeros(self.size)

    def invariant(self, y: np.ndarray) -> float:
        """Discrete solid volume sum_i (1 - phi_i) V_i, a linear function of y."""
        x, area = y[0:-1:2], y[-1]
        return 0.5 - self.a0**2 * area / 2 - np.dot(self.v0, x)

    def fields(self, y: np.ndarray, yp: np.ndarray) -> Fields:
        """The discrete fields of state (y, y')."""
        a0, xi = self.a0, self.grid.faces
        a = a0 * np.sqrt(y[-1])
        da_dt = a0**2 * yp[-1] / (2 * a)
        r_f, r_c = self.grid.radii(a)
        volumes = (r_f[1:] ** 2 - r_f[:-1] ** 2) / 2
        phi = self.v0 * y[0:-1:2] / volumes
        sigma = y[1:-1:2]
        g = np.empty(xi.size)
        g[0] = sigma[0] / (r_c[0] - a)
        g[1:-1] = np.diff(sigma) / np.diff(r_c)
        g[-1] = -self.alpha
        velocity = self.alpha / r_f + g
        velocity[-1] = 0.0
        return Fields(a, da_dt, r_f, r_c, volumes, phi, sigma, g, velocity)

    def residual(self, t, y, yp, res):
        """Fill ``res`` (shape (2N + 1,)) with F(t, y, y'); see the module docstring."""
        f = self.fields(y, yp)
        r_f, r_c, phi = f.r_faces, f.r_centres, f.phi
        w = f.da_dt * (1 - self.grid.faces)
        dvol_dt = r_f[1:] * w[1:] - r_f[:-1] * w[:-1]
        # porosity change at interior faces, interpolated linearly in r
        weight = (r_f[1:-1] - r_c[:-1]) / (r_c[1:] - r_c[:-1])
        phi_face = phi[:-1] + weight * (phi[1:] - phi[:-1])
        flux = np.zeros_like(r_f)
        flux[1:-1] = r_f[1:-1] * (1 - phi_face) * (f.velocity[1:-1] - w[1:-1])
        dc_dt = self.v0 * yp[0:-1:2]
        res[0:-1:2] = (dc_dt - dvol_dt + flux[:-1] - flux[1:]) / self.v0

        rv = r_f * f.velocity
        rate = (1 - phi) * (rv[1:] - rv[:-1]) / f.volumes
        res[1:-1:2] = f.sigma - self._stress(phi, rate)
        res[-1] = yp[-1] - 2 * f.a * f.velocity[0] / self.a0**2

    def _stress(self, phi, rate):
        """The law's stress, checked for shape and finiteness."""
        sigma = self.law.stress(phi, rate)
        if np.shape(sigma) != phi.shape:
            raise LawError(
                f"law '{self.law.name}' returned stress of shape {np.shape(sigma)}, "
                f"expected {phi.shape}"
            )
        if not np.all(np.isfinite(sigma)):
            bad = int(np.flatnonzero(~np.isfinite(sigma))[0])
            raise LawError(
                f"law '{self.law.name}' returned {sigma[bad]} in cell {bad} "
                f"(phi = {phi[bad]:.6g}, Dphi/Dt = {rate[bad]:.6g})"
            )
        return sigma

    def sparsity(self) -> sp.csc_matrix:
        """Exact Jacobian pattern: band -2..+3 around the diagonal, the area
        column, and the wall row (sigma_0 and A)."""
        n, last = self.size, self.size - 1
        rows, cols = [], []
        for offset in range(-2, 4):
            k = np.arange(max(0, -offset), min(last, last - offset))
            rows.append(k)
            cols.append(k + offset)
        rows += [np.arange(n), np.array([last])]
        cols += [np.full(n, last), np.array([1])]
        data = np.ones(sum(r.size for r in rows))
        pattern = sp.coo_matrix((data, (np.concatenate(rows), np.concatenate(cols))), (n, n))
        pattern = pattern.tocsc()
        pattern.data[:] = 1.0
        pattern.sort_indices()
        return pattern

    def column_groups(self) -> np.ndarray:
        """Colour of each column for grouped difference quotients: columns of
        one colour share no row. Banded columns 6 apart never do; the area
        column (dense) gets a colour of its own."""
        groups = np.arange(self.size) % 6
        groups[-1] = 6
        return groups
