"""The plugin system: every hook, entry-point discovery of an installed
package, single-file plugins, the autoload switch, and errors that name the
plugin. Also the built-in laws' promised behaviour."""

import inspect
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import porolines
from porolines import PermeabilityLaw, PluginError, StressLaw, hookimpl, hookspecs
from porolines.plugins import AUTOLOAD_ENV, plugin_manager
from porolines.studies import relaxation_half_time

from helpers import A0, ALPHA, dimensionless_case, q16_phases

DOCS = Path(__file__).resolve().parent.parent / "docs"


def hook_names():
    return [name for name, f in inspect.getmembers(hookspecs, inspect.isfunction)
            if hasattr(f, "porolines_spec")]


def test_every_hookspec_has_a_test():
    tests = {name for name in globals() if name.startswith("test_hook_")}
    assert hook_names(), "no hookspecs found"
    for name in hook_names():
        assert f"test_hook_{name}" in tests, f"hook {name} has no test"


class Doubled(StressLaw):
    name = "test-doubled-linear"

    def elastic(self, phi):
        return 2 * phi

    def elastic_inverse(self, sigma):
        return sigma / 2


class HalfCompacted(PermeabilityLaw):
    """k/k0 = exp(10 phi): halves where the packing compacts by 7 %."""

    name = "test-exponential-permeability"

    def relative(self, phi):
        return np.exp(10 * phi)


class ExamplePlugin:
    @hookimpl
    def porolines_register_laws(self, register):
        register(Doubled)

    @hookimpl
    def porolines_register_permeabilities(self, register):
        register(HalfCompacted)


@pytest.fixture
def example_plugin(fresh_plugins):
    plugin_manager().add(ExamplePlugin(), "example", "test object")


def test_hook_porolines_register_laws(example_plugin):
    """A registered stress law is found, created and solved with; a stiffer
    spring (f = 2 phi) gives exactly the steady cavity of alpha / 2."""
    assert porolines.laws()["test-doubled-linear"].origin == "test object"
    case = dimensionless_case([dict(rate=ALPHA, until=["steady"])], law="test-doubled-linear",
                              events=dict(steady_tolerance=1e-9), output_interval=50.0)
    a = porolines.solve(case)["cavity radius"][-1]
    linear_half = porolines.steady_cavity(porolines.create_law("linear"), ALPHA / 2, A0)
    assert a == pytest.approx(linear_half.cavity_radius, rel=1e-5)


def test_hook_porolines_register_permeabilities(example_plugin):
    """A registered permeability law reaches the flux: the transient ends at
    the steady state that law predicts, which differs from constant k."""
    assert "test-exponential-permeability" in porolines.permeabilities()
    case = dimensionless_case([dict(rate=ALPHA, until=["steady"])], beta=5.0,
                              events=dict(steady_tolerance=1e-9), output_interval=50.0)
    case.permeability.name = "test-exponential-permeability"
    a = porolines.solve(case)["cavity radius"][-1]
    predicted = porolines.steady_state(case, ALPHA).cavity_radius
    assert a == pytest.approx(predicted, rel=1e-5)
    case.permeability.name = "constant"
    assert predicted / porolines.steady_state(case, ALPHA).cavity_radius - 1 > 0.01


def test_builtin_laws_are_registered_by_import(fresh_plugins):
    """porolines' own plugins are its modules, not entry points (which are
    for third-party packages)."""
    from importlib.metadata import distribution

    from porolines.plugins import BUILTIN_PLUGINS

    assert not [ep for ep in distribution("porolines").entry_points if ep.group == "porolines"]
    assert all(plugin_manager().origins[name] == "built-in" for name in BUILTIN_PLUGINS)
    found = porolines.laws()
    assert {"hertz", "linear", "kelvin-voigt", "hysteretic", "stress-dependent"} <= found.keys()
    assert found["hertz"].origin == "built-in"
    assert found["hertz"].plugin == "porolines.builtin.hertz"


