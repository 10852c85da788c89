"""A grouped difference-quotient Jacobian for the sparse linear solver.

IDA needs J = dF/dy + cj dF/dy'. Columns that share no row are perturbed
together, one perturbed state per colour, and all colours are evaluated in a
single batched residual call, so a Jacobian costs one call on a
(colours, n) batch whatever N. Every entry of the exact pattern is kept, so
Newton stays exact despite the dense area column.
"""

import numpy as np
import scipy.sparse as sp

SQRT_EPS = np.sqrt(np.finfo(float).eps)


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
        self.groups = np.asarray(groups)
        self.entry_group = self.groups[self.cols]
        colours = np.arange(self.groups.max() + 1)
        self.masks = (self.groups == colours[:, None]).astype(float)  # (colours, n)
        self.scale = np.asarray(scale, dtype=float)
        self._perturbed = np.empty((colours.size, n))
        self.evaluations = 0
        self.exact = None
        if exact is not None:
            block, rows, cols, band_rows, band_cols = exact
            where = {(r, c): k for k, (r, c) in enumerate(zip(self.rows, self.cols))}
            positions = np.array([where[rc] for rc in zip(rows, cols)])
            self.exact = block, positions, band_rows, band_cols

    def __call__(self, t, y, yp, res, cj, JJ):
        inc = SQRT_EPS * np.maximum(np.abs(y), self.scale)
        inc = (y + inc) - y  # exactly representable increments
        steps = self.masks * inc
        self.residual(t, y + steps, yp + cj * steps, self._perturbed)
        self.evaluations += 1
        JJ[:] = (self._perturbed[self.entry_group, self.rows] - res[self.rows]) / inc[self.cols]
        if self.exact is not None:
            block, positions, band_rows, band_cols = self.exact
            JJ[positions] = block(y)[band_rows, band_cols]
