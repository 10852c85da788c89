"""The discretisation's structure: Jacobian pattern and grouped difference
quotients against a dense Jacobian, the linear invariant, the grid."""

import math

import numpy as np
import pytest

import porolines
from porolines.grid import Grid
from porolines.jacobian import GroupedJacobian
from porolines.residual import Discretisation

from helpers import A0, ALPHA, NativeCall, native_jacobian_call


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


@pytest.mark.parametrize("compiled", [False, True], ids=["methods", "compiled"])
@pytest.mark.parametrize("law, params, held, permeability", [
    ("kelvin-voigt", {}, "rate", "constant"), ("hysteretic", {"unloading": 0.2}, "rate", "constant"),
    ("kelvin-voigt", {}, "pressure", "kozeny-carman"),
    ("hysteretic", {"unloading": 0.2}, "pressure", "constant")])
def test_stress_block_matches_difference_quotients_even_at_rest(law, params, held, permeability,
                                                                compiled):
    """At rest (sigma = 0, rates 0) as well as in a deformed state, at a
    held rate or pressure (which puts sigma_{N-1} into the last cell's rate
    through alpha), with k/k0 varying or not: the block from the law's
    methods, and from the compiled residual (kernel.dae_stress_band, B the
    law's own)."""
    from porolines import lawkernels

    perm = porolines.create_permeability(permeability, porosity=0.51)
    disc = Discretisation(Grid.graded(20, 1.5), porolines.create_law(law, params, beta=5.0), A0, ALPHA,
                          permeability=perm, pressure_control=held == "pressure")
    if held == "pressure":
        disc.held = (ALPHA, 0.02, None)
    from porolines.consistent import stress_residual

    if compiled:
        disc.compile_residual(lawkernels.stress_kernels(disc.law, -0.51 / 0.49),
                              lawkernels.checked_relative(disc.permeability, -0.51 / 0.49))

        def not_called(*args):
            raise AssertionError("the block from the law's methods")

        disc._stress_parts = not_called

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


def docstring_residual(disc, y, yp):
    """F(t, y, y') written out from porolines.residual's module docstring in
    numpy, one state y (2N + 1,), with none of porolines' arithmetic: the
    oracle of the compiled kernels that compute it."""
    d, a0, n = disc.d, disc.a0, disc.grid.cells
    xi, xc = disc.grid.faces, disc.grid.centres
    s = (lambda r: np.ones_like(r)) if d == 1 else (lambda r: r ** (d - 1))

    def conductance(inner, width):  # 1 / integral dr / r^(d-1) over the gap
        return {1: 1 / width, 2: 1 / np.log1p(width / inner),
                3: inner * (inner + width) / width}[d]

    x, sigma, A = y[0:-1:2], y[1:-1:2], y[-1]
    a = a0 * A ** (1 / d)
    r = a + (1 - a) * xi
    volumes = (r[1:] ** d - r[:-1] ** d) / d
    v0 = ((a0 + (1 - a0) * xi[1:]) ** d - (a0 + (1 - a0) * xi[:-1]) ** d) / d
    phi = v0 * x / volumes
    w = (xi[1:-1] - xc[:-1]) / (xc[1:] - xc[:-1])
    phi_face = phi[:-1] + w * (phi[1:] - phi[:-1])
    k_faces, k_rim = np.ones(n - 1), 1.0
    if disc.permeability is not None:
        k_faces = disc.permeability.relative(phi_face)
        k_rim = disc.permeability.relative(phi[-1:])[0]
    c_rim = conductance(a + (1 - a) * xc[-1], (1 - a) * (1 - xc[-1]))
    c_wall = 0.0 if disc.piston == "impermeable" else conductance(a, (1 - a) * xc[0])
    if disc.velocity is not None:  # a piston moved at V
        swept = s(np.array(a)) * disc.velocity
        if disc.piston == "drained":
            load = (swept - c_rim * sigma[-1] - c_wall * sigma[0]) / (c_rim + c_wall)
            alpha = c_rim * (load + sigma[-1])
        else:
            alpha = swept
    elif disc.pressure is not None:
        alpha = k_rim * c_rim * (disc.pressure + sigma[-1])
    else:
        alpha = disc.alpha
    wall = sigma[-1] - alpha / c_rim if disc.piston == "drained" else 0.0
    c = conductance(a + (1 - a) * xc[:-1], (1 - a) * (xc[1:] - xc[:-1]))
    flux = np.concatenate([[c_wall * (sigma[0] - wall)], k_faces * c * np.diff(sigma), [-alpha]])
    rv = alpha + flux  # s_j v_j at the faces: 0 at the rim
    da_dt = a0 ** d * yp[-1] / (d * s(np.array(a)))
    h = s(r) * da_dt * (1 - xi)  # the volume face j sweeps, plus the solid through it
    h[1:-1] += (1 - phi_face) * (rv[1:-1] - h[1:-1])
    rate = (1 - phi) * np.diff(rv) / volumes
    res = np.empty_like(y)
    res[0:-1:2] = yp[0:-1:2] - np.diff(h) / v0
    res[1:-1:2] = sigma - disc.law.stress(phi, rate, disc.branch)
    res[-1] = yp[-1] - d * rv[0] / a0 ** d
    return res


