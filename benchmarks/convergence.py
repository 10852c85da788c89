"""Grid-convergence study: how the cavity radius converges with N and the
stretching, in injection and relaxation, for the paper's law (Kelvin-Voigt
on Hertz, beta = 5) and the long-time error against the semi-analytic steady
state. Prints tables; used to choose the defaults in porolines.case.Numerics.

    python benchmarks/convergence.py [--quick]
"""

import argparse
import math

import numpy as np

import porolines
from porolines.case import Case

A0 = 1.25 / 105.25
ALPHA = 0.004
TIMES = (10.0, 30.0, 95.0, 120.0)  # T_pe: two in injection, two in relaxation


def cavity_at_times(cells, stretching, beta=5.0, law="kelvin-voigt", rtol=1e-10):
    case = Case(
        dimensionless=dict(a0=A0, beta=beta),
        law=dict(name=law),
        schedule=dict(phases=[dict(rate=ALPHA, duration=90.0), dict(rate=0.0, duration=90.0)]),
        numerics=dict(cells=cells, stretching=stretching, rtol=rtol, atol=1e-13, output_interval=5.0),
    )
    sol = porolines.solve(case)
    t, a = sol["time"], sol["cavity radius"]
    keep = np.isin(np.round(t, 9), TIMES)
    return a[keep][: len(TIMES)]


def steady_error(cells, stretching, beta=5.0):
    case = Case(
        dimensionless=dict(a0=A0, beta=beta),
        schedule=dict(phases=[dict(rate=ALPHA, until=["steady"])]),
        events=dict(steady_tolerance=1e-12),
        numerics=dict(cells=cells, stretching=stretching, rtol=1e-10, atol=1e-13, output_interval=50.0),
    )
    a_end = porolines.solve(case)["cavity radius"][-1]
    return abs(a_end / porolines.steady_state(case, ALPHA).cavity_radius - 1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer grids")
    args = parser.parse_args()
    grids = [50, 100, 200, 400] if args.quick else [50, 100, 200, 400, 800]
    for p in (1.0, 1.5, 2.0, 2.5):
        ref = cavity_at_times(3200, p)
        print(f"\nstretching {p}: |a_N - a_3200| / a at t = {TIMES} T_pe, and the observed order")
        prev = None
        for n in grids:
            err = np.abs(cavity_at_times(n, p) / ref - 1)
            order = "" if prev is None else "  order " + " ".join(f"{math.log2(e0 / e1):5.2f}" for e0, e1 in zip(prev, err))
            print(f"  N={n:5d}  " + " ".join(f"{e:9.2e}" for e in err) + order)
            prev = err
        print("  steady-state error |a(t->inf)/a_ss - 1|: " + " ".join(
            f"N={n}: {steady_error(n, p):.2e}" for n in grids))


if __name__ == "__main__":
    main()
