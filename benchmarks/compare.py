"""porolines against the solvers a user would otherwise pick, at equal error.

    python benchmarks/compare.py [--cells 400] [--scaling-largest 12800] [--quick]
                                 [--write benchmarks/RESULTS.md]

Two problems, each solved by every method on the same semi-discretisation
(porolines' finite volumes at the same N):

- q16: the schedule of the paper's experiment (alpha = 0.004, beta = 5,
  Kelvin-Voigt on Hertz, three cycles of 90 T_pe injection and 90 T_pe
  relaxation);
- elastic: linear elasticity without viscosity (beta = 0), the first 0.5 T_pe
  of injection at N = 40, where the semi-discrete system is stiff (the Hertzian
  law would do too, but its zero stiffness at rest leaves a(t) at the trivial
  sqrt(a0^2 + 2 alpha t) for a while, which every method gets exactly).

Methods:

- porolines: IDA on the DAE residual, sparse exact-pattern Newton;
- scipy solve_ivp BDF and Radau on the ODE for (x, A), the stresses
  eliminated in each right-hand side by one banded solve (the stress
  equations are linear in sigma for these laws), with ``jac_sparsity``
  given: the exact pattern (dense, since the banded solve couples every cell)
  and the banded pattern of the local terms (an inexact Newton);
- an explicit scheme with an adaptive step (scipy RK23: Bogacki-Shampine
  with error control, which holds the step at the stability limit where
  that binds), as the paper's finite-volume explicit integration, on the
  same reduced ODE.

Equal error: the error of a run is max |a(t) / a_ref(t) - 1| over the
outputs, a_ref from porolines at the same N with rtol 1e-10 (only the time
integration is compared). Every method, porolines included, runs at rtol =
1e-4, 10^-4.5, ..., 1e-8 from loose to tight, and its entry is the first
(cheapest) run whose error is at most TARGET_ERROR.

Stiffness: the eigenvalues of the reduced ODE's Jacobian (dense, by central
differences, at the state part-way through the first injection) give RK23's
stable step h_s, the largest h with |R(h lambda)| <= 1 for all of them
(R(z) = 1 + z + z^2/2 + z^3/6); a median RK23 step well below h_s is set by
accuracy, not stability, and no implicit method can take many fewer steps.
"""

import argparse
import os
import platform
import time
import timeit
from dataclasses import dataclass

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
from porolines.solver import Integrator  # noqa: E402

A0, ALPHA = 1.25 / 105.25, 0.004
TARGET_ERROR = 1e-6
RTOLS = tuple(10.0 ** -np.arange(4.0, 8.01, 0.5))
REPEAT_BELOW = 5.0  # seconds


@dataclass(frozen=True)
class Problem:
    """A benchmark problem: a law, beta, phases (alpha, duration in T_pe),
    the output interval (T_pe) and the number of cells."""

    name: str
    law: str
    beta: float
    phases: tuple
    interval: float
    cells: int

    def case(self, rtol: float) -> Case:
        return Case(
            dimensionless=dict(a0=A0, beta=self.beta),
            law=dict(name=self.law),
            schedule=dict(phases=[dict(rate=a, duration=d) for a, d in self.phases]),
            numerics=dict(cells=self.cells, rtol=rtol, atol=rtol * 1e-3,
                          output_interval=self.interval),
        )

    def output_times(self) -> np.ndarray:
        end = sum(d for _, d in self.phases)
        return np.arange(self.interval, end + 1e-9, self.interval)


def q16(cells: int) -> Problem:
    return Problem("q16", "kelvin-voigt", 5.0, ((ALPHA, 90.0), (0.0, 90.0)) * 3, 5.0, cells)


def elastic(cells: int, duration: float) -> Problem:
    return Problem("elastic", "linear", 0.0, ((ALPHA, duration),), duration / 20, cells)


def porolines_run(problem: Problem, rtol: float) -> dict:
    started = time.perf_counter()
    sol = porolines.solve(problem.case(rtol))
    wall = time.perf_counter() - started
    t, a = sol["time"], sol["cavity radius"]
    keep = np.concatenate([np.diff(t) > 0, [True]])  # one value per time (end of phase)
    values = np.interp(problem.output_times(), t[keep], a[keep])
    s = sol.stats
    return dict(a=values, wall=wall, steps=s["steps"], calls=s["residual_calls"],
                jacobians=s["jacobian_evaluations"])


