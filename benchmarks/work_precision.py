"""Work-precision: porolines against a tuned independent peer (issue 22).

    python benchmarks/work_precision.py [--quick] [--fresh] [--write [PATH]]

The peer is benchmarks/peer.py: Lagrangian nodes that move with the solid,
one LAPACK dgtsv per right-hand side, the hysteretic law by an active set on
the rates' signs, sharing no code with porolines; integrated by scipy's
RK45, DOP853 and LSODA.

Cases (SPECS): q16 (cases/q16.yaml: three cycles of 135 s injection at 16 mL/min
and 135 s relaxation, outputs every 1 s, 816 outputs), hysteretic (the same
with law hysteretic, unloading 0.2, as cases/relaxation_unloading_0.2.yaml)
sphere (cases/sphere.yaml: spherical, 60 s injection, 60 s relaxation,
outputs every 0.5 s) and elastic (q16 with beta = 0, which porolines runs on
IDA: goal 4, against the peer on scipy's implicit BDF and LSODA, told the
Jacobian's band). The peer gets the case's dimensionless parameters
(a0 / b, beta, alpha and the durations in T_pe), computed here from the case
and checked against porolines' scales.

Error: max |a / a_ref - 1| over all outputs. For each target (TARGETS) and
each code, the cheapest settings that reach it: porolines (each integrator
of OUR_INTEGRATORS: auto, its default, and compiled-rk45) over cells N on a
geometric ladder (GRIDS, ratio sqrt 2) and rtol = 1e-3, 10^-3.5, ..., 1e-9
(atol = rtol 1e-3), for each stretching of STRETCHINGS, the cheapest of them; each peer method over nodes on the same ladder and the
same rtols (atol = rtol 1e-3), on the peer's best grading for the case (the
stretching p of the graded nodes with the smallest error at 400 nodes, from
P_TRIED). Each grid is walked loosest rtol first until the target is reached
or the error sits on a plateau (within 1.5x over 1.5 decades of rtol, at
rtols under a tenth of it: the grid's own error is above the target); a grid whose predicted error (the last
floor / 2) is over 1.5 times the target is skipped; finer grids are tried
until a grid's cheapest time is twice the best so far. A candidate's time is
the fastest of 3 runs. The winners of a case and target are then timed side
by side, ROUNDS rounds interleaved, and the median of each counts.

a_ref (the elastic case apart, below): the peer (DOP853, rtol 1e-12, stretching 2) at 1600 and 3200 nodes,
Richardson-extrapolated for its second order; its error is estimated from
the extrapolation from 800 and 1600. (Finer grids or tighter rtols do not
help: at 6400 nodes round-off in the stress solve, whose condition grows as
n^2, costs DOP853 steps at rtol 1e-12 and leaves about 1e-9 at 1e-11.) Checked against porolines (IDA, rtol
1e-10) at N = 1600 and 3200 extrapolated the same way (another
discretisation, another integrator, another code). Both are cached in
benchmarks/.cache/ (key: the case, the peer's source, the settings);
--fresh recomputes them.
On the elastic case the peer cannot reach that accuracy (its BDF, the
only method that meets the stiffness, underflows its step at rtol 1e-9 and
takes 105 s at 800 nodes and rtol 1e-10), so there a_ref is porolines' IDA
at 1600 and 3200 cells, extrapolated, and the check is the peer's BDF at
rtol 1e-10 from 200, 400 and 800 nodes (Spec.anchor, Spec.peer_nodes):
independent code and another integrator, but porolines is then graded
against its own limit, by as much as that check's difference.

A full run takes 4.5-6.5 minutes on this machine with the references
cached (about 50 s of it for the first three cases, the rest for the
elastic one, whose peer runs on BDF; computing the references adds about
5 minutes);
--cases picks some; --quick (a ladder of ratio 2, rtols by decades, 3
rounds) is shorter. --verbose prints every run of the search.
"""

