"""porolines against the solvers a user would otherwise pick, at equal error.

    python benchmarks/compare.py [--cells 400] [--scaling-largest 12800] [--quick]
                                 [--write benchmarks/RESULTS.md]

All methods solve the q16 schedule (alpha = 0.004, beta = 5, Kelvin-Voigt on
Hertz, three cycles of 90 T_pe injection and 90 T_pe relaxation) on the same
semi-discretisation (porolines' finite volumes at the same N):

- porolines: IDA on the DAE residual, sparse exact-pattern Newton;
- scipy solve_ivp BDF and Radau on the ODE for (x, A), the stresses
  eliminated in each right-hand side by one banded solve (the stress
  equations are linear in sigma for Kelvin-Voigt), with ``jac_sparsity``
  given: the exact pattern (dense, since the banded solve couples every cell)
  and the banded pattern of the local terms (an inexact Newton);
- an explicit scheme with an adaptive step (scipy RK23: Bogacki-Shampine
  with error control, which holds the step at the stability limit where
  that binds), as the paper's finite-volume explicit integration, on the
  same reduced ODE.

The error is max |a(t) - a_ref(t)| / a_ref over the outputs (every 5 T_pe),
against porolines at the same N with rtol 1e-10: only the time integration
is compared. Each method runs at rtol 1e-3 ... 1e-8 and the cheapest run
whose error is at most porolines' (at rtol 1e-6) is its entry in the table.
"""

import argparse
import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.linalg import solve_banded  # noqa: E402

import porolines  # noqa: E402
from porolines.case import Case  # noqa: E402
from porolines.grid import Grid  # noqa: E402
from porolines.residual import Discretisation  # noqa: E402

A0, ALPHA, BETA = 1.25 / 105.25, 0.004, 5.0
PHASES = [(ALPHA, 90.0), (0.0, 90.0)] * 3
INTERVAL = 5.0


def q16_case(cells, rtol):
    return Case(
        dimensionless=dict(a0=A0, beta=BETA),
        schedule=dict(phases=[dict(rate=a, duration=d) for a, d in PHASES[:2]], cycles=3),
        numerics=dict(cells=cells, rtol=rtol, atol=rtol * 1e-3, output_interval=INTERVAL),
    )


def output_times():
    ends = np.cumsum([d for _, d in PHASES])
    return np.arange(INTERVAL, ends[-1] + 1e-9, INTERVAL)


def porolines_run(cells, rtol):
    started = time.perf_counter()
    sol = porolines.solve(q16_case(cells, rtol))
    wall = time.perf_counter() - started
    t, a = sol["time"], sol["cavity radius"]
    keep = np.concatenate([np.diff(t) > 0, [True]])  # one value per time (end of phase)
    times = output_times()
    values = np.interp(times, t[keep], a[keep])
    s = sol.stats
    return dict(a=values, wall=wall, steps=s["steps"], calls=s["residual_calls"])


class ReducedODE:
    """The same semi-discretisation as an ODE in z = (x, A): the stresses
    are eliminated by a banded solve, the rates follow explicitly."""

    def __init__(self, cells, law=None):
        law = law or porolines.create_law("kelvin-voigt", beta=BETA)
        self.disc = Discretisation(Grid.graded(cells, 1.5), law, A0)
        self.n = cells
        self.calls = 0
        self._res = np.empty(self.disc.size)

    def full_state(self, z):
        y = np.zeros(self.disc.size)
        y[0:-1:2], y[-1] = z[:-1], z[-1]
        disc, res = self.disc, self._res
        disc.residual(0.0, y, np.zeros_like(y), res)  # stress rows at sigma = 0
        y[1:-1:2] = solve_banded((1, 1), disc.stress_jacobian(y), -res[1:-1:2])
        return y

    def __call__(self, t, z):
        self.calls += 1
        y = self.full_state(z)
        yp = np.zeros_like(y)
        res = self._res
        self.disc.residual(t, y, yp, res)
        yp[-1] = -res[-1]
        self.disc.residual(t, y, yp, res)
        return np.concatenate([-res[0:-1:2], [yp[-1]]])

    def sparsity(self, exact):
        n = self.n + 1
        if exact:
            return np.ones((n, n))  # every cell couples to every other through the stresses
        band = sp.diags([np.ones(n - abs(k)) for k in range(-2, 3)], range(-2, 3), format="lil")
        band[:, -1] = 1
        band[-1, :3] = 1
        return band.tocsc()

    def initial(self):
        y, _ = self.disc.initial_state()
        return np.concatenate([y[0:-1:2], [y[-1]]])


def scipy_run(cells, method, rtol, exact=True):
    """solve_ivp phase by phase on the reduced ODE; steps from its dense output."""
    ode = ReducedODE(cells)
    z = ode.initial()
    times, t0, values, steps = output_times(), 0.0, [], 0
    started = time.perf_counter()
    for alpha, duration in PHASES:
        ode.disc.alpha = alpha
        kwargs = dict(method=method, rtol=rtol, atol=rtol * 1e-3, dense_output=True)
        if method != "RK23":
            kwargs["jac_sparsity"] = ode.sparsity(exact)
        sol = solve_ivp(ode, (t0, t0 + duration), z, **kwargs)
        if not sol.success:
            raise RuntimeError(f"{method}: {sol.message}")
        inside = times[(times > t0 + 1e-9) & (times <= t0 + duration + 1e-9)]
        values.extend(A0 * np.sqrt(sol.sol(inside)[-1]))
        steps += sol.t.size - 1
        z, t0 = sol.y[:, -1], t0 + duration
    wall = time.perf_counter() - started
    return dict(a=np.array(values), wall=wall, steps=steps, calls=ode.calls)


