"""What the tests share: the paper's numbers, small cases built in Python,
and the command line run in-process (fixtures are in conftest.py)."""

import subprocess
import sys
from pathlib import Path

from porolines.case import Case

A0 = 1.25 / 105.25  # the paper's port radius over the cell radius
ALPHA = 0.004  # 16 mL/min with the paper's fitted K k
CASES = Path(__file__).resolve().parent.parent / "cases"


def dimensionless_case(phases, beta=0.0, law="kelvin-voigt", law_parameters=None, cycles=1,
                       events=None, geometry="cylindrical", a0=None, permeability="constant",
                       porosity=None, piston=None, **numerics):
    """A dimensionless case with the paper's a0 (or ``a0``); ``phases`` as
    dicts; ``piston`` at the wall (impermeable, drained) or None."""
    if law == "kelvin-voigt" and beta == 0.0 and law_parameters is None:
        law = "hertz"
    return Case(
        dimensionless=dict(a0=A0 if a0 is None else a0, beta=beta, geometry=geometry,
                           porosity=porosity, piston=piston),
        permeability=dict(name=permeability),
        law=dict(name=law, parameters=law_parameters or {}),
        schedule=dict(phases=phases, cycles=cycles),
        events=events or {},
        numerics=numerics,
    )


def q16_phases(injection=90.0, relaxation=90.0):
    return [dict(rate=ALPHA, duration=injection), dict(rate=0.0, duration=relaxation)]


def run(capsys, *args):
    """``porolines ARGS`` in this process: (exit status, stdout, stderr)."""
    from porolines import cli

    status = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def errors_against_lagrangian(phases, times, a0, case_for, cells=(100, 200), d=2, beta=5.0):
    """porolines' largest relative error in a(t) at ``times`` against
    tests/lagrangian.py (Kelvin-Voigt on Hertz, ``phases`` as it takes them,
    in d dimensions), Richardson-extrapolated from 400 and 800 nodes, for
    each grid of ``cells``; ``case_for(cells)`` makes porolines' case. The
    reference itself must be converging (its two grids agree to 1e-5)."""
    import lagrangian
    import numpy as np
    import porolines

    law = porolines.create_law("kelvin-voigt", beta=beta)
    coarse, fine = (lagrangian.cavity_radius(m, a0, law.elastic, beta, phases, times, d)
                    for m in (400, 800))
    assert np.max(np.abs(coarse / fine - 1)) < 1e-5
    reference = (4 * fine - coarse) / 3  # both second order
    errors = []
    for n in cells:
        sol = porolines.solve(case_for(n))
        keep = sol.distinct  # one value per time
        a = np.interp(times, sol["time"][keep], sol["cavity radius"][keep])
        errors.append(np.max(np.abs(a / reference - 1)))
    return errors


class Holder:
    """Another process that holds the lock of ``out`` (exclusive, or
    ``shared``) until it is closed; porolines.files.Busy if it cannot
    take it."""

    def __init__(self, out: Path, shared: bool = False):
        code = ("import sys\nfrom porolines import files\n"
                f"try: k = files.acquire({str(out)!r}, shared={shared})\n"
                "except files.Busy as e: print('busy', e, flush=True); sys.exit()\n"
                "print('held', flush=True); sys.stdin.read(); files.release(k)")
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
        said = self.proc.stdout.readline().strip()
        if said.startswith("busy"):
            from porolines import files

            self.proc.wait()
            raise files.Busy(said[5:])
        assert said == "held", said
        self.pid = self.proc.pid

    def close(self):
        self.proc.stdin.close()
        assert self.proc.wait(timeout=60) == 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if exc[0] is None:
            self.close()
        else:
            self.proc.kill()
            self.proc.wait()