@pytest.mark.parametrize("geometry", ["planar", "cylindrical", "spherical"])
@pytest.mark.parametrize("piston, held, permeability", [
    (None, "rate", "constant"), (None, "pressure", "constant"),
    (None, "rate", "kozeny-carman"), (None, "pressure", "kozeny-carman"),
    ("impermeable", "velocity", "constant"), ("drained", "velocity", "constant"),
    ("drained", "pressure", "constant")])
def test_the_residual_is_the_equations_of_the_docstring(geometry, piston, held, permeability):
    """The residual against the docstring's equations written out here in
    numpy, to round-off, for one state and for a batch: the kernels'
    (kernel.dae_geometry and dae_fluxes, with the law's stress from Python),
    then compiled whole (Discretisation.compile_residual: kernel.dae_prepare,
    the law's and the permeability's kernels, kernel.dae_rows), the law's
    methods never called; and the native residual IDA calls
    (kernel.dae_native_residual), the compiled one's values bit for bit,
    as the native Jacobian (kernel.dae_native_jacobian) gives the Python
    one's (porolines.jacobian.GroupedJacobian with its exact stress block)."""
    from porolines import lawkernels
    from porolines.geometry import GEOMETRIES

    law = porolines.create_law("hysteretic", {"unloading": 0.2}, beta=5.0)
    disc = Discretisation(Grid.graded(17, 1.5), law, 0.05, 0.01, geometry=GEOMETRIES[geometry],
                          permeability=porolines.create_permeability(permeability, porosity=0.51),
                          pressure_control=held != "rate", piston=piston)
    disc.held = {"rate": (0.01, None, None), "pressure": (0.01, 0.02, None),
                 "velocity": (0.01, None, 0.003)}[held]
    disc.branch = (np.arange(17) % 3 == 0)[None, :]  # cells on both branches
    states = [random_state(disc, seed) for seed in range(3)]
    y, yp = (np.array(s) for s in zip(*states))
    y[:, -1] = 8.0 ** (disc.d / 2)
    batch = np.empty_like(y)
    disc.residual(0.0, y, yp, batch)
    for k in range(3):
        one = np.empty(disc.size)
        disc.residual(0.0, y[k], yp[k], one)
        expected = docstring_residual(disc, y[k], yp[k])
        scale = np.abs(expected).max()
        assert np.max(np.abs(one - expected)) < 1e-12 * scale
        assert np.array_equal(batch[k], one)
    expected = np.array([docstring_residual(disc, y[k], yp[k]) for k in range(3)])
    kernels = lawkernels.stress_kernels(law, -0.51 / 0.49)
    disc.compile_residual(kernels, lawkernels.checked_relative(disc.permeability, -0.51 / 0.49))

    def not_called(*args, **kwargs):
        raise AssertionError("a law's method was called")

    law.stress = not_called
    if disc.permeability is not None:
        disc.permeability.relative = not_called
    compiled = np.empty_like(y)
    disc.residual(0.0, y, yp, compiled)
    native = NativeCall(disc.native_residual())
    for k in range(3):
        one = np.empty(disc.size)
        disc.residual(0.0, y[k], yp[k], one)
        scale = np.abs(expected[k]).max()
        assert np.max(np.abs(one - expected[k])) < 1e-12 * scale
        assert np.max(np.abs(compiled[k] - expected[k])) < 1e-12 * scale
        by_native, flag = native.residual(y[k], yp[k])  # what IDA calls: the same code
        assert flag == 0 and np.array_equal(by_native, one)
    assert native.fallbacks == [] and native.native.calls() == 3
    if not (piston == "drained" and held == "velocity"):  # its stress block is in Python
        for k in range(3):  # and IDA's Jacobian too, the Python one's bit for bit
            python, by_native, flag, indices, starts, fallbacks = native_jacobian_call(
                disc, native, y[k], yp[k], 37.5)
            pattern = disc.sparsity()
            assert flag == 0 and fallbacks == [] and np.array_equal(by_native, python)
            assert np.array_equal(indices, pattern.indices)
            assert np.array_equal(starts, pattern.indptr)
        assert native.native.jacobian.evaluations() == 1  # (its own, made for each state)
    native.close()