class ReducedODE:
    """The same semi-discretisation as an ODE in z = (x, A): the stresses
    are eliminated by a banded solve, the rates follow explicitly."""

    def __init__(self, problem: Problem):
        law = porolines.create_law(problem.law, beta=problem.beta)
        self.disc = Discretisation(Grid.graded(problem.cells, 1.5), law, A0)
        self.n = problem.cells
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

    def jacobian(self, t, z):
        """The dense Jacobian d(rhs)/dz by central differences, (N + 1, N + 1)."""
        h = 1e-6 * np.maximum(np.abs(z), 1e-3)
        columns = []
        for k in range(z.size):
            up, down = z.copy(), z.copy()
            up[k] += h[k]
            down[k] -= h[k]
            columns.append((self(t, up) - self(t, down)) / (2 * h[k]))
        return np.column_stack(columns)


def scipy_run(problem: Problem, method: str, rtol: float, exact=True) -> dict:
    """solve_ivp phase by phase on the reduced ODE; steps from its dense output."""
    ode = ReducedODE(problem)
    z = ode.initial()
    times, t0, values, steps = problem.output_times(), 0.0, [], 0
    started = time.perf_counter()
    for alpha, duration in problem.phases:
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


def error(run: dict, reference: dict) -> float:
    return float(np.max(np.abs(run["a"] / reference["a"] - 1)))


def retimed(run: dict, again) -> dict:
    """``run`` with the fastest wall time of itself and two more calls of
    ``again()`` if it took under REPEAT_BELOW seconds (the runs are
    deterministic; this machine is shared, so the fastest is the cost)."""
    if run["wall"] < REPEAT_BELOW:
        run["wall"] = min([run["wall"]] + [again()["wall"] for _ in range(2)])
    return run


def matched(runner, reference: dict, target: float = TARGET_ERROR) -> dict:
    """The first run of ``runner(rtol)``, loosest rtol first, whose error
    against ``reference`` is at most ``target`` (else the tightest tried)."""
    for rtol in RTOLS:
        run = runner(rtol)
        run["rtol"], run["error"] = rtol, error(run, reference)
        if run["error"] <= target:
            break
    return retimed(run, lambda: runner(run["rtol"]))


def methods(problem: Problem, with_dense: bool):
    """(label, runner) for every method on ``problem``."""
    rows = [("porolines (IDA, sparse exact Newton)", lambda rtol: porolines_run(problem, rtol))]
    for method in ("BDF", "Radau"):
        patterns = ((True, "exact (dense) pattern"),) if with_dense else ()
        for exact, label in patterns + ((False, "banded pattern"),):
            rows.append((f"scipy {method}, {label}",
                         lambda rtol, m=method, e=exact: scipy_run(problem, m, rtol, e)))
    rows.append(("explicit RK23 (adaptive, stability-limited)",
                 lambda rtol: scipy_run(problem, "RK23", rtol)))
    return rows


def spectrum(problem: Problem, at: float) -> np.ndarray:
    """Eigenvalues of the reduced ODE's Jacobian at time ``at`` of the first
    (injection) phase (per T_pe), the state from a tight BDF run."""
    ode = ReducedODE(problem)
    ode.disc.alpha = problem.phases[0][0]
    sol = solve_ivp(ode, (0.0, at), ode.initial(), method="BDF", rtol=1e-8, atol=1e-11,
                    jac_sparsity=ode.sparsity(False))
    return np.linalg.eigvals(ode.jacobian(at, sol.y[:, -1]))


def median_rk23_step(problem: Problem, rtol: float) -> float:
    """Median accepted RK23 step over the first phase, T_pe."""
    ode = ReducedODE(problem)
    alpha, duration = problem.phases[0]
    ode.disc.alpha = alpha
    sol = solve_ivp(ode, (0.0, duration), ode.initial(), method="RK23", rtol=rtol, atol=rtol * 1e-3)
    return float(np.median(np.diff(sol.t)))


def rk23_stable_step(eigenvalues: np.ndarray) -> float:
    """The largest h at which RK23 (three stages, third order: R(z) = 1 + z +
    z^2/2 + z^3/6) is stable on every eigenvalue with Re < 0 (those with
    Re >= 0 are the conserved solid volume, 0, and round-off)."""
    decaying = eigenvalues[eigenvalues.real < 0]
    h = np.linspace(0.0, 4.0, 4001)[1:] / np.max(np.abs(decaying))
    z = h[:, None] * decaying[None, :]
    unstable = np.flatnonzero(np.max(np.abs(1 + z + z**2 / 2 + z**3 / 6), axis=1) > 1)
    return float(h[unstable[0] - 1] if unstable.size else h[-1])


