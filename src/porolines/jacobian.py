"""A grouped difference-quotient Jacobian for the sparse linear solver.

IDA needs J = dF/dy + cj dF/dy'. Columns that share no row are perturbed
together, one perturbed state per colour, and all colours are evaluated in a
single batched residual call, so a Jacobian costs one call on a
(colours, n) batch whatever N. Every entry of the exact pattern is kept, so
Newton stays exact despite the dense area column.

The rule is compiled once (:func:`porolines.kernel.dq_increments`,
:func:`~porolines.kernel.dq_perturb`, :func:`~porolines.kernel.dq_assemble`)
and serves twice: :class:`GroupedJacobian` around a residual in Python,
and IDA's Jacobian as native code (:func:`porolines.kernel.dae_native_jacobian`,
its context :class:`NativeJacobian`) where IDA's residual is native code,
which gives the same values bit for bit.
"""

import numpy as np
import scipy.sparse as sp

from . import kernel
from .residual import KEPT_BATCH


class GroupedJacobian:
    """Fills the CSC data array of J by grouped difference quotients.

    Parameters
    ----------
    residual : callable ``(t, y, yp, res) -> None`` accepting batches,
        y of shape (colours, n)
    pattern : scipy.sparse.csc_matrix, shape (n, n), sorted indices
    groups : ndarray of int, shape (n,), colour of each column
    scale : ndarray, shape (n,), typical magnitude of each unknown (the
        increment is sqrt(eps) * max(|y|, scale))
    exact : optional ``(block, rows, cols, band_rows, band_cols)``:
        ``block(y)`` returns a banded array whose entries ``[band_rows,
        band_cols]`` replace the difference quotients at ``rows, cols`` (for
        blocks known better than by DQ)
    """

    def __init__(self, residual, pattern: sp.csc_matrix, groups, scale, exact=None):
        self.residual = residual
        n = pattern.shape[0]
        self.rows = pattern.indices
        self.cols = np.repeat(np.arange(n), np.diff(pattern.indptr))
        self.starts = pattern.indptr
        self.groups = np.ascontiguousarray(groups, dtype=np.int64)
        self.entry_group = self.groups[self.cols]
        colours = int(self.groups.max()) + 1
        self.scale = np.ascontiguousarray(scale, dtype=float)
        self._increments = np.empty(n)
        self._y, self._yp, self._perturbed = (np.empty((colours, n)) for _ in range(3))
        self.evaluations = 0
        self.exact = None
        if exact is not None:
            block, rows, cols, band_rows, band_cols = exact
            where = {(r, c): k for k, (r, c) in enumerate(zip(self.rows, self.cols))}
            positions = np.array([where[rc] for rc in zip(rows, cols)])
            self.exact = block, positions, band_rows, band_cols

    def __call__(self, t, y, yp, res, cj, JJ):
        if JJ.shape != self.rows.shape:  # the compiled rule writes it unchecked
            raise ValueError(f"the Jacobian has {self.rows.size} nonzeros, not {JJ.size}")
        inc = self._increments
        kernel.dq_increments(y, self.scale, inc)
        kernel.dq_perturb(y, yp, cj, inc, self.groups, self._y, self._yp)
        self.residual(t, self._y, self._yp, self._perturbed)
        self.evaluations += 1
        kernel.dq_assemble(self._perturbed, res, self.entry_group, self.rows, self.cols, inc, JJ)
        if self.exact is not None:
            block, positions, band_rows, band_cols = self.exact
            JJ[positions] = block(y)[band_rows, band_cols]


