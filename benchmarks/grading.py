"""The grid's error constant under other gradings of the Landau grid.

    python benchmarks/grading.py [--cases q16 hysteretic sphere] [--cells 200] [--write [PATH]]

porolines grades its cells toward the cavity wall as xi = eta^p (grid.py,
``numerics.stretching``). This script measures, on work_precision.py's
cases against its independent reference (benchmarks/peer.py extrapolated
from 1600 and 3200 nodes, cached in benchmarks/.cache), the error of the
cavity radius e = max |a/a_ref - 1| over the outputs, as e N^2 (the grid's
second-order constant), at N and N/2 cells and rtol 1e-9 (the case's
atol; the time error far below the grid's), for:

- the power gradings xi = eta^p, p = 1.25, 1.5, 2, 2.5, 3;
- a grading geometric near the wall, xi = l ((1 + 1/l)^(eta^q) - 1):
  uniform in log(xi + l) for q = 1, as the flux near a small cavity,
  which falls off as 1/r, asks; q > 1 grades it as a power at the wall
  too, where a Hertzian porosity behaves as (r - a)^(2/3).

The grid is given to the Simulation in place of the case's (its ``grid``,
a :class:`porolines.grid.Grid` of these faces and centres); nothing else
changes. e N^2 at the worst output, at the outputs before t = 5 s (the
cavity opening from the port) and after the first fifth of the run, and
the explicit steps, are printed per grading; equal e N^2 at N/2 and N say
the error is the grid's, at second order.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import report  # noqa: E402
import work_precision as wp  # noqa: E402

from porolines import Simulation  # noqa: E402
from porolines.grid import Grid  # noqa: E402

SECTION = "Grading of the Landau grid"
POWERS = (1.25, 1.5, 2.0, 2.5, 3.0)
GEOMETRIC = ((0.1, 1.2), (0.1, 1.3), (0.2, 1.2), (0.2, 1.3), (0.2, 1.4))  # (l, q)
RTOL = 1e-9


def power(p: float):
    """xi(eta) = eta^p."""
    return lambda eta: eta ** p


def geometric(length: float, q: float):
    """xi(eta) = l ((1 + 1/l)^(eta^q) - 1): 0 at eta = 0, 1 at eta = 1."""
    return lambda eta: length * ((1 + 1 / length) ** (eta ** q) - 1)


def graded(cells: int, mapping) -> Grid:
    """``cells`` cells uniform in eta, mapped by ``mapping`` (faces and centres)."""
    eta = np.linspace(0.0, 1.0, cells + 1)
    return Grid(faces=mapping(eta), centres=mapping((eta[:-1] + eta[1:]) / 2))


def run(problem, cells: int, mapping) -> tuple[np.ndarray, int]:
    """The cavity radius (b) at the problem's outputs on ``graded(cells,
    mapping)``, and the steps taken."""
    numerics = problem.case.numerics.model_copy(update=dict(cells=cells, rtol=RTOL))
    sim = Simulation(problem.case.model_copy(update=dict(numerics=numerics)))
    sim.grid = graded(cells, mapping)
    sol = sim.solve()
    return sol["cavity radius"] / problem.b, sol.stats["steps"]


def one_case(problem, cells: int) -> list[str]:
    a_ref = wp.reference(problem, fresh=False)["a"]
    t = problem.times * problem.T  # s
    early, late = t < 5.0, t > t[-1] / 5
    lines = [f"### {problem.spec.name}", "",
             f"| grading | e N^2, worst (N = {cells // 2}) | e N^2, worst (N = {cells}) | "
             f"t of the worst s | t < 5 s | later | steps |", "|---|---|---|---|---|---|---|"]
    gradings = [(f"power, p = {p:g}", power(p)) for p in POWERS]
    gradings += [(f"geometric, l = {l:g}, q = {q:g}", geometric(l, q)) for l, q in GEOMETRIC]
    for name, mapping in gradings:
        constants = []
        for n in (cells // 2, cells):
            a, steps = run(problem, n, mapping)
            e = np.abs(a / a_ref - 1)
            constants.append(e * n * n)
        c = constants[-1]
        lines.append(f"| {name} | {constants[0].max():.3f} | {c.max():.3f} | "
                     f"{t[np.argmax(c)]:.0f} | {c[early].max():.3f} | {c[late].max():.3f} | "
                     f"{steps} |")
    return lines + [""]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=[s.name for s in wp.SPECS],
                        choices=[s.name for s in wp.SPECS])
    parser.add_argument("--cells", type=int, default=200, help="N (and N/2) cells")
    report.write_option(parser)
    args = parser.parse_args()
    body = [report.machine(), "",
            f"`python benchmarks/grading.py --cells {args.cells}`: e = max |a/a_ref - 1| over "
            f"the outputs against work_precision.py's reference, as e N^2, rtol {RTOL:g} (the "
            f"case's atol); the "
            f"worst output at N/2 and N, then at N: its time, the worst before t = 5 s and "
            f"after the first fifth of the run; the explicit steps at N.", ""]
    for spec in wp.SPECS:
        if spec.name in args.cases:
            body += one_case(wp.Problem(spec), args.cells)
    text = "\n".join(body)
    report.publish({SECTION: text}, args.write)


if __name__ == "__main__":
    main()
