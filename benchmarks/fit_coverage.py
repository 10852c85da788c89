"""Coverage of `porolines fit`'s 95 % intervals over noisy synthetic datasets,
and the speed of the README's three-parameter fit.

    python benchmarks/fit_coverage.py [--fields two three] [--datasets 100] [--cells 40]
                                      [--noise 0.01] [--methods joint sequential]
                                      [--workers 2] [--speed] [--write] [--json]

The truth is one q16 cycle (135 s of injection at 16 mL/min, 135 s of
relaxation) with K k = 1.2e-4 Pa m^2 and eta k = 4e-4 Pa s m^2 (the values
of issue 14), Kelvin-Voigt (``two``: the default fit of K k and eta k) or
the exact-switch hysteretic law with unloading = 0.4 (``three``: K k, eta k
and the unloading ratio). porolines solves it once at N = ``--cells``; a
dataset is its area every 2 s plus Gaussian noise of ``--noise`` times the
largest area (seed = the dataset's index). Every fit starts from the same
wrong values (K k 1.4e-4, eta k 3e-4, unloading 0.6), at the same N, and
reports 95 % intervals as `porolines fit` does (``--intervals auto``).

Per method and field: the fraction of datasets whose interval covers the
truth (target, issue 14: 0.90 to 0.99), the mean interval width and the
rms error of the estimates, relative to the truth.

``--speed`` times the README's fit of docs/fit_example.csv (K k, eta k and
unloading, one hysteretic cycle at N = 200, `--workers` processes) and
checks it: within 0.5 % of the truth (the README says so), its intervals covering it.

``--write`` puts each result in benchmarks/RESULTS.md as a subsection of
"## Fit coverage" (others' sections are left as they are); ``--json`` ends
the output with one JSON line (for tests/test_fit.py).
"""

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CASE = HERE.parent / "cases" / "q16.yaml"
TRUTH = {"packing.Kk": 1.2e-4, "packing.etak": 4e-4, "law.parameters.unloading": 0.4}
START = {"packing.Kk": 1.4e-4, "packing.etak": 3e-4, "law.parameters.unloading": 0.6}
UNITS = {"packing.Kk": "Pa*m^2", "packing.etak": "Pa*s*m^2", "law.parameters.unloading": ""}
FIELDS = {"two": ["packing.Kk", "packing.etak"],
          "three": ["packing.Kk", "packing.etak", "law.parameters.unloading"]}
TARGET = (0.90, 0.99)


def settings(fields: str, cells: int, values: dict) -> list[str]:
    """The --set texts of a run: one cycle at N = cells, the law, ``values``."""
    law = ["law.name=hysteretic"] if fields == "three" else []
    return ["schedule.cycles=1", f"numerics.cells={cells}", *law,
            *(f"{k}={v!r} {UNITS[k]}".rstrip() for k, v in values.items())]


