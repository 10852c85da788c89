"""Finding, listing and creating laws through pluggy.

Every law reaches porolines through a plugin, a module (or any object)
implementing the hooks of :mod:`porolines.hookspecs`:

- porolines' own laws, the modules in ``BUILTIN_PLUGINS``, registered by
  import (as pytest, datasette and llm register theirs);
- an installed package's ``porolines`` entry point (set
  ``POROLINES_DISABLE_PLUGIN_AUTOLOAD=1`` to load none of these);
- a single Python file named in a case (``plugins: [my_law.py]``).

The hooks are called through pluggy's hook callers, so that its call
order (LIFO, ``tryfirst``/``trylast``), wrappers, tracing and blocking a
plugin by name (``plugin_manager().set_blocked(name)``) all apply. Each
law is attributed to the plugin that registered it, and that origin is
named in every message about the law: the hook is called once per plugin,
in pluggy's order, through ``pm.subset_hook_caller`` holding that plugin
and every wrapper (so a wrapper wraps each plugin's call), with a
``register`` that knows whose call it is.
"""

import functools
import hashlib
import importlib
import importlib.util
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pluggy
from pydantic import ValidationError

from . import hookspecs
from .booleans import refuse_yes_no
from .errors import LawError, PluginError, did_you_mean
from .laws import Law, PermeabilityLaw, SpringAndDashpot, StressLaw

hookimpl = pluggy.HookimplMarker("porolines")
BUILTIN_PLUGINS = tuple(f"porolines.builtin.{name}" for name in (
    "hertz", "linear", "kelvin_voigt", "hysteretic", "stress_dependent", "permeability"))
BUILTIN = "built-in"
ENTRY_POINT_GROUP = "porolines"
AUTOLOAD_ENV = "POROLINES_DISABLE_PLUGIN_AUTOLOAD"
KINDS = {  # hook name -> (base class, what the law is called in messages)
    "porolines_register_laws": (StressLaw, "stress law"),
    "porolines_register_permeabilities": (PermeabilityLaw, "permeability law"),
}


class Registered(NamedTuple):
    """A registered law: its class, where it came from (built-in, a
    package and its version, a file) and the plugin that registered it."""

    cls: type[Law]
    origin: str
    plugin: str


class _Manager(pluggy.PluginManager):
    """A plugin manager that remembers where each plugin came from."""

    def __init__(self):
        super().__init__("porolines")
        self.add_hookspecs(hookspecs)
        self.origins: dict[str, str] = {}

    def add(self, plugin, name: str, origin: str):
        """Register ``plugin``; it must implement at least one porolines hook.
        A blocked name (:meth:`set_blocked`) is skipped."""
        if self.is_blocked(name):
            return
        try:
            self.register(plugin, name=name)
            self.check_pending()
        except (pluggy.PluginValidationError, ValueError) as exc:
            if self.is_registered(plugin):
                self.unregister(plugin)
            raise PluginError(f"plugin '{name}' ({origin}): {exc}") from None
        if not self.get_hookcallers(plugin):
            self.unregister(plugin)
            hooks = " or ".join(KINDS)
            raise PluginError(f"plugin '{name}' ({origin}) implements no porolines hook ({hooks})")
        self.origins[name] = origin


@functools.cache
def plugin_manager() -> _Manager:
    """The process-wide plugin manager: porolines' own plugins, then the
    installed packages' entry points."""
    pm = _Manager()
    for module in BUILTIN_PLUGINS:
        pm.add(importlib.import_module(module), module, BUILTIN)
    if os.environ.get(AUTOLOAD_ENV, "") not in ("", "0"):
        return pm
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        dist = ep.dist
        origin = f"package {dist.name} {dist.version}" if dist else "entry point"
        try:
            plugin = ep.load()
        except (Exception, SystemExit) as exc:  # any import failure of foreign code
            raise PluginError(f"plugin '{ep.name}' ({origin}) failed to import: "
                              f"{_failure(exc)}") from None
        pm.add(plugin, ep.name, origin)
    return pm


