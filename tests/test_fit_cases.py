"""A fit parses each case file once and varies its fields with
model_copy(update=...) (issue 23, goal 2): the varied case is the one that
loading the file with the same --set texts gives, to the last bit; a value
that a case refuses gives the same error as loading it; and a whole fit
reads no case file after the problem is made."""

import numpy as np
import pytest

import independent_data
from porolines import fit
from porolines.casefile import CaseError, load_built, load_case
from porolines.experiments import experiment, simulation, varied
from porolines.fields import FitField, fit_field

from helpers import CASES

SETS = ["schedule.cycles=1", "law.name=stress-dependent", "law.parameters.sigma_ref=20 Pa",
        "packing.bulk_modulus=2 kPa", "packing.permeability=4.4e-8 m^2", "packing.Kk=null"]
PATHS = ["packing.bulk_modulus", "packing.permeability", "packing.etak", "packing.porosity",
         "law.parameters.sigma_ref", "law.parameters.exponent", "schedule.phases.0.rate",
         "schedule.phases.1.duration", "cell.gap", "cell.port_radius", "fluid.viscosity"]


@pytest.mark.parametrize("path", PATHS)
def test_a_varied_field_is_the_case_the_file_gives_with_it_set(path):
    """For each field, three values: the case made by model_copy and the
    case loaded with the field's --set text dump to the same data, and
    give the same dimensionless parameters."""
    base, laws = load_built(CASES / "q16.yaml", SETS)
    field = fit_field(base, laws, path, "q16.yaml")
    for factor in (0.7, 1.0 + 1e-9, 1.3):
        value = field.start * factor
        made = varied(base, [(field, value)])
        loaded = load_case(CASES / "q16.yaml", [*SETS, field.override(value)])
        assert made.model_dump() == loaded.model_dump(), (path, value)
        assert made.parameters() == loaded.parameters()
    assert base.model_dump() == load_case(CASES / "q16.yaml", SETS).model_dump()  # unchanged


def test_several_fields_at_once_and_a_laws_nested_parameter():
    base, laws = load_built(CASES / "q16.yaml", ["law.name=hysteretic"])
    fields = [fit_field(base, laws, p, "q16.yaml") for p in ("packing.Kk", "packing.etak",
                                                       "law.parameters.unloading")]
    values = [1.2e-4, 4e-4, 0.4]
    made = varied(base, list(zip(fields, values)))
    loaded = load_case(CASES / "q16.yaml", ["law.name=hysteretic",
                                            *[f.override(v) for f, v in zip(fields, values)]])
    assert made.model_dump() == loaded.model_dump()
    assert made.law.parameters["unloading"] == 0.4 and base.law.parameters.get("unloading") != 0.4
    spring = FitField("law.parameters.elastic_parameters.stiffness", 1.0, "1")
    nested = varied(base, [(spring, 2.5)])
    assert nested.law.parameters["elastic_parameters"] == {"stiffness": 2.5}


@pytest.mark.parametrize("path, unit, value", [
    ("cell.port_radius", "m", 0.2),  # beyond the rim: a check across the cell's fields
    ("packing.porosity", "1", 1.5),  # beyond its bound
])
def test_a_refused_value_gives_the_error_of_loading_it(tmp_path, path, unit, value):
    data = independent_data.write(tmp_path / "d.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 1)
    item = experiment(CASES / "q16.yaml", ["schedule.cycles=1"], data)
    field = FitField(path, 1.0, unit)
    with pytest.raises(CaseError) as loading:
        load_case(CASES / "q16.yaml", ["schedule.cycles=1", field.override(value)])
    with pytest.raises(CaseError) as fitting:
        simulation(item, [(field, value)])
    assert str(fitting.value) == str(loading.value)


def test_a_fit_reads_no_case_file_once_its_problem_is_made(tmp_path, monkeypatch):
    """Kelvin-Voigt data of the independent solver: the whole fit (about 30
    model runs, profile checks, warnings) reads no case file; the areas it
    fits are those of cases loaded from the file."""
    import porolines
    import porolines.casefile

    data = independent_data.write(tmp_path / "kv.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 2)
    sets = ["schedule.cycles=1", "numerics.cells=40"]
    problem = fit.problem([CASES / "q16.yaml"], [data], sets, list(fit.DEFAULT_FIELDS))
    reads = []
    real = porolines.casefile._text
    monkeypatch.setattr(porolines.casefile, "_text", lambda path: reads.append(path) or real(path))
    result = fit.fit(problem)
    assert result.model_runs > 20 and reads == []
    monkeypatch.undo()
    from porolines.experiments import areas_at

    loaded = load_case(CASES / "q16.yaml", [*sets, *result.settings()])
    times = problem.experiments[0].times
    np.testing.assert_array_equal(areas_at(porolines.solve(loaded), times), result.model)


def test_an_experiment_keeps_the_laws_its_check_built_in_this_process_only(tmp_path):
    """The fit's fields take the laws that loading the case built; a worker
    gets the experiment's case without them (a law need not pickle)."""
    import pickle

    data = independent_data.write(tmp_path / "kv.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 2)
    item = experiment(CASES / "q16.yaml", ["law.name=hysteretic"], data)
    law, permeability = item.laws
    assert law.name == "hysteretic" and permeability.constant
    field = fit_field(item.case, item.laws, "law.parameters.unloading", "q16.yaml")
    assert field.start == law.parameters.unloading
    sent = pickle.loads(pickle.dumps(item))
    assert sent.laws is None and sent.case.model_dump() == item.case.model_dump()