import argparse
import hashlib
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import porolines  # noqa: E402
from porolines.casefile import load_case  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
import peer as peer_module  # noqa: E402
import report  # noqa: E402

CACHE = HERE / ".cache"
SECTION = "Work-precision against an independent peer"
TARGETS = (1e-4, 1e-6)
GOAL = 3.0  # porolines at least this many times faster than the best peer
RTOLS = tuple(10.0 ** -np.arange(3.0, 9.01, 0.5))
QUICK_RTOLS = tuple(10.0 ** -np.arange(3.0, 9.01, 1.0))
GRIDS = tuple(int(round(50 * 2 ** (k / 2))) for k in range(13))  # 50, 71, ..., 3200
QUICK_GRIDS = (50, 100, 200, 400, 800, 1600)
PEER_METHODS = ("RK45", "DOP853", "LSODA")
P_TRIED = (1.0, 1.5, 2.0, 2.5)
STRETCHINGS = (1.25, 1.5, 2.0, 2.5)  # porolines' gradings tried (each its cheapest cells and rtol)
OUR_INTEGRATORS = ("auto", "compiled-rk45")  # with each grading, as the peer tries its methods
ROUNDS = 15  # medians of 5 gave the sphere at 1e-4 2.5x to 4.1x in four runs
REFERENCE_PEER = (800, 1600, 3200)  # nodes, DOP853 at rtol 1e-12, stretching 2
REFERENCE_POROLINES = (800, 1600, 3200)  # cells, IDA at rtol 1e-10
VERBOSE = False  # --verbose: every run of the search to stderr
SLOW = 30.0  # seconds: a run slower than this ends the walk to finer grids


@dataclass(frozen=True)
class Spec:
    """A case of the benchmark; ``peer_methods`` the peer's scipy methods,
    ``ours`` porolines' integrators tried, ``reference``: the peer's method
    and rtol for a_ref (and for its grading and steady check, at 1e2 times
    the rtol)."""

    name: str
    path: str
    overrides: tuple = ()
    note: str = ""
    peer_methods: tuple = PEER_METHODS
    ours: tuple = OUR_INTEGRATORS
    reference: tuple = ("DOP853", 1e-12)
    peer_nodes: tuple = REFERENCE_PEER
    anchor: str = "peer"  # whose extrapolation is a_ref: "peer", or "porolines" (the other checks it)


SPECS = (
    Spec("q16", "cases/q16.yaml", (), "cases/q16.yaml: Kelvin-Voigt on Hertz, beta = 5, three "
         "cycles of 135 s injection (alpha = 0.004) and 135 s relaxation, 1 s outputs"),
    Spec("hysteretic", "cases/q16.yaml", ("law.name=hysteretic", "law.parameters.unloading=0.2"),
         "cases/q16.yaml with law: hysteretic, unloading 0.2 (as "
         "cases/relaxation_unloading_0.2.yaml), three cycles, 1 s outputs"),
    Spec("sphere", "cases/sphere.yaml", (), "cases/sphere.yaml: spherical, beta = 5, alpha = "
         "0.012, 60 s injection and 60 s relaxation, 0.5 s outputs"),
    # issue 22's goal 4: IDA, on the elastic case, against implicit peers given the
    # banded Jacobian (peer.implicit_options). Radau is left out: on this degenerate
    # problem (Hertz's stiffness vanishes at rest) it took 4582 steps and 32436 LU
    # factorisations for the first T_pe at n = 50, rtol 1e-4 (6.2 s; by hand)
    Spec("elastic", "cases/q16.yaml", ("packing.etak=0",),
         "cases/q16.yaml with beta = 0 (packing.etak: 0, the elastic case, on IDA), three "
         "cycles, 1 s outputs", ("BDF", "LSODA"), ("auto",), ("BDF", 1e-10),
         (200, 400, 800), "porolines"),
)


