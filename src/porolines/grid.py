"""The Landau-mapped finite-volume grid.

The moving domain a(t) <= r <= 1 is mapped to the fixed interval
0 <= xi <= 1 by xi = (r - a) / (1 - a). Cells are uniform in a computational
coordinate eta and mapped by xi = eta**p: p = 1 is uniform, p > 1 clusters
cells toward the cavity wall (xi = 0), where the porosity of a Hertzian
packing behaves like (r - a)^(2/3). A power grading with p >= 6/5 restores
second-order accuracy of the cell averages despite that singularity.
"""

from dataclasses import dataclass

import numpy as np

from .geometry import CYLINDRICAL, Geometry


@dataclass(frozen=True)
class Grid:
    """N cells on 0 <= xi <= 1.

    Attributes
    ----------
    faces : ndarray, shape (N + 1,)
        Face positions xi_j, from 0 (wall) to 1 (rim).
    centres : ndarray, shape (N,)
        Cell centres xi_i (mapped midpoints in eta).
    """

    faces: np.ndarray
    centres: np.ndarray

    @classmethod
    def graded(cls, cells: int, stretching: float) -> "Grid":
        """``cells`` cells graded toward the wall as xi = eta**stretching."""
        if cells < 4:
            raise ValueError("a grid needs at least 4 cells")
        if not 1.0 <= stretching <= 4.0:
            raise ValueError("stretching must lie in [1, 4]")
        eta = np.linspace(0.0, 1.0, cells + 1)
        mid = (eta[:-1] + eta[1:]) / 2
        return cls(faces=eta**stretching, centres=mid**stretching)

    @property
    def cells(self) -> int:
        return self.centres.size

    def volumes(self, a: float, geometry: Geometry = CYLINDRICAL) -> np.ndarray:
        """Cell volumes V_i = (r_{i+1}^d - r_i^d) / d for a cavity radius a, shape (N,)."""
        return geometry.volumes(a + (1 - a) * self.faces)
