"""The Python API as a newcomer meets it: importing from any folder, rates
and dimensional fields given with units."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pint
import pytest

import porolines
from porolines.case import Case
from porolines.units import UNITS

from helpers import A0, CASES

ROOT = Path(__file__).resolve().parent.parent


def test_import_works_beside_a_clone(tmp_path):
    """A script in the folder that holds a clone named porolines imports the
    installed package, not the clone's folder as a namespace package."""
    clone = tmp_path / "porolines"
    shutil.copytree(ROOT, clone, symlinks=True,
                    ignore=shutil.ignore_patterns(".venv", ".git", "*.egg-info", "__pycache__",
                                                  "*.h5", "*.png"))
    assert (clone / "plugins").is_symlink()  # the layout keeps its top-level plugins/
    script = tmp_path / "script.py"
    script.write_text("import porolines\nfrom porolines.plugins import create_law\n"
                      "print(porolines.__file__)\nprint(create_law('hertz').name)\n")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("PYTHONPATH", None)
    done = subprocess.run([sys.executable, script.name], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    where, law = done.stdout.split()
    assert Path(where).name == "__init__.py" and law == "hertz"


def _q16(**cell):
    return Case(cell=dict(outer_radius="105.25 mm", gap="1.44 mm", port_radius="1.25 mm") | cell,
                fluid=dict(viscosity="0.012 Pa*s"),
                packing=dict(porosity=0.51, Kk="8.862e-5 Pa*m^2", etak="6.646e-4 Pa*s*m^2"),
                schedule=dict(phases=[dict(rate="16 mL/min", duration="135 s")]))


def test_steady_state_takes_a_unit_string_a_pint_quantity_or_si():
    """The three forms of 16 mL/min give one steady state, that of the
    case's own alpha; a dimensionless case refuses units."""
    case = _q16()
    by_string = porolines.steady_state(case, "16 mL/min").cavity_radius
    by_pint = porolines.steady_state(case, UNITS.Quantity(16, "mL/min")).cavity_radius
    by_app_registry = porolines.steady_state(case, pint.Quantity(0.96, "L/h")).cavity_radius
    by_si = porolines.steady_state(case, 16e-6 / 60).cavity_radius
    expected = porolines.steady_cavity(porolines.create_law("hertz"), case.alpha(16e-6 / 60),
                                       1.25 / 105.25).cavity_radius
    assert by_string == by_pint == pytest.approx(expected, rel=1e-14)
    assert by_app_registry == pytest.approx(expected, rel=1e-12)
    assert by_si == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="dimension"):
        porolines.steady_state(case, "16 mm")
    dimensionless = Case(dimensionless=dict(a0=A0), law=dict(name="hertz"),
                         schedule=dict(phases=[dict(rate=0.004, duration=10.0)]))
    with pytest.raises(ValueError, match="alpha"):
        porolines.steady_state(dimensionless, "16 mL/min")


def test_case_in_python_takes_quantities_and_refuses_bare_numbers():
    """Case(...) reads dimensional fields as a case file does: strings and
    pint quantities convert to SI; a bare number in a physical case is
    refused, as the YAML loader refuses it; the file gives the same case."""
    from porolines.casefile import load_case

    by_pint = _q16(gap=UNITS.Quantity(1.44, "mm"), port_radius=pint.Quantity(0.125, "cm"))
    from_file = load_case(CASES / "q16.yaml")
    assert by_pint.cell == _q16().cell == from_file.cell
    assert by_pint.cell.gap == pytest.approx(1.44e-3, rel=1e-15)
    with pytest.raises(ValueError, match=r"cell.gap[\s\S]*give units, e.g. '105.25 mm'"):
        _q16(gap=1.44)
    with pytest.raises(ValueError, match="expected .*length"):
        _q16(gap=UNITS.Quantity(1.44, "s"))
    # the dimensionless cases of the tests take plain numbers, and refuse units
    Case(dimensionless=dict(a0=A0), schedule=dict(phases=[dict(rate=0.004, duration=90.0)]))
    with pytest.raises(ValueError, match="plain number"):
        Case(dimensionless=dict(a0=A0),
             schedule=dict(phases=[dict(rate=UNITS.Quantity(1, "mL/min"), duration=9.0)]))
