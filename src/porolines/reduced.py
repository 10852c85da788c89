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
not another one. The arithmetic is compiled (:mod:`porolines.kernel`); the
law is called once per evaluation, with arrays. With beta > 0 the reduced
system is not stiff (its spectral radius is about 0.2 / T_pe at N = 400
for q16), which is what an explicit integrator needs
(:mod:`porolines.explicit`).
"""

import math

import numpy as np

from . import kernel
from .errors import LawError
from .laws import evaluate
from .residual import Discretisation


class ReducedModel:
    """The ODE of a discretisation whose law is linear in the rate.

    ``calls`` counts the right-hand side's evaluations, ``evaluations``
    the states evaluated (a repeated state is answered from the last)."""

    def __init__(self, disc: Discretisation):
        if not (disc.law.rate_dependent and disc.law.linear_in_rate):
            raise ValueError(f"law '{disc.law.name}' has no viscosity linear in the rate")
        self.disc = disc
        self.calls = self.evaluations = 0
        grid = disc.grid
        self._grid = (disc.d, disc.a0, disc._one_minus_xi, disc._inv_wall, disc._inv_dxc,
                      1.0 - grid.centres[-1], disc.v0)
        self._rim_measure = 1 / disc.a0**disc.d  # A at a = 1
        self._uniform = np.ones((1, grid.cells - 1)), np.ones(1)  # k/k0 of one state, constant k
        self._last = None  # (z, rate, pressure, branch, sigma, z', alpha) of the last state

    @property
    def size(self) -> int:
        return self.disc.grid.cells + 1

    @staticmethod
    def z_of(y: np.ndarray) -> np.ndarray:
        """The ODE's unknowns (x, A) of DAE states y (..., 2N + 1), shape (..., N + 1)."""
        z = np.empty((*y.shape[:-1], (y.shape[-1] + 1) // 2))
        z[..., :-1], z[..., -1] = y[..., 0:-1:2], y[..., -1]
        return z

    def derivatives(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stresses (K, N), z' (K, N + 1) and injection rates (K,) of K
        states z (K, N + 1), at the discretisation's current rate or held
        pressure and branches. Raises :class:`LawError` naming the law if
        a law value or a stress is not finite."""
        d = self.disc
        self.evaluations += 1
        z = np.ascontiguousarray(z, dtype=float)
        a, r_f, volumes, phi, phi_face = kernel.porosity(z, d.a0, d.d, d.grid.faces, d.v0,
                                                         d._face_weight)
        elastic, viscosity = self._law(phi)
        if d.permeability is None:
            k_faces, k_rim = self._uniform if z.shape[0] == 1 else (
                np.ones_like(phi_face), np.ones(z.shape[0]))
        else:
            k_faces, k_rim = d.kappa(phi_face, phi)
        pressure = np.nan if d.pressure is None else d.pressure
        alpha = 0.0 if d.pressure is not None else d.alpha
        sigma, zdot, injection, status = kernel.rates(
            a, r_f, volumes, phi, phi_face, elastic, viscosity, k_faces, k_rim, alpha,
            pressure, *self._grid)
        if status != kernel.OK:
            self._raise(phi)
        return sigma, zdot, injection

    def _law(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f(phi) and B(phi), shapes of ``phi`` (K, N): the law called once
        on the K N cells (the branches repeated for each state)."""
        d, law = self.disc, self.disc.law
        flat = phi.reshape(-1)
        branch = () if d.branch is None else (
            d.branch if phi.shape[0] == 1 else
            np.repeat(d.branch[:, None, :], phi.shape[0], axis=1).reshape(d.branch.shape[0], -1),)
        elastic = evaluate(law.elastic, flat, expected=flat.shape)
        viscosity = evaluate(law.viscosity, flat, *branch, expected=flat.shape)
        return (np.asarray(elastic, float).reshape(phi.shape),
                np.asarray(viscosity, float).reshape(phi.shape))

    def _raise(self, phi: np.ndarray):
        """The error of a state whose law values or stresses are not finite:
        the law's own check names the value and the cell; else the system
        was singular."""
        d = self.disc
        d.checked(d.law.elastic, phi)
        d.checked(d.law.viscosity, phi, branch=d.branch)
        raise LawError(f"law '{d.law.name}' ({d.law.origin}): the stresses cannot be "
                       "solved for here (a singular system)")

    def solve_all(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The DAE states y and rates y' (the cells' and the area's; the
        stresses' rates are left 0) of states z, shape (..., N + 1), one or
        a batch: shapes (..., 2N + 1). Each state of a batch is solved as
        it would be alone. Not cached."""
        batch = np.reshape(z, (-1, z.shape[-1]))
        sigma, zdot, _ = self.derivatives(batch)
        return self._dae(batch, sigma, zdot, z.shape[:-1])

    @staticmethod
    def _dae(z, sigma, zdot, shape) -> tuple[np.ndarray, np.ndarray]:
        """y and y' of states z (K, N + 1) with their stresses and rates, shaped (*shape, 2N + 1)."""
        y = np.empty((z.shape[0], 2 * z.shape[1] - 1))
        y[:, 0:-1:2], y[:, 1:-1:2], y[:, -1] = z[:, :-1], sigma, z[:, -1]
        yp = np.zeros_like(y)
        yp[:, 0:-1:2], yp[:, -1] = zdot[:, :-1], zdot[:, -1]
        return y.reshape(*shape, -1), yp.reshape(*shape, -1)

    def solve(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`solve_all` of one state z (N + 1,). The last state
        evaluated is kept (an integrator asks for the state where its last
        stage left it: DOP853's last stage is its step's end), for the
        same z, rate, pressure and branches only."""
        sigma, zdot = self._evaluated(z)
        return self._dae(z[None, :], sigma, zdot, ())

    def _evaluated(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stresses (1, N) and z' (1, N + 1) of one state, from the last
        evaluation if it was of the same z at the same rate, pressure and
        branches (a phase or a switch changes them)."""
        d, last = self.disc, self._last
        if (last is not None and last[2] == d.pressure and last[3] is d.branch
                and (d.pressure is not None or last[1] == d.alpha) and np.array_equal(last[0], z)):
            return last[4], last[5]
        sigma, zdot, _ = self.derivatives(z[None, :])
        self._last = (np.array(z), d.alpha, d.pressure, d.branch, sigma, zdot)
        return sigma, zdot

    def inside(self, z: np.ndarray) -> bool:
        """Whether z (N + 1,) is a state of the model's domain: finite, the
        cavity open (A > 0) and inside the rim (a < 1)."""
        measure = z[-1]
        return 0 < measure < self._rim_measure and math.isfinite(z.sum())

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        """z' = F(z), shape (N + 1,), or NaN outside the domain (:meth:`inside`),
        which makes an adaptive integrator reject its step and try a smaller one.
        The state is kept for :meth:`solve`."""
        self.calls += 1
        if not self.inside(z):
            return np.full_like(z, np.nan)
        sigma, zdot, _ = self.derivatives(z[None, :])
        d = self.disc
        self._last = (np.array(z), d.alpha, d.pressure, d.branch, sigma, zdot)
        return zdot[0]