class Problem:
    """A case, its dimensionless parameters for the peer, and its outputs."""

    def __init__(self, spec: Spec):
        self.spec = spec
        self.case = case = load_case(ROOT / spec.path, list(spec.overrides))
        b, mu = case.cell.outer_radius, case.fluid.viscosity
        kk, etak = case.packing.modulus_permeability, case.packing.viscosity_permeability
        self.b, self.T = b, mu * b * b / kk
        self.a0, self.beta = case.cell.port_radius / b, etak / (mu * b * b)
        self.d = {"cylindrical": 2, "spherical": 3}[case.cell.geometry]
        scale = (2 * math.pi * case.cell.gap if self.d == 2 else 4 * math.pi * b) * kk / mu
        if case.law.parameters.get("elastic", "hertz") != "hertz":
            raise ValueError("the peer has Hertz elasticity only")
        self.unloading = {"kelvin-voigt": None,
                          "hysteretic": case.law.parameters.get("unloading")}[case.law.name]
        for phase in case.schedule.phases:
            if phase.rate is None or phase.duration is None or phase.until:
                raise ValueError("the peer takes phases of a rate and a duration")
        self.phases = [(p.rate / scale, p.duration / self.T)
                       for p in case.schedule.phases] * case.schedule.cycles
        sol = porolines.solve(case)  # the output times; and a check of the scales
        if abs(sol.scales.time / self.T - 1) > 1e-12 or abs(
                sol.scales.rate / scale - 1) > 1e-12:
            raise RuntimeError("the dimensionless parameters differ from porolines' scales")
        self.times = sol["time"] / self.T
        self.unique, self.inverse = np.unique(self.times, return_inverse=True)
        self.reference = None

    def key(self, what: str) -> str:
        data = json.dumps([self.case.model_dump(mode="json"), what,
                           (HERE / "peer.py").read_text()], sort_keys=True, default=str)
        return hashlib.sha256(data.encode()).hexdigest()[:16]


# -- the runs --------------------------------------------------------------------

def porolines_run(problem: Problem, cells: int, rtol: float, integrator: str = "auto",
                  stretching: float | None = None, steps: int | None = None) -> dict:
    """One run of porolines; ``steps``: max_steps_per_output, if not the case's."""
    numerics = problem.case.numerics.model_copy(update=dict(
        cells=cells, rtol=rtol, atol=rtol * 1e-3, integrator=integrator,
        max_steps_per_output=steps or problem.case.numerics.max_steps_per_output,
        stretching=problem.case.numerics.stretching if stretching is None else stretching))
    case = problem.case.model_copy(update=dict(numerics=numerics))
    started = time.perf_counter()
    sol = porolines.solve(case)
    wall = time.perf_counter() - started
    a = sol["cavity radius"] / problem.b
    if a.shape != problem.times.shape:
        raise RuntimeError(f"porolines gave {a.size} outputs, not {problem.times.size}")
    return dict(a=a, wall=wall, steps=sol.stats["steps"], calls=sol.stats["residual_calls"],
                integrator=sol.stats["integrator"])


def peer_run(problem: Problem, cells: int, method: str, rtol: float,
             stretching: float = peer_module.STRETCHING) -> dict:
    started = time.perf_counter()
    system = peer_module.Peer(cells, problem.a0, problem.beta, problem.d, problem.unloading,
                              stretching)
    a, _ = peer_module.solve(system, problem.phases, problem.unique, method, rtol)
    wall = time.perf_counter() - started
    return dict(a=a[problem.inverse], wall=wall, calls=system.calls)


def error(a: np.ndarray, reference: np.ndarray) -> float:
    return float(np.max(np.abs(a / reference - 1)))


def extrapolated(runs: list) -> tuple[np.ndarray, float, float]:
    """From a at h, h/2, h/4 (second order): the extrapolation from the two
    finest, its distance to the one from the two coarsest (its error
    estimate), and the observed order."""
    coarse, middle, fine = runs
    best = fine + (fine - middle) / 3
    rough = middle + (middle - coarse) / 3
    order = math.log2(np.max(np.abs(coarse - middle)) / np.max(np.abs(middle - fine)))
    return best, error(rough, best), order