def load_file(path: str | Path) -> None:
    """Load and register the plugin in a single Python file (once per path)."""
    path = Path(path).resolve()
    name = f"file:{path}"
    pm = plugin_manager()
    if pm.has_plugin(name):
        return
    if path.is_dir():
        raise PluginError(f"plugin file {path} is a folder; give a Python file (.py)")
    if not path.is_file():
        raise PluginError(f"plugin file {path} does not exist")
    if path.suffix != ".py":
        raise PluginError(f"plugin file {path} is not a Python file: give a .py file")
    # a name of its own per path, in sys.modules: what imports the module again by
    # name finds it (numba's cache of a law's compiled kernels, porolines.lawkernels)
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(
        f"porolines_file_plugin_{path.stem}_{digest}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except (Exception, SystemExit) as exc:
        del sys.modules[spec.name]
        raise PluginError(f"plugin file {path} failed to import: {_failure(exc)}") from None
    pm.add(module, name, f"file {path}")


def _failure(exc: BaseException) -> str:
    """What foreign code did instead of returning: 'ValueError: bad', or
    'it called sys.exit(3)' (SystemExit, which would end porolines silently)."""
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}"


_COLLECTED: dict = {}  # (hook, the implementations it calls) -> what they registered


def _collect(hook_name: str) -> dict[str, Registered]:
    """Every law registered through ``hook_name``, by name, in the order
    pluggy calls the plugins; asked again of the same plugins (every
    Simulation asks), the laws they registered the first time."""
    pm = plugin_manager()
    impls = getattr(pm.hook, hook_name).get_hookimpls()
    key = (id(pm), hook_name, tuple((impl.plugin_name, impl.function) for impl in impls))
    if key not in _COLLECTED:
        _COLLECTED[key] = _registered(pm, hook_name, impls)
    return dict(_COLLECTED[key])


def _registered(pm, hook_name: str, impls) -> dict[str, Registered]:
    """:func:`_collect`: each plugin's hook called alone, its laws checked."""
    base, kind = KINDS[hook_name]
    called = [impl for impl in impls if not (impl.wrapper or impl.hookwrapper)]
    found: dict[str, Registered] = {}
    for impl in reversed(called):  # pluggy calls them from the last to the first
        origin = pm.origins.get(impl.plugin_name, impl.plugin_name)

        def register(law_class, origin=origin, plugin=impl.plugin_name):
            if not (isinstance(law_class, type) and issubclass(law_class, base)):
                raise PluginError(f"plugin '{plugin}' ({origin}) registered {law_class!r}, "
                                  f"which is not a {base.__name__} subclass")
            name = getattr(law_class, "name", None)
            if not isinstance(name, str) or not name:
                raise PluginError(f"plugin '{plugin}' ({origin}): {law_class.__name__} has no name")
            if name in found and found[name].cls is not law_class:
                raise PluginError(f"two {kind}s are named '{name}': one from "
                                  f"{found[name].origin}, one from {origin}")
            found[name] = Registered(law_class, origin, plugin)

        others = [other.plugin for other in called if other is not impl]
        try:
            pm.subset_hook_caller(hook_name, remove_plugins=others)(register=register)
        except PluginError:
            raise
        except (Exception, SystemExit) as exc:  # the plugin's own bug
            raise PluginError(f"plugin '{impl.plugin_name}' ({origin}): {hook_name} raised "
                              f"{_failure(exc)}") from None
    return found


def laws() -> dict[str, Registered]:
    """Every registered stress law, by name."""
    return _collect("porolines_register_laws")


def permeabilities() -> dict[str, Registered]:
    """Every registered permeability law, by name."""
    return _collect("porolines_register_permeabilities")


