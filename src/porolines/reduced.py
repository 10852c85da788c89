"""The model with the stresses eliminated, for laws whose viscous stress is
linear in the rate: an ODE z' = F(z) in z = (x_1 .. x_N, A).

At a given state (porosity volumes x and area A) the material rate is
affine in the stresses, rate = R sigma + c with R tridiagonal
(:meth:`Discretisation.rate_coupling`), and the law is sigma = f(phi) +
B(phi) rate. So the stresses solve one tridiagonal linear system,

    (I - diag(B) R) sigma = f(phi) + B c,

and the rates of x and A follow from the same cell balances and wall
condition as in the DAE (:meth:`Discretisation.volume_rates`,
:meth:`Discretisation.area_rate`): this is the same semi-discretisation,
not another one. With beta > 0 the reduced system is not stiff (its
spectral radius is about 0.2 / T_pe at N = 400 for q16), which is what an
explicit integrator needs (:mod:`porolines.explicit`).
"""

import numpy as np
from scipy.linalg.lapack import dgtsv

from .errors import LawError
from .residual import Discretisation


class ReducedModel:
    """The ODE of a discretisation whose law is linear in the rate.

    ``calls`` counts the right-hand side's evaluations."""

    def __init__(self, disc: Discretisation):
        if not (disc.law.rate_dependent and disc.law.linear_in_rate):
            raise ValueError(f"law '{disc.law.name}' has no viscosity linear in the rate")
        self.disc = disc
        self.calls = 0
        self._zero = np.zeros(disc.size)  # y' for one state's geometry
        self._last = None  # (key, y, y') of the last solve

    @property
    def size(self) -> int:
        return self.disc.grid.cells + 1

    @staticmethod
    def z_of(y: np.ndarray) -> np.ndarray:
        """The ODE's unknowns (x, A) of a DAE state y, shape (N + 1,)."""
        return np.append(y[0:-1:2], y[-1])

    def solve(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The DAE state y (2N + 1,) of z, its stresses solved for, and its
        rates y' (the cells' and the area's; the stresses' rates are left 0).
        The last one is kept: an integrator asks for the state where its
        last stage left it (DOP853's last stage is its step's end); it is
        kept for the same z, rate, pressure and branches only."""
        key = self._key(z)
        if self._last is not None and self._same(self._last[0], key):
            return self._last[1], self._last[2]
        y, yp = self.solve_all(z)
        self._last = key, y, yp
        return y, yp

    def solve_all(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`solve` for states z of shape (..., N + 1), one or a batch:
        y and y', shapes (..., 2N + 1). The stresses of a batch of K states
        are solved for by one tridiagonal solve of K N unknowns, the systems
        of the states its blocks, coupled by zeros: for finite values
        LAPACK's pivoting never crosses a zero, so each state's stresses are
        those of its own solve. Not cached."""
        d = self.disc
        y = np.zeros((*z.shape[:-1], d.size))
        y[..., 0:-1:2], y[..., -1] = z[..., :-1], z[..., -1]
        f = d.state(y, self._zero if z.ndim == 1 else np.zeros_like(y))  # the rates at sigma = 0
        rm, c = d.stencil(f)
        elastic = d._checked(d.law.elastic, f.phi)
        if d.branch is None:
            viscosity = d._checked(d.law.viscosity, f.phi)
        else:
            viscosity = d._checked(d.law.viscosity, f.phi, branch=d.branch)
        # (I - B R) sigma = f + B rate(sigma = 0), R = c (diff of rm Delta sigma)
        bc = viscosity * c
        diagonal = 1 + bc * (rm[..., 1:] + rm[..., :-1])
        upper, lower = -bc[..., :-1] * rm[..., 1:-1], -bc[..., 1:] * rm[..., 1:-1]
        if z.ndim > 1:  # the blocks of one system, a zero between them
            zero = np.zeros((*z.shape[:-1], 1))
            upper, lower = (np.concatenate([b, zero], axis=-1).ravel()[:-1] for b in (upper, lower))
        *_, sigma, info = dgtsv(lower, diagonal.ravel(), upper,
                                (elastic + viscosity * d.material_rate(f)).ravel())
        if info != 0:
            raise LawError(f"law '{d.law.name}' ({d.law.origin}): the stresses cannot be "
                           "solved for here (a singular system)")
        sigma = sigma.reshape(f.phi.shape)
        y[..., 1:-1:2] = sigma
        jump = sigma.copy()
        jump[..., 1:] -= sigma[..., :-1]  # sigma_j - sigma_{j-1}, sigma_{-1} = 0
        f.alpha = d.alpha if d.pressure is None else rm[..., -1] * (d.pressure + sigma[..., -1])
        alpha = f.alpha if z.ndim == 1 else np.asarray(f.alpha)[..., None]
        f.rv[..., :-1] = alpha + rm[..., :-1] * jump
        f.rv[..., -1] = 0.0
        f.sigma = sigma
        yp = np.zeros_like(y)
        wall_speed = f.rv[..., 0] / d.geometry.area_factor(f.a)  # a' = v_s(a)
        yp[..., 0:-1:2] = d.volume_rates(f, wall_speed)
        yp[..., -1] = d.area_rate(f)
        return y, yp

    def _key(self, z: np.ndarray) -> tuple:
        """What the state of z depends on: z, and the discretisation's rate,
        pressure and branches (a phase or a switch changes them)."""
        d = self.disc
        alpha = None if d.pressure is not None else d.alpha  # NaN under a held pressure
        return (z.copy(), alpha, d.pressure, None if d.branch is None else d.branch.copy())

    @staticmethod
    def _same(a: tuple, b: tuple) -> bool:
        return (np.array_equal(a[0], b[0]) and a[1] == b[1] and a[2] == b[2]
                and (a[3] is None) == (b[3] is None) and (a[3] is None or np.array_equal(a[3], b[3])))

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        """z' = F(z), shape (N + 1,)."""
        self.calls += 1
        return self.z_of(self.solve(z)[1])