@pytest.mark.parametrize("geometry", ["planar", "cylindrical", "spherical"])
@pytest.mark.parametrize("law", ["hertz", "linear"])
def test_an_elastic_laws_residual_compiled_is_the_equations_of_the_docstring(geometry, law):
    """An elastic law (its stress f(phi) whatever the rate) with a compiled
    elastic kernel gets IDA's compiled residual with B = 0
    (lawkernels.elastic_kernels): against the docstring's equations, its
    native residual and Jacobian against the Python ones, the law's methods
    never called; and where its kernel disagrees with its method, none."""
    from porolines import lawkernels
    from porolines.geometry import GEOMETRIES

    made = porolines.create_law(law)
    disc = Discretisation(Grid.graded(17, 1.5), made, 0.05, 0.01, geometry=GEOMETRIES[geometry])
    y, yp = random_state(disc, 1)
    y[-1] = 8.0 ** (disc.d / 2)
    expected = docstring_residual(disc, y, yp)
    kernels = lawkernels.elastic_kernels(made, -0.51 / 0.49)
    assert kernels is not None
    disc.compile_residual(kernels, lawkernels.checked_relative(None, -0.51 / 0.49))
    elastic = made.elastic

    def not_called(*args, **kwargs):
        raise AssertionError("a law's method was called")

    made.stress = made.elastic = not_called
    one = np.empty(disc.size)
    disc.residual(0.0, y, yp, one)
    assert np.max(np.abs(one - expected)) < 1e-12 * np.abs(expected).max()
    native = NativeCall(disc.native_residual())
    by_native, flag = native.residual(y, yp)
    assert flag == 0 and np.array_equal(by_native, one)
    python, by_native, flag, _, _, fallbacks = native_jacobian_call(disc, native, y, yp, 12.0)
    assert flag == 0 and fallbacks == [] and np.array_equal(by_native, python)
    native.close()
    made.elastic = lambda phi: elastic(phi) * (1 + 1e-9)  # a kernel that disagrees
    del made.stress
    assert lawkernels.elastic_kernels(made, -0.51 / 0.49) is None


@pytest.mark.parametrize("law, parameters", [("kelvin-voigt", {}), ("kelvin-voigt", None),
                                             ("hysteretic", {"unloading": 0.2})])
def test_the_stress_by_the_laws_kernels_is_the_laws_own(law, parameters):
    """IDA's residual takes a law's stress, f + B rate, from its compiled
    kernels where it has them (porolines.lawkernels.checked_kernels):
    the same residual as the law's methods give, for one state and a batch,
    on every combination of branches; beta = 0 (``None``) too."""
    from porolines import lawkernels

    beta = 0.0 if parameters is None else 5.0
    disc = Discretisation(Grid.graded(16, 1.5), porolines.create_law(law, parameters, beta=beta),
                          A0, ALPHA)
    kernels = lawkernels.stress_kernels(disc.law, -0.51 / 0.49)
    assert kernels is not None
    if disc.branch is not None:
        disc.branch = (np.arange(16) % 3 == 0)[None, :]
    y, yp = random_state(disc)
    batch_y, batch_yp = np.array([y, 0.5 * y]), np.array([yp, -yp])
    by_methods, one = np.empty_like(batch_y), np.empty_like(y)
    disc.residual(0.0, batch_y, batch_yp, by_methods)
    disc.law_kernels = kernels
    by_kernels = np.empty_like(batch_y)

    def not_called(*args):
        raise AssertionError("the law's stress method was called")

    disc.law.stress = not_called  # the kernels' path, not the methods' fallback
    disc.residual(0.0, batch_y, batch_yp, by_kernels)
    disc.residual(0.0, y, yp, one)
    scale = np.abs(by_methods).max()
    assert np.max(np.abs(by_kernels - by_methods)) < 1e-13 * scale
    assert np.max(np.abs(one - by_methods[0])) < 1e-13 * scale