def _validated(entry: Registered, name: str, parameters: dict | None, candidates: dict,
               chosen_by: str, context: dict | None = None):
    """The parameters of law ``name`` validated by its model (with
    ``context``, e.g. the case's bulk modulus); LawError naming each
    problem, a parameter this law does not have with the laws among
    ``candidates`` that do (chosen by the case field ``chosen_by``)."""
    try:
        refuse_yes_no(entry.cls.Parameters, parameters or {})
        return entry.cls.Parameters.model_validate(parameters or {}, context=context)
    except ValidationError as exc:
        known = entry.cls.Parameters.model_fields
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'parameters'}: {e['msg']}"
            + (did_you_mean(e['loc'][-1], known) + _elsewhere(e['loc'][-1], name, candidates,
                                                              chosen_by)
               if e['type'] == 'extra_forbidden' else '')
            for e in exc.errors()
        )
        raise LawError(f"law '{name}' ({entry.origin}): {problems}") from None


def _elsewhere(parameter, name: str, candidates: dict, chosen_by: str) -> str:
    """' (a parameter of law 'hysteretic': give law.name=hysteretic)' for a
    parameter that other laws among ``candidates`` have, or ''."""
    having = sorted(other for other, entry in candidates.items()
                    if other != name and parameter in entry.cls.Parameters.model_fields)
    if not having:
        return ""
    if len(having) == 1:
        return f" (a parameter of law '{having[0]}': give {chosen_by}={having[0]})"
    return (f" (a parameter of the laws {', '.join(repr(h) for h in having)}: give "
            f"{chosen_by} one of them)")


def _lookup(available: dict, name: str, kind: str) -> Registered:
    if name not in available:
        known = ", ".join(sorted(available)) or "none"
        raise LawError(f"unknown {kind} '{name}'{did_you_mean(name, available)} (known: {known})")
    return available[name]


def create_law(name: str, parameters: dict | None = None, beta: float = 0.0,
               bulk_modulus: float | None = None) -> StressLaw:
    """An instance of the stress law ``name`` with validated ``parameters``
    (and, for a law on a spring, the named elastic law inside it).
    ``bulk_modulus``: the case's K in Pa, if it gives one; a stress
    parameter (:data:`porolines.laws.Stress`) then takes a pressure with
    units, divided by it."""
    return _create_law(name, parameters, beta, {"bulk_modulus": bulk_modulus}, "law.name",
                       laws())


def _create_law(name: str, parameters: dict | None, beta: float, context: dict,
                chosen_by: str, candidates: dict) -> StressLaw:
    """:func:`create_law`, the law named by the case field ``chosen_by``,
    which could name any of ``candidates`` instead."""
    available = laws()
    entry = _lookup(available, name, "stress law")
    if beta > 0 and not entry.cls.rate_dependent:
        raise LawError(
            f"law '{name}' is purely elastic but the case has a viscosity "
            f"(beta = {beta:g}); use a viscous law such as 'kelvin-voigt'"
        )
    validated = _validated(entry, name, parameters, candidates, chosen_by, context)
    if issubclass(entry.cls, SpringAndDashpot):
        springs = {other: e for other, e in available.items() if not e.cls.rate_dependent}
        spring = _create_law(validated.elastic, validated.elastic_parameters, 0.0, context,
                             "law.parameters.elastic", springs)
        law = entry.cls(validated, beta, spring)
    else:
        law = entry.cls(validated, beta)
    law.origin = entry.origin
    return law


def create_permeability(name: str = "constant", parameters: dict | None = None,
                        porosity: float | None = None) -> PermeabilityLaw:
    """An instance of the permeability law ``name`` with validated ``parameters``."""
    available = permeabilities()
    entry = _lookup(available, name, "permeability law")
    law = entry.cls(_validated(entry, name, parameters, available, "permeability.name"), porosity)
    law.origin = entry.origin
    at_rest = float(law.relative(np.zeros(1))[0])
    if abs(at_rest - 1) > 1e-12:  # the wall condition uses k(0) = k0
        raise LawError(f"permeability law '{name}' ({entry.origin}) gives k/k0 = "
                       f"{at_rest:g} at phi = 0; it must be 1")
    return law
