"""porolines against what a user would otherwise run, at equal error (issue 12).

    python benchmarks/compare.py [--quick] [--write [PATH]]

Problems:

- q16: the paper's schedule (alpha = 0.004, beta = 5, Kelvin-Voigt on
  Hertz, three cycles of 90 T_pe injection and 90 T_pe relaxation), outputs
  every 5 T_pe;
- elastic: linear elasticity without viscosity (beta = 0), the first
  0.5 T_pe of injection at N = 40, where the semi-discrete system is stiff.

Error: max |a(t) / a_ref(t) - 1| over the outputs. For q16, a_ref is the
extrapolated fine solution: porolines (IDA, rtol 1e-10) at N = 800 and 1600,
Richardson-extrapolated for its second order; its own error is estimated
from the extrapolation from N = 400 and 800, and it is checked against the
hand-written Lagrangian solver at 3200 and 6400 nodes extrapolated the same
way (a different discretisation of the same model). Target: TARGET_ERROR,
just above the error of the shipped cases/q16.yaml (N = 400, rtol 1e-6).
For the elastic case, a_ref is porolines at the same N with rtol 1e-10
(only the time integration is compared, as there is no viscosity to make
the fine-grid run affordable for the stiff methods).

Tables (every method, porolines included, runs at rtol = 1e-4, 10^-4.5, ...,
1e-9, loosest first; its entry is the first run that reaches the target;
the entries of a table are then timed in turn, ROUNDS rounds, and the
fastest timing of each counts):

1. q16 at N = 400 on one semi-discretisation: porolines (auto, which is
   DOP853 compiled on the stress-eliminated ODE, and IDA on the DAE) against every
   scipy solve_ivp method (RK45, RK23, DOP853, LSODA, BDF, Radau; BDF and
   Radau with the banded pattern of the local terms as ``jac_sparsity``)
   on two right-hand sides of the same ODE: porolines' own
   (porolines.reduced.ReducedModel), and the one a user would write from
   porolines' DAE residual (:class:`ResidualODE`: the residual at zero
   stresses, a banded solve for them, the residual again for the rates);
   and SUNDIALS CVODE Adams (scikit-sundae) on the first.
2. q16, each method picking the grid and tolerance that reach the target at
   least cost: porolines against the hand-written Lagrangian code
   (tests/lagrangian.py: nodes that move with the solid, a banded stress
   solve, nothing shared with porolines' discretisation; the Hertz law
   written out below) with DOP853, RK45 and LSODA.
3. elastic: porolines (IDA) against scipy BDF, Radau (banded pattern) and
   LSODA on the same semi-discretisation.
4. fine grids: q16 at rtol 1e-6 for N = 400 ... 6400 with both integrators,
   steps and time per step; with the grid convergence order from the
   reference runs.

Stiffness: the eigenvalues of the reduced ODE's Jacobian (dense, by central
differences, part-way through the first injection) give RK23's stable step;
a median RK23 step well below it is set by accuracy, not stability.

The default run takes about 4 minutes; --quick (tiny grids, a target to
match, about 40 s) checks that it runs.
"""

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.linalg import solve_banded  # noqa: E402

import porolines  # noqa: E402
from porolines.case import Case  # noqa: E402
from porolines.grid import Grid  # noqa: E402
from porolines.reduced import ReducedModel  # noqa: E402
from porolines.residual import Discretisation  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
import lagrangian  # noqa: E402
import report  # noqa: E402

A0, ALPHA, STRETCHING = 1.25 / 105.25, 0.004, 1.5
TARGET_ERROR = 2e-6  # --quick: QUICK_TARGET, above the error of its coarse grids
QUICK_TARGET = 1e-3
RTOLS = tuple(10.0 ** -np.arange(4.0, 9.01, 0.5))
REPEAT_BELOW = 5.0  # seconds: runs shorter than this are timed ROUNDS times
ROUNDS = 5
SECTIONS = ("q16 at equal error, one semi-discretisation", "q16 at equal error, each method "
            "its own grid", "Elastic case at equal error", "Fine grids")
OLD_SECTIONS = ("q16 at N =", "elastic at N =", "Scaling:")  # their titles before issue 12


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

    def case(self, rtol: float, integrator: str = "auto", cells: int | None = None) -> Case:
        return Case(
            dimensionless=dict(a0=A0, beta=self.beta),
            law=dict(name=self.law),
            schedule=dict(phases=[dict(rate=a, duration=d) for a, d in self.phases]),
            numerics=dict(cells=cells or self.cells, stretching=STRETCHING, rtol=rtol,
                          atol=rtol * 1e-3, output_interval=self.interval, integrator=integrator),
        )

    def output_times(self) -> np.ndarray:
        end = sum(d for _, d in self.phases)
        return np.arange(self.interval, end + 1e-9, self.interval)