# -- the reference -----------------------------------------------------------------

def reference(problem: Problem, fresh: bool) -> dict:
    """a_ref and its checks, from the cache when it is there."""
    spec = problem.spec
    method, rtol = spec.reference
    settings = (f"peer {spec.peer_nodes} {method} {rtol:g} p 2; porolines {REFERENCE_POROLINES} "
                "IDA 1e-10")
    path = CACHE / f"work_precision_{problem.spec.name}_{problem.key(settings)}.npz"
    if path.exists() and not fresh:
        data = np.load(path)
        found = {k: data[k] for k in data.files}
    else:
        note(f"{problem.spec.name}: the reference (peer at {spec.peer_nodes} nodes, porolines IDA "
             f"at {REFERENCE_POROLINES} cells)")
        started = time.perf_counter()
        peer_runs = [peer_run(problem, n, method, rtol, 2.0)["a"] for n in spec.peer_nodes]
        ours = [porolines_run(problem, n, 1e-10, "ida", steps=10**6)["a"]
                for n in REFERENCE_POROLINES]
        found = dict(peer=np.array(peer_runs), porolines=np.array(ours),
                     seconds=np.array(time.perf_counter() - started))
        CACHE.mkdir(exist_ok=True)
        for stale in CACHE.glob(f"work_precision_{problem.spec.name}_*.npz"):
            stale.unlink()
        tmp = path.with_name(f".{path.name}.tmp")  # whole or not at all: a kill
        with open(tmp, "wb") as out:  # mid-write must not leave a cache to load
            np.savez(out, **found)
        tmp.replace(path)
    other = "porolines" if spec.anchor == "peer" else "peer"
    a_ref, own, order = extrapolated(list(found[spec.anchor]))
    check, check_own, check_order = extrapolated(list(found[other]))
    return dict(a=a_ref, own=own, order=order, check=error(check, a_ref), check_own=check_own,
                check_order=check_order, seconds=float(found["seconds"]))


def reference_line(problem: Problem, ref: dict) -> str:
    """What a_ref is and how it is checked, for the report."""
    spec = problem.spec
    method, rtol = spec.reference
    peer = spec.peer_nodes
    peer_text = f"the peer ({method}, rtol {rtol:g}) extrapolated from {peer[1]} and {peer[2]} nodes"
    ours = (f"porolines IDA (rtol 1e-10) extrapolated from N = {REFERENCE_POROLINES[1]} and "
            f"{REFERENCE_POROLINES[2]}")
    if spec.anchor == "peer":
        return (f"a_ref: {peer_text} (observed order {ref['order']:.2f}; the extrapolation from "
                f"{peer[0]} and {peer[1]} differs by {ref['own']:.1e}). Check: {ours} (order "
                f"{ref['check_order']:.2f}, own estimate {ref['check_own']:.1e}) differs from "
                f"a_ref by **{ref['check']:.1e}**.")
    return (f"a_ref: {ours} (observed order {ref['order']:.2f}; the extrapolation from "
            f"{REFERENCE_POROLINES[0]} and {REFERENCE_POROLINES[1]} differs by {ref['own']:.1e}): "
            f"the peer cannot reach that accuracy here (BDF at 800 nodes and rtol 1e-10 took "
            f"105 s; at rtol 1e-9 its step size underflowed; by hand). Check, independent: "
            f"{peer_text} (order {ref['check_order']:.2f}, own estimate "
            f"{ref['check_own']:.1e}) differs from a_ref by **{ref['check']:.1e}**.")


# -- the search ----------------------------------------------------------------------

