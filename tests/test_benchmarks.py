"""The benchmark scripts keep working (run once at a tiny size); the speed
targets themselves live in the benchmarks, not in timed tests."""

import re
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


def run(script, *args, timeout=600):
    done = subprocess.run([sys.executable, BENCH / script, *args], capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_compare_runs_at_a_tiny_size(tmp_path):
    out = run("compare.py", "--quick", "--write", str(tmp_path / "r.md"))
    assert (tmp_path / "r.md").read_text().startswith("# Benchmark results")
    rows = {m.group(1): float(m.group(2)) for m in
            re.finditer(r"^\| (porolines[^|]*|scipy [^|]*|explicit [^|]*) \| [^|]+ \| [^|]+ \| [^|]+ \| [^|]+ \| "
                        r"([0-9.e+-]+) \|", out, re.M)}
    assert len(rows) == 6
    # every method solved the same problem: errors against the reference are small
    assert all(error < 1e-4 for error in rows.values()), rows
    assert "Log-log slope" in out


def test_solver_benchmark_runs_at_a_tiny_size():
    out = run("solver.py", "--repeat", "1", "--largest", "200")
    assert re.search(r"steps\s+9\d\d", out), out
    assert "log-log slope" in out