def test_a_source_checkout_finds_the_builtin_laws(tmp_path):
    """PYTHONPATH=src, without the installed package metadata."""
    import os
    import subprocess

    src = Path(porolines.__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(src)}
    hide_metadata = textwrap.dedent("""
        import importlib.metadata as metadata, runpy, sys
        found = metadata.distribution
        def distribution(name):
            if name == "porolines":
                raise metadata.PackageNotFoundError(name)
            return found(name)
        metadata.distribution = distribution
        sys.argv = ["porolines", "plugins"]
        runpy.run_module("porolines.cli", run_name="__main__")
    """)
    done = subprocess.run([sys.executable, "-c", hide_metadata], env=env, cwd=tmp_path,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "kelvin-voigt  [built-in]" in done.stdout and "hysteretic  [built-in]" in done.stdout


def install_fake_package(tmp_path, body, name="porolines_example_law", version="1.2"):
    """A package installed the way pip leaves one: a module and a dist-info
    folder with its entry point, on sys.path."""
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(body))
    info = tmp_path / f"{name}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(f"[porolines]\nexample = {name}\n")
    sys.path.insert(0, str(tmp_path))


EXAMPLE_PACKAGE = """
    import numpy as np
    import porolines

    class Cubic(porolines.StressLaw):
        name = "example-cubic"

        def elastic(self, phi):
            return phi + phi**3

    @porolines.hookimpl
    def porolines_register_laws(register):
        register(Cubic)
"""


@pytest.fixture
def installed_package(tmp_path, fresh_plugins):
    install_fake_package(tmp_path, EXAMPLE_PACKAGE)
    yield
    sys.path.remove(str(tmp_path))
    sys.modules.pop("porolines_example_law", None)


def test_installed_package_is_found_through_its_entry_point(installed_package):
    entry = porolines.laws()["example-cubic"]
    assert entry.origin == "package porolines_example_law 1.2"
    # its elastic inverse falls back to the core's bisection
    sigma = np.array([-0.3, 0.0, 0.002])
    law = porolines.create_law("example-cubic")
    assert law.origin == entry.origin
    np.testing.assert_allclose(law.elastic(law.elastic_inverse(sigma)), sigma, rtol=1e-13, atol=1e-16)


def test_autoload_switch_skips_installed_packages_only(installed_package, monkeypatch):
    monkeypatch.setenv(AUTOLOAD_ENV, "1")
    plugin_manager.cache_clear()
    assert "example-cubic" not in porolines.laws()
    assert "hertz" in porolines.laws()


def test_single_file_plugin_from_the_guide_runs_end_to_end(fresh_plugins):
    """docs/writing-a-stress-law.md's example: a capped Hertzian law loaded
    from a file named in the case reaches its own semi-analytic steady state,
    a wider cavity than plain Hertz (the capped packing is softer)."""
    case = dimensionless_case([dict(rate=ALPHA, until=["steady"])], law="capped-hertz",
                              law_parameters={"cap": 0.01}, events=dict(steady_tolerance=1e-9),
                              output_interval=50.0)
    case.plugins = [str(DOCS / "capped_hertz.py")]
    a = porolines.solve(case)["cavity radius"][-1]
    ss = porolines.steady_state(case, ALPHA)
    assert a == pytest.approx(ss.cavity_radius, rel=1e-5)
    assert porolines.laws()["capped-hertz"].origin == f"file {DOCS / 'capped_hertz.py'}"
    hertz = porolines.steady_cavity(porolines.create_law("hertz"), ALPHA, A0)
    assert ss.cavity_radius > 1.02 * hertz.cavity_radius


@pytest.mark.parametrize("body, message", [
    ("raise ImportError('no module named fancy')", "failed to import: ImportError: no module named fancy"),
    ("import sys\nsys.exit(3)", r"failed to import: it called sys.exit\(3\)"),
    ("import porolines\n@porolines.hookimpl\ndef porolines_register_laws(register):\n"
     "    raise ValueError('no table')",
     "porolines_register_laws raised ValueError: no table"),
    ("x = 1", "implements no porolines hook"),
    ("import porolines\n@porolines.hookimpl\ndef porolines_register_lawz(register): pass",
     "porolines_register_lawz"),
])
def test_broken_package_plugins_are_named(tmp_path, fresh_plugins, body, message):
    install_fake_package(tmp_path, body, name="porolines_broken")
    try:
        with pytest.raises(PluginError, match=message) as info:
            porolines.laws()
        # the plugin by its entry point's name, and the package it comes from
        assert "plugin 'example' (package porolines_broken 1.2)" in str(info.value)
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("porolines_broken", None)


