"""How often `porolines fit --compare-laws` picks the law that made the data
(issue 25, goal 1), over noise seeds.

    python benchmarks/law_selection.py [--seeds 10] [--noise 0.01] [--cells 40]
                                       [--workers 2] [--write [PATH]] [--json]

The data are one q16 cycle (K k = 1.2e-4 Pa m^2, eta k = 4e-4 Pa s m^2,
every 2 s) made by the independent solvers of tests/independent_data.py
(never by porolines): Kelvin-Voigt, and the hysteretic law at unloading
0.4 (the shipped example's), 0.7, 0.9 and 0.95 (nearly Kelvin-Voigt),
each plus Gaussian noise of ``--noise`` times the largest area, seed 0 ..
``--seeds`` - 1. Each dataset is compared as `porolines fit q16.yaml --data
D --compare-laws kelvin-voigt,hysteretic --intervals linearised` does, at
N = ``--cells``, from K k 1.4e-4 and eta k 3e-4 (and unloading 1, the
hysteretic law's default).

Per truth: how often each law is preferred (the target: the generating
law in at least 9 of 10 seeds; on Kelvin-Voigt data, the nested hysteretic
law must not be preferred when its extra parameter is not needed), how
often the generating law has the smallest AICc (the choice without the
rule that keeps the simpler of laws within 2), the median Akaike weight of
the generating law, and the time.
"""

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import report

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
import independent_data  # noqa: E402  (tests/, beside the independent solvers)

CASE = HERE.parent / "cases" / "q16.yaml"
KK, ETAK = 1.2e-4, 4e-4
TRUTHS = {"kelvin-voigt": 1.0, "hysteretic 0.4": 0.4, "hysteretic 0.7": 0.7,
          "hysteretic 0.9": 0.9, "hysteretic 0.95": 0.95}
LAWS = ["kelvin-voigt", "hysteretic"]
TARGET = 0.9  # the fraction of seeds in which the generating law must win


def compare(path: Path, cells: int, executor):
    """The comparison (porolines.selection.Comparison) of LAWS on the data file."""
    from porolines import selection

    sets = ["schedule.cycles=1", f"numerics.cells={cells}", "packing.Kk=1.4e-4 Pa*m^2",
            "packing.etak=3e-4 Pa*s*m^2"]
    found = selection.problems([CASE], [path], sets, ["packing.Kk", "packing.etak"], LAWS, [])
    return selection.compare(found, "joint", "linearised", executor)


def study(truth: str, args, executor, folder: Path) -> dict:
    """One truth over the seeds: {truth, law, picked: {law: count}, smallest
    (seeds where the generating law has the smallest AICc), weights (its
    Akaike weight per seed), seconds}."""
    started = time.perf_counter()
    unloading = TRUTHS[truth]
    clean = independent_data.areas(KK, ETAK, unloading)
    law = truth.split()[0]
    picked, weight, smallest = dict.fromkeys(LAWS, 0), [], 0
    for seed in range(args.seeds):
        path = independent_data.write(folder / f"{law}_{seed}.csv", clean, args.noise, seed)
        comparison = compare(path, args.cells, executor)
        picked[comparison.preferred] = picked.get(comparison.preferred, 0) + 1
        weight += [f.weight for f in comparison.fits if f.law == law]
        best = min(comparison.fits, key=lambda f: f.criteria["aicc"])
        smallest += best.law == law
    return {"truth": truth, "law": law, "picked": picked, "smallest": smallest,
            "weights": weight, "seconds": time.perf_counter() - started}


def text(found: list[dict], args) -> str:
    """The RESULTS.md section: a table, one row per truth, and a verdict."""
    rows = ["| data made by | " + " | ".join(f"{law} preferred" for law in LAWS)
            + " | generating law's AICc smallest | its median Akaike weight | time |",
            "|---|" + "---|" * (len(LAWS) + 3)]
    for r in found:
        rows.append(f"| {r['truth']} | " + " | ".join(f"{r['picked'][law]} / {args.seeds}"
                                                     for law in LAWS)
                    + f" | {r['smallest']} / {args.seeds} | {np.median(r['weights']):.3g}"
                    f" | {r['seconds']:.0f} s |")
    met = all(r["picked"][r["law"]] >= TARGET * args.seeds for r in found)
    return "\n".join([
        f"`python benchmarks/law_selection.py --seeds {args.seeds}`: one q16 cycle every 2 s "
        f"made by tests/independent_data.py (K k 1.2e-4 Pa m^2, eta k 4e-4 Pa s m^2), "
        f"{args.noise:g} noise, fitted at N = {args.cells} with --compare-laws "
        f"{','.join(LAWS)}.", "", *rows, "",
        f"Target (issue 25): the generating law in at least {TARGET:.0%} of the seeds: "
        f"{'met' if met else 'NOT met'}.", "", report.machine()])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--noise", type=float, default=0.01, help="of the largest area")
    parser.add_argument("--cells", type=int, default=40)
    parser.add_argument("--truths", nargs="+", choices=sorted(TRUTHS), default=list(TRUTHS))
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", action="store_true", help="end with one JSON line")
    report.write_option(parser)
    args = parser.parse_args()
    from porolines.executor import Executor

    with Executor(args.workers) as executor, tempfile.TemporaryDirectory() as folder:
        found = [study(truth, args, executor, Path(folder)) for truth in args.truths]
    body = text(found, args)
    report.publish({"Law selection": body}, args.write)
    if args.json:
        print(json.dumps(found))


if __name__ == "__main__":
    main()
