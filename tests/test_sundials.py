"""porolines.sundials.IDA, IDA made through SUNDIALS' C API, on problems with
known solutions: its steps, roots, Python callbacks' errors, and freeing
one that never stepped (which crashed)."""

import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from porolines import sundials

pytestmark = pytest.mark.skipif(not sundials.available(), reason="no SUNDIALS 7 found")


def decay(residual=None, events=None, directions=(-1,)):
    """y' = -y (y(0) = 1) and the algebraic z = y^2, as IDA of its own; the
    event y - 1/2 (at t = ln 2) unless ``events`` is given."""
    def f(t, y, yp, res):
        res[0] = yp[0] + y[0]
        res[1] = y[1] - y[0] ** 2

    def jacobian(t, y, yp, res, cj, data):  # CSC of [[cj + 1, 0], [-2 y, 1]]
        data[:] = [cj + 1.0, -2.0 * y[0], 1.0]

    def half(t, y, yp, values):
        values[0] = y[0] - 0.5

    pattern = sp.csc_matrix(np.array([[1.0, 0.0], [1.0, 1.0]]))
    pattern.sort_indices()
    return sundials.IDA(0.0, np.array([1.0, 1.0]), np.array([-1.0, -2.0]), rtol=1e-9,
                        atol=np.full(2, 1e-12), max_order=5, algebraic=[1], pattern=pattern,
                        residual=residual or f, jacobian=jacobian, events=events or half,
                        directions=list(directions))


def test_ida_of_its_own_solves_to_its_tolerance_and_stops_at_a_root():
    """y = e^-t and z = y^2 to IDA's tolerance; the root of y - 1/2 found
    at ln 2 and said by fired(); the steps counted and capped."""
    ida = decay()
    try:
        ida.limit(10_000)
        flag, t = ida.solve(2.0)
        assert flag == 2 and ida.fired().tolist() == [True]  # IDA_ROOT_RETURN
        assert t == pytest.approx(math.log(2.0), rel=1e-7)
        first = ida.taken
        flag, t = ida.solve(2.0)
        assert flag == 0 and t == 2.0
        assert ida.y == pytest.approx([math.exp(-2.0), math.exp(-4.0)], rel=1e-7)
        assert ida.steps() == first + ida.taken and ida.taken > 0
        ida.limit(1)
        flag, _ = ida.solve(10.0)
        assert flag == -1 and ida.taken == 1  # IDA_TOO_MUCH_WORK after one step
    finally:
        ida.close()


def test_a_python_callbacks_error_comes_out_of_solve_with_its_steps():
    """An exception raised in a Python callback stops IDA and is raised by
    solve, with the steps taken before it counted."""
    calls = [0]

    def failing(t, y, yp, res):
        calls[0] += 1
        if calls[0] == 60:
            raise KeyboardInterrupt
        res[0] = yp[0] + y[0]
        res[1] = y[1] - y[0] ** 2

    ida = decay(residual=failing)
    try:
        ida.limit(10_000)
        with pytest.raises(KeyboardInterrupt):
            ida.solve(2.0)
        assert 0 < ida.taken == ida.steps() < 60
    finally:
        ida.close()


FREED = """
import numpy as np
sys_path = {path!r}
import sys; sys.path.insert(0, sys_path)
from test_sundials import decay
for _ in range(3):
    decay().close()  # never stepped
def failing(t, y, yp, res):
    raise ValueError("at once")
ida = decay(residual=failing)
ida.limit(100)
try:
    ida.solve(1.0)
except ValueError:
    pass
ida.close()
print("freed")
"""


def test_an_ida_that_never_stepped_or_failed_at_once_is_freed_without_a_crash():
    """Freeing a SuperLU_MT solver that never factored a Jacobian crashes
    (SUNDIALS 7.9): IDA made and closed unstepped, or closed after its first
    residual raised, must not (in a process of its own: a crash is a
    failure here, not the end of the test run)."""
    from pathlib import Path

    code = FREED.format(path=str(Path(__file__).parent))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "freed"


def test_an_interrupt_raised_as_a_callback_is_entered_still_stops_ida(monkeypatch):
    """Python raises a signal's KeyboardInterrupt at the first instruction it
    runs, which may be a ctypes callback's before its own code: ctypes can
    only report it as unraisable and hands IDA 0. solve keeps it all the
    same, IDA stops at the next callback, solve raises it, and the
    unraisable hook is given back."""
    calls, jacobian = [0], sundials.IDA._jacobian

    def entered(self, *args):
        calls[0] += 1
        if calls[0] == 3:
            raise KeyboardInterrupt  # outside the callback's own try
        return jacobian(self, *args)

    monkeypatch.setattr(sundials.IDA, "_jacobian", entered)
    hook = sys.unraisablehook
    ida = decay()
    try:
        ida.limit(10_000)
        with pytest.raises(KeyboardInterrupt):
            ida.solve(2.0)
        assert calls[0] == 3 and sys.unraisablehook is hook
    finally:
        ida.close()