def add_law_plugin(name: str, registered, called=None, **marks) -> None:
    """Add a plugin called ``name`` whose law hook (with pluggy's ``marks``)
    registers ``registered``, and appends ``name`` to ``called``."""
    class Plugin:
        @hookimpl(**marks)
        def porolines_register_laws(self, register):
            if called is not None:
                called.append(name)
            register(registered)

    plugin_manager().add(Plugin(), name, "test object")


@pytest.mark.parametrize("marks, first, second", [({}, "test object", "built-in"),
                                                  ({"trylast": True}, "built-in", "test object")])
def test_two_laws_with_one_name_are_an_error(fresh_plugins, marks, first, second):
    """Both origins are named, the plugin pluggy calls first first: the one
    added last, unless it is marked trylast."""
    class Impostor(StressLaw):
        name = "hertz"

        def elastic(self, phi):
            return phi

    add_law_plugin("impostor", Impostor, **marks)
    with pytest.raises(PluginError, match=f"two stress laws are named 'hertz': one from {first}, "
                                          f"one from {second}$"):
        porolines.laws()


def test_a_plugin_blocked_by_name_registers_nothing(fresh_plugins):
    """pluggy's set_blocked: the blocked plugin's laws are gone and the
    others stay; a plugin added under a blocked name is skipped."""
    pm = plugin_manager()
    assert "hertz" in porolines.laws()
    pm.set_blocked("porolines.builtin.hertz")
    found = porolines.laws()
    assert "hertz" not in found and {"linear", "kelvin-voigt", "hysteretic"} <= found.keys()
    with pytest.raises(porolines.LawError, match="unknown stress law 'hertz'"):
        porolines.create_law("hertz")
    pm.set_blocked("example")
    pm.add(ExamplePlugin(), "example", "test object")
    assert "test-doubled-linear" not in porolines.laws()
    assert "test-exponential-permeability" not in porolines.permeabilities()


def law_named(law_name: str) -> type[StressLaw]:
    return type("Law", (Doubled,), {"name": law_name})


def test_plugins_are_called_in_pluggys_order(fresh_plugins):
    """Last added, first called (the built-ins from the last of
    BUILTIN_PLUGINS to the first), unless tryfirst or trylast say otherwise;
    laws() holds the laws in the order of the calls."""
    from porolines.plugins import BUILTIN_PLUGINS

    called = []
    for name, marks in (("early", {"tryfirst": True}), ("late", {"trylast": True}), ("plain", {})):
        add_law_plugin(name, law_named(f"test-{name}"), called, **marks)
    found = list(porolines.laws())
    assert called == ["early", "plain", "late"]
    builtins = [porolines.laws()[law].plugin for law in found[2:-1]]
    assert found[:2] == ["test-early", "test-plain"] and found[-1] == "test-late"
    assert builtins == [m for m in reversed(BUILTIN_PLUGINS) if not m.endswith("permeability")]


def test_wrappers_tracing_and_monitoring_see_each_plugins_call(fresh_plugins):
    """A hook wrapper wraps, and tracing and hook-call monitoring see, the
    call of each plugin: one implementation a call (so that the law is
    attributed to it), each built-in's in turn."""
    pm = plugin_manager()
    wrapped, traced, monitored = [], [], []

    class Wrapper:
        @hookimpl(wrapper=True)
        def porolines_register_laws(self, register):
            wrapped.append(register)
            return (yield)

    pm.add(Wrapper(), "wrapper", "test object")
    pm.trace.root.setwriter(traced.append)
    undo = [pm.enable_tracing(), pm.add_hookcall_monitoring(
        lambda hook, impls, kwargs: monitored.append([i.plugin_name for i in impls if not i.wrapper]),
        lambda outcome, hook, impls, kwargs: None)]
    try:
        found = porolines.laws()
    finally:
        for u in undo:
            u()
    plugins = [[entry.plugin] for entry in found.values()]
    assert len(wrapped) == len(found) == 5 and monitored == plugins
    assert sum(line.startswith("  finish porolines_register_laws") for line in traced) == 5


