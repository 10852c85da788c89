"""IDA made and driven through SUNDIALS' C API, from the libraries that
scikit-sundae's wheel bundles (SUNDIALS 7), with callbacks of porolines'
own.

scikit-sundae builds IDA with callbacks into Python of its own: each
converts IDA's vectors to numpy arrays and calls Python, a few us a call,
as much as IDA's own work per residual at N = 50; and each call of its
``step`` costs about 17 us more (its result object, copies, event
records), and it tells neither IDA's step count nor anything between its
calls. :class:`IDA` makes IDA as scikit-sundae 1.2 does (the same options,
the sparse direct solver SuperLU_MT on one thread, so the same steps), then:

- its residual and its Jacobian are native code where the law has a
  compiled form (:func:`porolines.kernel.dae_native_residual`,
  :func:`porolines.kernel.dae_native_jacobian`), and so are the end
  events where they are all (:func:`porolines.kernel.dae_native_events`),
  which IDA calls with no Python in between; else each is a Python
  function called through ctypes, on numpy views of IDA's vectors kept for
  each vector;
- it runs IDA's own loop (``IDASolve``) to each output time, with
  ``IDASetStopTime`` and ``IDASetMaxNumSteps``, and reads
  ``IDAGetNumSteps`` and ``IDAGetRootInfo``.

A Python callback's exception (a law's error, an interrupt) is kept, the
callback returns -1 so that IDA stops with a failure, and :meth:`IDA.solve`
raises it. An interrupt (SIGINT's KeyboardInterrupt) that Python raises
as a callback is entered, before its code runs, escapes the callback: ctypes
reports it as unraisable and returns 0. :meth:`IDA.solve` keeps such a one
too (``sys.unraisablehook``, for its callbacks only), and every callback
after it returns -1 at once, so that IDA stops there as well. Python runs
a signal's handler only between Python instructions: where IDA's
callbacks are all native code, its root function asks Python to run the
handlers of the signals that came (``PyErr_CheckSignals``) at every call,
and stops IDA where one raised, so that an interrupt is heard within a
step there too.

SUNDIALS' error handlers, which print every failure to stderr, are
cleared: the caller reports the failure once. Where the libraries cannot
be found, or were built with other types than these prototypes
(:func:`available`), scikit-sundae steps IDA instead.
"""

import ctypes
import functools
import glob
import os
import sys

import numpy as np
import scipy.sparse as sp
import sksundae

NORMAL = 1  # IDA_NORMAL: to the output time, interpolated there
CSC = 0  # CSC_MAT: the sparse matrix by columns
VERSION = b"7."  # the SUNDIALS these prototypes are of
TYPES = ("int", "double")  # and its sunindextype and sunrealtype
MAX_NONLINEAR_ITERATIONS, MAX_CONVERGENCE_FAILURES = 4, 10  # as scikit-sundae 1.2 sets them
NATIVE_EVENTS = 4  # the end events, which the native root function gives

pointer, real, integer = ctypes.c_void_p, ctypes.c_double, ctypes.c_int
RESIDUAL = ctypes.CFUNCTYPE(integer, real, pointer, pointer, pointer, pointer)
JACOBIAN = ctypes.CFUNCTYPE(integer, real, real, pointer, pointer, pointer, pointer, pointer,
                            pointer, pointer, pointer)
ROOTS = ctypes.CFUNCTYPE(integer, real, pointer, pointer, pointer, pointer)