@dataclass
class Code:
    """One code with its ladder: ``run(cells, rtol)`` -> dict (a, wall, ...)."""

    label: str
    run: object
    unit: str  # "N" (cells) or "n" (nodes)
    extra: str = ""
    memo: dict = field(default_factory=dict)

    def get(self, cells: int, rtol: float, a_ref: np.ndarray) -> dict:
        if (cells, rtol) not in self.memo:
            try:
                found = self.run(cells, rtol)
                found["error"] = error(found["a"], a_ref)
            except (RuntimeError, porolines.PorolinesError, np.linalg.LinAlgError) as exc:
                found = dict(a=None, wall=math.inf, error=math.inf, failure=str(exc))
            found.update(cells=cells, rtol=rtol)
            self.memo[cells, rtol] = found
            if VERBOSE:
                print(f"  {self.label} {self.unit} = {cells} rtol {rtol:.2g}: error "
                      f"{found['error']:.2e}, {found['wall']:.3f} s", file=sys.stderr, flush=True)
        return self.memo[cells, rtol]

    def again(self, found: dict) -> dict:
        return self.run(found["cells"], found["rtol"])


def walk(code: Code, cells: int, target: float, a_ref, rtols) -> tuple[dict | None, float]:
    """The loosest rtol at which ``cells`` reaches the target (or None), and
    the grid's error floor (the plateau's error, or the smallest seen). The
    walk gives up on a grid at a plateau: the errors of the last
    ``patience`` rtols (1.5 decades) within 1.5x of each other, above the
    target, the last of them at an rtol under a tenth of the error. (At
    loose rtols porolines' error can sit flat or jump up and down, as its
    explicit steps are held by stability, before it falls: only a plateau
    at small rtols says that the grid's own error is reached.)"""
    errors, patience = [], (3 if len(rtols) > 7 else 2)
    for rtol in rtols:
        found = code.get(cells, rtol, a_ref)
        if found["error"] <= target:
            return found, found["error"]
        errors.append(found["error"])
        last = errors[-patience:]
        if len(last) == patience and max(last) < 1.5 * min(last) and rtol < 0.1 * min(last):
            return None, min(last)
        if found["wall"] > SLOW:
            break
    return None, min(errors)


def cheapest(code: Code, target: float, a_ref, grids, rtols) -> dict | None:
    """The cheapest (cells, rtol) of the ladder that reaches the target."""
    best, predicted, previous = None, None, None
    for cells in grids:
        if predicted is not None:
            predicted *= (previous / cells) ** 2  # the grid error, second order
        previous = cells
        if predicted is not None and predicted > 1.5 * target:
            continue
        found, predicted = walk(code, cells, target, a_ref, rtols)
        if found is None:
            continue
        predicted = None
        if "timed" not in found:
            found["wall"] = min([found["wall"]] + [code.again(found)["wall"] for _ in range(2)])
            found["timed"] = True
        if best is None or found["wall"] < best["wall"]:
            best = found
        elif found["wall"] > 2 * best["wall"] or found["wall"] > SLOW:
            break
    return best


def side_by_side(entries: list, rounds: int) -> list[float]:
    """The median wall time of each (code, run) over ``rounds`` interleaved rounds."""
    times = [[] for _ in entries]
    for _ in range(rounds):
        for k, (code, found) in enumerate(entries):
            times[k].append(code.again(found)["wall"])
    return [statistics.median(t) for t in times]


# -- one case ------------------------------------------------------------------------

def best_grading(problem: Problem, a_ref: np.ndarray) -> tuple[float, str]:
    """The peer's stretching with the smallest error at 400 nodes (the
    case's reference method at 100 times its rtol; a grading that fails
    is reported, not used)."""
    method, rtol = problem.spec.reference
    errors = {}
    for p in P_TRIED:
        try:
            errors[p] = error(peer_run(problem, 400, method, rtol * 100, p)["a"], a_ref)
        except RuntimeError as exc:  # BDF's step size can underflow at tight rtols
            errors[p] = math.inf
            note(f"{problem.spec.name}: the peer at p = {p:g} failed ({exc})")
    best = min(errors, key=errors.get)
    text = ", ".join(f"p = {p:g}: {e:.2e}" if math.isfinite(e) else f"p = {p:g}: failed"
                     for p, e in errors.items())
    return best, text