def stiffness_lines(problem: Problem, at: float, rtol: float) -> str:
    """The stiffness paragraph of ``problem`` at time ``at``: spectral
    radius, RK23's stable step and its median step at ``rtol``."""
    eigenvalues = spectrum(problem, at)
    rho = float(np.max(np.abs(eigenvalues)))
    stable, step = rk23_stable_step(eigenvalues), median_rk23_step(problem, rtol)
    limited = ("held at the stability limit" if step > 0.5 * stable
               else "set by accuracy, not stability: the system is not stiff")
    text = (f"Stiffness at t = {at:g} T_pe: spectral radius of the reduced ODE's Jacobian rho = "
            f"{rho:.3g} per T_pe; RK23 is stable up to h = {stable:.3g} T_pe, and its median "
            f"step in the first injection is {step:.3g} T_pe (h rho = {step * rho:.2g}, "
            f"{step / stable:.2g} of the limit): {limited}.")
    oscillating = eigenvalues[np.argmax(np.abs(eigenvalues.imag))]
    if abs(oscillating.imag) > 1e-6 * rho:
        text += (f" The eigenvalue of largest imaginary part, {oscillating.real:.3g} "
                 f"{oscillating.imag:+.3g}i per T_pe, comes from the moving grid; it grows with N "
                 f"and limits IDA's high BDF orders on fine grids (README, Speed).")
    return text


def callback_time(problem: Problem, run: dict) -> float:
    """Seconds that ``run`` spent in porolines' Python callbacks (residual
    and Jacobian): their cost per call (at the consistent initial state, with
    injection on; the cost of numpy operations does not depend on the values)
    times the counts of the run. The rest of its time is IDA, SuperLU_MT and
    the scikit-sundae wrapper."""
    integrator = Integrator(porolines.Simulation(problem.case(run["rtol"])), None)
    disc = integrator.disc
    disc.alpha = problem.phases[0][0]
    try:
        ode = ReducedODE(problem)
        ode.disc.alpha = disc.alpha
        y = ode.full_state(ode.initial())
        yp = np.full_like(y, 1e-3)
        res = np.empty_like(y)
        colours = integrator.jacobian.masks.shape[0]
        jj = np.empty(disc.sparsity().nnz)
        number = 200
        per_residual = timeit.timeit(lambda: integrator._residual(0.0, y, yp, res),
                                     number=number) / number
        per_jacobian = timeit.timeit(lambda: integrator.jacobian(0.0, y, yp, res, 1.0, jj),
                                     number=number) / number
    finally:
        integrator.close()
    single_calls = run["calls"] - colours * run["jacobians"]
    return single_calls * per_residual + run["jacobians"] * per_jacobian


def scaling(largest: int):
    rows, n = [], 100
    while n <= largest:
        run = retimed(porolines_run(q16(n), 1e-6), lambda: porolines_run(q16(n), 1e-6))
        rows.append((n, run["wall"], run["steps"], run["wall"] / run["steps"]))
        n *= 2
    sizes = np.array([r[0] for r in rows], dtype=float)
    slope = np.polyfit(np.log(sizes), np.log([r[3] for r in rows]), 1)[0]
    return rows, float(slope)


def table(problem: Problem, with_dense: bool) -> tuple[list, list]:
    """Markdown lines of the equal-error table of ``problem``, and its rows."""
    reference = porolines_run(problem, 1e-10)
    rows = [(label, matched(runner, reference)) for label, runner in methods(problem, with_dense)]
    ours = rows[0][1]
    lines = ["| method | rtol | wall s | steps | RHS/residual calls | error | time / porolines |",
             "|---|---|---|---|---|---|---|"]
    for label, run in rows:
        lines.append(f"| {label} | {run['rtol']:.2g} | {run['wall']:.3f} | {run['steps']} | "
                     f"{run['calls']} | {run['error']:.2e} | {run['wall'] / ours['wall']:.1f} |")
    return lines, rows


