"""numerics.accuracy against the truth (issue 22, goal 2): for each case of
work_precision.py and each accuracy asked for, the grid porolines chose,
the error it estimated, the true error against that script's reference
(the independent peer, Richardson-extrapolated; checked there against
porolines' IDA), and the time of all its runs.

    python benchmarks/accuracy.py [--write [PATH]] [--fresh]

The goals: the true error at most the accuracy asked for, and the
estimate within a factor 3 of the true error.
"""

import argparse
import sys
import time

import report
import work_precision as wp
import porolines

TARGETS = (1e-4, 1e-5, 1e-6)


def one(problem, accuracy: float, a_ref) -> dict:
    numerics = problem.case.numerics.model_copy(update={"accuracy": accuracy})
    case = problem.case.model_copy(update={"numerics": numerics})
    started = time.perf_counter()
    sol = porolines.solve(case)
    wall = time.perf_counter() - started
    true = wp.error(sol["cavity radius"] / problem.b, a_ref)
    stats = sol.stats
    return dict(cells=stats["cells"], half=stats["accuracy_half_cells"], wall=wall, true=true,
                estimate=stats["estimated_error"], met=stats["accuracy_met"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    report.write_option(parser)
    parser.add_argument("--fresh", action="store_true", help="recompute the references")
    args = parser.parse_args()
    lines = [report.machine(), "",
             "`python benchmarks/accuracy.py`: each case with `numerics.accuracy` instead of "
             "cells and rtol; true error max |a/a_ref - 1| over all outputs, a_ref as in "
             "\"Work-precision against an independent peer\".", "",
             "| case | accuracy | cells (half) | estimated | true | estimate / true | s |",
             "|---|---|---|---|---|---|---|"]
    verdicts = []
    for spec in wp.SPECS:
        problem = wp.Problem(spec)
        a_ref = wp.reference(problem, args.fresh)["a"]
        for accuracy in TARGETS:
            found = one(problem, accuracy, a_ref)
            ratio = found["estimate"] / found["true"]
            lines.append(f"| {spec.name} | {accuracy:g} | {found['cells']} ({found['half']}) | "
                         f"{found['estimate']:.2e} | {found['true']:.2e} | {ratio:.2f} | "
                         f"{found['wall']:.2f} |")
            good = found["true"] <= accuracy and 1 / 3 <= ratio <= 3
            verdicts.append(good)
    met = "met" if all(verdicts) else "NOT met"
    body = "\n".join(lines + ["", f"**Goal 2 (true error <= the accuracy, estimate within 3x "
                                  f"of it): {sum(verdicts)} of {len(verdicts)}: {met}.**"])
    report.publish({"Accuracy as the input": body}, args.write)


if __name__ == "__main__":
    sys.exit(main())
