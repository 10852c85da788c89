"""The semi-discrete model: conservative finite volumes on the Landau grid.

Unknowns, interleaved per cell so that the Jacobian is banded apart from one
dense column (``2N + 1`` in all)::

    y[2i]     x_i   = phi_i V_i / V_i(a0)   porosity change volume of cell i,
                                           scaled to be about phi_i
    y[2i + 1] s_i   = sigma_i               effective stress of cell i (algebraic)
    y[2N]     A     = (a / a0)^d            cavity measure, relative to the port

in d = 1, 2, 3 dimensions (planar, cylindrical, spherical; see
:mod:`porolines.geometry`), with cell volumes V_i = (r_{i+1}^d - r_i^d) / d
and r^(d-1) written s(r) below.

Equations (dimensionless; r in units of b, t in units of T_pe):

- cell i, solid volume S_i = V_i - phi_i V_i:
  dS_i/dt = G_i - G_{i+1}, with G_j = s(r_j) (1 - phi_j)(v_j - w_j) the solid
  flux through face j moving at w_j = a'(1 - xi_j). G_0 = 0 (the wall is a
  material surface) and G_N = 0 (rigid rim).
- stress: sigma_i = law.stress(phi_i, Dphi_i/Dt), with the material rate from
  solid incompressibility, Dphi/Dt = (1 - phi) (1/s) d(s v_s)/dr, taken over
  the cell: (1 - phi_i) (s_{i+1} v_{i+1} - s_i v_i) / V_i.
- wall: dA/dt = d s(a) v_0 / a0^d, v_0 = alpha / s(a) + g_0 (kinematic condition).
- injection: at a given rate alpha, or at a given pressure P = p(a) - p(b)
  = -sigma(b) (units of K; sigma(a) = 0 and dp/dr = d(sigma)/dr), which
  makes alpha a function of the state: the rim's stress, extrapolated from
  the last cell with the rim's flux -alpha/(k/k0) (below), must be -P (the
  rule by which every run reports its injection pressure), so
  alpha = (k/k0) c_N (P + sigma_{N-1}).

- a piston at the wall instead of the fluid cavity (MODEL.md, Mechanical
  driving): the solid moves with it, v_s(a) = a'. An impermeable piston
  lets no fluid through, so the relative Darcy flux vanishes there, g_0 =
  0, and alpha = s(a) a' is the volume it sweeps; a drained one (a porous
  platen) has p(a) = 0, so sigma(a) = -P. The load P on the piston is
  -sigma(b), as the injection pressure is, so a held load is held as a
  held pressure is; a held wall velocity V makes alpha = s(a) V
  (impermeable), or (drained) P the function of the state at which the
  wall moves at V.

Every term uses one discrete stress gradient g_j at the faces, through the
flux s_j g_j = c_j (sigma_j - sigma_{j-1}) between the centres rho_{j-1}
and rho_j on either side of face j, with the conductance c_j = 1 /
integral dr / s(r) between them (:func:`porolines.kernel.conductance`): exact
where that flux is uniform, as it is in a steady state, whose stresses at
the centres are then exact (against 1 / c_j = (rho_j - rho_{j-1}) / s_j,
this cuts the grid's error constant of the cavity radius 1.8-3.7x on the
benchmarks' cases, each at its best stretching). At the wall the centre before is r = a, with the
wall's stress sigma(a) (0 at a fluid cavity, -P at a drained piston; c_0 =
0 at an impermeable one); at the rim (k/k0) g_N = -alpha, and the rim's
stress is sigma_{N-1} - alpha / ((k/k0) c_N), c_N from rho_{N-1} to 1.
Because the unknowns are cell volumes and the
area, the solid volume sum_i S_i = (1 - a^d)/d - sum_i phi_i V_i is a linear
function of y, and the cell rows sum to its rate exactly: BDF with Newton
keeps it to round-off whatever the Newton tolerance.
"""

import ctypes
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.linalg import solve_banded

from .errors import LawError
from .geometry import CYLINDRICAL, Geometry
from .grid import Grid
from .laws import PermeabilityLaw, StressLaw, evaluate


def law_arguments(phi: np.ndarray, *more: np.ndarray, branch: np.ndarray | None = None) -> list:
    """The arguments a law's method gets for cells ``phi`` of one state or a
    batch (..., N) and ``more`` arrays of their shape: all flattened, since a
    law always sees 1-D arrays of cell values, then ``branch`` (switches, N)
    if given, repeated for every state of a batch."""
    args = [phi.ravel(), *(m.ravel() for m in more)]
    if branch is not None and phi.ndim > 1:  # the same branches for every state
        args.append(np.broadcast_to(branch[:, None, :], (branch.shape[0], *phi.shape))
                    .reshape(branch.shape[0], -1))
    elif branch is not None:
        args.append(branch)
    return args


@dataclass
class State:
    """The discrete fields of a state (y, y'), all dimensionless, with any
    leading batch dimensions of y: shapes (...,) for scalars, (..., N) at
    cell centres, (..., N + 1) at faces and (..., N - 1) at interior faces."""

    a: np.ndarray  # cavity radius
    da_dt: np.ndarray
    r_faces: np.ndarray
    rv: np.ndarray  # r^(d-1) v_s at the faces: the solid flux per unit porosity; 0 at the rim
    volumes: np.ndarray  # cell volumes (r_{i+1}^d - r_i^d) / d
    phi: np.ndarray
    sigma: np.ndarray
    phi_face: np.ndarray  # phi at the interior faces
    gradient: np.ndarray  # d(sigma)/dr at the faces
    conductances: np.ndarray  # c_j of the faces j < N, (..., N) (the wall's 0 at an impermeable piston)
    dx_dt: np.ndarray  # the cells' volume rates from their balances, (..., N)
    rate: np.ndarray  # the material rate Dphi/Dt over each cell, (..., N)
    xi_centres: np.ndarray  # of the grid, (N,)
    geometry: Geometry = CYLINDRICAL
    alpha: np.ndarray | float = 0.0  # the injection rate

    @property
    def r_centres(self) -> np.ndarray:
        return self.a[..., None] + (1 - self.a[..., None]) * self.xi_centres

    @property
    def velocity(self) -> np.ndarray:
        """The solid velocity v_s at the faces."""
        return self.rv / self.geometry.area_factor(self.r_faces)