@pytest.mark.parametrize("geometry", ["planar", "cylindrical", "spherical"])
def test_the_end_events_of_a_dae_state(geometry):
    """The phase-ending events of a DAE state (kernel.dae_end_events, what
    IDA's root functions and the integrators' limit checks call), against
    the state's radius, area rate and least porosity change computed here."""
    from porolines.geometry import GEOMETRIES
    from porolines.limits import RIM, zero_porosity
    from porolines.phases import Events

    disc = Discretisation(Grid.graded(21, 1.5), porolines.create_law("hertz"), 0.05, ALPHA,
                          geometry=GEOMETRIES[geometry])
    events = Events(disc, 1e-4, 0.1, 0.51, 1e-6, 1e-9)
    events.active = (True, True)
    d = disc.d
    for seed in range(3):
        y, yp = random_state(disc, seed)
        y[-1] = 6.0 ** d
        values = np.empty(events.count)
        events(0.0, y, yp, values)
        a = 0.05 * y[-1] ** (1 / d)
        da_dt = 0.05 ** d * yp[-1] / (d * a ** (d - 1))
        r = a + (1 - a) * disc.grid.faces
        phi = disc.v0 * y[0:-1:2] / ((r[1:] ** d - r[:-1] ** d) / d)
        expected = [abs(da_dt) - 1e-4, (a - 0.05) / 0.05 - 0.1, phi.min() - zero_porosity(0.51),
                    RIM - a]
        assert values == pytest.approx(expected, rel=1e-12, abs=1e-15)
        unknown = Events(disc, 1e-4, 0.1, None, 1e-6, 1e-9)  # no porosity: no zero porosity
        unknown(0.0, y, yp, values)
        assert values[2] == 1.0
    y[0] = np.nan  # a cell that is not finite reaches the limit's check as NaN
    events(0.0, y, yp, values)
    assert np.isnan(values[2])


@pytest.mark.parametrize("geometry", ["planar", "cylindrical", "spherical"])
def test_the_native_end_events_and_the_native_residuals_fallback(geometry):
    """IDA's native root function (kernel.dae_native_events) gives the end
    events of Events (its compiled kernel, checked above) bit for bit, with
    the porosity known or not and each event on or off; and the native
    residual hands a state whose stress is not finite (a NaN cell) to the
    Python residual, once, and counts no call of its own, as the native
    Jacobian hands it to the Jacobian in Python."""
    from porolines import lawkernels
    from porolines.geometry import GEOMETRIES
    from porolines.phases import Events

    disc = Discretisation(Grid.graded(21, 1.5), porolines.create_law("kelvin-voigt", beta=5.0),
                          0.05, ALPHA, geometry=GEOMETRIES[geometry])
    disc.compile_residual(lawkernels.stress_kernels(disc.law, -0.51 / 0.49),
                          lawkernels.checked_relative(None, -0.51 / 0.49))
    native = NativeCall(disc.native_residual())
    for porosity, active in ((0.51, (True, True)), (None, (False, True)), (0.51, (True, False))):
        events = Events(disc, 1e-4, 0.1, porosity, 1e-6, 1e-9)
        events.active = active
        native.native.refresh(events.parameters())
        for seed in range(3):
            y, yp = random_state(disc, seed)
            y[-1] = 6.0 ** disc.d
            expected = np.empty(events.count)
            events(0.0, y, yp, expected)
            values, flag = native.events(y, yp)
            assert flag == 0 and np.array_equal(values, expected)
    y[0] = np.nan
    res, flag = native.residual(y, yp)
    assert flag == 0 and np.isnan(res).all() and len(native.fallbacks) == 1
    assert native.native.calls() == 0
    _, _, flag, _, _, fallbacks = native_jacobian_call(disc, native, y, yp, 2.0, python=False)
    assert flag == 0 and fallbacks == [0.0]  # the Jacobian in Python, where IDA has one
    assert native.native.calls() == 0 and native.native.jacobian.evaluations() == 0
    native.close()


def test_a_law_whose_stress_is_not_f_plus_b_rate_keeps_its_own_on_ida():
    """A law may define viscosity (and kernels that match it) yet override
    viscous: its stress is then not f + B rate, and IDA must not take it
    so from the kernels (lawkernels.stress_kernels gives None), nor may a
    law whose kernels disagree with its methods stop IDA, which never
    needs them."""
    from porolines import lawkernels
    from porolines.builtin.kelvin_voigt import KelvinVoigt

    law = porolines.create_law("kelvin-voigt", beta=5.0)
    assert lawkernels.stress_kernels(law, math.nan) is not None

    class Clipped(KelvinVoigt):
        def viscous(self, phi, rate, branch=None):
            return np.clip(super().viscous(phi, rate), -0.01, 0.01)

    clipped = Clipped(law.parameters, 5.0, law.spring)
    clipped.name, clipped.origin = "clipped", "test"
    assert lawkernels.stress_kernels(clipped, math.nan) is None

    class Disagreeing(KelvinVoigt):
        def viscosity(self, phi, branch=None):
            return 2 * super().viscosity(phi)

    disagreeing = Disagreeing(law.parameters, 5.0, law.spring)
    disagreeing.name, disagreeing.origin = "disagreeing", "test"
    assert lawkernels.stress_kernels(disagreeing, math.nan) is None
