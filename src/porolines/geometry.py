"""The geometry of the cell: planar, cylindrical (the paper's Hele-Shaw
cell) or spherical, d = 1, 2, 3 dimensions.

The model is the same in each (MacMinn, Dufresne & Wettlaufer, Phys. Rev.
Applied 5, 044020, 2016): the divergence is (1/r^(d-1)) d/dr (r^(d-1) ...),
volumes are integrals of r^(d-1) dr (per unit solid angle, per unit gap or
per unit cross-section), and the solid volume between the cavity and the
rigid rim r = b is conserved:

    a^d = a0^d + d * integral_a^1 r^(d-1) (-phi) dr.

This module is the one place that knows these powers of r, and which
measure of the cavity people read (its area in the paper's cell, its
volume otherwise).
"""

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Geometry:
    """One of ``GEOMETRIES``: its name and its dimension d."""

    name: str
    dimension: int

    def inner_volume(self, r):
        """r^d / d, the volume inside radius r (per unit solid angle etc.), any shape."""
        return np.asarray(r, dtype=float) ** self.dimension / self.dimension

    def volumes(self, r_faces: np.ndarray) -> np.ndarray:
        """Cell volumes (r_{i+1}^d - r_i^d) / d along the last axis, shape
        (..., N), factored so that thin cells lose no digits:
        (r_{i+1} - r_i) times the mean of r_{i+1}^k r_i^(d-1-k)."""
        outer, inner = r_faces[..., 1:], r_faces[..., :-1]
        width = outer - inner
        if self.dimension == 1:
            return width
        if self.dimension == 2:
            return width * (outer + inner) / 2
        return width * (outer * outer + outer * inner + inner * inner) / 3

    def area_factor(self, r):
        """r^(d-1): the flux through radius r per unit of radial flux density
        (r itself in the paper's cell: the residual's hot path makes no copy)."""
        r = np.asarray(r, dtype=float)
        if self.dimension == 2:
            return r
        return r * r if self.dimension == 3 else np.ones_like(r)

    def potential(self, r, a):
        """g(r; a) with d g/dr = 1 / r^(d-1), g(a) = 0: the steady stress is
        sigma = -alpha g for constant permeability; r - a (planar), ln(r/a)
        (cylindrical), 1/a - 1/r (spherical). Shapes broadcast."""
        r = np.asarray(r, dtype=float)
        if self.dimension == 1:
            return r - a
        if self.dimension == 2:
            return np.log(r / a)
        return 1 / a - 1 / r

    def conductance(self, inner, width):
        """1 / integral dr / r^(d-1) from r = inner to inner + width: the
        flux r^(d-1) dsigma/dr across that gap per unit of stress
        difference, exact when the flux is uniform in it (as in a steady
        state, at constant permeability): 1 / w, 1 / ln(1 + w / inner),
        inner (inner + w) / w. The width is given, not a difference of
        radii, so that thin cells lose no digits (the first centre lies
        (1 - a) 1.6e-8 from the wall at N = 200 and stretching 3). Shapes
        broadcast.
        (Compiled as :func:`porolines.kernel.conductance`; a test holds the
        two equal.)"""
        inner, width = np.asarray(inner, dtype=float), np.asarray(width, dtype=float)
        if self.dimension == 1:
            return 1 / width
        if self.dimension == 2:
            return 1 / np.log1p(width / inner)
        return inner * (inner + width) / width

    def displacement(self, r, integral):
        """The radial displacement u of the solid now at r, from the exact
        kinematics (paper eq. B11 in d dimensions): the solid between r - u
        and the rim held the volume now between r and the rim, so
        r^d - (r - u)^d = d I(r) with I(r) = -integral_r^1 s^(d-1) phi ds.
        Written without cancellation; shapes broadcast."""
        r, integral = np.asarray(r, dtype=float), np.asarray(integral, dtype=float)
        d = self.dimension
        if d == 1:
            return integral
        if d == 2:
            return 2 * integral / (r + np.sqrt(r**2 - 2 * integral))
        q = np.cbrt(r**3 - 3 * integral)
        return 3 * integral / (r * r + r * q + q * q)

    @property
    def measure(self) -> str:
        """The measure of the cavity people read: its "area" in the plane of
        the paper's cell, its "volume" otherwise (also its quantity in
        :mod:`porolines.scales`)."""
        return "area" if self.dimension == 2 else "volume"

    @property
    def size_name(self) -> str:
        """The name of the cavity's measure as an output: "cavity area" or "cavity volume"."""
        return f"cavity {self.measure}"

    @property
    def coordinate(self) -> str:
        """What r is called: the radius, or in a planar cell the position x."""
        return "position x" if self.dimension == 1 else "radius r"

    def size_formula(self, radius: str = "a") -> str:
        """The cavity's measure as a formula in ``radius`` (TeX, for plot labels)."""
        return {1: f"A {radius}", 2: rf"\pi {radius}^2",
                3: rf"\frac{{4}}{{3}}\pi {radius}^3"}[self.dimension]

    def size(self, a):
        """The cavity's measure in units of the model (b^2; b^3; the
        cross-section times b): pi a^2, 4/3 pi a^3, a."""
        a = np.asarray(a, dtype=float)
        return {1: a, 2: math.pi * a**2, 3: 4 / 3 * math.pi * a**3}[self.dimension]

    @property
    def flux_angle(self) -> float:
        """The solid angle a radial flux spreads over: Q = (this) * (flux per unit
        angle): 1 (planar, per unit cross-section), 2 pi, 4 pi."""
        return {1: 1.0, 2: 2 * math.pi, 3: 4 * math.pi}[self.dimension]


GEOMETRIES = {g.name: g for g in (Geometry("planar", 1), Geometry("cylindrical", 2),
                                  Geometry("spherical", 3))}
CYLINDRICAL = GEOMETRIES["cylindrical"]
