"""The discretisation's structure: Jacobian pattern and grouped difference
quotients against a dense Jacobian, the linear invariant, the grid."""

import numpy as np
import pytest

import porolines
from porolines.grid import Grid
from porolines.jacobian import GroupedJacobian
from porolines.residual import Discretisation

from helpers import A0, ALPHA


def random_state(disc, seed=1):
    rng = np.random.default_rng(seed)
    y = np.empty(disc.size)
    y[0:-1:2] = -0.02 * rng.random(disc.grid.cells)
    y[1:-1:2] = -0.01 * rng.random(disc.grid.cells)
    y[-1] = 30.0
    yp = 1e-3 * rng.standard_normal(disc.size)
    return y, yp


def dense_jacobian(disc, y, yp, cj):
    """Column by column, central differences: J = dF/dy + cj dF/dy'."""
    n = disc.size
    J = np.empty((n, n))
    plus, minus = np.empty(n), np.empty(n)
    for k in range(n):
        h = 1e-6 * max(abs(y[k]), 1e-3)
        e = np.zeros(n)
        e[k] = h
        disc.residual(0.0, y + e, yp + cj * e, plus)
        disc.residual(0.0, y - e, yp - cj * e, minus)
        J[:, k] = (plus - minus) / (2 * h)
    return J


@pytest.mark.parametrize("law, beta, permeability", [
    ("hertz", 0.0, "constant"), ("kelvin-voigt", 5.0, "constant"),
    ("hertz", 0.0, "kozeny-carman"), ("kelvin-voigt", 5.0, "kozeny-carman"),
])
def test_pattern_holds_every_nonzero_and_grouped_dq_matches_dense(law, beta, permeability):
    disc = Discretisation(Grid.graded(13, 1.5), porolines.create_law(law, beta=beta), A0, ALPHA,
                          permeability=porolines.create_permeability(permeability, porosity=0.51))
    y, yp = random_state(disc)
    cj = 7.0
    dense = dense_jacobian(disc, y, yp, cj)
    pattern = disc.sparsity().toarray() != 0
    assert np.all(dense[~pattern] == 0.0)
    # the pattern is exact: no structural entry is identically zero
    assert np.count_nonzero(dense[pattern]) == pattern.sum()

    res = np.empty(disc.size)
    disc.residual(0.0, y, yp, res)
    jac = GroupedJacobian(disc.residual, disc.sparsity(), disc.column_groups(),
                          np.full(disc.size, 1e-3), exact=(disc.stress_jacobian, *disc.stress_block()))
    data = np.empty(disc.sparsity().nnz)
    jac(0.0, y, yp, res, cj, data)
    grouped = disc.sparsity().copy()
    grouped.data = data
    scale = np.abs(dense).max(axis=1, keepdims=True)
    assert np.max(np.abs(grouped.toarray() - dense) / scale) < 1e-5


def test_cell_rows_sum_to_the_rate_of_the_solid_volume_invariant():
    """sum_i V0_i F_i over the cell rows equals -d/dt(solid volume) for any
    (y, y'): the reason BDF keeps it to round-off."""
    disc = Discretisation(Grid.graded(50, 1.5), porolines.create_law("kelvin-voigt", beta=5.0), A0, ALPHA)
    for seed in range(3):
        y, yp = random_state(disc, seed)
        res = np.empty(disc.size)
        disc.residual(0.0, y, yp, res)
        rate_of_invariant = -(np.dot(disc.v0, yp[0:-1:2]) + A0**2 * yp[-1] / 2)
        assert np.dot(disc.v0, res[0:-1:2]) == pytest.approx(-rate_of_invariant, abs=1e-15)


def test_grid_grading():
    g = Grid.graded(100, 1.5)
    assert g.faces[0] == 0 and g.faces[-1] == 1
    widths = np.diff(g.faces)
    assert widths[0] == pytest.approx(0.01**1.5) and np.all(np.diff(widths) > 0)
    assert np.sum(g.volumes(0.2)) == pytest.approx((1 - 0.2**2) / 2, rel=1e-14)
    with pytest.raises(ValueError):
        Grid.graded(100, 0.5)


@pytest.mark.parametrize("law, params", [("kelvin-voigt", {}), ("hysteretic", {"unloading": 0.2})])
def test_stress_block_matches_difference_quotients_even_at_rest(law, params):
    """At rest (sigma = 0, rates 0) as well as in a deformed state."""
    disc = Discretisation(Grid.graded(20, 1.5), porolines.create_law(law, params, beta=5.0), A0, ALPHA)
    from porolines.consistent import stress_residual

    rest, _ = disc.initial_state()
    for y in (rest, random_state(disc)[0]):
        f0 = stress_residual(disc, y)
        dense = np.empty((20, 20))
        for j in range(20):
            e = y.copy()
            h = 1e-7 * max(abs(y[2 * j + 1]), 1e-4)
            e[2 * j + 1] += h
            dense[:, j] = (stress_residual(disc, e) - f0) / h
        ab = disc.stress_jacobian(y)
        banded = np.diag(ab[1]) + np.diag(ab[0, 1:], 1) + np.diag(ab[2, :-1], -1)
        assert np.max(np.abs(banded - dense)) < 1e-4 * np.max(np.abs(dense))
