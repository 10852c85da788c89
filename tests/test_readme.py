"""The README's Python API block runs as written (issue 26), in a fresh
process (so after nothing but its own imports), from a folder holding a
copy of the cases, on a coarse grid: the only change made to its text is
``numerics.cells=<any N>`` -> ``numerics.cells=40``."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py

from helpers import CASES

README = Path(__file__).resolve().parents[1] / "README.md"
CELLS = 40


def python_api_block(text: str) -> str:
    """The first ```python block under the heading "## Python API"."""
    section = re.search(r"^## Python API\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    assert section, "README.md has no '## Python API' section"
    block = re.search(r"^```python\n(.*?)^```", section.group(1), re.M | re.S)
    assert block, "the README's Python API section has no ```python block"
    return block.group(1)


def run_block(code: str, folder: Path) -> subprocess.CompletedProcess:
    """``code`` with its grid made coarse, run in a fresh process in
    ``folder`` (which gets a copy of the cases)."""
    small, substituted = re.subn(r"numerics\.cells=\d+", f"numerics.cells={CELLS}", code)
    assert substituted >= 1  # else the block would run at the case's 400 cells: slow
    shutil.copytree(CASES, folder / "cases")
    return subprocess.run([sys.executable, "-c", small], cwd=folder, capture_output=True,
                          text=True, timeout=300)


def test_the_python_api_block_runs_as_written(tmp_path):
    code = python_api_block(README.read_text())
    assert "import porolines" in code and "q16.h5" in code
    done = run_block(code, tmp_path)
    assert done.returncode == 0, f"the README's Python API block failed:\n{done.stderr}"
    with h5py.File(tmp_path / "q16.h5") as f:  # what sim.solve(output="q16.h5") wrote
        assert f["state/y"].shape[1] == 2 * CELLS + 1 and f.attrs["completed"]


def test_a_broken_block_fails(tmp_path):
    """The check above sees an error in the block (here, its first line
    made to call a name the API lacks)."""
    code = python_api_block(README.read_text()).replace(
        "import porolines\n", "import porolines\nporolines.no_such_function()\n", 1)
    done = run_block(code, tmp_path)
    assert done.returncode != 0 and "no_such_function" in done.stderr