def q16(cells: int) -> Problem:
    return Problem("q16", "kelvin-voigt", 5.0, ((ALPHA, 90.0), (0.0, 90.0)) * 3, 5.0, cells)


def elastic(cells: int, duration: float) -> Problem:
    return Problem("elastic", "linear", 0.0, ((ALPHA, duration),), duration / 20, cells)


# -- porolines ---------------------------------------------------------------

def porolines_run(problem: Problem, rtol: float, integrator="auto", cells=None) -> dict:
    """a(t) at the outputs, wall time, steps and right-hand side or residual calls."""
    started = time.perf_counter()
    sol = porolines.solve(problem.case(rtol, integrator, cells))
    wall = time.perf_counter() - started
    t, a = sol["time"], sol["cavity radius"]
    # one value per time: of a phase's last output and the next one's first at
    # that time, the latter
    keep = np.concatenate([np.diff(t) > 0, [True]])
    values = np.interp(problem.output_times(), t[keep], a[keep])
    return dict(a=values, wall=wall, steps=sol.stats["steps"], calls=sol.stats["residual_calls"],
                cells=cells or problem.cells)


# -- right-hand sides for scipy -------------------------------------------------

class SemiDiscrete:
    """porolines' semi-discretisation at ``cells`` as an ODE in z = (x, A)
    (cell volumes and the area, the stresses eliminated)."""

    def __init__(self, problem: Problem, cells: int):
        law = porolines.create_law(problem.law, beta=problem.beta)
        self.disc = Discretisation(Grid.graded(cells, STRETCHING), law, A0)
        self.n = cells

    def phase(self, alpha: float) -> None:
        """Start a phase at injection rate alpha."""
        self.disc.alpha = alpha

    def initial(self):
        y = self.disc.initial_state()[0]
        return np.append(y[0:-1:2], y[-1])

    def radius(self, z):
        return A0 * np.sqrt(z[-1])

    def sparsity(self):
        """The banded pattern of the local terms (the stresses couple every
        cell, so it makes an inexact Newton; the exact, dense pattern costs
        N + 1 calls per Jacobian and took 80-135x porolines' time)."""
        n = self.n + 1
        band = sp.diags([np.ones(n - abs(k)) for k in range(-2, 3)], range(-2, 3), format="lil")
        band[:, -1] = 1
        band[-1, :3] = 1
        return band.tocsc()


class PorolinesODE(SemiDiscrete):
    """porolines' own reduced right-hand side (porolines.reduced)."""

    label = "porolines' reduced RHS"

    def __init__(self, problem: Problem, cells: int):
        super().__init__(problem, cells)
        self.model = ReducedModel(self.disc)

    @property
    def calls(self):
        return self.model.calls

    def phase(self, alpha: float) -> None:
        """Start a phase at alpha with a new model (its calls carry over)."""
        calls = self.model.calls
        super().phase(alpha)
        self.model = ReducedModel(self.disc)
        self.model.calls = calls

    def __call__(self, t, z):
        """z', or NaN where a trial stage left the physical domain (as
        porolines' explicit integrator does): the solver then shrinks its step."""
        if not (np.all(np.isfinite(z)) and z[-1] > 0):
            self.model.calls += 1
            return np.full_like(z, np.nan)
        return self.model(t, z)


class ResidualODE(SemiDiscrete):
    """The right-hand side a user would write from porolines' DAE residual:
    the residual at zero stresses gives the stress equations' right-hand
    side, one banded solve the stresses, the residual again the rates."""

    label = "a user's RHS from the DAE residual"

    def __init__(self, problem: Problem, cells: int):
        super().__init__(problem, cells)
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
        if not (np.all(np.isfinite(z)) and z[-1] > 0):
            return np.full_like(z, np.nan)
        y = self.full_state(z)
        yp = np.zeros_like(y)
        res = self._res
        self.disc.residual(t, y, yp, res)
        yp[-1] = -res[-1]
        self.disc.residual(t, y, yp, res)
        return np.concatenate([-res[0:-1:2], [yp[-1]]])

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


def hertz(phi):
    """The paper's elastic law f(phi) = phi |phi|^(1/2), as a user writes it."""
    return phi * np.sqrt(np.abs(phi))


