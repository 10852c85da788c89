"""IDA's own loop, step count and roots, through SUNDIALS' C API: what
scikit-sundae 1.2 keeps to itself.

scikit-sundae builds IDA (its memory, linear solver and the callbacks into
Python) and steps it, but each call of its ``step`` costs about 17 us
beyond IDA's own work (its result object, copies, event records), as much
as a step of IDA at N = 50, and it tells neither IDA's step count nor
anything between its calls. :class:`Direct` takes the IDA memory of a
solver it built and calls ``IDASolve`` itself, with vectors of its own for
the result, sets ``IDASetStopTime`` and ``IDASetMaxNumSteps``, and reads
``IDAGetNumSteps`` and ``IDAGetRootInfo``. The
callbacks stay scikit-sundae's: a Python exception raised in one (a law's
error, an interrupt) comes back from ``IDASolve`` as it comes back from
scikit-sundae's ``step`` (ctypes' PyDLL holds the GIL and raises the error
the callback left).

The IDA memory is a field of scikit-sundae's Cython object, not an
attribute: in scikit-sundae 1.2.0 the object holds it, then its
SUNContext, right after its header and vtable pointer, and IDA's memory
starts with the SUNContext it was made with. :meth:`Direct.of` takes the
memory only for scikit-sundae 1.2, where the object has that version's
size and the two contexts agree; else None, and the caller steps IDA
through scikit-sundae. It also clears SUNDIALS' error handlers of that
context, which print every failure to stderr: the caller reports it.
"""

import ctypes
import functools
import glob
import os

import numpy as np
import sksundae

NORMAL = 1  # IDA_NORMAL: to the output time, interpolated there
VERSION = "1.2."  # scikit-sundae's versions whose object layout this reads
SIZE, MEMORY = 144, 24  # scikit-sundae 1.2.0's IDA object: its size, its memory's offset


@functools.cache
def _libraries():
    """The SUNDIALS libraries scikit-sundae's wheel bundles (loaded already),
    with the prototypes used here: (ida, nvecserial, core), or None."""
    folder = os.path.join(os.path.dirname(os.path.dirname(sksundae.__file__)),
                          "scikit_sundae.libs")
    found = [sorted(glob.glob(os.path.join(folder, f"libsundials_{name}-*.so*")))
             for name in ("ida", "nvecserial", "core")]
    if not all(found):
        return None
    ida, nvec, core = (ctypes.PyDLL(paths[0]) for paths in found)
    pointer, real = ctypes.c_void_p, ctypes.c_double
    ida.IDASolve.argtypes = [pointer, real, ctypes.POINTER(real), pointer, pointer, ctypes.c_int]
    ida.IDASetStopTime.argtypes = [pointer, real]
    ida.IDAGetNumSteps.argtypes = [pointer, ctypes.POINTER(ctypes.c_long)]
    ida.IDAGetRootInfo.argtypes = [pointer, ctypes.POINTER(ctypes.c_int)]
    ida.IDASetMaxNumSteps.argtypes = [pointer, ctypes.c_long]
    nvec.N_VNew_Serial.argtypes = [ctypes.c_int, pointer]  # sunindextype: int in this build
    nvec.N_VNew_Serial.restype = pointer
    core.N_VGetArrayPointer.argtypes = [pointer]
    core.N_VGetArrayPointer.restype = ctypes.POINTER(real)
    core.N_VDestroy.argtypes = [pointer]
    core.N_VDestroy.restype = None
    core.SUNContext_ClearErrHandlers.argtypes = [pointer]
    return ida, nvec, core


class Direct:
    """The IDA memory of a ``sksundae.ida.IDA`` (initialised: init_step),
    driven through the C API (the module docstring). ``size``: the number
    of unknowns; ``events``: of root functions."""

    def __init__(self, memory: int, context: int, size: int, events: int, libraries):
        self._ida, nvec, self._core = libraries
        self._memory = ctypes.c_void_p(memory)
        self._vectors = [nvec.N_VNew_Serial(size, context) for _ in range(2)]
        if not all(self._vectors):
            raise MemoryError("N_VNew_Serial failed")
        self.y, self.yp = (np.ctypeslib.as_array(self._core.N_VGetArrayPointer(v), (size,))
                           for v in self._vectors)
        self._t, self._count = ctypes.c_double(), ctypes.c_long()
        self._roots = (ctypes.c_int * max(events, 1))()
        self.events = events

    @classmethod
    def of(cls, solver, size: int, events: int) -> "Direct | None":
        """The IDA memory of ``solver`` so driven, or None where it cannot
        be found as the module docstring says."""
        inner = getattr(solver, "_IDA__IDA", None)
        if not sksundae.__version__.startswith(VERSION) or inner is None or \
                type(inner).__basicsize__ != SIZE:
            return None
        libraries = _libraries()
        memory = ctypes.c_void_p.from_address(id(inner) + MEMORY).value
        context = ctypes.c_void_p.from_address(id(inner) + MEMORY + 8).value
        if libraries is None or not memory or not context or \
                ctypes.c_void_p.from_address(memory).value != context:
            return None
        # SUNDIALS prints its errors to stderr; porolines says what failed, once
        libraries[2].SUNContext_ClearErrHandlers(context)
        return cls(memory, context, size, events, libraries)

    def limit(self, steps: int) -> None:
        """At most ``steps`` (>= 1) steps in a call of :meth:`solve` (IDA's
        max_num_steps), else it returns IDA_TOO_MUCH_WORK."""
        if self._ida.IDASetMaxNumSteps(self._memory, steps) < 0:
            raise RuntimeError("IDASetMaxNumSteps failed")

    def stop_at(self, t: float) -> None:
        """IDA stops at time t (its tstop), interpolating to none beyond it."""
        if self._ida.IDASetStopTime(self._memory, t) < 0:
            raise RuntimeError("IDASetStopTime failed")

    def solve(self, t: float) -> tuple[int, float]:
        """IDA to time t in its own loop: (its flag, the time reached);
        the state there in :attr:`y` and :attr:`yp` (overwritten by the
        next call)."""
        flag = self._ida.IDASolve(self._memory, t, ctypes.byref(self._t), self._vectors[0],
                                  self._vectors[1], NORMAL)
        return flag, self._t.value

    def steps(self) -> int:
        """IDA's steps since its last (re)initialisation."""
        if self._ida.IDAGetNumSteps(self._memory, ctypes.byref(self._count)) < 0:
            raise RuntimeError("IDAGetNumSteps failed")
        return self._count.value

    def fired(self) -> np.ndarray:
        """Which root functions (bool, one per event) the last root return found."""
        if self._ida.IDAGetRootInfo(self._memory, self._roots) < 0:
            raise RuntimeError("IDAGetRootInfo failed")
        return np.ctypeslib.as_array(self._roots)[:self.events] != 0

    def close(self) -> None:
        """Free the result vectors (before the IDA memory whose context made them)."""
        for vector in self._vectors:
            self._core.N_VDestroy(vector)
        self._vectors = []
        self.y = self.yp = None
