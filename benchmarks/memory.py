"""Peak memory of `porolines run` against the length of the run.

    python benchmarks/memory.py [--cells 1600 6400] [--cycles 1 10 40] [--write [PATH]]

Each run is the q16 case (outputs every 1 s) with the given number of cells
and cycles, run by the command line in a fresh process, which reports its
own peak resident memory (getrusage's ru_maxrss). Target (issue 13): peak
memory flat in the length of the run, at most 500 MiB for any run at
N <= 6400. ``--write`` puts the table in benchmarks/RESULTS.md, or PATH (section
"Memory").
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import report  # noqa: E402

CASE = HERE.parent / "cases" / "q16.yaml"
TARGET_MIB = 500
PROBE = """
import json, resource, sys, time
from porolines import cli
started = time.perf_counter()
status = cli.main(sys.argv[1:])
print(json.dumps({"status": status, "wall": time.perf_counter() - started,
                  "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def measure(cells: int, cycles: int, folder: Path) -> dict:
    """One run in a fresh process: its peak memory, wall time and file size."""
    out = folder / f"q16_{cells}_{cycles}.h5"
    args = ["run", str(CASE), "-o", str(out), "--force", "--set", f"numerics.cells={cells}",
            "--set", f"schedule.cycles={cycles}"]
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True,
                          env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if result["status"] != 0:
        raise RuntimeError(done.stderr)
    result.update(cells=cells, cycles=cycles, file_mb=out.stat().st_size / 1e6)
    return result


def table(rows: list[dict]) -> str:
    lines = ["| N | cycles | peak memory, MiB | wall s | result file, MB |", "|---|---|---|---|---|"]
    lines += [f"| {r['cells']} | {r['cycles']} | {r['peak_mib']:.0f} | {r['wall']:.1f} | "
              f"{r['file_mb']:.1f} |" for r in rows]
    return "\n".join(lines)


def verdict(rows: list[dict]) -> str:
    worst = max(r["peak_mib"] for r in rows)
    growth = []
    for cells in sorted({r["cells"] for r in rows}):
        mine = sorted((r for r in rows if r["cells"] == cells), key=lambda r: r["cycles"])
        growth.append(f"N = {cells}: {mine[-1]['peak_mib'] / mine[0]['peak_mib']:.2f}x from "
                      f"{mine[0]['cycles']} to {mine[-1]['cycles']} cycles")
    met = "met" if worst <= TARGET_MIB else "NOT met"
    return (f"Largest peak {worst:.0f} MiB (target <= {TARGET_MIB} MiB: {met}); "
            + "; ".join(growth) + ".")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, nargs="+", default=[1600, 6400])
    parser.add_argument("--cycles", type=int, nargs="+", default=[1, 10, 40])
    report.write_option(parser)
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for cells in args.cells:
            for cycles in args.cycles:
                rows.append(measure(cells, cycles, Path(folder)))
                print(table(rows[-1:]).splitlines()[-1], flush=True)
    text = (f"`python benchmarks/memory.py` ({time.strftime('%Y-%m-%d')}): `porolines run "
            "cases/q16.yaml` with outputs every 1 s, each in a fresh process (peak resident "
            "memory from getrusage).\n\n" + table(rows) + "\n\n"
            + verdict(rows))
    report.publish({"Memory": text}, args.write)


if __name__ == "__main__":
    main()