class LagrangianODE:
    """The hand-written alternative: tests/lagrangian.py's node ODE for
    Kelvin-Voigt on Hertz, q_j = r_j^2 of nodes that move with the solid."""

    label = "hand-written Lagrangian"

    def __init__(self, problem: Problem, cells: int):
        nodes = lagrangian.reference_nodes(cells, A0, STRETCHING)
        self.initial_area, self.q0 = np.diff(nodes**2), nodes[:-1] ** 2
        self.beta, self.calls, self.alpha = problem.beta, 0, 0.0

    def phase(self, alpha: float) -> None:
        self.alpha = alpha

    def __call__(self, t, q):
        self.calls += 1
        return lagrangian.node_rates(t, q, self.initial_area, hertz, self.beta, self.alpha)

    def initial(self):
        return self.q0

    def radius(self, q):
        return np.sqrt(q[0])


def scipy_run(system, problem: Problem, method: str, rtol: float) -> dict:
    """solve_ivp phase by phase on ``system``; steps from its accepted steps."""
    z = system.initial()
    times, t0, values, steps = problem.output_times(), 0.0, [], 0
    started = time.perf_counter()
    for alpha, duration in problem.phases:
        system.phase(alpha)
        kwargs = dict(method=method, rtol=rtol, atol=rtol * 1e-3, dense_output=True)
        if method in ("BDF", "Radau"):
            kwargs["jac_sparsity"] = system.sparsity()
        sol = solve_ivp(system, (t0, t0 + duration), z, **kwargs)
        if not sol.success:
            raise RuntimeError(f"{method}: {sol.message}")
        inside = times[(times > t0 + 1e-9) & (times <= t0 + duration + 1e-9)]
        values.extend(system.radius(sol.sol(inside)))
        steps += sol.t.size - 1
        z, t0 = sol.y[:, -1], t0 + duration
    wall = time.perf_counter() - started
    return dict(a=np.array(values), wall=wall, steps=steps, calls=system.calls)


def cvode_run(system, problem: Problem, rtol: float) -> dict:
    """SUNDIALS CVODE Adams (scikit-sundae; its Newton iteration needs a
    linear solver, GMRES here: no Jacobian is formed) phase by phase on
    ``system``, output at the output times; steps from a second, untimed
    solve that returns every internal step (CVODE interpolates outputs, so
    they do not change its steps)."""
    from sksundae.cvode import CVODE

    def rhs(t, z, zp):
        zp[:] = system(t, z)

    def solve(z, times):
        solver = CVODE(rhs, method="Adams", linsolver="gmres", rtol=rtol, atol=rtol * 1e-3,
                       max_num_steps=100000)
        result = solver.solve(times, z)
        if not result.success:
            raise RuntimeError(f"CVODE: {result.message}")
        return result

    z, times, t0, values, starts = system.initial(), problem.output_times(), 0.0, [], []
    started = time.perf_counter()
    for alpha, duration in problem.phases:
        system.phase(alpha)
        inside = times[(times > t0 + 1e-9) & (times < t0 + duration - 1e-9)]
        result = solve(z, np.concatenate([[t0], inside, [t0 + duration]]))
        values.extend(system.radius(result.y[1:].T))
        starts.append(z)
        z, t0 = result.y[-1], t0 + duration
    wall = time.perf_counter() - started
    calls, steps, t0 = system.calls, 0, 0.0
    for (alpha, duration), start in zip(problem.phases, starts):
        system.phase(alpha)
        steps += solve(start, np.array([t0, t0 + duration])).t.size - 1
        t0 += duration
    return dict(a=np.array(values), wall=wall, steps=steps, calls=calls)


# -- equal error ---------------------------------------------------------------

def error(run: dict, reference: np.ndarray) -> float:
    return float(np.max(np.abs(run["a"] / reference - 1)))


def retimed(run: dict, again) -> dict:
    """``run`` with the fastest wall time of itself and two more calls of
    ``again()`` if it took under REPEAT_BELOW seconds (the runs are
    deterministic; this machine is shared, so the fastest is the cost):
    for choosing between grids."""
    if run["wall"] < REPEAT_BELOW:
        run["wall"] = min([run["wall"]] + [again()["wall"] for _ in range(2)])
    return run