def steady_line(problem: Problem) -> str:
    """The peer's cavity after a long injection (the case's law) against
    porolines' semi-analytic a_ss, and its solid volume."""
    alpha = max(a for a, _ in problem.phases)
    from porolines.geometry import GEOMETRIES

    law = porolines.create_law("kelvin-voigt", beta=problem.beta)
    a_ss = porolines.steady_cavity(law, alpha, problem.a0,
                                   geometry=GEOMETRIES[problem.case.cell.geometry]).cavity_radius
    parts = []
    for cells in (400, 800):
        system = peer_module.Peer(cells, problem.a0, problem.beta, problem.d, problem.unloading)
        method, rtol = problem.spec.reference
        a, q = peer_module.solve(system, [(alpha, 4000.0)], [4000.0], method, rtol * 100)
        volume = system.solid_volume(q) / (1 - problem.a0 ** problem.d) - 1
        parts.append(f"{a[0] / a_ss - 1:+.1e} at n = {cells} (solid volume {volume:+.0e})")
    return (f"Peer check: after 4000 T_pe of injection at alpha = {alpha:.4g} its cavity radius "
            f"differs from porolines.steady_cavity's a_ss = {a_ss:.8f} by " + ", ".join(parts)
            + " (second order in n).")


def settings(found: dict, code: Code) -> str:
    text = f"{code.unit} = {found['cells']}, rtol {found['rtol']:.2g}"
    if "integrator" in found:
        text += f" ({found['integrator']}, {found['steps']} steps)"
    return text + code.extra


def one_case(problem: Problem, args) -> tuple[list[str], list[dict]]:
    grids = QUICK_GRIDS if args.quick else GRIDS
    rtols = QUICK_RTOLS if args.quick else RTOLS
    rounds = 3 if args.quick else ROUNDS
    name = problem.spec.name
    ref = reference(problem, args.fresh)
    a_ref = ref["a"]
    problem.reference = a_ref
    note(f"{name}: the peer's grading")
    p, grading = best_grading(problem, a_ref)
    gradings = [Code("porolines", lambda n, r, s=s, i=i: porolines_run(problem, n, r, i, s), "N",
                     f", stretching {s:g}") for s in STRETCHINGS for i in problem.spec.ours]
    codes = []
    for method in problem.spec.peer_methods:
        codes.append(Code(f"peer {method}", lambda n, r, m=method: peer_run(problem, n, m, r, p),
                          "n", f", p = {p:g}"))
    lines = [f"### {name}", "", problem.spec.note + f"; {problem.times.size} outputs, "
             f"{sum(d for _, d in problem.phases):.0f} T_pe (T_pe = {problem.T:.4g} s).", "",
             reference_line(problem, ref), "",
             f"Peer grading (error at 400 nodes, {problem.spec.reference[0]} rtol "
             f"{problem.spec.reference[1] * 100:g}): {grading}; used p = {p:g}.", "",
             "| target | code | settings | RHS calls | us / call | error | time s | time / porolines |",
             "|---|---|---|---|---|---|---|---|"]
    verdicts, results = [], []
    for target in TARGETS:
        note(f"{name}: the cheapest settings for {target:g}")
        winners = []
        found_ours = [(code, cheapest(code, target, a_ref, grids, rtols)) for code in gradings]
        found_ours = [(c, f) for c, f in found_ours if f is not None]
        if found_ours:  # porolines at its cheapest grading, as the peer at its best one
            winners.append(min(found_ours, key=lambda cf: cf[1]["wall"]))
        else:
            lines.append(f"| {target:g} | porolines | none of the ladder reached it | | | | | |")
        for code in codes:
            found = cheapest(code, target, a_ref, grids, rtols)
            if found is not None:
                winners.append((code, found))
            else:
                lines.append(f"| {target:g} | {code.label} | none of the ladder reached it | | | | | |")
        timed = [(c, f) for c, f in winners if f is not None]
        note(f"{name}: {target:g} side by side")
        medians = side_by_side(timed, rounds)
        walls = {c.label: m for (c, _), m in zip(timed, medians)}
        ours = walls.get("porolines")
        for code, found in timed:
            ratio = f"{walls[code.label] / ours:.2f}" if ours else ""
            lines.append(f"| {target:g} | {code.label} | {settings(found, code)} | "
                         f"{found['calls']} | {walls[code.label] / found['calls'] * 1e6:.0f} | "
                         f"{found['error']:.2e} | {walls[code.label]:.3f} | {ratio} |")
        peers = [(c, walls[c.label], f) for c, f in timed if c.label != "porolines"]
        if ours and peers:
            code, wall, found = min(peers, key=lambda x: x[1])
            ratio = wall / ours
            verdict = "met" if ratio >= GOAL else "NOT met"
            verdicts.append(f"**{name}, target {target:g}: the best peer, {code.label} "
                            f"({settings(found, code)}), takes {ratio:.2f}x porolines' time "
                            f"(goal >= {GOAL:g}x: {verdict}).**")
            results.append(dict(case=name, target=target, ratio=ratio, met=ratio >= GOAL))
        else:
            verdicts.append(f"**{name}, target {target:g}: no comparison (a code reached no "
                            f"setting of the ladder).**")
    lines += [""] + verdicts + ["", steady_line(problem)]
    return lines, results