def rim_conductance(geometry: Geometry, a, xi_last: float):
    """The conductance from the last cell's centre, at xi = ``xi_last``, to
    the rim r = 1 (:meth:`porolines.geometry.Geometry.conductance`), for
    cavity radii a, shape (...,): the one rule of the rim's stress, for the
    model (:meth:`Kinematics.rim_conductance`) and the injection pressure
    it reports (:func:`porolines.outputs.rim_stress`)."""
    a = np.asarray(a, dtype=float)
    return geometry.conductance(a + (1 - a) * xi_last, (1 - a) * (1 - xi_last))


def _plain(size: int, y, *others) -> bool:
    """Whether y and ``others`` are all float64, C-contiguous and of one
    state or a batch (K, ``size``) of one shape: what the compiled
    residual's code takes as it is (it reads its arguments' memory as
    that, unchecked)."""
    if not (1 <= y.ndim <= 2 and y.shape[-1] == size and y.dtype == np.float64
            and y.flags.c_contiguous):
        return False
    for x in others:
        if not (x.shape == y.shape and x.dtype == np.float64 and x.flags.c_contiguous):
            return False
    return True


WALLS = (None, "impermeable", "drained")  # the kernels' code of each wall (Kinematics.piston)
KEPT_BATCH = 64  # the arrays of batches up to this many states are kept, made once


class GridConstants(NamedTuple):
    """What the compiled kernels (:mod:`porolines.kernel`) take of a grid,
    all independent of the state: the faces xi_j (N + 1,), the cell volumes
    at a0 (N,), the weights that interpolate centres to interior faces
    (N - 1,), 1 - xi_j (N + 1,), the centres xc_i (N,), their spacings
    xc_{i+1} - xc_i (N - 1,) and the wall's code (:data:`WALLS`)."""

    faces: np.ndarray
    v0: np.ndarray
    face_weight: np.ndarray
    one_minus_xi: np.ndarray
    centres: np.ndarray
    spacings: np.ndarray
    wall: int


class CompiledResidual(NamedTuple):
    """IDA's residual compiled whole (:meth:`Discretisation.compile_residual`):
    the compiled code of :func:`porolines.kernel.dae_residual` and
    :func:`porolines.kernel.dae_stress_band_at`; the grid's constants; the
    kernels' constants; their work arrays by batch size; where the held
    values (alpha, P, V) start in the constants; the status that says all
    went well; the law's kernels as dae_residual takes them (their params
    one after the other, their sizes, the addresses of their code)."""

    residual: object
    band: object
    grid: np.ndarray
    constants: np.ndarray
    works: dict
    held: int
    ok: int
    params: np.ndarray
    sizes: np.ndarray
    laws: np.ndarray


class NativeResidual:
    """The context of IDA's native residual for a discretisation whose
    residual is compiled whole (:func:`porolines.kernel.dae_native_residual`):
    an int64 array of the addresses and sizes it reads (``context``, handed
    to IDA as its user data), and the arrays behind them, kept here. IDA
    gives it the address of the Python residual to fall back on
    (:meth:`fall_back_on`); :meth:`refresh` writes what the phase holds,
    the law's branches and the end events' parameters, before every
    (re)start. Its root function, :attr:`events_address`
    (:func:`porolines.kernel.dae_native_events`), serves a run whose events
    are the end events alone."""

    def __init__(self, disc: "Discretisation"):
        from . import kernel

        compiled = disc._compiled
        self.disc, self.address = disc, kernel.dae_native_residual_address()
        # the compiled residual's own buffer and branch table for one state, and
        # its constants, which Discretisation.compiled_inputs fills (refresh)
        self.work, self.table = disc.compiled_inputs(1)
        self.compiled = compiled  # its arrays, whose addresses the context holds
        self.time, self.events = np.zeros(1), np.zeros(kernel.EVENT_PARAMETERS)
        c = self.context = np.zeros(kernel.NATIVE_SLOTS, np.int64)
        c[kernel.NATIVE_CELLS], c[kernel.NATIVE_SWITCHES] = disc.grid.cells, self.table.shape[0]
        c[kernel.NATIVE_WORK_SIZE] = self.work.size
        for slot, array in ((kernel.NATIVE_CONSTANTS, compiled.constants),
                            (kernel.NATIVE_GRID, compiled.grid), (kernel.NATIVE_WORK, self.work),
                            (kernel.NATIVE_LAWS, compiled.laws),
                            (kernel.NATIVE_PARAMS, compiled.params),
                            (kernel.NATIVE_PARAMS_SIZES, compiled.sizes),
                            (kernel.NATIVE_BRANCH, self.table), (kernel.NATIVE_TIME, self.time),
                            (kernel.NATIVE_EVENTS, self.events)):
            c[slot] = array.ctypes.data
        # where IDA's root function asks Python for the signals that came
        c[kernel.NATIVE_SIGNALS] = ctypes.cast(ctypes.pythonapi.PyErr_CheckSignals,
                                               ctypes.c_void_p).value
        self._calls = kernel.NATIVE_CALLS
        self.events_address = kernel.dae_native_events_address()
        self.jacobian = None  # the native Jacobian, where one joins (porolines.jacobian)

    def fall_back_on(self, array_pointer: int, residual: int) -> None:
        """The addresses of SUNDIALS' ``N_VGetArrayPointer`` and of IDA's
        residual in Python (an ``IDAResFn``), called where the native one
        declines."""
        from . import kernel

        self.context[kernel.NATIVE_ARRAY_POINTER] = array_pointer
        self.context[kernel.NATIVE_FALLBACK] = residual

    def refresh(self, events: np.ndarray) -> None:
        """What the phase holds (alpha, P, V), the law's branches and the end
        events' parameters (``events``, :meth:`porolines.phases.Events.parameters`),
        into the context's arrays: all change only where IDA restarts."""
        self.events[:] = events
        self.disc.compiled_inputs(1)  # what is held, and the branches, into this state's
        if self.jacobian is not None:
            self.jacobian.refresh()

    def calls(self) -> int:
        """The native code's residuals so far: the native residual's calls
        and the states of the native Jacobian's batches (not those they fell
        back on)."""
        return int(self.context[self._calls])


