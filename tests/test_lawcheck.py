"""A user's elastic law is checked before a run, over the range the case
reaches: f(0) = 0, f increasing, elastic_inverse inverting elastic to 1e-8."""

import textwrap

import numpy as np
import pytest
import yaml

from porolines.case import Case
from porolines.errors import LawError
from porolines.lawcheck import check_elastic
from porolines.limits import reachable_stress
from porolines.materials import materials
from porolines.plugins import create_law, create_permeability, load_file

from helpers import A0, ALPHA, CASES, dimensionless_case, q16_phases, run

DOCS = CASES.parent / "docs"


@pytest.fixture(autouse=True)
def _own_plugins(fresh_plugins):
    """Each test registers its laws in a plugin manager of its own."""


def plugin(folder, name, elastic, inverse=None):
    """A single-file plugin with the elastic law ``name``: f = ``elastic``."""
    body = f"    def elastic(self, phi):\n        return {elastic}\n"
    if inverse is not None:
        body += f"    def elastic_inverse(self, sigma):\n        return {inverse}\n"
    path = folder / f"{name.replace('-', '_')}.py"
    path.write_text(textwrap.dedent(f"""\
        import numpy as np
        import porolines
        class Law(porolines.StressLaw):
            name = "{name}"
        """) + body + textwrap.dedent("""\
        @porolines.hookimpl
        def porolines_register_laws(register):
            register(Law)
        """))
    return path


def case_with(path, name, permeability="constant"):
    """q16 in dimensionless form (its a0, alpha and beta = 5, porosity 0.51),
    with Kelvin-Voigt on the elastic law ``name`` of the file ``path``."""
    return Case(plugins=[str(path)], dimensionless=dict(a0=A0, beta=5.0, porosity=0.51),
                law=dict(name="kelvin-voigt", parameters=dict(elastic=name)),
                permeability=dict(name=permeability),
                schedule=dict(phases=[dict(rate=ALPHA, duration=90.0)]))


def test_a_decreasing_law_is_refused_naming_it_and_its_file(tmp_path):
    """sigma = -phi |phi|^(1/2), the wrong sign: refused, and the message
    names the spring inside kelvin-voigt, with its file."""
    path = plugin(tmp_path, "wrong-sign", "-phi * np.sqrt(np.abs(phi))")
    with pytest.raises(LawError, match=rf"elastic law 'wrong-sign' \(file {path}\) is not "
                                       r"increasing: f\(-1.041\) = 1.062 >= f\(0\) = 0"):
        materials(case_with(path, "wrong-sign"))


def test_nonzero_stress_at_rest_is_refused(tmp_path):
    path = plugin(tmp_path, "offset", "phi + 1e-3")
    with pytest.raises(LawError, match=r"'offset' .*f\(0\) = 0.001, expected 0"):
        materials(case_with(path, "offset"))


@pytest.mark.parametrize("error, refused", [(1e-10, False), (1e-8, True)])
def test_an_inverse_is_checked_to_1e_8(tmp_path, error, refused):
    """An inverse off by a relative 1e-10 passes, by 1e-8 (1.5e-8 in the
    stress) is refused; an
    inverse of the wrong power is refused."""
    name = f"off-{error:g}"
    path = plugin(tmp_path, name, "phi * np.sqrt(np.abs(phi))",
                  f"np.sign(sigma) * np.abs(sigma) ** (2 / 3) * (1 + {error})")
    if refused:
        with pytest.raises(LawError, match=f"'{name}'.*elastic_inverse does not invert elastic: "
                           r"f\(f\^-1\(sigma\)\) is 1.5e-08 off sigma = -?[\d.e-]+ relatively "
                           r"\(phi = -?[\d.e-]+; needed to 1e-08\)"):
            materials(case_with(path, name))
    else:
        materials(case_with(path, name))
    path = plugin(tmp_path, "power", "phi * np.sqrt(np.abs(phi))",
                  "np.sign(sigma) * np.abs(sigma) ** 0.66")
    with pytest.raises(LawError, match="'power'.*elastic_inverse does not invert elastic"):
        materials(case_with(path, "power"))