def note(what: str) -> None:
    print(f"work_precision.py: {what} ...", file=sys.stderr, flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a smaller ladder, 3 rounds")
    parser.add_argument("--fresh", action="store_true", help="recompute the cached references")
    report.write_option(parser)
    parser.add_argument("--verbose", action="store_true", help="every run of the search to stderr")
    parser.add_argument("--cases", nargs="*", default=[s.name for s in SPECS],
                        choices=[s.name for s in SPECS])
    args = parser.parse_args()
    global VERBOSE
    VERBOSE = args.verbose
    started = time.perf_counter()
    grids = QUICK_GRIDS if args.quick else GRIDS
    rtols = QUICK_RTOLS if args.quick else RTOLS
    body = [report.machine(), "",
            f"`python benchmarks/work_precision.py{' --quick' if args.quick else ''}`. Error: max "
            f"|a/a_ref - 1| over all outputs. Each code at the cheapest settings that reach the "
            f"target: porolines (integrator {' or '.join(OUR_INTEGRATORS)}; auto, IDA, on the "
            f"elastic case; stretching "
            f"{', '.join(f'{s:g}' for s in STRETCHINGS[:-1])} or {STRETCHINGS[-1]:g}) over N = {', '.join(map(str, grids))} "
            f"cells, the peer (benchmarks/peer.py: Lagrangian nodes, one dgtsv per right-hand "
            f"side, no code shared with porolines) with scipy {', '.join(PEER_METHODS)} (on the "
            f"elastic case BDF and LSODA, given its banded Jacobian) over as many "
            f"nodes; rtol = {rtols[0]:.0e} ... {rtols[-1]:.0e} in "
            f"{'half-decades' if len(rtols) > 7 else 'decades'}, atol = rtol 1e-3, for both. The "
            f"winners of a target are timed side by side, {3 if args.quick else ROUNDS} rounds "
            f"interleaved; the median counts. Goal: porolines >= {GOAL:g}x faster than the best "
            f"peer.", ""]
    results = []
    for spec in SPECS:
        if spec.name not in args.cases:
            continue
        lines, found = one_case(Problem(spec), args)
        body += lines + [""]
        results += found
    met = sum(r["met"] for r in results)
    body.append(f"Goal met in {met} of {len(results)} (case, target) pairs. "
                f"(work_precision.py took {time.perf_counter() - started:.0f} s.)")
    text = "\n".join(body)
    report.publish({SECTION: text}, args.write)


if __name__ == "__main__":
    main()