def truth_areas(fields: str, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and noise-free areas (m^2): the truth's outputs every 2 s."""
    import porolines
    from porolines.casefile import load_case

    truth = {k: TRUTH[k] for k in FIELDS[fields]}
    sol = porolines.solve(load_case(CASE, settings(fields, cells, truth)))
    keep = sol.distinct
    return sol["time"][keep][1::2], sol["cavity area"][keep][1::2]


def one_dataset(job) -> dict:
    """Fit dataset ``seed`` by every method, serially (in a worker):
    method -> [(value, low, high, interval method)] per field, and runs."""
    from porolines import fit
    from porolines.experiments import write_data

    seed, fields, cells, noise, methods, times, areas, folder = job
    rng = np.random.default_rng(seed)
    noisy = areas + rng.normal(0, noise * areas.max(), areas.size)
    data = write_data(Path(folder) / f"data{seed}.csv", times, noisy,
                      [f"SYNTHETIC: fit_coverage.py dataset {seed}"])
    start = settings(fields, cells, {k: START[k] for k in FIELDS[fields]})
    out = {}
    for method in methods:
        problem = fit.problem([CASE], [data], start, FIELDS[fields], method)
        result = fit.fit(problem, method)
        out[method] = {"estimates": [(e.value, *e.interval, e.interval_method)
                                     for e in result.estimates], "runs": result.model_runs}
    return out


def summarise(found: list[dict], fields: str, methods: list[str]) -> dict:
    """Per method and field: coverage, mean width / truth, rms error / truth,
    and how many intervals were profiled."""
    summary = {}
    for method in methods:
        rows = {}
        for k, name in enumerate(FIELDS[fields]):
            truth = TRUTH[name]
            est = [f[method]["estimates"][k] for f in found]
            values = np.array([e[0] for e in est])
            covered = np.mean([e[1] <= truth <= e[2] for e in est])
            rows[name] = {"coverage": float(covered),
                          "width": float(np.mean([(e[2] - e[1]) / truth for e in est])),
                          "rms_error": float(np.sqrt(np.mean((values / truth - 1) ** 2))),
                          "profiled": int(sum(e[3] == "profile" for e in est))}
        summary[method] = {"fields": rows,
                           "runs": float(np.mean([f[method]["runs"] for f in found]))}
    return summary


def table(summary: dict) -> str:
    lines = ["| method | field | coverage | mean 95 % width / truth | rms error / truth | "
             "profiled | model runs per fit |", "|---|---|---|---|---|---|---|"]
    for method, entry in summary.items():
        for name, row in entry["fields"].items():
            lines.append(f"| {method} | {name} | {row['coverage']:.3f} | {row['width']:.4f} | "
                         f"{row['rms_error']:.4f} | {row['profiled']} | {entry['runs']:.0f} |")
    return "\n".join(lines)


def verdict(summary: dict, datasets: int) -> str:
    lows = [(m, n, r["coverage"]) for m, e in summary.items() for n, r in e["fields"].items()]
    met = all(TARGET[0] <= c <= TARGET[1] for _, _, c in lows)
    text = (f"Coverage over {datasets} datasets: {min(c for *_, c in lows):.3f} to "
            f"{max(c for *_, c in lows):.3f} (target {TARGET[0]:.2f} to {TARGET[1]:.2f}: "
            f"{'met' if met else 'NOT met'}).")
    if {"joint", "sequential"} <= set(summary):
        better = [n for n in summary["joint"]["fields"]
                  if summary["joint"]["fields"][n]["rms_error"]
                  <= summary["sequential"]["fields"][n]["rms_error"]]
        text += (f" The joint fit's rms error is at most the sequential fit's for "
                 f"{len(better)} of {len(summary['joint']['fields'])} fields.")
    return text


SECTION = "Fit coverage"


def write_section(title: str, text: str) -> None:
    """Replace the subsection ``### title`` of RESULTS.md's section
    ``## SECTION`` (adding either if missing); nothing else changes."""
    path = HERE / "RESULTS.md"
    old = path.read_text() if path.exists() else "# Benchmark results\n"
    head, marker, rest = old.partition(f"\n## {SECTION}\n")
    end = rest.find("\n## ") if marker else -1
    body, tail = (rest[:end], rest[end:]) if end >= 0 else (rest, "")
    before, found, after = body.partition(f"\n### {title}\n")
    after = after[after.find("\n### "):] if found and "\n### " in after else ""
    kept = before.strip("\n")
    body = (f"\n{kept}\n" if kept else "") + f"\n### {title}\n\n{text}\n" + after
    path.write_text(head.rstrip("\n") + f"\n\n## {SECTION}\n" + body.rstrip("\n") + "\n"
                    + tail)


def coverage(args, fields: str, executor) -> tuple[str, dict]:
    """The study of one field set: (its text for RESULTS.md, its summary)."""
    started = time.perf_counter()
    times, areas = truth_areas(fields, args.cells)
    with tempfile.TemporaryDirectory() as folder:
        jobs = [(seed, fields, args.cells, args.noise, args.methods, times, areas, folder)
                for seed in range(args.datasets)]
        found = executor.map(one_dataset, jobs)
    summary = summarise(found, fields, args.methods)
    wall = time.perf_counter() - started
    text = (f"`python benchmarks/fit_coverage.py --fields {fields} --datasets {args.datasets} "
            f"--cells {args.cells} --noise {args.noise} --methods {' '.join(args.methods)}` "
            f"({time.strftime('%Y-%m-%d')}, {wall:.0f} s on {args.workers} processes): truth "
            + ", ".join(f"{k} = {TRUTH[k]:g}" for k in FIELDS[fields])
            + f"{' (hysteretic law)' if fields == 'three' else ' (Kelvin-Voigt)'}; "
            f"{times.size} points per dataset, noise {args.noise:g} of the largest area.\n\n"
            + table(summary) + "\n\n" + verdict(summary, args.datasets))
    return text, summary


EXAMPLE = HERE.parent / "docs" / "fit_example.csv"
EXAMPLE_FIT = ["--fit", "packing.Kk,packing.etak,law.parameters.unloading",
               "--set", "law.name=hysteretic", "--set", "schedule.cycles=1",
               "--set", "numerics.cells=200"]
EXAMPLE_TRUTH = {"packing.Kk": 1.2e-4, "packing.etak": 4e-4, "law.parameters.unloading": 0.4}


def speed(args) -> tuple[str, dict]:
    """The README's fit of docs/fit_example.csv, timed (wall, s) and
    checked against the truth: (its text for RESULTS.md, its report)."""
    import subprocess

    with tempfile.TemporaryDirectory() as folder:
        command = ["porolines", "fit", "cases/q16.yaml", "--data", "docs/fit_example.csv",
                   *EXAMPLE_FIT, "--json", "--workers", str(args.workers)]
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "porolines.cli", *command[1:], "-o",
                               str(Path(folder) / "fitted.yaml")],
                              cwd=HERE.parent, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - started
    report = json.loads(done.stdout)
    rows = ["| field | truth | value | error / truth | 95 % interval | covers |",
            "|---|---|---|---|---|---|"]
    good = True
    for entry in report["parameters"]:
        truth = EXAMPLE_TRUTH[entry["field"]]
        low, high = entry["interval_95"]
        covers, error = low <= truth <= high, entry["value"] / truth - 1
        good &= covers and abs(error) <= 0.005  # the README's claim
        rows.append(f"| {entry['field']} | {truth:g} | {entry['value']:.5g} | {error:+.4f} | "
                    f"{low:.5g} to {high:.5g} | {'yes' if covers else 'NO'} |")
    text = (f"`{' '.join(command)}` ({time.strftime('%Y-%m-%d')}): {wall:.1f} s wall on "
            f"{args.workers} processes (target 60 s), {report['model_runs']} model runs, rms "
            f"{report['rms']:.3g} {report['rms_units']} over {report['points']} points "
            "(docs/fit_example.csv: synthetic, noise 1 % of the largest area, made at N = 400 "
            "by python docs/fit_example.py).\n\n" + "\n".join(rows) + "\n\n"
            + ("Within 0.5 % of the truth and covering it: met." if good else
               "Within 0.5 % of the truth and covering it: NOT met.")
            + (" Speed target met." if wall <= 60 else " Speed target NOT met."))
    return text, {"wall": wall, **report}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fields", nargs="*", choices=sorted(FIELDS), default=["two", "three"],
                        help="the field sets to study (none: only --speed)")
    parser.add_argument("--datasets", type=int, default=100)
    parser.add_argument("--cells", type=int, default=40)
    parser.add_argument("--noise", type=float, default=0.01, help="of the largest area")
    parser.add_argument("--methods", nargs="+", default=["joint", "sequential"])
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--speed", action="store_true", help="time the README's three-parameter fit")
    parser.add_argument("--write", action="store_true", help="update benchmarks/RESULTS.md")
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from porolines.executor import Executor

    out = {"datasets": args.datasets, "summary": {}}
    with Executor(args.workers) as executor:
        for fields in args.fields:
            text, out["summary"][fields] = coverage(args, fields, executor)
            print(text + "\n")
            if args.write:
                write_section(f"{', '.join(FIELDS[fields])}", text)
    if args.speed:
        text, out["speed"] = speed(args)
        print(text)
        if args.write:
            write_section("Speed: the README's three-parameter fit at N = 200", text)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
