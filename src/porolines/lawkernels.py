"""Compiled laws: the optional numba form of a stress law, which lets the
compiled integrator (:mod:`porolines.compiled`) march a whole phase with
no Python call per right-hand side.

A stress law whose viscous stress is linear in the rate may define, beside
``elastic(phi)`` and ``viscosity(phi)``, two methods that return a compiled
kernel and the numbers it needs::

    def elastic_kernel(self):           # f(phi)
        return my_elastic, np.array([...])

    def viscosity_kernel(self):         # B(phi), given f(phi) and the branches
        return my_viscosity, np.array([self.beta, ...])

and a law with switches (``switches = K > 0``) a third, for its switching
functions::

    def switching_kernel(self):
        return my_switching, np.array([...])

where the kernels are module-level functions decorated with
:func:`law_kernel`::

    @law_kernel
    def my_elastic(phi, params, out):                # phi, out: (N,)
        for i in range(phi.size):
            out[i] = ...

    @law_kernel
    def my_viscosity(phi, f, branch, params, out):   # f: the elastic stress
        ...                                          # branch: (K, N), 1.0 where
                                                     # branch k holds
    @law_kernel
    def my_switching(phi, rate, params, out):        # out: (K, N)
        ...

They are told apart by their number of arguments (3, 5 and 4), compiled
by numba on first use (``cache=True``: once per install) with the
signatures of :func:`_signatures`, every array float64 and contiguous,
``params`` (P,). A law without them runs on the other integrators,
unchanged. Before a run uses them, :func:`check` compares each kernel
with its Python method over the porosities the case can reach: a law
whose two forms disagree is an error naming it. The built-in laws define
them; a spring-and-dashpot law takes its elastic kernel from its spring
(:class:`porolines.laws.SpringAndDashpot`).
"""

import functools
import math
import sys

import numpy as np

from .errors import LawError
from .once import digest, once

AGREEMENT = 1e-12  # |kernel - method| / max(1, |method|)
# each method's kernel: its number of arguments, and what they are
ROLES = {"elastic_kernel": (3, "phi, params, out"),
         "viscosity_kernel": (5, "phi, f, branch, params, out"),
         "switching_kernel": (4, "phi, rate, params, out"),
         "relative_kernel": (3, "phi, params, out")}  # a permeability law's k/k0


def _signatures():
    """The numba signatures of the three kernels, by their number of
    arguments (numba imported here only)."""
    from numba import types

    array, table = types.float64[::1], types.float64[:, ::1]
    return {3: types.void(array, array, array),  # elastic(phi, params, out)
            5: types.void(array, array, table, array, array),  # viscosity(phi, f, branch, ...)
            4: types.void(array, array, array, table)}  # switching(phi, rate, params, out)


class LawKernel:
    """A law's kernel: the Python function, compiled with numba on first
    use (:attr:`compiled`); called from Python, the compiled code runs."""

    def __init__(self, function):
        functools.update_wrapper(self, function)
        self.function = function
        self.arguments = function.__code__.co_argcount
        self._compiled = None

    @property
    def compiled(self):
        """The numba dispatcher, compiled with its signature: cached on disk
        where its module can be imported by name (numba's cache imports it
        again: an installed package's, or a single-file plugin's, which
        porolines.plugins.load_file puts in sys.modules), else compiled in
        each process."""
        if self._compiled is None:
            from numba import njit

            signature = _signatures()[self.arguments]
            cache = self.function.__module__ in sys.modules
            self._compiled = njit(signature, cache=cache, error_model="numpy")(self.function)
        return self._compiled

    def __call__(self, *args):
        return self.compiled(*args)


def law_kernel(function) -> LawKernel:
    """Decorate a law's kernel: ``fn(phi, params, out)`` (elastic),
    ``fn(phi, f, branch, params, out)`` (viscosity) or ``fn(phi, rate,
    params, out)`` (switching), told apart by their arguments."""
    count = function.__code__.co_argcount
    if count not in (3, 4, 5):
        raise TypeError(f"law kernel {function.__qualname__} takes (phi, params, out), "
                        "(phi, f, branch, params, out) or (phi, rate, params, out), not "
                        f"{count} arguments")
    return LawKernel(function)


@law_kernel
def no_switching(phi, rate, params, out):
    """The switching kernel of a law without switches (never called)."""


@law_kernel
def no_viscosity(phi, f, branch, params, out):
    """B = 0: the viscosity kernel of an elastic law, whose stress is f(phi)
    whatever the rate (for IDA's compiled residual, :func:`elastic_kernels`)."""
    out[:] = 0.0


@law_kernel
def unit_relative(phi, params, out):
    """k/k0 = 1: the kernel of a constant permeability (never called)."""
    out[:] = 1.0


