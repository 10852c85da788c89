"""Solver benchmark: the q16 schedule, how the cost per step grows with N,
and the exact loading/unloading switch against Kelvin-Voigt.

    python benchmarks/solver.py [--repeat 5] [--largest 6400] [--orders]

The q16 schedule: alpha = 0.004, beta = 5 (Kelvin-Voigt on Hertz), three
cycles of 90 T_pe injection then 90 T_pe relaxation, rtol 1e-6. Targets (issue
2): at most 0.2 s of solve time at N = 400 on a 2-core machine, and cost per
step growing at most linearly in N (log-log slope <= 1) from 100 to 6400.
Timings are the best of ``--repeat`` runs, measured side by side in this run.
``--orders`` adds IDA's steps, solve times and time errors for max_order
2..5 at N = 1600..6400 (BDF3-5 lose stability on fine grids, BDF2 keeps it
but is less accurate; see the README).

The switch (issue 11): q16 with the hysteretic law (unloading 0.2) against
Kelvin-Voigt, solve times side by side (target: within 2x); and 20 phases
alternating alpha and alpha / 2 every 6.7 T_pe, then 40 T_pe of
relaxation, IDA steps (target: within 3x of Kelvin-Voigt's).
"""

import argparse
import math
import os
import platform

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import porolines  # noqa: E402
from porolines.case import Case  # noqa: E402

A0 = 1.25 / 105.25


def q16_case(cells: int, output_interval: float = 5.0, max_order: int = 5,
             law: dict | None = None, phases: list | None = None, cycles: int = 3,
             integrator: str = "ida", rtol: float = 1e-6) -> Case:
    return Case(
        dimensionless=dict(a0=A0, beta=5.0),
        law=law or dict(name="kelvin-voigt"),
        schedule=dict(phases=phases or [dict(rate=0.004, duration=90.0),
                                        dict(rate=0.0, duration=90.0)], cycles=cycles),
        numerics=dict(cells=cells, rtol=rtol, atol=rtol * 1e-3, output_interval=output_interval,
                      max_order=max_order, integrator=integrator),
    )


HYSTERETIC = dict(name="hysteretic", parameters=dict(unloading=0.2))
ALTERNATING = [dict(rate=0.004 / (1 + k % 2), duration=20 / 3) for k in range(20)] + \
    [dict(rate=0.0, duration=40.0)]


def switch_table(repeat: int) -> None:
    """The hysteretic law against Kelvin-Voigt: q16 solve times, best of
    ``repeat`` interleaved runs, and the many-switch schedule's steps."""
    times = {"kelvin-voigt": [], "hysteretic": []}
    for _ in range(repeat):
        for name, law in (("kelvin-voigt", None), ("hysteretic", HYSTERETIC)):
            times[name].append(porolines.solve(q16_case(400, law=law)).stats)
    kv, hy = (min(times[k], key=lambda s: s["solve_time_s"]) for k in times)
    ratio = hy["solve_time_s"] / kv["solve_time_s"]
    print("\nexact switch: q16 (N = 400, outputs every 5 T_pe), unloading 0.2 against "
          "Kelvin-Voigt")
    print(f"  solve time {hy['solve_time_s']:.3f} s against {kv['solve_time_s']:.3f} s: "
          f"{ratio:.2f}x (target <= 2x: {'met' if ratio <= 2 else 'NOT met'}); steps "
          f"{hy['steps']} against {kv['steps']}, {hy['switches']} located switches")
    kv, hy = (porolines.solve(q16_case(400, 1.0, law=law, phases=ALTERNATING, cycles=1)).stats
              for law in (None, HYSTERETIC))
    ratio = hy["steps"] / kv["steps"]
    print(f"  20 phases alternating 16 and 8 mL/min every 10 s, then relaxation: {hy['steps']} "
          f"steps against {kv['steps']}: {ratio:.2f}x (target <= 3x: "
          f"{'met' if ratio <= 3 else 'NOT met'}); {hy['switches']} located switches")