def test_registering_something_else_is_an_error(fresh_plugins):
    add_law_plugin("odd", len)
    with pytest.raises(PluginError, match="'odd'.*not a StressLaw subclass"):
        porolines.laws()


def test_missing_plugin_file_and_bad_parameters(fresh_plugins, tmp_path):
    from porolines.plugins import load_file

    with pytest.raises(PluginError, match="does not exist"):
        load_file(tmp_path / "nope.py")
    with pytest.raises(porolines.LawError, match=r"law 'hysteretic' \(built-in\): unloading"):
        porolines.create_law("hysteretic", {"unloading": -1}, beta=1.0)


def test_smaller_unloading_viscosity_closes_the_cavity_faster():
    """q16 (beta = 5): unloading viscosity 0.2 beta. Measured: the relaxation
    half-time (of the area) falls from 27.4 to 8.0 T_pe, while injection is unchanged
    (measured: identical, since the loading branch is Kelvin-Voigt's)."""
    kv = porolines.solve(dimensionless_case(q16_phases(90.0, 180.0), beta=5.0, output_interval=0.5))
    fast = porolines.solve(dimensionless_case(q16_phases(90.0, 180.0), beta=5.0, law="hysteretic",
                                              law_parameters={"unloading": 0.2}, output_interval=0.5))
    injection = kv.phase == 0
    np.testing.assert_allclose(fast["cavity radius"][injection], kv["cavity radius"][injection],
                               rtol=1e-9)
    port = np.pi * A0**2
    t_kv, t_fast = relaxation_half_time(kv, port), relaxation_half_time(fast, port)
    assert t_fast < 0.5 * t_kv


def test_kozeny_carman_changes_the_steady_cavity_as_predicted():
    """Compaction lowers k, so the packing near the rim is pushed harder: the
    semi-analytic steady cavity grows by 2.6 % (0.17084 to 0.17521 at alpha =
    0.004, phi_f0 = 0.51), and the transient reaches that value."""
    from porolines.case import Case

    def case(permeability):
        return Case(dimensionless=dict(a0=A0, beta=5.0, porosity=0.51),
                    permeability=dict(name=permeability),
                    schedule=dict(phases=[dict(rate=ALPHA, until=["steady"])]),
                    events=dict(steady_tolerance=1e-9), numerics=dict(output_interval=50.0))

    kc, const = case("kozeny-carman"), case("constant")
    a_kc = porolines.steady_state(kc, ALPHA).cavity_radius
    assert a_kc / porolines.steady_state(const, ALPHA).cavity_radius - 1 == pytest.approx(0.0256, abs=5e-4)
    assert porolines.solve(kc)["cavity radius"][-1] == pytest.approx(a_kc, rel=1e-5)


def test_kozeny_carman_is_its_formula():
    """k/k0 = [phi_f^3 / (1 - phi_f)^2] / [phi_f0^3 / (1 - phi_f0)^2] with
    phi_f = phi_f0 + (1 - phi_f0) phi, written out here, at values worked by
    hand: phi_f0 = 0.5, phi = -0.2 gives phi_f = 0.4 and k/k0 = (0.064 / 0.36)
    / (0.125 / 0.25) = 0.35556."""
    law = porolines.create_permeability("kozeny-carman", porosity=0.5)
    assert law.relative(np.array([-0.2]))[0] == pytest.approx(0.064 / 0.36 / 0.5, rel=1e-14)
    assert 0.064 / 0.36 / 0.5 == pytest.approx(0.35556, abs=1e-5)
    phi_f0, phi = 0.51, np.linspace(-0.3, 0.2, 11)
    phi_f = phi_f0 + (1 - phi_f0) * phi
    expected = (phi_f**3 / (1 - phi_f) ** 2) / (phi_f0**3 / (1 - phi_f0) ** 2)
    np.testing.assert_allclose(porolines.create_permeability("kozeny-carman", porosity=phi_f0)
                               .relative(phi), expected, rtol=1e-13)