def error(run, reference):
    return float(np.max(np.abs(run["a"] / reference["a"] - 1)))


def matched(runner, target, rtols):
    """The cheapest run of ``runner(rtol)`` with error <= target (else the
    most accurate one tried), and its rtol."""
    best = None
    for rtol in rtols:
        run = runner(rtol)
        run["rtol"] = rtol
        if best is None or run["error"] < best["error"]:
            best = run
        if run["error"] <= target:
            return run
    return best


def explicit_elastic_step(cells, duration):
    """Median RK23 step over the first ``duration`` T_pe of injection with the
    purely elastic Hertzian law (beta = 0), where the system is stiff."""
    ode = ReducedODE(cells, porolines.create_law("hertz"))
    ode.disc.alpha = ALPHA
    started = time.perf_counter()
    sol = solve_ivp(ode, (0.0, duration), ode.initial(), method="RK23", rtol=1e-6, atol=1e-9)
    return float(np.median(np.diff(sol.t))), sol.t.size - 1, time.perf_counter() - started


def scaling(largest):
    rows, n = [], 100
    while n <= largest:
        run = porolines_run(n, 1e-6)
        rows.append((n, run["wall"], run["steps"], run["wall"] / run["steps"]))
        n *= 2
    sizes = np.array([r[0] for r in rows], dtype=float)
    slope = np.polyfit(np.log(sizes), np.log([r[3] for r in rows]), 1)[0]
    return rows, float(slope)


def main():
    parser = argparse.ArgumentParser(description="porolines against scipy and an explicit scheme")
    parser.add_argument("--cells", type=int, default=400)
    parser.add_argument("--scaling-largest", type=int, default=12800)
    parser.add_argument("--quick", action="store_true", help="tiny sizes, to check that it runs")
    parser.add_argument("--write", help="also write the report to this Markdown file")
    args = parser.parse_args()
    if args.quick:
        args.cells, args.scaling_largest = 20, 200
    n = args.cells
    lines = [f"Machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}; "
             f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
             f"porolines {porolines.__version__}. Run: `python benchmarks/compare.py"
             f"{' --quick' if args.quick else ''}`.", ""]

    reference = porolines_run(n, 1e-10)
    ours = porolines_run(n, 1e-6)
    ours["error"], ours["rtol"] = error(ours, reference), 1e-6
    target = ours["error"]
    rows = [("porolines (IDA, sparse exact Newton)", ours)]
    rtols = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
    for method in ("BDF", "Radau"):
        for exact, label in ((True, "exact (dense) pattern"), (False, "banded pattern")):
            def runner(rtol, method=method, exact=exact):
                run = scipy_run(n, method, rtol, exact)
                run["error"] = error(run, reference)
                return run
            rows.append((f"scipy {method}, {label}", matched(runner, target, rtols)))

    def explicit(rtol):
        run = scipy_run(n, "RK23", rtol)
        run["error"] = error(run, reference)
        return run

    rows.append(("explicit RK23 (adaptive, stability-limited)", matched(explicit, target, rtols)))

    lines += [f"## q16 at N = {n}: equal error", "",
              "Steps: IDA's internal steps; solve_ivp's accepted steps. Calls: residual "
              "evaluations (porolines, Jacobian columns included) or right-hand sides.", "",
              f"Error: max |a/a_ref - 1| over outputs every {INTERVAL:g} T_pe, a_ref from porolines "
              f"at the same N with rtol 1e-10 (so only time integration differs). Each scipy "
              f"method: the cheapest rtol in {rtols} with error <= porolines' {target:.2e}.", "",
              "| method | rtol | wall s | steps | RHS/residual calls | error | time / porolines |",
              "|---|---|---|---|---|---|---|"]
    for label, run in rows:
        lines.append(f"| {label} | {run['rtol']:g} | {run['wall']:.3f} | {run['steps']} | "
                     f"{run['calls']} | {run['error']:.2e} | {run['wall'] / ours['wall']:.1f} |")
    best_scipy = min((run for label, run in rows[1:-1] if run["error"] <= 1.5 * target),
                     key=lambda r: r["wall"], default=None)
    lines.append("")
    if best_scipy is not None:
        lines.append(f"Best scipy variant at equal error: {best_scipy['wall'] / ours['wall']:.1f}x "
                     f"porolines' time (target >= 10x).")
    else:
        lines.append("No scipy variant reached porolines' error with the tolerances tried.")
    explicit_run = rows[-1][1]
    lines.append(f"Explicit scheme: {explicit_run['wall'] / ours['wall']:.1f}x porolines' time "
                 f"(target >= 100x): with beta = 5 the system with the stresses eliminated is "
                 f"not stiff.")
    cells_e, span = (20, 0.5) if args.quick else (100, 2.0)
    h, steps_e, wall_e = explicit_elastic_step(cells_e, span)
    lines.append(f"The elastic case is: RK23 with the Hertzian law, beta = 0, N = {cells_e}, over the "
                 f"first {span:g} T_pe: median step {h:.2e} T_pe, {steps_e} steps in {wall_e:.1f} s.")

    rows_s, slope = scaling(args.scaling_largest)
    lines += ["", "## Scaling: porolines on q16, rtol 1e-6", "",
              "| N | total s | steps | time per step, us |", "|---|---|---|---|"]
    lines += [f"| {r[0]} | {r[1]:.3f} | {r[2]} | {r[3] * 1e6:.0f} |" for r in rows_s]
    lines += ["", f"Log-log slope of time per step against N: {slope:.2f} (target <= 1.1)."]
    report = "\n".join(lines)
    print(report)
    if args.write:
        with open(args.write, "w") as f:
            f.write("# Benchmark results\n\n" + report + "\n")


if __name__ == "__main__":
    main()
