"""Compiled laws: the optional numba form of a stress law, which lets the
compiled integrator (:mod:`porolines.compiled`) march a whole phase with
no Python call per right-hand side.

A stress law whose viscous stress is linear in the rate may define, beside
``elastic(phi)`` and ``viscosity(phi)``, two methods that return a compiled
kernel and the numbers it needs::

    def elastic_kernel(self):           # f(phi)
        return my_elastic, np.array([...])

    def viscosity_kernel(self):         # B(phi), given f(phi)
        return my_viscosity, np.array([self.beta, ...])

where the kernels are module-level functions decorated with
:func:`law_kernel`::

    @law_kernel
    def my_elastic(phi, params, out):       # phi, out: (N,); params: (P,)
        for i in range(phi.size):
            out[i] = ...

    @law_kernel
    def my_viscosity(phi, f, params, out):  # f: the elastic stress at phi
        ...

Both are compiled by numba on first use (``cache=True``: once per install)
with the signatures :data:`ELASTIC` and :data:`VISCOSITY`, all arrays
float64 and contiguous. A law without them (or with switches, as a
loading/unloading law) runs on the other integrators, unchanged. Before a
run uses them, :func:`check` compares each kernel with its Python method
over the porosities the case reaches: a law whose two forms disagree is
an error naming it. The built-in laws define both; a spring-and-dashpot
law takes its elastic kernel from its spring
(:class:`porolines.laws.SpringAndDashpot`).
"""

import functools
import sys

import numpy as np

from .errors import LawError

AGREEMENT = 1e-12  # |kernel - method| / max(1, |method|)


def _signatures():
    """The numba signatures of the two kernels (numba imported here only)."""
    from numba import types

    array = types.float64[::1]
    return (types.void(array, array, array),  # elastic(phi, params, out)
            types.void(array, array, array, array))  # viscosity(phi, f, params, out)


class LawKernel:
    """A law's kernel: the Python function, compiled with numba on first
    use (:attr:`compiled`); called from Python, the compiled code runs."""

    def __init__(self, function, elastic: bool):
        functools.update_wrapper(self, function)
        self.function, self.elastic = function, elastic
        self._compiled = None

    @property
    def compiled(self):
        """The numba dispatcher, compiled with its signature: cached on disk
        where its module can be imported by name (numba's cache imports it
        again), compiled in each process for a single-file plugin's."""
        if self._compiled is None:
            from numba import njit

            signature = _signatures()[0 if self.elastic else 1]
            cache = self.function.__module__ in sys.modules
            self._compiled = njit(signature, cache=cache, error_model="numpy")(self.function)
        return self._compiled

    def __call__(self, *args):
        return self.compiled(*args)


def law_kernel(function) -> LawKernel:
    """Decorate a law's kernel: ``fn(phi, params, out)`` (elastic) or
    ``fn(phi, f, params, out)`` (viscosity), told apart by their arguments."""
    count = function.__code__.co_argcount
    if count not in (3, 4):
        raise TypeError(f"law kernel {function.__qualname__} takes (phi, params, out) or "
                        f"(phi, f, params, out), not {count} arguments")
    return LawKernel(function, elastic=count == 3)


def kernels(law) -> tuple | None:
    """The compiled form of ``law``: ((elastic dispatcher, its params),
    (viscosity dispatcher, its params)), or None if it has none (no
    ``elastic_kernel``/``viscosity_kernel``, or switches)."""
    elastic = getattr(law, "elastic_kernel", None)
    viscosity = getattr(law, "viscosity_kernel", None)
    if elastic is None or viscosity is None or law.active_switches:
        return None
    found = elastic(), viscosity()
    if any(kernel is None for kernel in found):
        return None
    return tuple((kernel.compiled, np.ascontiguousarray(params, dtype=float))
                 for kernel, params in found)


def check(law, compiled, phi: np.ndarray) -> None:
    """Raise :class:`LawError` naming ``law`` if its ``compiled`` kernels
    (as :func:`kernels` gives them) differ from its ``elastic`` and
    ``viscosity`` at the porosity changes ``phi`` (1-D) by more than
    :data:`AGREEMENT` (a NaN agrees with a NaN: where a law stops, both
    forms must)."""
    (elastic, p_elastic), (viscosity, p_viscosity) = compiled
    phi = np.ascontiguousarray(phi, dtype=float)
    f, b = np.empty_like(phi), np.empty_like(phi)
    elastic(phi, p_elastic, f)
    viscosity(phi, f, p_viscosity, b)
    for name, kernel, method in (("elastic", f, law.elastic(phi)),
                                 ("viscosity", b, law.viscosity(phi))):
        method = np.asarray(method, dtype=float)
        close = np.abs(kernel - method) <= AGREEMENT * np.maximum(1.0, np.abs(method))
        bad = ~(close | (kernel == method) | (np.isnan(kernel) & np.isnan(method)))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise LawError(f"law '{law.name}' ({law.origin}): its {name}_kernel gives "
                           f"{kernel[i]:.17g} at phi = {phi[i]:.17g}, its {name} "
                           f"{method[i]:.17g}: the compiled form must compute the same")