class NativeCall:
    """Calls IDA's native callbacks (porolines.kernel.dae_native_residual,
    dae_native_events) as IDA would, on N_Vectors of SUNDIALS' own, for
    tests: ``native`` a porolines.residual.NativeResidual, refreshed with
    what its discretisation holds now (and no events on); a fallback that
    records its calls (``fallbacks``) and writes NaN."""

    def __init__(self, native):
        import ctypes

        import numpy as np

        from porolines import sundials

        lib = sundials._libraries()
        self.core, self.native, self.size = lib["core"], native, 2 * native.disc.grid.cells + 1
        self.context = ctypes.c_void_p()
        assert self.core.SUNContext_Create(0, ctypes.byref(self.context)) == 0
        self.vectors = [lib["nvecserial"].N_VNew_Serial(self.size, self.context) for _ in range(3)]
        self.arrays = [np.ctypeslib.as_array(ctypes.cast(self.core.N_VGetArrayPointer(v),
                                                         ctypes.POINTER(ctypes.c_double)),
                                             (self.size,)) for v in self.vectors]
        self.fallbacks = []

        def fallback(t, yy, yp, rr, data):
            self.fallbacks.append(t)
            self.arrays[2][:] = np.nan
            return 0

        self._fallback = sundials.RESIDUAL(fallback)
        native.fall_back_on(ctypes.cast(self.core.N_VGetArrayPointer, ctypes.c_void_p).value,
                            ctypes.cast(self._fallback, ctypes.c_void_p).value)
        native.refresh(np.zeros_like(native.events))

    @staticmethod
    def prototype(kind):
        """``kind`` (a sundials callback type) as a function called with the
        GIL held, as IDA calls it through ctypes' PyDLL (the native root
        function asks Python for signals)."""
        import ctypes

        return ctypes.PYFUNCTYPE(kind._restype_, *kind._argtypes_)

    def residual(self, y, yp):
        """F(t, y, y') by the native residual (2N + 1,), and its flag."""
        from porolines import sundials

        self.arrays[0][:], self.arrays[1][:] = y, yp
        function = self.prototype(sundials.RESIDUAL)(self.native.address)
        flag = function(0.0, *self.vectors, self.native.context.ctypes.data)
        return self.arrays[2].copy(), flag

    def events(self, y, yp):
        """The end events (4,) by the native root function, and its flag."""
        import ctypes

        import numpy as np

        from porolines import sundials

        self.arrays[0][:], self.arrays[1][:] = y, yp
        values = np.full(4, np.nan)
        function = self.prototype(sundials.ROOTS)(self.native.events_address)
        flag = function(0.0, self.vectors[0], self.vectors[1], values.ctypes.data,
                        self.native.context.ctypes.data)
        return values, flag

    def close(self):
        import ctypes

        for vector in self.vectors:
            self.core.N_VDestroy(vector)
        self.core.SUNContext_Free(ctypes.byref(self.context))


def native_jacobian_call(disc, native_call, y, yp, cj, python=True):
    """IDA's Jacobian at (y, y', cj) both ways, for tests: the grouped
    difference quotients in Python (porolines.jacobian.GroupedJacobian, as
    IDA's integrator builds it) and the native Jacobian
    (porolines.kernel.dae_native_jacobian) through ``native_call`` (a
    NativeCall), on arrays of their own: (python, native, flag, the native
    one's row indices, column starts, its fallback's calls); ``python``
    False: not the Python one (None), and res NaN."""
    import ctypes

    import numpy as np

    from porolines import sundials
    from porolines.jacobian import GroupedJacobian, NativeJacobian

    scale = np.full(disc.size, 1e-3)
    scale[-1] = 1.0
    grouped = GroupedJacobian(disc.residual, disc.sparsity(), disc.column_groups(), scale,
                              exact=(disc.stress_jacobian, *disc.stress_block()))
    native = native_call.native
    made = NativeJacobian(grouped, native)
    native.refresh(np.zeros_like(native.events))
    res, values = np.full(disc.size, np.nan), None
    if python:
        disc.residual(0.0, y, yp, res)
        values = np.empty(grouped.rows.size)
        grouped(0.0, y, yp, res, cj, values)
    data, indices = np.full(grouped.rows.size, np.nan), np.zeros(grouped.rows.size, np.int32)
    starts, fallbacks = np.zeros(disc.size + 1, np.int32), []

    def fallback(*args):
        fallbacks.append(args[0])
        return 0

    keep = sundials.JACOBIAN(fallback)
    made.attach(data.ctypes.data, indices.ctypes.data, starts.ctypes.data,
                ctypes.cast(keep, ctypes.c_void_p).value)
    arrays, vectors = native_call.arrays, native_call.vectors
    arrays[0][:], arrays[1][:], arrays[2][:] = y, yp, res
    flag = native_call.prototype(sundials.JACOBIAN)(made.address)(
        0.0, cj, *vectors, None, native.context.ctypes.data, None, None, None)
    return values, data, flag, indices, starts, fallbacks


def beside(function, calls: list):
    """``function`` wrapped so that each call says whether other threads
    ran during it: a thread waiting on an event (its lock, the GIL let go)
    is let go just before the call, and needs the GIL to note the time it
    ran; ``calls`` gets (start, when it ran, end) of each call. A call that
    holds the GIL throughout keeps the thread waiting to its end (the
    thread may note its time just before ``end`` is taken); one that lets
    it go (numba's nogil, ctypes' CDLL) lets it run at once, within a
    fraction of a ms here: :func:`ran_during`."""
    import threading
    import time

    def wrapped(*args):
        go, ran = threading.Event(), []
        thread = threading.Thread(target=lambda: (go.wait(), ran.append(time.monotonic())))
        thread.start()
        start = time.monotonic()
        go.set()
        try:
            return function(*args)
        finally:
            end = time.monotonic()
            thread.join()
            calls.append((start, ran[0], end))
    return wrapped


def ran_during(calls: list) -> bool:
    """Whether, in a call of 10 ms or more that :func:`beside` watched,
    the other thread ran in the first half of it."""
    return any(end - start >= 0.01 and ran - start < (end - start) / 2
               for start, ran, end in calls)
