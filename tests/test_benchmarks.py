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
    errors = [float(m.group(1)) for m in
              re.finditer(r"^\| (?:porolines|scipy|explicit)[^|]* \| [^|]+ \| [^|]+ \| [^|]+ \| "
                          r"[^|]+ \| ([0-9.e+-]+) \|", out, re.M)]
    assert len(errors) == 6 + 4  # q16: porolines, 4 scipy, RK23; elastic: porolines, 2 scipy, RK23
    # every method solved the same problem to the target error
    assert all(e <= 1e-6 for e in errors), errors
    # RK23's median step as a fraction of its stability limit (computed from the
    # spectrum): far below it with beta = 5 (accuracy-limited), at it for the
    # elastic law (stability-limited)
    fractions = [float(x) for x in re.findall(r"h rho = [0-9.e+-]+, ([0-9.e+-]+) of the limit", out)]
    assert len(fractions) == 2
    assert fractions[0] < 0.2 and 0.8 < fractions[1] <= 1.0, fractions
    assert "Log-log slope" in out


def test_solver_benchmark_runs_at_a_tiny_size():
    out = run("solver.py", "--repeat", "1", "--largest", "200")
    assert re.search(r"steps\s+9\d\d", out), out
    assert "log-log slope" in out