def side_by_side(runs: list[dict]) -> None:
    """Time the runs of a table in turn, ROUNDS - 1 more rounds (those that
    took over REPEAT_BELOW s are not repeated); each one's wall time becomes
    the fastest of its timings, so that a burst of load on this shared
    machine falls on all the entries of a round alike."""
    for _ in range(ROUNDS - 1):
        for run in runs:
            if run["wall"] < REPEAT_BELOW:
                run["wall"] = min(run["wall"], run["again"]()["wall"])


def matched(runner, reference: np.ndarray, floor=False) -> dict:
    """The first run of ``runner(rtol)``, loosest rtol first, whose error
    against ``reference`` is at most TARGET_ERROR, else the most accurate
    tried; ``run["again"]()`` repeats it. A run that fails counts as not
    reaching it. ``floor``: stop once two tighter rtols in a row did not
    lower the error by a fifth (the grid's own error is above the target)."""
    best, flat = None, 0
    for rtol in RTOLS:
        try:
            run = runner(rtol)
        except (RuntimeError, porolines.PorolinesError) as exc:  # a failed solve: try tighter
            run = dict(a=None, wall=np.inf, steps=0, calls=0, failure=str(exc))
        run["rtol"], run["again"] = rtol, lambda rtol=rtol: runner(rtol)
        run["error"] = np.inf if run["a"] is None else error(run, reference)
        if run["error"] <= TARGET_ERROR:
            return run
        if best is not None and run["error"] > 0.8 * best["error"]:
            flat += 1
            if floor and flat == 2:
                break
        else:
            flat = 0
        if best is None or run["error"] < best["error"]:
            best = run
    return best


def cheapest(runner, grids, reference: np.ndarray) -> dict:
    """The cheapest run of ``runner(rtol, cells)`` over ``grids`` (coarse
    first) and the rtols that reaches the target (or the most accurate);
    grids finer than one that took twice the best time are not tried."""
    best, closest = None, None
    for cells in grids:
        run = matched(lambda rtol: runner(rtol, cells), reference, floor=True)
        if closest is None or run["error"] < closest["error"]:
            closest = run
        if run["error"] <= TARGET_ERROR:
            run = retimed(run, run["again"])
            if best is None or run["wall"] < best["wall"]:
                best = run
            elif run["wall"] > 2 * best["wall"]:
                break
    return best or closest


def extrapolated(problem: Problem, coarse: int) -> tuple[np.ndarray, float, float]:
    """The extrapolated fine solution from porolines at 2 coarse and 4 coarse
    cells, its estimated error (against the extrapolation from coarse and 2
    coarse), and the observed order of the grid error at 2 coarse."""
    runs = {n: porolines_run(problem, 1e-10, "ida", n)["a"] for n in (coarse, 2 * coarse, 4 * coarse)}
    fine = runs[4 * coarse] + (runs[4 * coarse] - runs[2 * coarse]) / 3
    rough = runs[2 * coarse] + (runs[2 * coarse] - runs[coarse]) / 3
    order = np.log2(np.max(np.abs(runs[coarse] - fine)) / np.max(np.abs(runs[2 * coarse] - fine)))
    return fine, float(np.max(np.abs(rough / fine - 1))), float(order)


def lagrangian_extrapolated(problem: Problem, cells: int) -> np.ndarray:
    """The Lagrangian solution at cells and 2 cells (DOP853, rtol 1e-10), extrapolated."""
    one, two = (scipy_run(LagrangianODE(problem, n), problem, "DOP853", 1e-10)["a"]
                for n in (cells, 2 * cells))
    return two + (two - one) / 3


# -- tables ----------------------------------------------------------------------

HEADER = ["| method | N | rtol | wall s | steps | RHS/residual calls | error | time / porolines |",
          "|---|---|---|---|---|---|---|---|"]


def rows_table(rows: list, ours: dict) -> list[str]:
    return HEADER + [f"| {label} | {run['cells']} | {run['rtol']:.2g} | {run['wall']:.3f} | "
                     f"{run['steps']} | {run['calls']} | {run['error']:.2e} | "
                     f"{run['wall'] / ours['wall']:.2f} |" for label, run in rows]


def goal_line(what: str, rows: list, ours: dict, target: float) -> str:
    """The ratio of the fastest of ``rows`` (label, run) that reached the
    target error to porolines' time ``ours``, against the goal ``target``."""
    reached = [(label, run) for label, run in rows if run["error"] <= TARGET_ERROR]
    if not reached:
        return f"{what}: no method reached the target error with the grids and tolerances tried."
    label, run = min(reached, key=lambda lr: lr[1]["wall"])
    ratio = run["wall"] / ours["wall"]
    verdict = "met" if ratio >= target else "NOT met"
    return (f"**{what}: the fastest, {label}, takes {ratio:.2f}x porolines' time "
            f"(goal >= {target:g}x: {verdict}).**")


