"""Convergence studies. Prints tables; used to choose the defaults in
porolines.case.Numerics and quoted in the README.

- grid: how the cavity radius converges with N and the stretching, in
  injection and relaxation, for the paper's law (Kelvin-Voigt on Hertz,
  beta = 5), and the long-time error against the semi-analytic steady state;
- relaxation: the relaxation half-time and final area of the shipped
  relaxation cases (cases/relaxation_unloading_*.yaml, exact
  loading/unloading switch) and of unloading 0.1, as N doubles and rtol
  falls tenfold.

    python benchmarks/convergence.py [--quick] [--only grid|relaxation]
"""

import argparse
import math
from pathlib import Path

import numpy as np

import porolines
from porolines.case import Case
from porolines.casefile import load_case
from porolines.studies import relaxation_half_time

CASES = Path(__file__).resolve().parent.parent / "cases"

A0 = 1.25 / 105.25
ALPHA = 0.004
TIMES = (10.0, 30.0, 95.0, 120.0)  # T_pe: two in injection, two in relaxation


def cavity_at_times(cells, stretching, beta=5.0, law="kelvin-voigt", rtol=1e-10):
    case = Case(
        dimensionless=dict(a0=A0, beta=beta),
        law=dict(name=law),
        schedule=dict(phases=[dict(rate=ALPHA, duration=90.0), dict(rate=0.0, duration=90.0)]),
        # the explicit steps at N = 3200 and stretching 2 are stability-bound, 1e5 per output
        numerics=dict(cells=cells, stretching=stretching, rtol=rtol, atol=1e-13, output_interval=5.0,
                      max_steps_per_output=10**6),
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


def relaxation_numbers(unloading: str, cells: int, rtol: float) -> tuple[float, float]:
    """Half-time (s) and final area (mm^2) of cases/relaxation_unloading_0.2.yaml
    with ``unloading``, on ``cells`` cells at ``rtol``."""
    case = load_case(CASES / "relaxation_unloading_0.2.yaml",
                     [f"law.parameters.unloading={unloading}", f"numerics.cells={cells}",
                      f"numerics.rtol={rtol}", "numerics.atol=1e-12"])
    sol = porolines.solve(case)
    port = math.pi * case.cell.port_radius**2
    return relaxation_half_time(sol, port), sol["cavity area"][-1] * 1e6


def relaxation_table(quick: bool):
    """Half-time and final area against N and rtol, and their relative changes."""
    grids = (200, 400) if quick else (200, 400, 800, 1600)
    print("\nrelaxation (135 s at 16 mL/min, then 270 s; beta = 5, exact switch): "
          "half-time [s] and final area [mm^2]; change against the next finer grid, "
          "and against rtol / 10 at the same grid")
    print(f"  {'unloading':>9} {'N':>5} {'half-time':>10} {'final area':>11} "
          f"{'dN half':>9} {'dN area':>9} {'drtol half':>10} {'drtol area':>10}")
    for unloading in ("1.0", "0.5", "0.2", "0.1"):
        rows = [relaxation_numbers(unloading, n, 1e-6) for n in grids]
        for k, n in enumerate(grids):
            half, area = rows[k]
            finer = rows[k + 1] if k + 1 < len(rows) else None
            tight = relaxation_numbers(unloading, n, 1e-7)
            dn = (f"{abs(finer[0] / half - 1):9.1e} {abs(finer[1] / area - 1):9.1e}"
                  if finer else f"{'':9} {'':9}")
            print(f"  {unloading:>9} {n:5d} {half:10.5f} {area:11.4f} {dn} "
                  f"{abs(tight[0] / half - 1):10.1e} {abs(tight[1] / area - 1):10.1e}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer grids")
    parser.add_argument("--only", choices=["grid", "relaxation"], help="one study only")
    args = parser.parse_args()
    if args.only != "grid":
        relaxation_table(args.quick)
    if args.only == "relaxation":
        return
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