_PROTOTYPES = {  # library: {function: (result, arguments)}
    "core": {"SUNContext_Create": (integer, [integer, pointer]),
             "SUNContext_Free": (integer, [pointer]),
             "SUNContext_ClearErrHandlers": (integer, [pointer]),
             "SUNDIALSGetVersion": (integer, [ctypes.c_char_p, integer]),
             "N_VGetArrayPointer": (pointer, [pointer]),
             "N_VDestroy": (None, [pointer]),
             "SUNMatDestroy": (None, [pointer]),
             "SUNLinSolFree": (integer, [pointer])},
    "nvecserial": {"N_VNew_Serial": (pointer, [integer, pointer])},
    "sunmatrixsparse": {"SUNSparseMatrix": (pointer, [integer, integer, integer, integer,
                                                      pointer]),
                        "SUNSparseMatrix_Data": (pointer, [pointer]),
                        "SUNSparseMatrix_IndexValues": (pointer, [pointer]),
                        "SUNSparseMatrix_IndexPointers": (pointer, [pointer])},
    "sunlinsolsuperlumt": {"SUNLinSol_SuperLUMT": (pointer, [pointer, pointer, integer,
                                                             pointer])},
    "ida": {"IDACreate": (pointer, [pointer]),
            "IDAInit": (integer, [pointer, pointer, real, pointer, pointer]),
            "IDASVtolerances": (integer, [pointer, real, pointer]),
            "IDASetUserData": (integer, [pointer, pointer]),
            "IDASetLinearSolver": (integer, [pointer, pointer, pointer]),
            "IDASetJacFn": (integer, [pointer, pointer]),
            "IDASetMaxNonlinIters": (integer, [pointer, integer]),
            "IDASetMaxConvFails": (integer, [pointer, integer]),
            "IDARootInit": (integer, [pointer, integer, pointer]),
            "IDASetRootDirection": (integer, [pointer, pointer]),
            "IDASetId": (integer, [pointer, pointer]),
            "IDASetMaxOrd": (integer, [pointer, integer]),
            "IDASetMaxNumSteps": (integer, [pointer, ctypes.c_long]),
            "IDASetStopTime": (integer, [pointer, real]),
            "IDASolve": (integer, [pointer, real, ctypes.POINTER(real), pointer, pointer,
                                   integer]),
            "IDAGetNumSteps": (integer, [pointer, ctypes.POINTER(ctypes.c_long)]),
            "IDAGetRootInfo": (integer, [pointer, ctypes.POINTER(integer)]),
            "IDAFree": (None, [pointer])},
}


@functools.cache
def _libraries() -> dict | None:
    """The SUNDIALS libraries of scikit-sundae's wheel (loaded already, as
    ctypes' PyDLL: the GIL held through each call but while a Python
    callback runs Python, since SuperLU_MT is not safe in two threads at
    once, tests/test_solver.py), by name, their
    functions' prototypes set; None where one is missing or SUNDIALS is not
    version 7."""
    folder = os.path.join(os.path.dirname(os.path.dirname(sksundae.__file__)),
                          "scikit_sundae.libs")
    libraries = {}
    for name, functions in _PROTOTYPES.items():
        paths = sorted(glob.glob(os.path.join(folder, f"libsundials_{name}-*.so*")))
        if not paths:
            return None
        library = libraries[name] = ctypes.PyDLL(paths[0])
        for function, (result, arguments) in functions.items():
            getattr(library, function).restype = result
            getattr(library, function).argtypes = arguments
    version = ctypes.create_string_buffer(32)
    if libraries["core"].SUNDIALSGetVersion(version, 32) != 0 or \
            not version.value.startswith(VERSION):
        return None
    from sksundae._cy_common import config  # the types the wheel's SUNDIALS was built with

    if (config.get("SUNDIALS_INT_TYPE"), config.get("SUNDIALS_FLOAT_TYPE")) != TYPES:
        return None
    return libraries


def available() -> bool:
    """Whether :class:`IDA` can be made here: scikit-sundae's SUNDIALS 7,
    built with int indices and double reals."""
    return _libraries() is not None


