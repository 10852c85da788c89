"""The registry of outputs (porolines.outputs): each variable one entry,
from which a solution, a result file and an export take their names and
values (issue 23, goal 3)."""

import numpy as np
import pytest

import porolines
from porolines import export, outputs, results
from porolines.geometry import GEOMETRIES
from porolines.outputs import CELL, Output

from helpers import dimensionless_case


def small_case(**kwargs):
    return dimensionless_case([dict(rate=0.5, duration=0.1), dict(rate=0.0, duration=0.1)],
                              beta=2.0, cells=20, output_interval=0.02, **kwargs)


@pytest.fixture
def new_outputs(monkeypatch):
    """Two outputs more, each given by its entry alone: a scalar (the
    cavity's relative measure A, the solver's unknown) and a field."""
    added = {"relative measure": Output("1", "A = (a/a0)^d",
                                        lambda history, kinematics, rows: history.measure(rows)),
             "phi squared": Output("1", "phi^2", lambda state, scales: state.phi**2, CELL)}
    for name, entry in added.items():
        monkeypatch.setitem(outputs.OUTPUTS, name, entry)  # VARIABLES is OUTPUTS
        monkeypatch.setitem(outputs.FIELDS if entry.shape else outputs.SCALARS, name, entry)
    return added


def test_an_output_added_by_its_entry_alone_is_solved_stored_read_and_exported(new_outputs,
                                                                              tmp_path):
    case = small_case(porosity=0.5)
    sim = porolines.Simulation(case)
    sol = porolines.solve(case)
    a0 = sim.parameters.a0
    for name in new_outputs:
        assert sol.names.count(name) == 1 and sol.units(name) == "1"
    np.testing.assert_allclose(sol["relative measure"], (sol["cavity radius"] / a0) ** 2,
                               rtol=1e-12)
    np.testing.assert_array_equal(sol["phi squared"], sol["porosity change"] ** 2)
    assert sol.field("phi squared", slice(2, 4)).shape == (2, 20)

    path = results.write(tmp_path / "r.h5", sol, sim)
    back, _ = results.read(path)
    assert "relative measure" in back._scalars  # stored in the file, read, not derived
    np.testing.assert_array_equal(back["relative measure"], sol["relative measure"])
    np.testing.assert_array_equal(back["phi squared"], sol["phi squared"])
    assert "relative_measure" in export.series(back)  # no unit: a pure number
    assert "phi_squared" in export.profiles(back, [0.1])


def test_scalars_follow_the_geometry_and_the_piston():
    """Which scalars a run reports, as before the entries said it (a
    cavity's area or volume; a piston's load and drainage rate in place of
    the injection's pressure and rate)."""
    common = ["time", "cavity radius"]
    fluid = ["cavity velocity", "injection pressure", "injection rate"]
    piston = ["cavity velocity", "piston load", "drainage rate"]
    cylinder, sphere = GEOMETRIES["cylindrical"], GEOMETRIES["spherical"]
    assert outputs.scalar_names(cylinder) == [*common, "cavity area", *fluid]
    assert outputs.scalar_names(sphere) == [*common, "cavity volume", *fluid]
    assert outputs.scalar_names(GEOMETRIES["planar"], "drained") == \
        [*common, "cavity volume", *piston]
    assert outputs.scalar_names(cylinder, "impermeable") == [*common, "cavity area", *piston]


@pytest.mark.parametrize("porosity, fields", [(None, 7), (0.5, 8)])
def test_a_solution_names_each_variable_once(porosity, fields):
    """Also once its scalars are derived (each was named twice after it
    was first read); the porosity only where phi_f0 is known."""
    sol = porolines.solve(small_case(porosity=porosity))
    before = list(sol.names)
    for name in before:
        sol[name]
    assert sol.names == before and len(set(before)) == len(before) == 6 + fields
    assert ("porosity" in sol) == (porosity is not None)


def test_the_writer_and_the_solution_compute_alike(tmp_path):
    """The values a result file stores are those the solution derives (one
    computation, outputs.scalar and outputs.field), the fields as float32."""
    case = small_case(porosity=0.5, geometry="spherical")
    sim = porolines.Simulation(case)
    sol = porolines.solve(case)
    path = results.write(tmp_path / "r.h5", sol, sim,
                         fields=[outputs.stored_name(n) for n in outputs.FIELDS])
    back, _ = results.read(path)
    import h5py

    with h5py.File(path) as f:
        for name in outputs.scalar_names(sim.parameters.geometry):
            np.testing.assert_array_equal(f[outputs.stored_name(name)][()], sol[name])
        for name in outputs.FIELDS:
            np.testing.assert_array_equal(f[outputs.stored_name(name)][()],
                                          sol[name].astype(np.float32))
    assert back.names == sol.names


def test_the_readme_names_every_output_of_the_registry():
    """The result file's table names each variable's dataset, and the case
    field ``output.fields`` each field: an entry added to the registry
    without its documentation fails here."""
    from helpers import CASES

    readme = (CASES.parent / "README.md").read_text()
    layout = readme[readme.index("| `/time` |"):readme.index("Root attributes:")]
    fields_row = next(line for line in readme.splitlines() if line.startswith("| `output` |"))
    for name in outputs.OUTPUTS:
        assert f"`/{outputs.stored_name(name)}`" in layout, name
    for name in outputs.FIELDS:
        assert f"`{outputs.stored_name(name)}`" in fields_row, name
