"""The model with the stresses eliminated, for laws whose viscous stress is
linear in the rate: an ODE z' = F(z) in z = (x_1 .. x_N, A).

At a given state (porosity volumes x and area A) the material rate is
affine in the stresses, rate = R sigma + c with R tridiagonal
(:meth:`Discretisation.rate_coupling`), and the law is sigma = f(phi) +
B(phi) rate. So the stresses solve one tridiagonal linear system,

    (I - diag(B) R) sigma = f(phi) + B c,

and the rates of x and A follow from the same cell balances and wall
condition as in the DAE (:func:`porolines.kernel.volume_rates`,
:meth:`Discretisation.area_rate`): this is the same semi-discretisation,
not another one. The arithmetic is compiled (:mod:`porolines.kernel`); the
law is called once per evaluation, with arrays. With beta > 0 the reduced
system is not stiff (its spectral radius is about 0.2 / T_pe at N = 400
for q16), which is what an explicit integrator needs
(:mod:`porolines.explicit`).
"""

import numpy as np

from . import kernel
from .errors import LawError, PorolinesError
from .laws import evaluate
from .residual import Discretisation, law_arguments

class ReducedModel:
    """The ODE of a discretisation whose law is linear in the rate.

    ``calls`` counts the right-hand side's evaluations, ``evaluations``
    the kernel's (one per state or batch of states; a repeated state is
    answered from the last)."""

    def __init__(self, disc: Discretisation):
        if not (disc.law.rate_dependent and disc.law.linear_in_rate):
            raise ValueError(f"law '{disc.law.name}' has no viscosity linear in the rate")
        self.disc = disc
        self.calls = self.evaluations = 0
        g = self._constants = disc.constants
        self._grid = (g.wall, disc.d, disc.a0, g.one_minus_xi, g.centres, g.spacings, g.v0)
        self._one = _Arrays(1, disc.grid.cells + 1)  # the work arrays of one state
        # (z, what is held, branches, sigma, z') of the last state; branches are
        # compared by identity: every change of them assigns a new array
        self._last = None

    @property
    def size(self) -> int:
        return self.disc.grid.cells + 1

    @staticmethod
    def z_of(y: np.ndarray) -> np.ndarray:
        """The ODE's unknowns (x, A) of DAE states y (..., 2N + 1), shape (..., N + 1)."""
        z = np.empty((*y.shape[:-1], (y.shape[-1] + 1) // 2))
        z[..., :-1], z[..., -1] = y[..., 0:-1:2], y[..., -1]
        return z

    def derivatives(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The stresses (K, N), z' (K, N + 1) and injection rates (K,) of K
        states z (K, N + 1), at the discretisation's current rate or held
        pressure and branches; None if a state is outside the model's
        domain (:func:`porolines.kernel.porosity`). For one state the
        arrays are the model's own, overwritten by the next call. Raises
        :class:`LawError` naming the law if a law value or a stress is not
        finite."""
        d = self.disc
        self.evaluations += 1
        z = np.ascontiguousarray(z, dtype=float)
        w = self._one if z.shape[0] == 1 else _Arrays(*z.shape)
        g = self._constants
        if kernel.porosity(z, d.a0, d.d, g.faces, g.v0, g.face_weight,
                           w.a, w.r_f, w.volumes, w.phi, w.phi_face) != kernel.OK:
            return None
        elastic, viscosity = self._law(w.phi)
        k_faces, k_rim = (w.k_faces, w.k_rim) if d.permeability is None else \
            d.kappa(w.phi_face, w.phi)
        if kernel.rates(w.a, w.r_f, w.volumes, w.phi, w.phi_face, elastic, viscosity, k_faces,
                        k_rim, *d.kernel_held, *self._grid,
                        w.sigma, w.zdot, w.injection, w.scratch) != kernel.OK:
            self._raise(w.phi)
        return w.sigma, w.zdot, w.injection

    def _law(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f(phi) and B(phi), shapes of ``phi`` (K, N): the law called once
        on the K N cells (the branches repeated for each state)."""
        d, law = self.disc, self.disc.law
        args = law_arguments(phi, branch=d.branch)
        elastic = evaluate(law.elastic, args[0], expected=args[0].shape)
        viscosity = evaluate(law.viscosity, *args, expected=args[0].shape)
        return (np.asarray(elastic, float).reshape(phi.shape),
                np.asarray(viscosity, float).reshape(phi.shape))

    def _raise(self, phi: np.ndarray):
        """The error of a state whose law values or stresses are not finite,
        or whose viscosity is negative: the law's own check names the value
        and the cell; else the system was singular."""
        d = self.disc
        d.checked(d.law.elastic, phi)
        viscosity = d.checked(d.law.viscosity, phi, branch=d.branch)
        if viscosity.min() < 0:
            k, i = np.unravel_index(int(np.argmin(viscosity)), viscosity.shape)
            raise LawError(f"law '{d.law.name}' ({d.law.origin}) returned viscosity = "
                           f"{viscosity[k, i]:.6g} < 0 in cell {i} for phi = {phi[k, i]:.6g}: "
                           "a viscosity is never negative")
        raise LawError(f"law '{d.law.name}' ({d.law.origin}): the stresses cannot be "
                       "solved for here (a singular system)")

    def solve_all(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The DAE states y and rates y' (the cells' and the area's; the
        stresses' rates are left 0) of states z, shape (..., N + 1), one or
        a batch: shapes (..., 2N + 1). Each state of a batch is solved as
        it would be alone. Not cached."""
        batch = np.reshape(z, (-1, z.shape[-1]))
        return self._dae(batch, *self._derived(batch)[:2], z.shape[:-1])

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
        if (last is not None and last[1] == d.held_key and last[2] is d.branch
                and np.array_equal(last[0], z)):
            return last[3], last[4]
        return self._remember(z, *self._derived(z[None, :])[:2])

    def _remember(self, z: np.ndarray, sigma: np.ndarray, zdot: np.ndarray):
        """Keep one state's stresses (1, N) and z' (1, N + 1), copied, with
        what they depend on (:meth:`_evaluated`); return the copies."""
        d = self.disc
        self._last = (np.array(z), d.held_key, d.branch, sigma.copy(), zdot.copy())
        return self._last[3], self._last[4]

    def _derived(self, z: np.ndarray):
        """:meth:`derivatives`, or an error for a state outside the domain."""
        found = self.derivatives(z)
        if found is None:
            raise PorolinesError("a state outside the model's domain (not finite, the "
                                 "cavity closed or at the rim)")
        return found

    def __call__(self, t: float, z: np.ndarray) -> np.ndarray:
        """z' = F(z), shape (N + 1,), or NaN outside the domain (not finite,
        the cavity closed or at the rim),
        which makes an adaptive integrator reject its step and try a smaller one.
        The state is kept for :meth:`solve`."""
        self.calls += 1
        found = self.derivatives(z[None, :])
        if found is None:
            return np.full_like(z, np.nan)
        return self._remember(z, *found[:2])[1][0]


class _Arrays:
    """The work arrays of the kernels for K states of N cells (shapes as
    :func:`porolines.kernel.porosity` and :func:`porolines.kernel.rates` fill
    them); k/k0 ones, for a constant permeability."""

    def __init__(self, states: int, size: int):
        n = size - 1
        self.a, self.injection = np.empty(states), np.empty(states)
        self.r_f, self.zdot = np.empty((states, n + 1)), np.empty((states, n + 1))
        self.volumes, self.phi, self.sigma = (np.empty((states, n)) for _ in range(3))
        self.phi_face = np.empty((states, n - 1))
        self.k_faces, self.k_rim = np.ones((states, n - 1)), np.ones(states)
        self.scratch = np.empty((kernel.SCRATCH, n + 1))