class Kinematics:
    """The Landau-mapped grid of cells for a port radius a0 in a geometry,
    and what a state (y, y') means on it, without any law: the one place
    that turns the unknowns into radii, volumes, porosity and the discrete
    stress gradient. The solver's :class:`Discretisation` and the readers
    of result files both use it. ``piston``: None for the fluid cavity,
    "impermeable" or "drained" for a piston at the wall (its boundary
    condition: the module docstring)."""

    def __init__(self, grid: Grid, a0: float, geometry: Geometry = CYLINDRICAL,
                 piston: str | None = None):
        if piston not in (None, "impermeable", "drained"):
            raise ValueError(f"no piston '{piston}' (impermeable or drained)")
        self.grid, self.a0, self.geometry, self.piston = grid, a0, geometry, piston
        self.d = geometry.dimension
        xi, xc = grid.faces, grid.centres
        self.v0 = grid.volumes(a0, geometry)
        self._one_minus_xi = 1 - xi
        self._spacings = np.diff(xc)  # of the centres, in xi: (1 - a) times it in r
        # linear interpolation weights from centres to interior faces (independent of a)
        self._face_weight = (xi[1:-1] - xc[:-1]) / self._spacings
        self._constants = self.constants
        self._unit = {}  # k/k0 = 1, by batch size (:meth:`_ones`)

    @property
    def constants(self) -> GridConstants:
        """The grid's constants as the compiled kernels take them."""
        return GridConstants(self.grid.faces, self.v0, self._face_weight, self._one_minus_xi,
                             self.grid.centres, self._spacings, WALLS.index(self.piston))

    @property
    def size(self) -> int:
        return 2 * self.grid.cells + 1

    def state_at(self, y: np.ndarray, yp: np.ndarray, alpha: float, kappa=None) -> State:
        """Geometry, porosity and the one discrete stress gradient of (y, y')
        at injection rate alpha, shapes (..., 2N + 1) (batches allowed),
        with the fluxes and the rates they give (the cells' balances, the
        material rates): the compiled kernels :func:`porolines.kernel.dae_geometry`
        and :func:`porolines.kernel.dae_fluxes`, the equations of the
        module docstring. ``kappa(phi_face, phi)`` gives k/k0 at the
        interior faces and in the last cell, shapes (K, N - 1) and (K,) for
        K states; None for constant k. ``alpha`` is a number, or an array
        of the batch shape (...,)."""
        from . import kernel  # numba: only where states are evaluated, not to check a case

        shape, n = y.shape[:-1], self.grid.cells
        flat = np.ascontiguousarray(y, dtype=float).reshape(-1, y.shape[-1])
        k = flat.shape[0]
        g = self._constants
        a, da_dt = np.empty(k), np.empty(k)
        r_f, rv, gradient = np.empty((k, n + 1)), np.empty((k, n + 1)), np.empty((k, n + 1))
        volumes, phi, conductances, dx_dt, rate = (np.empty((k, n)) for _ in range(5))
        phi_face = np.empty((k, n - 1))
        kernel.dae_geometry(flat, self.a0, self.d, g.faces, g.v0, g.face_weight, a, r_f,
                            volumes, phi, phi_face)
        if kappa is None:
            k_faces, k_rim = self._ones(k)
        else:  # kappa may give them in the batch's shape, (..., N - 1) and (...,)
            at_faces, at_rim = kappa(phi_face, phi)
            k_faces = np.ascontiguousarray(np.broadcast_to(
                np.reshape(at_faces, (-1, n - 1)), (k, n - 1)), dtype=float)
            k_rim = np.ascontiguousarray(np.broadcast_to(np.ravel(at_rim), (k,)), dtype=float)
        rates = (np.full(k, float(alpha)) if np.ndim(alpha) == 0
                 else np.broadcast_to(np.asarray(alpha, dtype=float), shape).reshape(k))
        area_rate = np.broadcast_to(np.asarray(yp, dtype=float)[..., -1], shape).reshape(k)
        kernel.dae_fluxes(flat, area_rate, rates, k_faces, k_rim, self.a0, self.d, g.wall,
                          g.one_minus_xi, g.centres, g.spacings, g.v0, a, r_f, volumes, phi,
                          phi_face, da_dt, conductances, gradient, rv, dx_dt, rate,
                          np.empty(n + 1))
        fields = [a, da_dt, r_f, rv, volumes, phi, phi_face, gradient, conductances, dx_dt, rate]
        if shape == ():  # one state: its own shapes
            fields = [x[0] for x in fields]
        elif len(shape) > 1:
            fields = [x.reshape(shape + x.shape[1:]) for x in fields]
        a, da_dt, r_f, rv, volumes, phi, phi_face, gradient, conductances, dx_dt, rate = fields
        return State(a, da_dt, r_f, rv, volumes, phi, y[..., 1:-1:2], phi_face, gradient,
                     conductances, dx_dt, rate, self.grid.centres, self.geometry, alpha)

    def _ones(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """k/k0 = 1 at the interior faces (k, N - 1) and the last cell (k,),
        kept for the small batches a residual and its Jacobian repeat."""
        if k in self._unit:
            return self._unit[k]
        ones = np.ones((k, self.grid.cells - 1)), np.ones(k)
        if k <= KEPT_BATCH:
            self._unit[k] = ones
        return ones

    def wall_conductance(self, a):
        """c_0 of an open wall (a fluid cavity, a drained piston): from r = a
        to the first centre rho_0, for cavity radii a, shape (...,)."""
        a = np.asarray(a, dtype=float)
        return self.geometry.conductance(a, (1 - a) * self.grid.centres[0])

    def rim_conductance(self, a):
        """c_N, the rim's conductance from the last cell's centre rho_{N-1}
        to r = 1 (:func:`rim_conductance`), for cavity radii a, shape (...,)."""
        return rim_conductance(self.geometry, a, self.grid.centres[-1])

    def radius(self, y: np.ndarray) -> np.ndarray:
        """The cavity radius a = a0 A^(1/d) of states y (..., 2N + 1), shape (...,)."""
        measure = y[..., -1]
        if self.d == 2:
            return self.a0 * np.sqrt(measure)
        return self.a0 * measure ** (1 / self.d)

    def radius_rate(self, a, measure_rate):
        """da/dt = a0^d A' / (d a^(d-1)) from A' = dA/dt, shapes (...,)."""
        return self.a0**self.d * measure_rate / (self.d * self.geometry.area_factor(a))


class Discretisation(Kinematics):
    """The residual F(t, y, y') = 0 of the model on a grid, for one law.

    ``alpha`` (the dimensionless injection rate), or ``pressure`` (the
    injection pressure or a piston's load P/K held instead, None
    otherwise), or ``velocity`` (a piston's speed da/dt held, None
    otherwise), and, for a law with kinks, ``branch`` (shape (switches,
    N), bool) change as a run goes on; set them and restart the
    integrator. ``pressure_control``: whether any phase will hold a
    pressure, a load or (at a drained piston) a velocity: the Jacobian's
    pattern then has the last cell's columns dense, since alpha depends on
    them (and the first cell's stress, at a drained piston).
    """

    def __init__(self, grid: Grid, law: StressLaw, a0: float, alpha: float = 0.0,
                 permeability: PermeabilityLaw | None = None, geometry: Geometry = CYLINDRICAL,
                 pressure_control: bool = False, piston: str | None = None):
        super().__init__(grid, a0, geometry, piston)
        self.law, self.pressure_control = law, pressure_control
        self.held = alpha, None, None
        # None: constant, k = k0
        self.permeability = None if permeability is None or permeability.constant else permeability
        switches = law.active_switches
        self.branch = np.zeros((switches, grid.cells), bool) if switches else None
        # the law's compiled kernels, where IDA found that they give its stress
        # as f + B rate (porolines.lawkernels.stress_kernels, elastic_kernels)
        self.law_kernels = None
        self._compiled = None  # the residual compiled whole (:meth:`compile_residual`)

    @property
    def held(self) -> tuple:
        """What the model holds now, (alpha, pressure, velocity), to save and
        restore (:meth:`hold` sets it from a phase); alpha only counts where
        neither of the others is held (it is NaN then)."""
        return self.alpha, self.pressure, self.velocity

    @held.setter
    def held(self, value: tuple) -> None:
        self.alpha, self.pressure, self.velocity = value

    @property
    def held_key(self) -> tuple:
        """:attr:`held` with alpha left out where it does not count: equal
        keys give equal right-hand sides (NaN compares unequal)."""
        pressure, velocity = self.pressure, self.velocity
        return (self.alpha if pressure is None and velocity is None else None, pressure, velocity)

    @property
    def kernel_held(self) -> tuple:
        """What the kernels are given of what is held (:func:`porolines.kernel.rates`,
        :func:`porolines.kernel.injection`): (alpha, P, V), 0 or NaN where
        not held."""
        pressure, velocity = self.pressure, self.velocity
        return (self.alpha if pressure is None and velocity is None else 0.0,
                math.nan if pressure is None else pressure,
                math.nan if velocity is None else velocity)

    def hold(self, phase) -> None:
        """Hold what phase ``phase`` (a :class:`porolines.case.PhaseSpec`) holds."""
        self.held = phase.alpha, phase.pressure, phase.velocity

    @property
    def algebraic(self) -> np.ndarray:
        """Indices of the algebraic unknowns (the stresses)."""
        return np.arange(1, 2 * self.grid.cells, 2)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """y, y' at rest (phi = 0, a = a0); IDA makes sigma and y' consistent."""
        y = np.zeros(self.size)
        y[-1] = 1.0
        return y, np.zeros(self.size)

    def state(self, y: np.ndarray, yp: np.ndarray) -> State:
        """:meth:`Kinematics.state_at` at the current rate, with the law's permeability."""
        return self.state_at(y, yp, self.injection_rate(y),
                             None if self.permeability is None else self.kappa)

    def injection_rate(self, y: np.ndarray):
        """alpha of states y (..., 2N + 1): the phase's rate; under a held
        pressure or load the rate at which the rim's stress is -P (see the
        module docstring); under a held wall velocity V the rate at which
        the wall moves at V (:func:`porolines.kernel.injection`, the one
        place of this rule). Shape (...,)."""
        if self.pressure is None and self.velocity is None:
            return self.alpha
        from . import kernel  # numba: only where states are evaluated

        flat = np.ascontiguousarray(y, dtype=float).reshape(-1, y.shape[-1])
        a = np.ascontiguousarray(self.radius(flat), dtype=float)
        k_rim = np.ones(flat.shape[0])
        if self.permeability is not None and self.velocity is None:
            last = self.geometry.volumes(a[:, None] + (1 - a[:, None]) * self.grid.faces[-2:])
            k_rim = np.ascontiguousarray(self.checked(
                self.permeability.relative, self.v0[-1] * flat[:, -3] / last[:, 0]), dtype=float)
        alpha = np.empty(flat.shape[0])
        kernel.injections(flat, a, k_rim, self.d, WALLS.index(self.piston),
                          self.grid.centres, *self.kernel_held, alpha)
        return float(alpha[0]) if y.ndim == 1 else alpha.reshape(y.shape[:-1])

    def _end_mobilities(self, a):
        """m_0, the wall face's conductance (:meth:`conductances`), and m_N
        = :meth:`rim_mobility` (constant permeability, as at a drained
        piston), for cavity radii a (...,)."""
        return self.wall_conductance(a), self.rim_mobility(a)

    def rim_mobility(self, a, phi_last=None):
        """(k/k0) c_N (:meth:`Kinematics.rim_conductance`), for cavity radii
        a and the last cell's porosity change phi_last (None for a constant
        permeability), shapes (...,)."""
        c = self.rim_conductance(a)
        if self.permeability is None:
            return c
        return self.checked(self.permeability.relative, np.asarray(phi_last)) * c

    def kappa(self, phi_face: np.ndarray, phi: np.ndarray):
        """k/k0 of the permeability law at the interior faces and in the last cell."""
        at_faces = self.checked(self.permeability.relative, phi_face)
        if at_faces.min() <= 0:
            raise LawError(f"permeability law '{self.permeability.name}' returned "
                           f"k/k0 = {at_faces.min():.3g} <= 0")
        return at_faces, self.checked(self.permeability.relative, phi[..., -1:])[..., 0]

    def porosity_change(self, y: np.ndarray) -> np.ndarray:
        """phi of the cells of state y (one state), shape (N,) (cheap)."""
        a = float(self.radius(y))
        return self.v0 * y[0:-1:2] / self.grid.volumes(a, self.geometry)

    def residual(self, t, y, yp, res):
        """Fill ``res`` with F(t, y, y'), shape (..., 2N + 1) like ``y``;
        see the module docstring for the equations. Compiled whole where
        :meth:`compile_residual` made it so, for one state or a batch (K, 2N
        + 1); by these methods where it was not, and where the compiled form
        finds a stress that is not finite or a k/k0 that is not positive
        (the law's methods then name it)."""
        if self._compiled is not None and _plain(self.size, y, yp, res) and \
                self.compiled_residual(y, yp, res):
            return
        f = self.state(y, yp)
        res[..., 0:-1:2] = yp[..., 0:-1:2] - f.dx_dt
        res[..., 1:-1:2] = f.sigma - self.stress(f.phi, f.rate)
        res[..., -1] = yp[..., -1] - self.area_rate(f)

    def compile_residual(self, kernels: tuple, relative: tuple) -> None:
        """Take the residual from the compiled kernels from now on
        (:func:`porolines.kernel.dae_residual`): the law's stress f + B rate
        by its compiled ``kernels`` (B = 0 for an elastic law) and k/k0 by
        its permeability's ``relative``, both checked against their methods
        first (:func:`porolines.lawkernels.stress_kernels`,
        :func:`porolines.lawkernels.elastic_kernels`,
        :func:`porolines.lawkernels.checked_relative`)."""
        from . import kernel

        self.law_kernels = kernels
        (elastic, p_elastic), (viscosity, p_viscosity), _ = kernels
        g = self.constants
        grid = kernel.dae_grid_buffer(g.faces, g.v0, g.face_weight, g.one_minus_xi, g.centres,
                                      g.spacings)
        c = np.zeros(kernel.DAE_CONSTANTS)
        c[kernel.DAE_A0], c[kernel.DAE_D], c[kernel.DAE_WALL] = self.a0, self.d, g.wall
        params = [np.ascontiguousarray(p, dtype=float).ravel()
                  for p in (p_elastic, p_viscosity, relative[1])]
        laws = np.zeros(kernel.LAW_PERMEABLE + 1, np.int64)
        for slot, dispatcher in ((kernel.LAW_ELASTIC, elastic),
                                 (kernel.LAW_VISCOSITY, viscosity),
                                 (kernel.LAW_RELATIVE, relative[0])):
            laws[slot] = kernel.native_address(dispatcher)
        laws[kernel.LAW_PERMEABLE] = self.permeability is not None
        self._compiled = CompiledResidual(
            *kernel.dae_entries(), grid, c, {}, kernel.DAE_ALPHA, kernel.OK,
            np.concatenate([*params, [0.0]]), np.array([p.size for p in params], np.int64), laws)

    @property
    def compiled(self) -> bool:
        """Whether the residual is compiled whole (:meth:`compile_residual`)."""
        return self._compiled is not None

    def compiled_residual(self, y, yp, res) -> bool:
        """F(t, y, y') into res by :func:`porolines.kernel.dae_residual`, for
        one state or K (K, 2N + 1), where :meth:`compile_residual` was
        called; whether it gave it. The arrays must be float64, C-contiguous
        and of one shape (:meth:`residual` checks that; IDA's are)."""
        compiled, k = self._compiled, 1 if y.ndim == 1 else y.shape[0]
        work, table = self.compiled_inputs(k)
        return compiled.residual(y.reshape(k, -1), yp.reshape(k, -1), compiled.constants,
                                 compiled.grid, work, table, compiled.params, compiled.sizes,
                                 compiled.laws, res.reshape(k, -1)) == compiled.ok

    def compiled_inputs(self, k: int) -> tuple:
        """The compiled residual's work buffer and branch table for k states
        (:meth:`_residual_work`), what the phase holds written into its
        constants and the branches into the table, each state's the same:
        the same arrays at every call for k up to :data:`KEPT_BATCH` (IDA's
        native code holds their addresses)."""
        compiled = self._compiled
        work, table = compiled.works.get(k) or self._residual_work(k)
        if self.branch is not None:
            table.reshape(self.branch.shape[0], k, -1)[:] = self.branch[:, None, :]
        c, held = compiled.constants, compiled.held
        c[held], c[held + 1], c[held + 2] = self.kernel_held
        return work, table

    def native_residual(self) -> "NativeResidual":
        """IDA's residual as native code (:func:`porolines.kernel.dae_native_residual`),
        where :meth:`compile_residual` was called: its context, which IDA
        hands it (:class:`NativeResidual`)."""
        return NativeResidual(self)

    def _compiled_stress_band(self, y) -> np.ndarray | None:
        """:meth:`stress_jacobian` at state y (2N + 1,) by the compiled
        kernels (:func:`porolines.kernel.dae_stress_band_at`): B is the law's
        exactly, where a difference quotient takes it otherwise; None where
        the compiled residual gives none at y."""
        compiled = self._compiled
        work, table = self.compiled_inputs(1)
        ab = np.empty((3, self.grid.cells))
        status = compiled.band(y.reshape(1, -1), np.zeros((1, y.size)), compiled.constants,
                               compiled.grid, work, table, compiled.params, compiled.sizes,
                               compiled.laws, np.empty((1, y.size)), ab)
        return ab if status == compiled.ok else None

    def _residual_work(self, k: int) -> tuple:
        """The compiled residual's buffer for k states
        (:func:`porolines.kernel.dae_work`) and its branch table (switches,
        k N), kept for small batches."""
        from .kernel import dae_work

        work, _ = dae_work(k, self.grid.cells)
        switches = 0 if self.branch is None else self.branch.shape[0]
        pair = work, np.zeros((switches, k * self.grid.cells))
        if k <= KEPT_BATCH:  # IDA's one state and a Jacobian's batch
            self._compiled.works[k] = pair
        return pair

    def area_rate(self, f: State) -> np.ndarray:
        """dA/dt = d a^(d-1) v_0 / a0^d, the kinematic condition at the wall (r_0 = a)."""
        return self.d * f.rv[..., 0] / self.a0**self.d

    def rate_coupling(self, y: np.ndarray):
        """How the material rate depends on the stresses at state y.

        The rate is affine in sigma at fixed porosity and area,
        rate = R sigma + c, with R tridiagonal; returns phi and the rates
        (N,), and R in banded storage (3, N) (row 0: d rate_i / d sigma_{i+1} at column
        i + 1; row 1: the diagonal; row 2: d rate_{i+1} / d sigma_i)."""
        f = self.state(y, np.zeros_like(y))
        rm, c = self.stencil(f)
        ab = np.zeros((3, self.grid.cells))
        ab[1] = -c * (rm[1:] + rm[:-1])
        ab[0, 1:] = c[:-1] * rm[1:-1]
        ab[2, :-1] = c[1:] * rm[1:-1]
        return f.phi, f.rate, ab

    def stencil(self, f: State) -> tuple[np.ndarray, np.ndarray]:
        """The affine map from the stresses to the rates at the geometry of
        states f (one, or a batch): ``rm`` (..., N + 1) and ``c`` (..., N)
        with s_j v_j = alpha + rm_j (sigma_j - sigma_{j-1}) for j < N
        (sigma_{-1} = sigma(a), the wall's stress: 0 at a fluid cavity, -P
        at a drained piston; rm_0 = 0 at an impermeable one),
        s_N v_N = 0 (the rim), and rate_i = c_i (s_{i+1} v_{i+1} - s_i v_i),
        s_j = r_j^(d-1). Under a held pressure, alpha = rm_N (P +
        sigma_{N-1}) too (rm_N = 0 otherwise), so that the rates are R sigma
        + c with the same R whether the rate or the pressure is held.
        rm includes the permeability (k/k0 = 1 at the wall)."""
        m = np.empty(f.r_faces.shape)
        m[..., :-1] = f.conductances
        m[..., -1] = 0.0
        if self.permeability is not None:
            m[..., 1:-1] *= self.checked(self.permeability.relative, f.phi_face)
        if self.pressure is not None or (self.velocity is not None and self.piston == "drained"):
            # alpha = m_N (P + sigma_{N-1}): a Dirichlet rim, sigma_N = -P (a drained
            # piston's P moved by the wall's velocity is taken as fixed here)
            m[..., -1] = self.rim_mobility(f.a, f.phi[..., -1])
        return m, (1 - f.phi) / f.volumes

    @property
    def ends_coupled(self) -> bool:
        """Whether the stresses of the first and last cells are coupled by
        what is held: at a drained piston moved at a velocity, the load that
        moves it depends on both, outside the stress block's band (which
        the compiled band, :func:`porolines.kernel.dae_stress_band`, does
        not hold)."""
        return self.piston == "drained" and self.velocity is not None

    def stress_jacobian(self, y: np.ndarray) -> np.ndarray:
        """d(stress rows)/d(sigma) at state y, banded storage (3, N): exact
        in the band (for :class:`porolines.jacobian.GroupedJacobian`; the
        corners of a drained piston moved at a velocity lie in its dense
        columns).

        F_i = sigma_i - S(phi_i, rate_i) with rate = R sigma + c: the stencil
        R is exact and only dS/d(rate) is a (central, pointwise) difference
        quotient. A difference quotient of the whole rows would not do: R
        spans beta / dr^2 near the wall down to 1, so its smooth modes drown
        in round-off, and increments in sigma move the rate across any kink
        of the law (the hysteretic switch). Where the residual is compiled
        (:meth:`compile_residual`), dS/d(rate) is the law's B itself
        (:meth:`_compiled_stress_band`), but at a drained piston moved at a
        velocity."""
        if self._compiled is not None and y.ndim == 1 and _plain(self.size, y) and \
                not self.ends_coupled:
            ab = self._compiled_stress_band(y)
            if ab is not None:
                return ab
        ab, low_rank = self._stress_parts(y)
        if low_rank is not None:  # the part of p q^T in the band: its corners of the diagonal
            p, q = low_rank
            for i in (0, -1):
                ab[1, i] -= p[i] * q[i]
        return ab

    def stress_step(self, y: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """The solution x (N,) of J x = rhs, J the stress rows' Jacobian
        at state y (:meth:`stress_jacobian`, with its corners): banded, or
        banded minus p q^T at a drained piston moved at a velocity (its load
        depends on sigma_0 and sigma_{N-1}), by the Sherman-Morrison formula."""
        ab, low_rank = self._stress_parts(y)
        if low_rank is None:
            return solve_banded((1, 1), ab, rhs)
        p, q = low_rank
        solved = solve_banded((1, 1), ab, np.column_stack([rhs, p]))
        x, z = solved[:, 0], solved[:, 1]
        return x + z * (q @ x) / (1 - q @ z)

    def _stress_parts(self, y: np.ndarray):
        """The stress rows' Jacobian at state y as a band (3, N) and, at a
        drained piston moved at a velocity, vectors (p, q) (N,) with J =
        band - p q^T (else None). The load P = q . sigma + ... moves the
        rates of the first and last cells (rate = R sigma + c + u P)."""
        phi, rate, ab = self.rate_coupling(y)
        h = 1e-7 * np.abs(rate) + 1e-12  # laws must be smooth on rates of 1e-12 / T_pe
        ds = (self.stress(phi, rate + h) - self.stress(phi, rate - h)) / (2 * h)
        ab = -ab
        ab[1] *= ds
        ab[0, 1:] *= ds[:-1]
        ab[2, :-1] *= ds[1:]
        ab[1] += 1.0
        if not self.ends_coupled:
            return ab, None
        a = float(self.radius(y))
        m0, mn = (float(m) for m in self._end_mobilities(a))
        _, c = self.stencil(self.state(y, np.zeros_like(y)))
        u, q = np.zeros(self.grid.cells), np.zeros(self.grid.cells)
        u[0], u[-1] = -c[0] * m0, -c[-1] * mn  # d rate / dP
        q[0], q[-1] = -m0 / (mn + m0), -mn / (mn + m0)  # dP / d sigma
        return ab, (ds * u, q)

    def stress(self, phi: np.ndarray, rate: np.ndarray, branch: np.ndarray | None = None
               ) -> np.ndarray:
        """The law's stress (..., N), on ``branch`` (default: the current
        branches) if it has kinks: by its compiled kernels, f + B rate, where
        :attr:`law_kernels` holds them (checked against the law's methods
        and its stress first), else, or where they give a value that is not finite, by its
        methods (which name the value)."""
        if self.law_kernels is not None:
            sigma = self._compiled_stress(phi, rate, self.branch if branch is None else branch)
            if sigma is not None:
                return sigma
        if self.branch is None:
            return self.checked(self.law.stress, phi, rate)
        return self.checked(self.law.stress, phi, rate,
                             branch=self.branch if branch is None else branch)

    def _compiled_stress(self, phi: np.ndarray, rate: np.ndarray, branch) -> np.ndarray | None:
        """f(phi) + B(phi) rate by the law's compiled kernels
        (:func:`porolines.lawkernels.kernels`), phi and rate (..., N), on
        the branches ``branch`` (switches, N) (repeated for each state of a
        batch); None if a value is not finite."""
        (elastic, p_elastic), (viscosity, p_viscosity), _ = self.law_kernels
        flat = np.ascontiguousarray(phi, dtype=float).reshape(-1)
        f, b = np.empty_like(flat), np.empty_like(flat)
        elastic(flat, p_elastic, f)
        table = (np.zeros((0, flat.size)) if branch is None else
                 np.tile(branch.astype(float), (1, flat.size // branch.shape[1])))
        viscosity(flat, f, table, p_viscosity, b)
        sigma = f + b * np.ravel(rate)
        return sigma.reshape(phi.shape) if math.isfinite(sigma.sum()) else None

    def branch_margins(self, y: np.ndarray, rtol: float, atol: float) -> np.ndarray:
        """How far each cell is from leaving its branch, shape (switches, N)
        (:func:`porolines.kernel.switch_margins`, switch by switch, the
        other branch's stress from the law). Continuous in y: IDA's root
        functions. The rate is the law's (:meth:`law_rate`)."""
        from .kernel import switch_margins  # numba: only where a run starts

        phi, rate, viscosity = self.law_rate(y)
        values = self.checked(self.law.switching, phi, rate, rows=self.branch.shape[0])
        now = self.stress(phi, rate) if viscosity is None else None
        sigma = np.ascontiguousarray(y[1:-1:2])
        margins = np.empty(values.shape)
        for k in range(self.branch.shape[0]):
            other = self.branch.copy()
            other[k] = ~other[k]
            if viscosity is None:
                change = self.stress(phi, rate, other) - now
            else:  # linear in the rate: only the viscosity changes
                change = (self.checked(self.law.viscosity, phi, branch=other) - viscosity) * rate
            switch_margins(np.ascontiguousarray(values[k], dtype=float), self.branch[k],
                           np.ascontiguousarray(change, dtype=float), sigma, rtol, atol,
                           margins[k])
        return margins

    def law_rate(self, y: np.ndarray, iterations: int = 8):
        """phi, the material rate at which the law gives the stresses of
        state y, and (for a viscous stress linear in the rate) the
        viscosity there, shapes (N,) (viscosity None otherwise). The rate
        comes from the stresses through the law rather than through the
        stencil: both agree where y is consistent, but the stencil's rate
        carries the stresses' errors magnified by 1/dr^2 (near the wall,
        IDA's interpolated states give rates wrong by 1e-5 where the law's
        rate is 2e-6); the law's is as accurate as the stresses (divided by
        the viscosity). Exact for a viscosity linear in the rate; otherwise
        Newton on the law's stress from the stencil's rate."""
        sigma = y[1:-1:2]
        if self.law.rate_dependent and self.law.linear_in_rate:
            phi = self.porosity_change(y)
            elastic = self.checked(self.law.elastic, phi)
            if self.branch is None:
                viscosity = self.checked(self.law.viscosity, phi)
            else:
                viscosity = self.checked(self.law.viscosity, phi, branch=self.branch)
            if np.all(viscosity > 0):
                return phi, (sigma - elastic) / viscosity, viscosity
            # where the law has no viscosity, it does not know the rate
            _, rate, _ = self.rate_coupling(y)
            inviscid = viscosity <= 0
            rate = np.where(inviscid, rate, (sigma - elastic) / np.where(inviscid, 1, viscosity))
            return phi, rate, viscosity
        phi, rate, _ = self.rate_coupling(y)
        if not self.law.rate_dependent:
            return phi, rate, None
        h = 1e-7 * np.abs(rate) + 1e-12
        up, down = self.stress(phi, rate + h), self.stress(phi, rate - h)
        slope = (up - down) / (2 * h)  # kept: a modified Newton iteration
        step = ((up + down) / 2 - sigma) / slope
        for _ in range(iterations):
            rate = rate - step
            if np.all(np.abs(step) <= 1e-10 * np.abs(rate) + 1e-300):
                break
            step = (self.stress(phi, rate) - sigma) / slope
        return phi, rate, None

    @staticmethod
    def checked(method, phi, *more, branch=None, rows=None):
        """``method(phi, *more[, branch])`` of a law, checked for shape and
        finiteness; ``rows``: the method returns that many values per cell.

        Batches are flattened (:func:`law_arguments`)."""
        args = law_arguments(phi, *more, branch=branch)
        values = evaluate(method, *args,
                          expected=(phi.size,) if rows is None else (rows, phi.size))
        if not math.isfinite(values.sum()) and not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0]) % phi.size
            inputs = ", ".join(f"{x.flat[bad]:.6g}" for x in (phi, *more))
            value = values.reshape(-1, phi.size)[:, bad]
            law = method.__self__
            culprit = law.responsible(method.__name__, phi.ravel()[bad:bad + 1])
            what = method.__name__ if culprit is law else "elastic"
            raise LawError(
                f"law '{culprit.name}' ({culprit.origin}) returned {what} = "
                f"{value[0] if rows is None else value} in cell {bad % phi.shape[-1]} "
                f"for (phi, ...) = ({inputs})"
            )
        return values.reshape(phi.shape if rows is None else (rows, *phi.shape))

    def sparsity(self) -> sp.csc_matrix:
        """The exact Jacobian pattern, shape (2N + 1, 2N + 1).

        Cell row 2i: x and sigma of cells i-1, i, i+1 (offsets -2..+3);
        stress row 2i+1: x_i and sigma_i, and for a viscous law (the rate is
        a Laplacian of sigma) sigma of cells i-1 and i+1 (offsets -1, 0,
        and -2, +2); every row: the area A (the dense column); the wall row:
        sigma_0 and A.
        """
        n, last = self.size, self.size - 1
        cells = np.arange(0, last, 2)
        dense = self.dense_columns
        stress_offsets = (-2, -1, 0, 2) if self.law.rate_dependent else (-1, 0)
        if self.law.rate_dependent and self.permeability is not None:
            stress_offsets += (-3, 1)  # the mobility at faces i, i+1 uses x_{i-1}, x_{i+1}
        rows = [np.tile(np.arange(n), dense.size), np.array([last])]
        cols = [np.repeat(dense, n), np.array([1])]
        for first, offsets in ((cells, range(-2, 4)), (cells + 1, stress_offsets)):
            for offset in offsets:
                col = first + offset
                keep = (col >= 0) & (col < last)
                rows.append(first[keep])
                cols.append(col[keep])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        pattern = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
        pattern.sum_duplicates()
        pattern.data[:] = 1.0
        pattern.sort_indices()
        return pattern

    def stress_block(self):
        """Where :meth:`stress_jacobian` goes in the full Jacobian:
        ``(rows, cols, band_rows, band_cols)`` for ``GroupedJacobian(exact=)``."""
        n = self.grid.cells
        i = np.repeat(np.arange(n), 3)
        j = i + np.tile([-1, 0, 1], n)
        keep = (j >= 0) & (j < n)
        if not self.law.rate_dependent:
            keep &= i == j
        i, j = i[keep], j[keep]
        return 2 * i + 1, 2 * j + 1, 1 + i - j, j

    def column_groups(self) -> np.ndarray:
        """Colour of each column for grouped difference quotients: columns of
        one colour share no row. In the banded part a column touches rows
        within the band's width w of it, so colour = column mod w; the area
        columns (dense) get a colour each."""
        pattern = self.sparsity().tocoo()
        dense = self.dense_columns
        band = (pattern.row < self.size - 1) & ~np.isin(pattern.col, dense)
        offsets = pattern.col[band] - pattern.row[band]
        width = offsets.max() - offsets.min() + 1
        groups = np.arange(self.size) % width
        groups[dense] = width + np.arange(dense.size)
        return groups

    @property
    def dense_columns(self) -> np.ndarray:
        """The columns every row may depend on: the area A, and under a held
        pressure the last cell's x and sigma (through alpha); at a drained
        piston the first cell's stress too (through the wall's stress)."""
        last = self.size - 1
        if not self.pressure_control:
            return np.array([last])
        first = [1] if self.piston == "drained" else []
        return np.array([*first, last - 2, last - 1, last])