def test_the_check_covers_the_range_the_case_reaches_and_no_more(tmp_path):
    """The q16 rate compacts a Hertzian packing to phi = -0.068 at most
    (f = -alpha ln(1/a0)): a law that breaks below phi = -0.3 is fine there,
    one that breaks below -0.05 is not; with no porosity bound, -1 is the
    floor for a law that never reaches the stress."""
    stress = reachable_stress(dimensionless_case(q16_phases()).parameters())
    assert stress == pytest.approx(ALPHA * np.log(1 / A0), rel=1e-15)
    assert -create_law("hertz").elastic_inverse(np.array([-stress]))[0] == pytest.approx(0.0680, abs=1e-4)
    deep = plugin(tmp_path, "deep", "np.where(phi < -0.3, np.nan, phi * np.sqrt(np.abs(phi)))")
    materials(case_with(deep, "deep"))
    shallow = plugin(tmp_path, "shallow", "np.where(phi < -0.05, np.nan, phi * np.sqrt(np.abs(phi)))")
    with pytest.raises(LawError, match=r"'shallow'.*f\(-0.05.*\) = nan"):
        materials(case_with(shallow, "shallow"))
    load_file(DOCS / "capped_hertz.py")  # saturates at -0.01 < 0.0177: flat, never decreasing
    check_elastic(create_law("capped-hertz", {"cap": 0.01}), stress, None)


def test_a_permeability_that_falls_with_compaction_widens_the_range(tmp_path):
    """With Kozeny-Carman (phi_f0 = 0.51) the steady stress at the rim, the
    cavity held at a0, is 0.0223 K (Hertz: phi = -0.0792) rather than
    alpha ln(1/a0) = 0.0177 K (phi = -0.0680): a law that breaks below
    phi = -0.075 passes with constant permeability, not with Kozeny-Carman."""
    hertz = create_law("hertz")
    kc = create_permeability("kozeny-carman", porosity=0.51)
    params = dimensionless_case(q16_phases()).parameters()
    assert reachable_stress(params, hertz, kc) == pytest.approx(0.02227, rel=1e-3)
    assert reachable_stress(params, hertz, create_permeability()) == reachable_stress(params)
    path = plugin(tmp_path, "brittle", "np.where(phi < -0.075, np.nan, phi * np.sqrt(np.abs(phi)))")
    materials(case_with(path, "brittle"))
    with pytest.raises(LawError, match=r"'brittle'.*f\(-0.075.*\) = nan.*phi from -0.075 to 0"):
        materials(case_with(path, "brittle", "kozeny-carman"))


def test_validate_and_run_refuse_the_law_in_one_line(workdir, capsys):
    path = plugin(workdir, "wrong-sign", "-phi * np.sqrt(np.abs(phi))")
    data = yaml.safe_load((CASES / "q16.yaml").read_text())
    data["plugins"] = [path.name]
    data["law"]["parameters"] = {"elastic": "wrong-sign"}
    (workdir / "wrong.yaml").write_text(yaml.safe_dump(data))
    for command in ("validate", "run", "steady"):
        before = set(workdir.iterdir())
        status, out, err = run(capsys, command, workdir / "wrong.yaml")
        assert status == 2 and out == "" and len(err.splitlines()) == 1, err
        assert err.startswith(f"porolines: {workdir / 'wrong.yaml'}: law: elastic law "
                              f"'wrong-sign' (file {path}) is not increasing")
        assert set(workdir.iterdir()) == before


def test_the_range_in_other_geometries_and_under_a_held_pressure():
    """alpha g(1; a0): alpha (1/a0 - 1) in a spherical cell, alpha (1 - a0)
    in a planar one; a held pressure P reaches -P at the rim."""
    for geometry, g in (("spherical", 1 / A0 - 1), ("planar", 1 - A0)):
        params = dimensionless_case(q16_phases(), geometry=geometry).parameters()
        assert reachable_stress(params) == pytest.approx(ALPHA * g, rel=1e-14)
    held = dimensionless_case([dict(pressure=0.3, duration=10.0)]).parameters()
    assert reachable_stress(held) == 0.3
