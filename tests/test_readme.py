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
import pytest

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


def test_what_the_commands_write_beside_a_case_is_ignored_by_git(tmp_path):
    """porolines run, plot --format and export write beside cases/q16.yaml:
    all of it is in .gitignore, so that the README's commands leave a clone clean."""
    root = README.parent
    if not (root / ".git").exists():
        pytest.skip("not a git checkout")
    written = ["q16.h5", "q16.partial.h5", "q16.csv", "q16_profiles.csv",
               *(f"q16_{plot}.{fmt}" for plot in ("area", "pressure", "spacetime", "profiles")
                 for fmt in ("png", "pdf", "svg"))]
    found = subprocess.run(["git", "check-ignore", "--no-index", *(f"cases/{n}" for n in written)],
                           cwd=root, capture_output=True, text=True).stdout.split()
    assert sorted(found) == sorted(f"cases/{n}" for n in written)
    assert subprocess.run(["git", "check-ignore", "-q", "cases/q16.yaml"], cwd=root).returncode == 1