class NativeJacobian:
    """The context of IDA's Jacobian as native code
    (:func:`porolines.kernel.dae_native_jacobian`): ``grouped``'s difference
    quotients and its exact stress block as the compiled residual gives it
    (:func:`porolines.kernel.dae_stress_band_at`), for a residual that is
    native code (``native``, a :class:`porolines.residual.NativeResidual`,
    whose context it joins). IDA gives it its sparse matrix's arrays and
    the Jacobian in Python to fall back on (:meth:`attach`), one IDA at a
    time."""

    def __init__(self, grouped: GroupedJacobian, native):
        if grouped.exact is None:
            raise ValueError("the native Jacobian takes the stress block exactly: give "
                             "GroupedJacobian its exact block")
        colours, size = grouped._perturbed.shape
        if colours > KEPT_BATCH:  # its arrays would not stay those the context holds
            raise ValueError(f"the native Jacobian takes at most {KEPT_BATCH} colours")
        n = (size - 1) // 2
        self.grouped, self.address = grouped, kernel.dae_native_jacobian_address()
        self.disc, self.colours = native.disc, colours
        self.starts = np.ascontiguousarray(grouped.starts, dtype=np.int32)
        self.rows = np.ascontiguousarray(grouped.rows, dtype=np.int32)
        self.groups = np.ascontiguousarray(grouped.groups, dtype=np.int64)
        self.columns = np.ascontiguousarray(grouped.cols, dtype=np.int64)
        self.entry_group = np.ascontiguousarray(grouped.entry_group, dtype=np.int64)
        _, positions, band_rows, band_cols = grouped.exact
        self.positions, self.band_rows, self.band_cols = (
            np.ascontiguousarray(a, dtype=np.int64) for a in (positions, band_rows, band_cols))
        self.increments, self.zeros, self.scratch = np.zeros(size), np.zeros(size), np.zeros(size)
        self.y, self.yp, self.perturbed = (np.zeros((colours, size)) for _ in range(3))
        # the compiled residual's own buffer and branch table for the batch (refresh)
        self.work, self.table = native.disc.compiled_inputs(colours)
        self.band = np.zeros((3, n))
        c = self.context = np.zeros(kernel.JAC_SLOTS, np.int64)
        c[kernel.JAC_COLOURS], c[kernel.JAC_NONZEROS] = colours, self.rows.size
        c[kernel.JAC_EXACT], c[kernel.JAC_WORK_SIZE] = self.positions.size, self.work.size
        for slot, array in ((kernel.JAC_GROUPS, self.groups), (kernel.JAC_SCALE, grouped.scale),
                            (kernel.JAC_ROWS, self.rows), (kernel.JAC_STARTS, self.starts),
                            (kernel.JAC_COLUMNS, self.columns),
                            (kernel.JAC_ENTRY_GROUP, self.entry_group),
                            (kernel.JAC_POSITIONS, self.positions),
                            (kernel.JAC_BAND_ROWS, self.band_rows),
                            (kernel.JAC_BAND_COLUMNS, self.band_cols),
                            (kernel.JAC_INCREMENTS, self.increments), (kernel.JAC_Y, self.y),
                            (kernel.JAC_YP, self.yp), (kernel.JAC_PERTURBED, self.perturbed),
                            (kernel.JAC_WORK, self.work), (kernel.JAC_TABLE, self.table),
                            (kernel.JAC_BAND, self.band), (kernel.JAC_ZEROS, self.zeros),
                            (kernel.JAC_SCRATCH, self.scratch)):
            c[slot] = array.ctypes.data
        native.context[kernel.NATIVE_JACOBIAN] = c.ctypes.data
        native.jacobian = self

    def attach(self, data: int, indices: int, pointers: int, fallback: int) -> None:
        """The addresses of IDA's sparse matrix's nonzeros, row indices and
        column starts, and of its Jacobian in Python (an ``IDALsJacFn``)."""
        c = self.context
        c[kernel.JAC_DATA], c[kernel.JAC_INDICES], c[kernel.JAC_POINTERS] = data, indices, pointers
        c[kernel.JAC_FALLBACK] = fallback

    def refresh(self) -> None:
        """The law's branches, for each state of the batch, into its table
        (:meth:`porolines.residual.Discretisation.compiled_inputs`)."""
        self.disc.compiled_inputs(self.colours)

    def evaluations(self) -> int:
        """The native Jacobian's evaluations so far (not those it fell back on)."""
        return int(self.context[kernel.JAC_EVALUATIONS])