def same_grid(problem: Problem, reference: np.ndarray) -> tuple[list, list]:
    """Table 1: every method on the semi-discretisation at problem.cells."""
    n = problem.cells
    rows = [("porolines auto (compiled DOP853, reduced ODE)",
             matched(lambda rtol: porolines_run(problem, rtol, "auto"), reference)),
            ("porolines IDA (DAE)", matched(lambda rtol: porolines_run(problem, rtol, "ida"), reference))]
    for system in (PorolinesODE, ResidualODE):
        for method in ("RK45", "RK23", "DOP853", "LSODA", "BDF", "Radau"):
            run = matched(lambda rtol, s=system, m=method: scipy_run(s(problem, n), problem, m, rtol),
                          reference)
            run["cells"] = n
            rows.append((f"scipy {method} on {system.label}", run))
    run = matched(lambda rtol: cvode_run(PorolinesODE(problem, n), problem, rtol), reference)
    run["cells"] = n
    rows.append((f"SUNDIALS CVODE Adams (GMRES) on {PorolinesODE.label}", run))
    side_by_side([run for _, run in rows])
    ours = rows[0][1]
    lines = rows_table(rows, ours) + [""]
    for system in (PorolinesODE, ResidualODE):
        lines.append(goal_line(f"Goal 1 (>= 3x the fastest method on {system.label})",
                               [r for r in rows if r[0].endswith(system.label)], ours, 3))
    return lines, rows


def own_grids(problem: Problem, reference: np.ndarray, grids: tuple, fine_grids: tuple) -> list[str]:
    """Table 2: porolines and the Lagrangian code, each at its cheapest grid and rtol."""
    rows = [(f"porolines {name}", cheapest(lambda rtol, n, i=integrator: porolines_run(
                problem, rtol, i, n), grids, reference))
            for name, integrator in (("auto (compiled DOP853, reduced ODE)", "auto"),
                                     ("IDA (DAE)", "ida"))]
    for method in ("DOP853", "RK45", "LSODA"):
        def runner(rtol, cells, m=method):
            run = scipy_run(LagrangianODE(problem, cells), problem, m, rtol)
            run["cells"] = cells
            return run
        rows.append((f"hand-written Lagrangian, scipy {method}", cheapest(runner, fine_grids, reference)))
    side_by_side([run for _, run in rows])
    ours = min((run for _, run in rows[:2]), key=lambda r: r["wall"])
    return rows_table(rows, ours) + ["", goal_line(
        "Goal 1 (>= 3x the hand-written Lagrangian code, each at its cheapest grid and rtol)",
        rows[2:], ours, 3)]


def elastic_table(problem: Problem) -> list[str]:
    reference = porolines_run(problem, 1e-10, "ida")["a"]
    rows = [("porolines IDA (DAE)", matched(lambda rtol: porolines_run(problem, rtol, "ida"), reference))]
    for method in ("BDF", "Radau", "LSODA"):
        run = matched(lambda rtol, m=method: scipy_run(ResidualODE(problem, problem.cells), problem, m,
                                                       rtol), reference)
        run["cells"] = problem.cells
        rows.append((f"scipy {method} on {ResidualODE.label}", run))
    side_by_side([run for _, run in rows])
    return rows_table(rows, rows[0][1]) + ["", goal_line(
        "Goal 1, elastic (>= 10x the fastest scipy method)", rows[1:], rows[0][1], 10)]


