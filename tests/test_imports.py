"""Commands import only what they need (the start-up of a command is mostly
imports): checked by the modules a fresh process has loaded, not by timing."""

import json
import subprocess
import sys
from pathlib import Path

CASE = Path(__file__).resolve().parent.parent / "cases" / "q16.yaml"
HEAVY = ("pint", "pydantic", "scipy", "h5py", "matplotlib", "sksundae", "yaml")
PROBE = """
import json, sys
from porolines import cli
status = cli.main(sys.argv[1:])
print(json.dumps({"status": status, "loaded": sorted(m for m in sys.modules if "." not in m)}))
"""


def loaded(*args) -> set[str]:
    """The top-level modules loaded by ``porolines ARGS`` in a fresh process."""
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True,
                          env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["status"] == 0, done.stderr
    return set(report["loaded"])


def test_importing_porolines_loads_nothing_heavy():
    done = subprocess.run([sys.executable, "-c", "import sys, porolines; porolines.__version__; "
                           "print(' '.join(sys.modules))"], capture_output=True, text=True, check=True)
    assert not set(done.stdout.split()) & set(HEAVY + ("numpy",))


def test_validate_loads_neither_h5py_nor_matplotlib():
    modules = loaded("validate", str(CASE))
    assert {"pint", "pydantic", "scipy"} <= modules  # it validates, and finds the steady state
    assert not modules & {"h5py", "matplotlib", "sksundae", "numba"}  # numba: 0.15 s
    assert "dask" not in modules  # hidden from pint where installed (0.09 s)


def test_version_exits_before_loading_anything_heavy():
    done = subprocess.run([sys.executable, "-c", "import sys; from porolines import cli\n"
                           "try:\n    cli.main(['--version'])\nexcept SystemExit:\n"
                           "    print(' '.join(sys.modules))"], capture_output=True, text=True,
                          check=True)
    assert "porolines" in done.stdout
    assert not set(done.stdout.split()) & set(HEAVY + ("numpy",))


def test_a_run_without_plots_loads_no_matplotlib(tmp_path):
    case = tmp_path / "q.yaml"
    case.write_text(CASE.read_text().replace("cycles: 3", "cycles: 1").replace("cells: 400", "cells: 40"))
    modules = loaded("run", str(case), "--no-plots")
    assert "h5py" in modules and "matplotlib" not in modules