def relative(permeability) -> tuple | None:
    """The compiled k/k0 of a permeability law (None: constant): (its
    dispatcher, its params), :func:`unit_relative`'s for a constant one, or
    None if it has no ``relative_kernel``."""
    if permeability is None or permeability.constant:
        return unit_relative.compiled, np.empty(0)
    method = getattr(permeability, "relative_kernel", None)
    found = None if method is None else method()
    if found is None:
        return None
    kernel, params = found
    if getattr(kernel, "arguments", None) != ROLES["relative_kernel"][0]:
        raise LawError(f"permeability law '{permeability.name}' ({permeability.origin}): its "
                       f"relative_kernel must be a @law_kernel function of "
                       f"({ROLES['relative_kernel'][1]})")
    return kernel.compiled, np.ascontiguousarray(params, dtype=float)


def check_relative(permeability, compiled, phi: np.ndarray) -> None:
    """Raise :class:`LawError` naming ``permeability`` if its compiled k/k0
    (as :func:`relative` gives it) differs from its ``relative`` at ``phi``
    by more than :data:`AGREEMENT` (a NaN agrees with a NaN); once for a
    law of the same identity (:mod:`porolines.once`), kernel and ``phi``."""
    kernel, params = compiled
    phi = np.ascontiguousarray(phi, dtype=float)

    def compare():
        values = np.empty_like(phi)
        kernel(phi, params, values)
        _compare(permeability, "relative", values, permeability.relative(phi), phi)
    once(permeability, ("relative", kernel, digest(params.tobytes()), digest(phi.tobytes())),
         compare)


def kernels(law) -> tuple | None:
    """The compiled form of ``law``: ((elastic dispatcher, its params),
    (viscosity's), (switching's: :func:`no_switching` for a law without
    switches)), or None if it has none."""
    names = ["elastic_kernel", "viscosity_kernel"]
    if law.active_switches:
        names.append("switching_kernel")
    methods = [getattr(law, name, None) for name in names]
    if any(method is None for method in methods):
        return None
    found = [method() for method in methods]
    if any(kernel is None for kernel in found):
        return None
    for name, (kernel, _) in zip(names, found):
        wanted = ROLES[name]
        if getattr(kernel, "arguments", None) != wanted[0]:
            raise LawError(f"law '{law.name}' ({law.origin}): its {name} must be a "
                           f"@law_kernel function of ({wanted[1]})")
    if not law.active_switches:
        found.append((no_switching, ()))
    return tuple((kernel.compiled, np.ascontiguousarray(params, dtype=float))
                 for kernel, params in found)


def checked_kernels(law, permeability, phi_zero: float) -> tuple:
    """The compiled forms of ``law`` (:func:`kernels`) and of its
    ``permeability`` law (:func:`relative`), each checked against its
    methods (:func:`check`, :func:`check_relative`) over the porosity
    changes a run can reach: from just above ``phi_zero``, the change at
    zero porosity (NaN where the packing's porosity is not known: from
    -1), to 0.5. Returns (kernels or None, relative or None)."""
    compiled, relative_form = kernels(law), relative(permeability)
    reached = _reached(phi_zero)
    if compiled is not None:
        check(law, compiled, reached)
    if relative_form is not None and permeability is not None:
        check_relative(permeability, relative_form, reached)
    return compiled, relative_form


def _reached(phi_zero: float) -> np.ndarray:
    """The porosity changes a run can reach, from just above ``phi_zero``
    (NaN: -1) to 0.5, where the compiled forms are checked (301,)."""
    floor = -1.0 if math.isnan(phi_zero) else phi_zero
    return np.linspace(0.999 * floor, 0.5, 301)


def _branches(switches: int, size: int) -> list:
    """Branch tables (switches, size) that give every point of ``size``
    both branches of each switch: every combination along the points
    (with 2^switches points or more), then its complement; [None] without
    switches."""
    held = (np.arange(size)[None, :] >> np.arange(switches)[:, None]) & 1 == 1
    return [held, ~held] if switches else [None]


def stress_kernels(law, phi_zero: float) -> tuple | None:
    """The compiled kernels of a law linear in the rate (:func:`kernels`),
    for IDA to take its stress as f + B rate, where they agree with the
    law's methods (:func:`checked_kernels`) and its ``stress`` is that f + B
    rate (a law may override ``stress`` or ``viscous``) over the porosity
    changes a run reaches, at rates of both signs, on every combination of
    branches; else None: the law's own methods serve, as they always can."""
    try:
        compiled, _ = checked_kernels(law, None, phi_zero)
    except LawError:
        return None
    if compiled is None:
        return None
    (elastic, p_elastic), (viscosity, p_viscosity), _ = compiled
    phi = _reached(phi_zero)
    rate = np.linspace(-1.0, 1.0, phi.size)
    f, b = np.empty_like(phi), np.empty_like(phi)
    elastic(phi, p_elastic, f)
    for branch in _branches(law.active_switches, phi.size):
        table = np.zeros((0, phi.size)) if branch is None else branch.astype(float)
        viscosity(phi, f, table, p_viscosity, b)
        method = np.asarray(law.stress(phi, rate) if branch is None else
                            law.stress(phi, rate, branch), dtype=float)
        if not _agree(f + b * rate, method).all():
            return None
    return compiled