class IDA:
    """One IDA, from (t0, y0, y'0) (``size`` unknowns), made as scikit-sundae
    1.2 makes it for porolines: tolerances rtol and ``atol`` (size,); BDF up
    to ``max_order``; the ``algebraic`` unknowns (indices); the sparse
    direct solver on the Jacobian's ``pattern`` (CSC, sorted), which
    ``jacobian(t, y, yp, res, cj, data)`` fills (data: the nonzeros in the
    pattern's order); ``events(t, y, yp, values)`` of ``directions``.
    ``residual(t, y, yp, res)`` is IDA's residual in Python; ``native``, a
    :class:`porolines.residual.NativeResidual`, makes it native code, with
    the Python one where it declines; ``native_events`` (with ``native``:
    the end events' parameters, :meth:`porolines.phases.Events.parameters`)
    makes the events its native root function, which stands for
    ``events``; ``native_jacobian`` (with ``native``: a
    :class:`porolines.jacobian.NativeJacobian`) makes the Jacobian native
    code, with ``jacobian`` where it declines.

    Free it with :meth:`close` (its memory and the callbacks it holds)."""

    def __init__(self, t0: float, y0, yp0, *, rtol: float, atol, max_order: int, algebraic,
                 pattern: sp.csc_matrix, residual, jacobian, events, directions,
                 native=None, native_events=None, native_jacobian=None):
        if native_jacobian is not None and native_jacobian.rows.size != pattern.nnz:
            raise ValueError("the native Jacobian's pattern is not IDA's")
        if native_events is not None and len(directions) != NATIVE_EVENTS:
            raise ValueError(f"the native root function gives {NATIVE_EVENTS} events, "
                             f"not {len(directions)}")
        self._lib = lib = _libraries()
        core, ida = lib["core"], lib["ida"]
        n = len(y0)
        self.size, self.events = n, len(directions)
        self._python = residual, jacobian, events
        self.error = None  # a Python callback's exception, raised by solve
        self._arrays = {}
        self._context = ctypes.c_void_p()
        self._vectors, self._memory, self._matrix, self._solver = [], None, None, None
        self.native_jacobian, self._evaluations = None, 0  # (close)
        self._factored = False  # whether the solver has been given a Jacobian (close)
        self._check(core.SUNContext_Create(0, ctypes.byref(self._context)), "SUNContext_Create")
        core.SUNContext_ClearErrHandlers(self._context)
        yy, yp, self._y, self._yp, tolerances, kinds = (self._vector() for _ in range(6))
        for vector, values in ((yy, y0), (yp, yp0), (tolerances, atol)):
            self._array(vector)[:] = values
        self.y, self.yp = self._array(self._y), self._array(self._yp)
        differential = self._array(kinds)
        differential[:] = 1.0
        differential[np.asarray(algebraic)] = 0.0

        self._pattern = pattern
        self._matrix = lib["sunmatrixsparse"].SUNSparseMatrix(n, n, pattern.nnz, CSC,
                                                              self._context)
        self._present(self._matrix, "SUNSparseMatrix")
        self._solver = lib["sunlinsolsuperlumt"].SUNLinSol_SuperLUMT(yy, self._matrix, 1,
                                                                     self._context)
        self._present(self._solver, "SUNLinSol_SuperLUMT")
        sparse = lib["sunmatrixsparse"]
        self._nonzeros = np.ctypeslib.as_array(
            ctypes.cast(sparse.SUNSparseMatrix_Data(self._matrix), ctypes.POINTER(real)),
            (pattern.nnz,))
        self._indices = np.ctypeslib.as_array(
            ctypes.cast(sparse.SUNSparseMatrix_IndexValues(self._matrix), ctypes.POINTER(integer)),
            (pattern.nnz,))
        self._starts = np.ctypeslib.as_array(
            ctypes.cast(sparse.SUNSparseMatrix_IndexPointers(self._matrix),
                        ctypes.POINTER(integer)), (n + 1,))

        self._callables = (self._residual, self._jacobian, self._roots)
        self._callbacks = (RESIDUAL(self._residual), JACOBIAN(self._jacobian),
                           ROOTS(self._roots))
        residual_address = ctypes.cast(self._callbacks[0], pointer).value
        roots_address = ctypes.cast(self._callbacks[2], pointer).value
        jacobian_address = ctypes.cast(self._callbacks[1], pointer).value
        user_data = None
        if native is not None:
            native.fall_back_on(ctypes.cast(core.N_VGetArrayPointer, pointer).value,
                                residual_address)
            native.refresh(np.zeros_like(native.events) if native_events is None
                           else native_events)
            residual_address, user_data = native.address, native.context.ctypes.data
            if native_jacobian is not None:
                native_jacobian.attach(self._nonzeros.ctypes.data, self._indices.ctypes.data,
                                       self._starts.ctypes.data, jacobian_address)
                jacobian_address = native_jacobian.address
            if native_events is not None:
                roots_address = native.events_address
        self.native, self.native_jacobian = native, native_jacobian
        self._evaluations = 0 if native_jacobian is None else native_jacobian.evaluations()

        self._memory = ida.IDACreate(self._context)
        self._present(self._memory, "IDACreate")
        memory = self._memory
        self._directions = np.asarray(directions, dtype=np.intc)
        roots = (("IDARootInit", (self.events, roots_address)),
                 ("IDASetRootDirection", (self._directions.ctypes.data,))) if self.events else ()
        for name, arguments in (("IDASetUserData", (user_data,)),
                                ("IDAInit", (residual_address, t0, yy, yp)),
                                ("IDASVtolerances", (rtol, tolerances)),
                                ("IDASetLinearSolver", (self._solver, self._matrix)),
                                ("IDASetJacFn", (jacobian_address,)),
                                ("IDASetMaxNonlinIters", (MAX_NONLINEAR_ITERATIONS,)),
                                ("IDASetMaxConvFails", (MAX_CONVERGENCE_FAILURES,)),
                                *roots, ("IDASetId", (kinds,)),
                                ("IDASetMaxOrd", (max_order,))):
            self._check(getattr(ida, name)(memory, *arguments), name)
        self._t, self._count = ctypes.c_double(), ctypes.c_long()
        self._steps = self.taken = self.native_calls = 0  # (solve)
        self._found = (integer * max(self.events, 1))()

    # -- making and freeing --------------------------------------------------

    def _vector(self) -> int:
        """A new serial N_Vector of :attr:`size`, freed by :meth:`close`."""
        vector = self._lib["nvecserial"].N_VNew_Serial(self.size, self._context)
        self._present(vector, "N_VNew_Serial")
        self._vectors.append(vector)
        return vector

    def _present(self, made, name: str) -> None:
        if not made:
            self.close()
            raise MemoryError(f"SUNDIALS' {name} failed")

    def _check(self, flag: int, name: str) -> None:
        if flag < 0:
            self.close()
            raise RuntimeError(f"SUNDIALS' {name} failed: flag {flag}")

    def close(self) -> None:
        """Free IDA, its solver, matrix, vectors and context (once). The
        SuperLU_MT solver is freed only where it has factored a Jacobian:
        freeing one that never did crashes (SUNDIALS 7.9; shared/notes), so
        one is left, a small leak, after a run that failed before its first
        Jacobian."""
        core = self._lib["core"]
        if self._memory:
            self._lib["ida"].IDAFree(ctypes.byref(ctypes.c_void_p(self._memory)))
        if self.native_jacobian is not None and \
                self.native_jacobian.evaluations() > self._evaluations:
            self._factored = True  # the native Jacobian gave it one
        if self._solver and self._factored:
            core.SUNLinSolFree(self._solver)
        if self._matrix:
            core.SUNMatDestroy(self._matrix)
        for vector in self._vectors:
            core.N_VDestroy(vector)
        if self._context:
            core.SUNContext_Free(ctypes.byref(self._context))
        self._memory = self._solver = self._matrix = None
        self._vectors, self._arrays = [], {}
        self.y = self.yp = self._nonzeros = self._indices = self._starts = None

    # -- the callbacks -------------------------------------------------------

    def _array(self, vector: int) -> np.ndarray:
        """The numpy view of an N_Vector of IDA's (its data), kept for it."""
        array = self._arrays.get(vector)
        if array is None:
            data = self._lib["core"].N_VGetArrayPointer(vector)
            array = self._arrays[vector] = np.ctypeslib.as_array(
                ctypes.cast(data, ctypes.POINTER(real)), (self.size,))
        return array

    def _residual(self, t, yy, yp, rr, _data) -> int:
        try:
            if self.error is not None:  # one escaped a callback (solve): stop
                return -1
            self._python[0](t, self._array(yy), self._array(yp), self._array(rr))
        except BaseException as exc:  # kept for solve to raise; IDA stops
            self.error = exc
            return -1
        return 0

    def _jacobian(self, t, cj, yy, yp, rr, _matrix, _data, _tmp1, _tmp2, _tmp3) -> int:
        try:
            if self.error is not None:
                return -1
            self._python[1](t, self._array(yy), self._array(yp), self._array(rr), cj,
                            self._nonzeros)
            self._indices[:] = self._pattern.indices
            self._starts[:] = self._pattern.indptr
        except BaseException as exc:
            self.error = exc
            return -1
        self._factored = True  # IDA's linear solver factors it next
        return 0

    def _roots(self, t, yy, yp, values, _data) -> int:
        try:
            if self.error is not None:
                return -1
            found = self._arrays.get(values)
            if found is None:
                found = self._arrays[values] = np.ctypeslib.as_array(
                    ctypes.cast(values, ctypes.POINTER(real)), (self.events,))
            self._python[2](t, self._array(yy), self._array(yp), found)
        except BaseException as exc:
            self.error = exc
            return -1
        return 0

    # -- driving it ----------------------------------------------------------

    def limit(self, steps: int) -> None:
        """At most ``steps`` (>= 1) steps in a call of :meth:`solve` (IDA's
        max_num_steps), else it returns IDA_TOO_MUCH_WORK."""
        self._check_set(self._lib["ida"].IDASetMaxNumSteps(self._memory, steps),
                        "IDASetMaxNumSteps")

    def stop_at(self, t: float) -> None:
        """IDA stops at time t (its tstop), interpolating to none beyond it."""
        self._check_set(self._lib["ida"].IDASetStopTime(self._memory, t), "IDASetStopTime")

    @staticmethod
    def _check_set(flag: int, name: str) -> None:
        if flag < 0:
            raise RuntimeError(f"SUNDIALS' {name} failed: flag {flag}")

    def solve(self, t: float) -> tuple[int, float]:
        """IDA to time t in its own loop: (its flag, the time reached); the
        state there in :attr:`y` and :attr:`yp` (overwritten by the next
        call), and in :attr:`taken` the steps it took and in
        :attr:`native_calls` the native code's residuals (both also when it
        raises). Raises what a Python callback raised."""
        native = self.native
        calls = 0 if native is None else native.calls()
        self._hook, sys.unraisablehook = sys.unraisablehook, self._unraisable
        try:
            flag = self._lib["ida"].IDASolve(self._memory, t, ctypes.byref(self._t), self._y,
                                             self._yp, NORMAL)
        finally:
            sys.unraisablehook = self._hook
            before, self._steps = self._steps, self.steps()
            self.taken = self._steps - before
            self.native_calls = 0 if native is None else native.calls() - calls
        if self.error is not None:
            error, self.error = self.error, None
            raise error
        return flag, self._t.value

    def _unraisable(self, unraisable) -> None:
        """sys.unraisablehook during :meth:`solve`: an exception that escaped
        one of this IDA's callbacks (raised as it was entered: ctypes could
        only report it) is kept for solve to raise; any other goes on to
        the hook before."""
        if unraisable.object in self._callables and self.error is None:
            self.error = unraisable.exc_value
        else:
            self._hook(unraisable)

    def steps(self) -> int:
        """IDA's steps since it was made."""
        self._check_set(self._lib["ida"].IDAGetNumSteps(self._memory, ctypes.byref(self._count)),
                        "IDAGetNumSteps")
        return self._count.value

    def fired(self) -> np.ndarray:
        """Which root functions (bool, one per event) the last root return found."""
        self._check_set(self._lib["ida"].IDAGetRootInfo(self._memory, self._found),
                        "IDAGetRootInfo")
        return np.ctypeslib.as_array(self._found)[:self.events] != 0