def best_run(cells: int, repeat: int, output_interval: float = 5.0) -> dict:
    """Solver statistics of the fastest of ``repeat`` identical solves."""
    runs = [porolines.solve(q16_case(cells, output_interval)).stats for _ in range(repeat)]
    return min(runs, key=lambda s: s["solve_time_s"])


def main():
    parser = argparse.ArgumentParser(description="porolines solver benchmark")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--largest", type=int, default=6400)
    parser.add_argument("--orders", action="store_true",
                        help="also count steps for max_order 2..5 at N = 1600..6400")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, porolines {porolines.__version__}")

    switch_table(args.repeat)
    q16 = best_run(400, args.repeat)
    dense = best_run(400, args.repeat, output_interval=1.0)
    print("\nq16 schedule, N = 400, rtol 1e-6, outputs every 5 T_pe (every 1 T_pe)")
    print(f"  solve time   {q16['solve_time_s']:.3f} s ({dense['solve_time_s']:.3f} s)   "
          f"target 0.2 s: ratio {q16['solve_time_s'] / 0.2:.2f} ({dense['solve_time_s'] / 0.2:.2f})")
    print(f"  steps        {q16['steps']}")
    print(f"  residual evaluations {q16['residual_calls']} (Jacobian columns included)")
    print(f"  Jacobian evaluations {q16['jacobian_evaluations']}")

    print("\nscaling: cost per step against N")
    print(f"  {'N':>6} {'time s':>8} {'steps':>6} {'us/step':>9} {'ratio to N=100':>15}")
    sizes, per_step = [], []
    n = 100
    while n <= args.largest:
        s = best_run(n, args.repeat if n <= 1600 else 1)
        sizes.append(n)
        per_step.append(s["solve_time_s"] / s["steps"])
        print(f"  {n:6d} {s['solve_time_s']:8.3f} {s['steps']:6d} {per_step[-1] * 1e6:9.1f} "
              f"{per_step[-1] / per_step[0]:15.2f}")
        n *= 2
    slope = np.polyfit(np.log(sizes), np.log(per_step), 1)[0]
    print(f"  log-log slope of time per step against N: {slope:.2f} (target <= 1)")
    tail = math.log(per_step[-1] / per_step[-2]) / math.log(sizes[-1] / sizes[-2])
    print(f"  slope over the last doubling: {tail:.2f}")
    if args.orders:
        order_table()


def radii(sol) -> np.ndarray:
    """The cavity radius at the outputs of the q16 schedule (every 5 T_pe)."""
    t, a = sol["time"], sol["cavity radius"]
    # one value per time: of a phase's last output and the next one's first at
    # that time, the latter
    keep = np.concatenate([np.diff(t) > 0, [True]])
    return np.interp(np.arange(5.0, 540.0 + 1e-9, 5.0), t[keep], a[keep])


def order_table() -> None:
    """IDA's steps, solve time and time error against numerics.max_order,
    at rtol 1e-6, and BDF2 at rtol 1e-8 (about the default's error); the
    error is max |a/a_ref - 1| over the outputs against IDA at rtol 1e-10
    on the same grid."""
    runs = [(k, 1e-6) for k in range(2, 6)] + [(2, 1e-8)]
    print("\nIDA against numerics.max_order: steps / solve s / time error")
    print(f"  {'N':>6} " + " ".join(f"{f'{k} at rtol {rtol:g}':>24}" for k, rtol in runs))
    for n in (1600, 3200, 6400):
        exact = q16_case(n)
        exact = exact.model_copy(update={"numerics": exact.numerics.model_copy(
            update={"rtol": 1e-10, "atol": 1e-13, "max_steps_per_output": 10**6})})
        reference = radii(porolines.solve(exact))
        cells = []
        for k, rtol in runs:
            sol = porolines.solve(q16_case(n, max_order=k, rtol=rtol))
            error = np.max(np.abs(radii(sol) / reference - 1))
            cells.append(f"{sol.stats['steps']:6d} {sol.stats['solve_time_s']:7.2f} {error:9.1e}")
        print(f"  {n:6d} " + " ".join(f"{c:>24}" for c in cells))


if __name__ == "__main__":
    main()