def fine_grids(problem: Problem, sizes: tuple, order: float, reference: np.ndarray) -> list[str]:
    """Table 4: steps, time per step and error of both integrators against
    N, and beside them the hand-written Lagrangian code (DOP853) on as many
    cells: nodes that move with the solid have no advection relative to
    their grid."""
    lines = ["| N | auto (compiled DOP853) steps | auto s | auto us/step | auto error | IDA steps | IDA s | "
             "IDA us/step | IDA error | Lagrangian DOP853 steps | Lagrangian s | Lagrangian error |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    found = {}
    for n in sizes:
        found[n] = [porolines_run(problem, 1e-6, i, n) for i in ("auto", "ida")]
        for run, i in zip(found[n], ("auto", "ida")):
            run["again"] = lambda i=i, n=n: porolines_run(problem, 1e-6, i, n)
        nodes = scipy_run(LagrangianODE(problem, n), problem, "DOP853", 1e-6)
        nodes["again"] = lambda n=n: scipy_run(LagrangianODE(problem, n), problem, "DOP853", 1e-6)
        found[n].append(nodes)
    side_by_side([run for n in sizes for run in found[n]])
    for n in sizes:
        ours, nodes = found[n][:2], found[n][2]
        lines.append(f"| {n} | " + " | ".join(
            f"{r['steps']} | {r['wall']:.3f} | {r['wall'] / r['steps'] * 1e6:.0f} | "
            f"{error(r, reference):.1e}" for r in ours)
            + f" | {nodes['steps']} | {nodes['wall']:.3f} | {error(nodes, reference):.1e} |")
    lines.append("")
    first, last = sizes[0], sizes[-1]
    for k, name in enumerate(("auto (compiled DOP853)", "IDA")):
        growth = found[last][k]["steps"] / found[first][k]["steps"]
        per_step = [found[n][k]["wall"] / found[n][k]["steps"] for n in sizes]
        slope = float(np.polyfit(np.log(sizes), np.log(per_step), 1)[0])
        lines.append(f"**Goal 2, {name}: {growth:.2f}x the steps at N = {last} as at N = {first} "
                     f"(goal <= 1.2x: {'met' if growth <= 1.2 else 'NOT met'}); time per step grows "
                     f"with a log-log slope of {slope:.2f} in N (goal: linear, <= 1.1: "
                     f"{'met' if slope <= 1.1 else 'NOT met'}).**")
    nodes_growth = found[last][2]["steps"] / found[first][2]["steps"]
    lines.append(f"The Lagrangian code: {nodes_growth:.2f}x the steps at N = {last} as at N = "
                 f"{first}. Errors: max |a/a_ref - 1| at rtol 1e-6 (a_ref's own error is about "
                 f"1e-9: smaller entries are not resolved).")
    lines.append(f"Grid convergence of the semi-discretisation (from the reference runs): observed "
                 f"order {order:.2f} (goal: second order kept: {'met' if order >= 1.9 else 'NOT met'}).")
    return lines


def advection_line(problem: Problem, sizes: tuple, at: float) -> str:
    """Where the moving grid's advection is fastest at time ``at`` of the
    first injection: the largest |v_s - w| / dr over the interior faces
    (v_s the solid's velocity, w = a'(1 - xi) the face's, dr the smaller
    neighbouring cell), per T_pe, for each N; the explicit method's stable
    step is inversely proportional to it."""
    parts = []
    for n in sizes:
        ode = PorolinesODE(problem, n)
        ode.phase(problem.phases[0][0])
        z = solve_ivp(ode, (0.0, at), ode.initial(), method="DOP853", rtol=1e-8, atol=1e-11).y[:, -1]
        y, _ = ode.model.solve(z)
        disc = ode.disc
        f = disc.state(y, np.zeros_like(y))
        w = f.rv[0] / disc.geometry.area_factor(f.a) * (1 - disc.grid.faces)
        v, widths = f.velocity, np.diff(f.r_faces)
        rate = np.abs(v[1:-1] - w[1:-1]) / np.minimum(widths[:-1], widths[1:])
        j = int(np.argmax(rate)) + 1
        parts.append(f"N = {n}: {rate.max():.3g} per T_pe at r = {f.r_faces[j] / f.a:.2g} a, where "
                     f"v_s = {v[j] / w[j]:.2f} w")
    return (f"Advection relative to the grid at t = {at:g} T_pe (a = {float(f.a):.3g}): the largest "
            f"|v_s - w| / dr over the faces is " + "; ".join(parts) + ". It grows as N. A face of "
            "any map r(xi, a) moves at a' times a function of xi; the solid at a given xi does not "
            "(here at about half the face's speed, 1 at the wall): only faces that move with the "
            "solid remove it.")


# -- stiffness -----------------------------------------------------------------

def rk23_stable_step(eigenvalues: np.ndarray) -> float:
    """The largest h at which RK23 (R(z) = 1 + z + z^2/2 + z^3/6) is stable
    on every eigenvalue with Re < 0 (Re >= 0: the conserved solid volume,
    0, and round-off)."""
    decaying = eigenvalues[eigenvalues.real < 0]
    h = np.linspace(0.0, 4.0, 4001)[1:] / np.max(np.abs(decaying))
    z = h[:, None] * decaying[None, :]
    unstable = np.flatnonzero(np.max(np.abs(1 + z + z**2 / 2 + z**3 / 6), axis=1) > 1)
    return float(h[unstable[0] - 1] if unstable.size else h[-1])


def stiffness_line(problem: Problem, at: float, rtol: float) -> str:
    """Spectral radius at time ``at`` of the first injection, RK23's stable
    step there, and the median step RK23 takes from there at ``rtol`` (over
    the rest of the phase, or 400 stable steps if that is shorter)."""
    ode = ResidualODE(problem, problem.cells)
    ode.phase(problem.phases[0][0])
    state = solve_ivp(ode, (0.0, at), ode.initial(), method="BDF", rtol=1e-8, atol=1e-11,
                      jac_sparsity=ode.sparsity()).y[:, -1]
    eigenvalues = np.linalg.eigvals(ode.jacobian(at, state))
    rho = float(np.max(np.abs(eigenvalues)))
    stable = rk23_stable_step(eigenvalues)
    end = min(problem.phases[0][1], at + 400 * stable)
    steps = solve_ivp(ode, (at, end), state, method="RK23", rtol=rtol, atol=rtol * 1e-3).t
    step = float(np.median(np.diff(steps)))
    limited = ("held at the stability limit" if step > 0.5 * stable
               else "set by accuracy, not stability: the system is not stiff")
    text = (f"Stiffness at t = {at:g} T_pe: spectral radius of the reduced ODE's Jacobian rho = "
            f"{rho:.3g} per T_pe; RK23 (rtol {rtol:.2g}) is stable up to h = {stable:.3g} T_pe, "
            f"and its median step from there is {step:.3g} T_pe (h rho = {step * rho:.2g}, "
            f"{step / stable:.2g} of the limit): {limited}.")
    oscillating = eigenvalues[np.argmax(np.abs(eigenvalues.imag))]
    if abs(oscillating.imag) > 1e-6 * rho:
        text += (f" The eigenvalue of largest imaginary part, {oscillating.real:.3g} "
                 f"{oscillating.imag:+.3g}i per T_pe, comes from the moving grid; it grows with N.")
    return text


# -- the report --------------------------------------------------------------------

ANALYSIS = """On the same right-hand side: porolines' default integrator for q16 is the
compiled one, scipy's DOP853 written out in numba with the law's kernels
inside, which takes the steps scipy's DOP853 takes on porolines' reduced
right-hand side (the first section shows them side by side, at about the
same number of right-hand sides). What it saves is every Python call: of a
stage, of the law, of the step; a user handing that right-hand side to
scipy's DOP853 (or RK45, LSODA) pays them. 3x over scipy's fastest on the
same right-hand side, at the same number of evaluations, is whatever the
Python calls cost beside the arithmetic. Against a user's right-hand side
built from the DAE residual, porolines' gain is the cost of its
right-hand side as well (one tridiagonal solve instead of two residual calls and
a banded solve). SUNDIALS CVODE's Adams method (scikit-sundae, which needs a
linear solver for it: GMRES) on the same right-hand side is in the first
section too. The Lagrangian code here (tests/lagrangian.py's
discretisation) has no moving-grid advection term, so its step count does
not grow with its grid; its grid error is larger at the same number of
cells (the N column). The tuned peer of benchmarks/peer.py, whose flux
quadrature is exact for the steady state, needs fewer cells than porolines:
see "Work-precision against an independent peer".

Why goal 2 is out of reach: on the Landau grid the solid moves relative to the
faces (the advection line under the fine-grid table: fastest near the wall,
where the solid moves at about half the faces' speed, and growing as N), which
gives eigenvalues close to the imaginary axis, of size growing with N (the
stiffness line of the first section). An explicit method's stable step shrinks
with them; BDF3-5 are not stable there at IDA's steps. Measured by hand, not
by this script (a patched Kinematics.volume_rates, not kept): upwind-biased
face values (kappa = 1/3, third order) for the relative flux damp those modes
and cut IDA's steps at N = 6400 to 2807 (4471-4651 with centred values, the
table's column, over runs; 1.6x faster there), but the count still grows 2.97x
from N = 400, the wider Jacobian costs 25 % at N = 400, and DOP853's steps
grow (431 -> 570 at N = 6400), so they were not adopted. IDA with
numerics.max_order = 2 (A-stable) has a flat count (2380 / 2378 steps at N =
1600 / 6400, rtol 1e-6, `python benchmarks/solver.py --orders`), but its time
error there is 2.2e-5, ten times the target, so at equal error it takes more
steps still (rtol 1e-8: 10567 steps at N = 3200). Faces that move with the
solid (the Lagrangian columns) keep a flat count, but at the same N their
error is about ten times porolines' (1.0e-5 against 1.1e-6 at N = 400), so
they need about three times the cells for q16's target (the own-grid table),
where they are about as fast as porolines (0.7-1.6x its time over runs of this
script); they would be another discretisation, not the Landau grid's."""


def note(what: str) -> None:
    print(f"compare.py: {what} ...", file=sys.stderr, flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, to check that it runs")
    report.write_option(parser)
    args = parser.parse_args()
    started = time.perf_counter()
    if args.quick:
        global TARGET_ERROR
        TARGET_ERROR = QUICK_TARGET
    cells = 25 if args.quick else 400
    viscous = q16(cells)
    grids = (25, 35, 50) if args.quick else (283, 400, 566)
    lagrangian_grids = (50, 71, 100, 141) if args.quick else (800, 1131, 1600, 2263)
    sizes = (25, 50, 100) if args.quick else (400, 800, 1600, 3200, 6400)
    stiff = elastic(20, 0.2) if args.quick else elastic(40, 0.5)

    coarse = 50 if args.quick else 400
    note("the extrapolated reference")
    reference, own_error, order = extrapolated(viscous, coarse)
    independent = lagrangian_extrapolated(viscous, 200 if args.quick else 3200)
    cross = float(np.max(np.abs(independent / reference - 1)))
    shipped = error(porolines_run(viscous, 1e-6), reference)  # as cases/q16.yaml runs
    intro = [report.machine(), "", f"Error: max |a/a_ref - 1| over the outputs; target <= "
             f"{TARGET_ERROR:g}, just above the error of porolines as cases/q16.yaml runs it (N = "
             f"{viscous.cells}, rtol 1e-6, auto): {shipped:.2e}"
             f"{' (--quick: coarse grids)' if args.quick else ''}. a_ref: porolines (IDA, rtol 1e-10) at N = {2 * coarse} and {4 * coarse}, "
             f"Richardson-extrapolated; its error, estimated from the extrapolation from N = "
             f"{coarse} and {2 * coarse}, is {own_error:.1e}, and the hand-written Lagrangian "
             f"solver extrapolated the same way differs from it by {cross:.1e}. Every method runs "
             f"at rtol = 1e-4, 10^-4.5, ..., 1e-9 (atol = rtol 1e-3), loosest first, and its "
             f"entry is the first run that reaches the target. The entries of a table are then timed "
             f"in turn, {ROUNDS} rounds (once if over {REPEAT_BELOW:g} s), and the fastest of each "
             f"counts. Steps: accepted steps. Calls: right-hand sides, or "
             f"IDA residuals with the Jacobian's columns.", ""]

    note("q16 on one grid")
    lines1, _ = same_grid(viscous, reference)
    table1 = intro + [f"`python benchmarks/compare.py{' --quick' if args.quick else ''}`: q16 "
                      f"(beta = 5, three cycles, 540 T_pe, outputs every 5 T_pe) at N = "
                      f"{viscous.cells} for every method.", ""] + lines1 + [
        "", stiffness_line(viscous, 30.0, 1e-6)]
    note("q16, each method its own grid")
    table2 = [f"q16 as above; porolines on N = {', '.join(map(str, grids))}, the Lagrangian code "
              f"on {', '.join(map(str, lagrangian_grids))} cells; each entry the cheapest grid "
              "and rtol that reach the target.", ""] + own_grids(
        viscous, reference, grids, lagrangian_grids) + ["", ANALYSIS]
    note("elastic")
    lines3 = elastic_table(stiff)
    table3 = [f"Linear elasticity, beta = 0, the first {stiff.phases[0][1]:g} T_pe of injection at "
              f"N = {stiff.cells}, outputs every {stiff.interval:g} T_pe; a_ref: porolines at the "
              "same N with rtol 1e-10 (only the time integration differs).", ""] + lines3 + [
        "", stiffness_line(stiff, stiff.phases[0][1] / 2, 1e-6)]
    note("fine grids")
    table4 = [f"q16 at rtol 1e-6, each integrator (timed as above).",
              ""] + fine_grids(viscous, sizes, order, reference) + [
        "", advection_line(viscous, sizes[:3:2] if args.quick else (400, 1600), 5.0)]
    sections = dict(zip(SECTIONS, ("\n".join(t) for t in (table1, table2, table3, table4))))
    report.publish(sections, args.write, OLD_SECTIONS)
    print(f"(compare.py took {time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
