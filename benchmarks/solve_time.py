"""The solve time of the shipped q16 and of a 3-cycle run at N = 50 (issue 22,
goal 3), beside what scipy's stepper alone costs on the same right-hand side.

    python benchmarks/solve_time.py [--rounds 10] [--write [PATH]]

For each case: ``porolines.Simulation(case).solve()`` (``auto``: the
compiled integrator, its outputs made on demand, the solution built), and
scipy's DOP853 and RK45 stepping porolines' reduced right-hand side (its
Python entry, the law called from Python) alone through the same phases,
with no events, no outputs and no solution (the floor of the explicit
integrator, which runs that way); and the time of one such right-hand side
alone, at the state of q16 at the end of its first injection. Best of
``--rounds`` rounds, the runs of a round in turn. The goals: q16 at most
20 ms, N = 50 at most 5 ms.
"""

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.integrate import DOP853, RK45  # noqa: E402

import report  # noqa: E402
from porolines.casefile import load_case  # noqa: E402
from porolines.reduced import ReducedModel  # noqa: E402
from porolines.simulation import Simulation  # noqa: E402

CASES = Path(__file__).resolve().parent.parent / "cases"
GOALS = {400: 0.020, 50: 0.005}  # s


def floor(sim: Simulation, method) -> tuple[int, int]:
    """``method`` on the reduced right-hand side through the schedule, a
    dense output built at every step (as the integrator does), nothing else:
    (right-hand sides, steps)."""
    disc = sim.discretisation()
    model = ReducedModel(disc)
    z, t, steps = model.z_of(disc.initial_state()[0]), 0.0, 0
    atol = np.full(z.size, sim.case.numerics.atol)
    atol[-1] /= disc.a0**disc.d
    for phase in sim.parameters.phases:
        disc.alpha, disc.pressure = phase.alpha, phase.pressure
        solver = method(model, t, z, t + phase.duration, rtol=sim.case.numerics.rtol, atol=atol)
        while solver.status == "running":
            solver.step()
            solver.dense_output()
            steps += 1
        t, z = solver.t, solver.y
    return model.calls, steps


def one_call(sim: Simulation, calls: int = 2000) -> float:
    """The time (s) of one reduced right-hand side, at the state of q16 at the
    end of its first injection (best of 5 batches of ``calls``)."""
    solution = sim.solve()
    end = sim.parameters.phases[0].duration
    k = int(np.flatnonzero(solution["time"] / sim.scales.time <= end + 1e-9)[-1])
    disc = sim.discretisation()
    disc.alpha = sim.parameters.phases[0].alpha
    model = ReducedModel(disc)
    z = model.z_of(np.asarray(solution.history.y[k]))
    best = np.inf
    for _ in range(5):
        started = time.perf_counter()
        for _ in range(calls):
            model(0.0, z)
        best = min(best, (time.perf_counter() - started) / calls)
    return best


def measure(cells: int, rounds: int) -> dict:
    case = load_case(CASES / "q16.yaml", [f"numerics.cells={cells}"])
    sim = Simulation(case)
    explicit = Simulation(load_case(CASES / "q16.yaml", [f"numerics.cells={cells}",
                                                          "numerics.integrator=explicit"]))
    runs = {"porolines": lambda: sim.solve(), "explicit": lambda: explicit.solve(),
            "DOP853 floor": lambda: floor(sim, DOP853), "RK45 floor": lambda: floor(sim, RK45)}
    for run in runs.values():  # the kernels' first call (their cache) outside the timing
        run()
    best = {name: np.inf for name in runs}
    for _ in range(rounds):
        for name, run in runs.items():
            started = time.perf_counter()
            run()
            best[name] = min(best[name], time.perf_counter() - started)
    solution = sim.solve()
    return {"best": best, "steps": solution.stats["steps"],
            "calls": solution.stats["residual_calls"], "one call": one_call(sim)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    report.write_option(parser)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    lines = [report.machine(), "",
             f"`python benchmarks/solve_time.py` (best of {args.rounds} rounds; load average "
             f"at the start {load:.1f} on {os.cpu_count()} cores): cases/q16.yaml (three "
             "cycles, 816 outputs at 1 s), `Simulation(case).solve()` (auto: the compiled "
             "integrator), beside scipy's stepper on porolines' reduced right-hand side "
             "called from Python (the explicit integrator's floor: no events, outputs or "
             "solution); explicit: `numerics.integrator: explicit`, scipy's DOP853 on that "
             "right-hand side with the same phases, events and outputs; one RHS: that Python "
             "right-hand side; us / RHS: porolines' time over its right-hand sides, "
             "everything included.", "",
             "| cells | porolines s | steps | RHS | us / RHS | explicit s | one RHS us | "
             "DOP853 floor s | RK45 floor s |",
             "|---|---|---|---|---|---|---|---|---|"]
    goals = []
    for cells in (400, 50):
        found = measure(cells, args.rounds)
        best = found["best"]
        lines.append(f"| {cells} | {best['porolines']:.4f} | {found['steps']} | {found['calls']} "
                     f"| {best['porolines'] / found['calls'] * 1e6:.1f} "
                     f"| {best['explicit']:.4f} | {found['one call'] * 1e6:.1f} "
                     f"| {best['DOP853 floor']:.4f} | {best['RK45 floor']:.4f} |")
        met = "met" if best["porolines"] <= GOALS[cells] else "NOT met"
        goals.append(f"**Goal 3, N = {cells}: {best['porolines'] * 1e3:.1f} ms (goal <= "
                     f"{GOALS[cells] * 1e3:.0f} ms: {met}); the explicit integrator takes "
                     f"{best['explicit'] / best['porolines']:.2f}x that, and scipy's DOP853 alone "
                     f"on the Python right-hand side {best['DOP853 floor'] * 1e3:.1f} ms.**")
    body = "\n".join(lines + [""] + goals)
    report.publish({"Solve time of q16": body}, args.write)


if __name__ == "__main__":
    sys.exit(main())
