"""Finding and creating stress laws through pluggy.

Every law, built-in or third-party, is registered through the ``porolines``
entry-point group (see ``pyproject.toml``) and the hook
``porolines_register_laws``.
"""

import functools

import pluggy
from pydantic import ValidationError

from . import hookspecs
from .errors import LawError
from .laws import StressLaw

hookimpl = pluggy.HookimplMarker("porolines")


@functools.cache
def plugin_manager() -> pluggy.PluginManager:
    """The process-wide plugin manager, with installed plugins loaded."""
    pm = pluggy.PluginManager("porolines")
    pm.add_hookspecs(hookspecs)
    pm.load_setuptools_entrypoints("porolines")
    return pm


def laws() -> dict[str, type[StressLaw]]:
    """Every registered stress law, by name."""
    found: dict[str, type[StressLaw]] = {}

    def register(law_class):
        if not (isinstance(law_class, type) and issubclass(law_class, StressLaw)):
            raise LawError(f"register() takes a StressLaw subclass, got {law_class!r}")
        if law_class.name in found and found[law_class.name] is not law_class:
            raise LawError(f"two laws are named '{law_class.name}'")
        found[law_class.name] = law_class

    plugin_manager().hook.porolines_register_laws(register=register)
    return found


def create_law(name: str, parameters: dict | None = None, beta: float = 0.0) -> StressLaw:
    """An instance of the law called ``name`` with validated ``parameters``."""
    available = laws()
    if name not in available:
        known = ", ".join(sorted(available)) or "none"
        raise LawError(f"unknown stress law '{name}' (known: {known})")
    law_class = available[name]
    if beta > 0 and not law_class.viscous:
        raise LawError(
            f"law '{name}' is purely elastic but the case has a viscosity "
            f"(beta = {beta:g}); use a viscous law such as 'kelvin-voigt'"
        )
    try:
        params = law_class.Parameters(**(parameters or {}))
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'parameters'}: {e['msg']}" for e in exc.errors()
        )
        raise LawError(f"law '{name}': {problems}") from None
    return law_class(params, beta)
