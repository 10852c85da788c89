"""porolines: fluid-driven deformation of a soft porous packing.

Solves the radial injection model of MacMinn, Dufresne & Wettlaufer
(Phys. Rev. X 5, 011020, 2015) on a Landau-mapped finite-volume grid with
SUNDIALS IDA. Start with :func:`solve` and :func:`steady_state`.
"""

from __future__ import annotations

import importlib
import sys
import types

from .version import __version__  # a leaf: results reads it too, without this package

# The public names, each from the module that defines it, imported when first
# used (PEP 562): ``porolines --version`` and ``import porolines`` stay cheap,
# and pint, scipy, h5py and matplotlib load only where a command needs them.
_SOURCES = {
    "Case": "case", "LawError": "errors", "PluginError": "errors", "PorolinesError": "errors",
    "SolverError": "errors", "PermeabilityLaw": "laws", "StressLaw": "laws",
    "law_kernel": "lawkernels", "create_law": "plugins", "create_permeability": "plugins", "hookimpl": "plugins",
    "permeabilities": "plugins", "Simulation": "simulation",
    "Solution": "solution", "SteadyState": "steady", "steady_cavity": "steady",
    "steady_under_pressure": "steady",
}


def __getattr__(name: str):
    """A public name of :data:`_SOURCES`, imported from its module on first
    use; or a submodule, imported on first use (``import porolines;
    porolines.results.read(path)``, as after ``import porolines.results``)."""
    if name in _SOURCES:
        value = getattr(importlib.import_module(f".{_SOURCES[name]}", __name__), name)
        globals()[name] = value
        return value
    from importlib.util import find_spec  # here: 3 ms that a plain import need not pay

    if not name.startswith("_") and find_spec(f".{name}", __name__) is not None:
        return importlib.import_module(f".{name}", __name__)  # which sets the attribute
    raise AttributeError(f"module 'porolines' has no attribute '{name}'")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_SOURCES))


def laws() -> dict:
    """Every stress law the plugins register, by name (see :func:`porolines.plugins.laws`)."""
    from .plugins import laws as registered

    return registered()


class _Package(types.ModuleType):
    """The package's module: importing the submodule ``porolines.laws`` (the
    law base classes) leaves the function :func:`laws` in its place."""

    def __setattr__(self, name, value):
        if not (name == "laws" and isinstance(value, types.ModuleType)):
            super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def solve(case: Case, progress=None, restart=None) -> Solution:
    """Run the case's schedule, or continue ``restart`` (a Solution or a
    result file's path) with it; see :meth:`Simulation.solve`."""
    from .simulation import Simulation

    return Simulation(case).solve(progress, restart)


def steady_state(case: Case, rate) -> SteadyState:
    """The semi-analytic steady state of ``case`` at injection ``rate``: a
    quantity ('16 mL/min', or a pint quantity) or a number in m^3/s for a
    physical case; alpha for a dimensionless one."""
    from .simulation import Simulation
    from .units import rate_value

    return Simulation(case).steady_state(rate_value(rate, case.physical))


def steady_states(case: Case) -> list[SteadyState]:
    """The semi-analytic steady state for each distinct injection rate of
    the case's schedule, in the order they first appear, then for each
    distinct pressure that its phases hold."""
    from .simulation import Simulation

    return Simulation(case).steady_states


__all__ = [
    "Case", "LawError", "PermeabilityLaw", "PluginError", "PorolinesError", "Simulation",
    "SolverError", "Solution", "SteadyState", "StressLaw", "create_law", "create_permeability",
    "hookimpl", "laws", "permeabilities", "solve", "steady_cavity", "steady_state",
    "steady_states", "steady_under_pressure",
]