def ratio_line(rows: list, what: str, target: float) -> str:
    """The time ratio of the fastest of ``rows`` (label, run) that reached the
    target error to porolines' (rows[0]), against the issue's ``target``."""
    ours = rows[0][1]
    reached = [run for _, run in rows[1:] if run["error"] <= TARGET_ERROR]
    if not reached:
        return f"No {what} reached the target error with the tolerances tried."
    ratio = min(run["wall"] for run in reached) / ours["wall"]
    verdict = "met" if ratio >= target else "NOT met"
    return f"Fastest {what} at equal error: {ratio:.1f}x porolines' time (target >= {target:g}x: {verdict})."


def main():
    parser = argparse.ArgumentParser(description="porolines against scipy and an explicit scheme")
    parser.add_argument("--cells", type=int, default=400)
    parser.add_argument("--scaling-largest", type=int, default=12800)
    parser.add_argument("--quick", action="store_true", help="tiny sizes, to check that it runs")
    parser.add_argument("--write", help="also write the report to this Markdown file")
    args = parser.parse_args()
    if args.quick:
        args.cells, args.scaling_largest = 20, 200
    viscous = q16(args.cells)
    stiff = elastic(20, 0.2) if args.quick else elastic(40, 0.5)
    lines = [f"Machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}; "
             f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
             f"porolines {porolines.__version__}. Run: `python benchmarks/compare.py"
             f"{' --quick' if args.quick else ''}`.", "",
             f"Equal error: max |a/a_ref - 1| over the outputs <= {TARGET_ERROR:g}, a_ref from "
             "porolines at the same N with rtol 1e-10 (only the time integration differs). Every "
             "method, porolines included, runs at rtol = 1e-4, 10^-4.5, ..., 1e-8, loosest first; "
             "its entry is the first run that reaches the target error. Steps: IDA's internal "
             "steps, solve_ivp's accepted steps. Calls: residual evaluations (porolines, Jacobian "
             "columns included) or right-hand sides.", ""]

    lines += [f"## q16 at N = {viscous.cells}: Kelvin-Voigt, beta = 5, three cycles (540 T_pe), "
              f"outputs every {viscous.interval:g} T_pe", ""]
    body, rows = table(viscous, with_dense=True)
    ours = rows[0][1]
    scipy_rows, explicit_row = rows[:-1], [rows[0], rows[-1]]
    in_callbacks = callback_time(viscous, ours)
    lines += body + ["",
                     ratio_line(scipy_rows, "scipy variant", 10),
                     ratio_line(explicit_row, "explicit scheme", 100), "",
                     f"Where porolines' {ours['wall']:.3f} s go: {in_callbacks:.3f} s in its Python "
                     f"residual and Jacobian ({ours['calls']} residual rows, {ours['jacobians']} "
                     f"Jacobians), the other {ours['wall'] - in_callbacks:.3f} s in IDA, SuperLU_MT "
                     f"and the scikit-sundae wrapper. Even with free callbacks the fastest scipy "
                     f"variant would be at most "
                     f"{min(r['wall'] for _, r in scipy_rows[1:]) / (ours['wall'] - in_callbacks):.1f}x "
                     f"porolines' time.", "",
                     stiffness_lines(viscous, 30.0, explicit_row[1][1]["rtol"]), ""]

    lines += [f"## elastic at N = {stiff.cells}: linear elasticity, beta = 0, the first {stiff.phases[0][1]:g} "
              f"T_pe of injection, outputs every {stiff.interval:g} T_pe", ""]
    body, rows = table(stiff, with_dense=False)
    lines += body + ["",
                     ratio_line(rows[:-1], "scipy variant", 10),
                     ratio_line([rows[0], rows[-1]], "explicit scheme", 100), "",
                     stiffness_lines(stiff, stiff.phases[0][1] / 2, rows[-1][1]["rtol"])]

    rows_s, slope = scaling(args.scaling_largest)
    lines += ["", "## Scaling: porolines on q16, rtol 1e-6", "",
              "| N | total s | steps | time per step, us |", "|---|---|---|---|"]
    lines += [f"| {r[0]} | {r[1]:.3f} | {r[2]} | {r[3] * 1e6:.0f} |" for r in rows_s]
    verdict = "met" if slope <= 1.1 else "NOT met"
    lines += ["", f"Log-log slope of time per step against N: {slope:.2f} (target <= 1.1: {verdict})."]
    report = "\n".join(lines)
    print(report)
    if args.write:
        with open(args.write, "w") as f:
            f.write("# Benchmark results\n\n" + report + "\n")


if __name__ == "__main__":
    main()
