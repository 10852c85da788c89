"""How long the commands take to answer, against importing what they use.

    python benchmarks/latency.py [--repeat 9] [--write [PATH]]

Each command runs in a fresh process, the commands in turn (so that the
load of this shared machine falls on all of them alike), ``--repeat``
times; the median wall time of each counts. Goals (issue 12, goal 3):

- ``porolines --version`` at most 2x ``python -c "import numpy"``;
- ``porolines validate cases/q16.yaml`` at most 0.8x, and
- ``porolines run cases/q16.yaml`` at most 1.8x
  ``python -c "import numpy, scipy.integrate, h5py, matplotlib.pyplot"``;

and issue 22's goal 5: ``porolines run cases/q16.yaml --no-plots`` at most
0.8x that import line, ``porolines run cases/q16.yaml`` at most 1.5x.

``--write`` puts the table in the "Latency" section of benchmarks/RESULTS.md.
"""

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import report  # noqa: E402

CASE = HERE.parent / "cases" / "q16.yaml"
NUMPY = "import numpy"
STACK = "import numpy, scipy.integrate, h5py, matplotlib.pyplot"
GOALS = (("issue 12", "version", "numpy", 2.0), ("issue 12", "validate", "stack", 0.8),
         ("issue 12", "run", "stack", 1.8), ("issue 22", "result", "stack", 0.8),
         ("issue 22", "run", "stack", 1.5))
LOAD = os.getloadavg()[0]


def commands(folder: Path) -> dict[str, list[str]]:
    """The command lines timed, by name: two import lines and five commands
    (the installed ``porolines`` script next to this Python, as a user runs it);
    ``run --no-plots`` has no goal: it shows what the plots cost, and the same
    on the explicit integrator what loading the compiled march costs."""
    script = shutil.which("porolines", path=str(Path(sys.executable).parent)) or "porolines"
    return {
        "numpy": [sys.executable, "-c", NUMPY],
        "stack": [sys.executable, "-c", STACK],
        "version": [script, "--version"],
        "validate": [script, "validate", str(CASE)],
        "run": [script, "run", str(CASE), "-o", str(folder / "q16.h5"), "--force"],
        "result": [script, "run", str(CASE), "-o", str(folder / "q16.h5"), "--force", "--no-plots"],
        "explicit": [script, "run", str(CASE), "-o", str(folder / "q16.h5"), "--force",
                     "--no-plots", "--set", "numerics.integrator=explicit"],
    }


def cpu_seconds() -> float:
    """User and system CPU time of the finished child processes so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(line: list[str]) -> tuple[float, float, str]:
    """Wall and CPU time (s) of one run of ``line``, and its standard output."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cpu, started = cpu_seconds(), time.perf_counter()
    done = subprocess.run(line, capture_output=True, text=True, env=env)
    wall, cpu = time.perf_counter() - started, cpu_seconds() - cpu
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(line)} failed: {done.stderr}")
    return wall, cpu, done.stdout


def measure(repeat: int) -> tuple[dict, dict, float]:
    """Median wall and CPU time of each command, and the median of the wall
    time that ``porolines run`` prints (its solve, result file and plots)."""
    walls, cpus, inside = {}, {}, []
    with tempfile.TemporaryDirectory() as folder:
        lines = commands(Path(folder))
        timed(lines["run"])  # the first run fills pint's cache and the OS's file cache
        for _ in range(repeat):
            for name, line in lines.items():
                wall, cpu, out = timed(line)
                walls.setdefault(name, []).append(wall)
                cpus.setdefault(name, []).append(cpu)
                if name == "run":
                    inside.append(reported(out))
    median = lambda found: {k: statistics.median(v) for k, v in found.items()}  # noqa: E731
    return median(walls), median(cpus), statistics.median(inside)


def reported(out: str) -> float:
    """The time (s) a run's summary reports: its solve and result file, and its plots."""
    found = re.search(r"solve and result file ([0-9.]+) s[^,;]*(?:, plots ([0-9.]+) s)?", out)
    return float(found.group(1)) + float(found.group(2) or 0.0)


def text(medians: dict, cpus: dict, inside: float, repeat: int) -> str:
    labels = {"numpy": f'`python -c "{NUMPY}"`', "stack": f'`python -c "{STACK}"`',
              "version": "`porolines --version`", "validate": "`porolines validate cases/q16.yaml`",
              "run": "`porolines run cases/q16.yaml`",
              "result": "`porolines run cases/q16.yaml --no-plots`",
              "explicit": "`porolines run cases/q16.yaml --no-plots --set "
                          "numerics.integrator=explicit`"}
    lines = [report.machine(), "",
             f"`python benchmarks/latency.py` ({time.strftime('%Y-%m-%d')}): each command in a "
             f"fresh process, the seven in turn, {repeat} times; median wall times (the goals), "
             f"and median CPU times (user + system), which the load of other jobs on this "
             f"shared machine changes less. Load average at the start: {LOAD:.1f} on "
             f"{os.cpu_count()} cores.", "",
             "| command | median wall s | median CPU s |", "|---|---|---|"]
    lines += [f"| {labels[k]} | {v:.3f} | {cpus[k]:.3f} |" for k, v in medians.items()]
    lines.append("")
    for issue, name, base, goal in GOALS:
        ratio = medians[name] / medians[base]
        lines.append(f"**{issue.capitalize()}: {labels[name]} takes {ratio:.2f}x {labels[base]} "
                     f"(goal <= {goal:g}x: {'met' if ratio <= goal else 'NOT met'}).** "
                     f"CPU time: {cpus[name] / cpus[base]:.2f}x.")
    lines += ["", f"Of `porolines run`'s {medians['run']:.2f} s, {inside:.2f} s are what it reports "
              f"as its wall time (the solve, the HDF5 file and the four plots); the other "
              f"{medians['run'] - inside:.2f} s are the start: the imports (numpy, scipy, pint, "
              "pydantic, h5py, scikit-sundae; matplotlib is imported after the solve and counts "
              "in the reported time), the case's validation and the steady states. Without its "
              f"plots the run takes {medians['result']:.2f} s; on the explicit "
              f"integrator (the law called from Python, no compiled march to load from numba's "
              f"cache) {medians['explicit']:.2f} s."]
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    report.write_option(parser)
    args = parser.parse_args()
    medians, cpus, inside = measure(args.repeat)
    body = text(medians, cpus, inside, args.repeat)
    report.publish({"Latency": body}, args.write)


if __name__ == "__main__":
    main()