def elastic_kernels(law, phi_zero: float) -> tuple | None:
    """The compiled form of an elastic law (its stress does not depend on
    the rate), for IDA to take its stress as f + B rate with B = 0
    (:func:`no_viscosity`): as :func:`kernels` gives a law's, from its
    ``elastic_kernel``, where that is a @law_kernel of (phi, params, out)
    that agrees with its ``elastic`` and its ``stress`` over the porosity
    changes a run reaches (at rates of both signs); else None: its methods
    serve."""
    method = getattr(law, "elastic_kernel", None)
    found = None if method is None else method()
    if found is None or getattr(found[0], "arguments", None) != ROLES["elastic_kernel"][0]:
        return None
    (kernel, params), none = found, np.zeros(0)
    compiled = ((kernel.compiled, np.ascontiguousarray(params, dtype=float)),
                (no_viscosity.compiled, none), (no_switching.compiled, none))
    phi = _reached(phi_zero)
    f = np.empty_like(phi)
    compiled[0][0](phi, compiled[0][1], f)
    rate = np.linspace(-1.0, 1.0, phi.size)
    if not (_agree(f, law.elastic(phi)).all() and _agree(f, law.stress(phi, rate)).all()):
        return None
    return compiled


def checked_relative(permeability, phi_zero: float) -> tuple | None:
    """The compiled k/k0 of ``permeability`` (:func:`relative`) where it
    agrees with its method over the porosity changes a run reaches
    (:func:`check_relative`), else None: for IDA, whose residual can always
    take the law's method instead. A ``relative_kernel`` that is not a
    kernel at all is still the law's error (:func:`relative` raises)."""
    form = relative(permeability)
    if form is None or permeability is None or permeability.constant:
        return form
    try:
        check_relative(permeability, form, _reached(phi_zero))
    except LawError:
        return None
    return form


def check(law, compiled, phi: np.ndarray) -> None:
    """Raise :class:`LawError` naming ``law`` if its ``compiled`` kernels
    (as :func:`kernels` gives them) differ from its ``elastic``,
    ``viscosity`` (on every branch) and ``switching`` at the porosity
    changes ``phi`` (1-D; rates of both signs for the switching functions)
    by more than :data:`AGREEMENT` (a NaN agrees with a NaN: where a law
    stops, both forms must); once for a law of the same identity
    (:mod:`porolines.once`), kernels and ``phi``."""
    phi = np.ascontiguousarray(phi, dtype=float)
    inputs = ("kernels", *((kernel, digest(params.tobytes())) for kernel, params in compiled),
              digest(phi.tobytes()))
    once(law, inputs, lambda: _check(law, compiled, phi))


def _check(law, compiled, phi: np.ndarray) -> None:
    """:func:`check`, made."""
    (elastic, p_elastic), (viscosity, p_viscosity), (switching, p_switching) = compiled
    switches = law.active_switches
    f, b = np.empty_like(phi), np.empty_like(phi)
    elastic(phi, p_elastic, f)
    compared = [("elastic", f, law.elastic(phi))]
    for branch in _branches(switches, phi.size):  # switch j holds where bit j of the index is set
        table = np.zeros((0, phi.size)) if branch is None else branch.astype(float)
        viscosity(phi, f, table, p_viscosity, b)
        method = law.viscosity(phi) if branch is None else law.viscosity(phi, branch)
        compared.append(("viscosity", b.copy(), method))
    if switches:
        rate = np.linspace(-1.0, 1.0, phi.size)
        values = np.empty((switches, phi.size))
        switching(phi, rate, p_switching, values)
        compared.append(("switching", values.ravel(), np.ravel(law.switching(phi, rate))))
    for name, kernel, method in compared:
        _compare(law, name, kernel, method, phi)


def _agree(kernel: np.ndarray, method) -> np.ndarray:
    """Where a kernel's values agree with a method's: within AGREEMENT of
    them relatively (of 1 below 1), equal, or both NaN."""
    method = np.asarray(method, dtype=float)
    close = np.abs(kernel - method) <= AGREEMENT * np.maximum(1.0, np.abs(method))
    return close | (kernel == method) | (np.isnan(kernel) & np.isnan(method))


def _compare(law, name: str, kernel: np.ndarray, method, phi: np.ndarray) -> None:
    """LawError naming ``law`` where its ``name`` kernel's values differ
    from its method's (flat, in turn along phi) by more than AGREEMENT."""
    method = np.asarray(method, dtype=float)
    bad = ~_agree(kernel, method)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        kind = "permeability law" if name == "relative" else "law"
        raise LawError(f"{kind} '{law.name}' ({law.origin}): its {name}_kernel gives "
                       f"{kernel[i]:.17g} at phi = {phi[i % phi.size]:.17g}, its {name} "
                       f"{method[i]:.17g}: the compiled form must compute the same")
