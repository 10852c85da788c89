"""The ``porolines`` command: run, validate, steady, plot, plugins."""

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import porolines

from . import plots, results
from .casefile import CaseError, load_case
from .errors import PorolinesError, SolverError, SteadyStateError
from .limits import steady_warnings
from .solver import INTERRUPTED

EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED = 1, 2, 130


def _fail(message: str, status: int) -> int:
    for line in message.splitlines():
        print(f"porolines: {line}", file=sys.stderr)
    return status


def _numbers(case) -> dict:
    """alpha per phase, beta and T_pe of a case, for messages and files."""
    params = case.parameters()
    return {"alpha": [p.alpha for p in params.phases], "beta": params.beta,
            "T_pe": params.scales.time}


def _describe(case) -> str:
    n = _numbers(case)
    alphas = ", ".join(f"{a:.4g}" for a in dict.fromkeys(n["alpha"]))
    t_pe = f"{n['T_pe']:.4g} s" if n["T_pe"] else "1 (dimensionless case)"
    return f"alpha = {alphas}; beta = {n['beta']:.4g}; T_pe = {t_pe}"


def steady_block(case, points: int = 200) -> dict:
    """The semi-analytic steady state of every injection rate, for the
    result file: name -> (array, units), radii graded toward the wall."""
    states = porolines.steady_states(case)
    scales = case.parameters().scales
    L = scales.length or 1.0
    L_u, A_u = ("m", "m^2") if scales.length else ("1", "1")
    K, K_u = (scales.stress, "Pa") if scales.stress else (1.0, "K" if case.physical else "1")
    rates = list(dict.fromkeys(p.rate for p in case.schedule.phases if p.rate > 0))
    block = {
        "rate": (np.array(rates), "m^3/s" if case.physical else "1"),
        "alpha": (np.array([s.alpha for s in states]), "1"),
        "cavity_radius": (np.array([s.cavity_radius * L for s in states]), L_u),
        "cavity_area": (np.array([s.cavity_area * L**2 for s in states]), A_u),
    }
    if not states:
        return block
    eta = np.linspace(0, 1, points) ** 2
    r = np.array([s.cavity_radius + (1 - s.cavity_radius) * eta for s in states])
    phi = np.array([s.phi(ri) for s, ri in zip(states, r)])
    block.update({
        "r": (r * L, L_u),
        "porosity_change": (phi, "1"),
        "stress": (np.array([s.stress(ri) for s, ri in zip(states, r)]) * K, K_u),
        "pressure": (np.array([s.pressure(ri) for s, ri in zip(states, r)]) * K, K_u),
        "displacement": (np.array([s.displacement(ri) for s, ri in zip(states, r)]) * L, L_u),
    })
    if scales.porosity is not None:
        block["porosity"] = (scales.porosity + (1 - scales.porosity) * phi, "1")
    return block


def _output_path(case_path: Path, case, option: str | None) -> Path:
    if option:
        return Path(option)
    if case.output.path:
        return case_path.parent / case.output.path
    return case_path.with_suffix(".h5")


class _Progress:
    """One line per phase on a terminal (stderr); silent otherwise."""

    def __init__(self, stream):
        self.stream, self.live = stream, stream.isatty()
        self.current = None

    def __call__(self, index, phase, elapsed):
        if not self.live:
            return
        total = f"/{phase.duration:.0f}" if np.isfinite(phase.duration) else ""
        end = "\n" if self.current not in (None, index) else ""
        self.current = index
        self.stream.write(f"{end}\r  {phase.name}: t = {elapsed:.1f}{total} T_pe")
        self.stream.flush()

    def close(self):
        if self.live and self.current is not None:
            self.stream.write("\n")


def _warn_limits(case) -> None:
    """Say before solving which rates the steady state shows to be too much."""
    for message in steady_warnings(case):
        print(f"porolines: warning: {message}", file=sys.stderr)


def _unwritable(out: Path, suffixes: tuple, force: bool, folder: bool = False) -> str | None:
    """Why the file ``out`` cannot be written (a folder, the wrong suffix,
    already there without --force, no such folder, no permission), or None:
    checked before any work, so that nothing computed is lost at the end."""
    if folder or out.is_dir():
        return f"{out} is a folder; give a file name"
    if out.suffix not in suffixes:
        return f"{out}: give a name ending in {suffixes[0]}"
    if out.exists() and not force:
        return f"{out} exists; use --force to overwrite it"
    if not out.parent.is_dir():
        return f"{out.parent}: no such folder"
    try:
        tempfile.TemporaryFile(dir=out.parent).close()
    except OSError as exc:
        return f"{out.parent}: cannot write there ({exc.strerror})"
    return None


def cmd_run(args) -> int:
    case = load_case(args.case, args.set)
    given = str(args.output or case.output.path or "")
    out = _output_path(Path(args.case), case, args.output)
    problem = _unwritable(out, (".h5", ".hdf5"), args.force, given.endswith(("/", os.sep)))
    if problem:
        return _fail(problem, EXIT_INPUT)
    partial = results.partial_path(out)
    _warn_limits(case)
    print(f"porolines {porolines.__version__}: {args.case}: {_describe(case)}", flush=True)
    try:
        steady = steady_block(case)
    except SteadyStateError as exc:
        print(f"porolines: warning: no semi-analytic steady state ({exc})", file=sys.stderr)
        steady = {}
    numbers = _numbers(case)
    attrs = {"porolines_version": porolines.__version__, "case": case.as_yaml(),
             "alpha": numbers["alpha"], "beta": numbers["beta"],
             "T_pe": numbers["T_pe"] if numbers["T_pe"] else float("nan"),
             "rate": [p.rate for p in case.parameters().phases]}
    progress = _Progress(sys.stderr)
    started = time.perf_counter()
    # Ctrl-C and kill both stop the solve and keep what it computed, even
    # when the shell started us with SIGINT ignored (a background job)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        solution = porolines.solve(case, progress=progress)
    except SolverError as exc:
        progress.close()
        results.write(partial, exc.solution, attrs, steady, case.output.fields)
        if args.traceback and exc.__cause__ is not None:
            raise  # a plugin's (or our) exception inside the solve, for its author
        status = EXIT_INTERRUPTED if exc.cause == INTERRUPTED else EXIT_FAILED
        return _fail(f"{exc}\nwhat was computed is in {partial} (completed = false)", status)
    progress.close()
    results.write(out, solution, attrs, steady, case.output.fields)
    if partial.exists():
        partial.unlink()  # superseded by the finished result
    try:
        made = plots.all_plots(solution, {k: v for k, (v, _) in steady.items()},
                               attrs["rate"], out.with_suffix(""))
    except KeyboardInterrupt:
        return _fail(f"interrupted while plotting; {out} is complete "
                     f"(porolines plot {out} makes the plots)", EXIT_INTERRUPTED)
    scale, units = (1e6, "mm^2") if solution.units("cavity area") == "m^2" else (1.0, "b^2")
    area = solution["cavity area"] * scale
    print(f"  largest cavity area {area.max():.4g} {units}, final {area[-1]:.4g} {units}")
    print(f"  wall time {time.perf_counter() - started:.2f} s "
          f"({solution.stats['steps']} steps); wrote {out} and {len(made)} plots")
    return 0


def _terminate(signum, frame):
    raise KeyboardInterrupt


def cmd_validate(args) -> int:
    case = load_case(args.case, args.set)
    _warn_limits(case)
    print(f"{args.case}: valid ({'physical' if case.physical else 'dimensionless'} case, "
          f"{len(case.parameters().phases)} phases)")
    print(f"  {_describe(case)}; a0 = {case.parameters().a0:.5g} b")
    return 0


def cmd_steady(args) -> int:
    case = load_case(args.case, args.set)
    _warn_limits(case)
    if not any(p.rate > 0 for p in case.schedule.phases):
        print("porolines: warning: no phase injects: there is no steady cavity to report",
              file=sys.stderr)
    L = case.parameters().scales.length
    report = {"units": "SI" if case.physical else "dimensionless", "beta": case.parameters().beta,
              "T_pe_s": case.parameters().scales.time, "phases": []}
    first_phases = {}
    for p in case.schedule.phases:
        if p.rate > 0:
            first_phases.setdefault(p.rate, p)  # one entry per distinct rate, as steady_states
    for state, phase in zip(porolines.steady_states(case), first_phases.values()):
        entry = {"name": phase.name or "injection", "alpha": state.alpha, "cavity_radius": state.cavity_radius,
                 "cavity_area": state.cavity_area,
                 "rate_m3_s": phase.rate if case.physical else None,
                 "cavity_radius_m": state.cavity_radius * L if L else None,
                 "cavity_area_m2": state.cavity_area * L**2 if L else None}
        report["phases"].append(entry)
    report["alpha"] = [p["alpha"] for p in report["phases"]]
    if args.json:
        print(json.dumps(report))
        return 0
    for p in report["phases"]:
        if case.physical:
            print(f"Q = {p['rate_m3_s'] * 6e7:.4g} mL/min (alpha = {p['alpha']:.4g}): cavity radius "
                  f"{p['cavity_radius_m'] * 1e3:.4g} mm, area {p['cavity_area_m2'] * 1e6:.4g} mm^2")
        else:
            print(f"alpha = {p['alpha']:.4g}: cavity radius {p['cavity_radius']:.6g} b, "
                  f"area {p['cavity_area']:.6g} b^2")
    return 0


def cmd_plot(args) -> int:
    solution, attrs = results.read(Path(args.result))
    made = plots.all_plots(solution, attrs["steady"], list(attrs.get("rate", [])),
                                      Path(args.result).with_suffix(""))
    print("wrote " + ", ".join(str(p) for p in made))
    return 0


def _prepare_study(args, name):
    """Validate every variant, refusing to overwrite any of the study's
    files without --force; (variants, folder)."""
    from .studies import variants

    items = variants([Path(c) for c in args.case], args.vary, args.set)
    out = Path(args.output)
    mine = [out / f"{name}.csv", out / f"{name}.png"]
    for item in items:
        mine += [_study_file(out, item.label), results.partial_path(_study_file(out, item.label))]
    existing = [path for path in mine if path.exists()]
    if existing and not args.force:
        raise CaseError([f"{existing[0]} exists; use --force to overwrite it, or another -o"])
    return items, out


def _run_study(args, items, out):
    """Run every variant (pool or Dask); their (solution, error) pairs."""
    from .studies import run_all

    out.mkdir(parents=True, exist_ok=True)
    bar = _Bar(sys.stderr)
    results_ = run_all(items, args.workers, getattr(args, "scheduler", None), bar)
    bar.close()
    return results_


def _study_file(out: Path, label: str) -> Path:
    """The result file of the run ``label`` of a study in folder ``out``."""
    from .studies import file_stem

    return out / f"{file_stem(label)}.h5"


class _Bar:
    """One progress bar for a study, on a terminal only."""

    def __init__(self, stream):
        self.stream, self.live = stream, stream.isatty()

    def __call__(self, done, total):
        if self.live:
            filled = int(30 * done / total)
            self.stream.write(f"\r  [{'#' * filled}{'.' * (30 - filled)}] {done}/{total} runs")
            self.stream.flush()

    def close(self):
        if self.live:
            self.stream.write("\n")


def _study_table(items, results_, out: Path, name: str, extra=None) -> tuple[list[str], int]:
    """Write each run's HDF5 and the CSV table; print the table; failures."""
    import csv

    from .studies import summary

    rows, failed = [], 0
    for k, (item, (sol, error)) in enumerate(zip(items, results_)):
        label = item.label
        target = _study_file(out, label)
        if error is not None:
            failed += 1
            target = results.partial_path(target)
            print(f"porolines: run {label} failed: {error}", file=sys.stderr)
        attrs = {"porolines_version": porolines.__version__, "case": item.case.as_yaml()}
        if len(sol):
            results.write(target, sol, attrs)
        case = item.case
        a0 = case.cell.port_radius if case.physical else case.dimensionless.a0
        values = summary(sol, np.pi * a0**2) if len(sol) else {}
        row = {"run": label, **values, **((extra or {}).get(k, {})), "file": str(target),
               "completed": error is None}
        rows.append(row)
    fields = list(dict.fromkeys(key for row in rows for key in row))
    with open(out / f"{name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    time_units = "s" if items[0].case.physical else "T_pe"
    scale, a_units = (1e6, "mm^2") if items[0].case.physical else (1.0, "b^2")
    print(f"{'run':30s} {'largest area':>14s} {'half-time':>12s} {'final area':>12s}")
    for row in rows:
        if "largest_area" in row:
            print(f"{row['run']:30s} {row['largest_area'] * scale:10.4g} {a_units:3s} "
                  f"{row['half_time']:8.4g} {time_units:3s} {row['final_area'] * scale:8.4g} {a_units}")
    return rows, failed


def cmd_compare(args) -> int:
    items, out = _prepare_study(args, "compare")
    results_ = _run_study(args, items, out)
    rows, failed = _study_table(items, results_, out, "compare")
    finished = [(item.label, sol) for item, (sol, _) in zip(items, results_) if len(sol)]
    if finished:
        plots.overlay(finished, out / "compare.png")
    print(f"wrote {out / 'compare.csv'}, {out / 'compare.png'} and {len(finished)} result files")
    return EXIT_FAILED if failed else 0


def _sweep_axis(source: str, field: str, values: list[str]) -> tuple[list[float], str]:
    """The swept values as numbers in the units of the first, and that unit
    (" [mL/min]", or "" for plain numbers); CaseError if they are not numbers
    of one dimension."""
    import pint

    from .units import UNITS

    try:
        quantities = [UNITS.Quantity(v) for v in values]
        first = quantities[0].units
        x = [float(q.to(first).magnitude) for q in quantities]
    except (pint.PintError, ValueError, TypeError, AttributeError):
        raise CaseError([f"{source}: --vary {field}: sweep takes numbers of one dimension "
                         f"(e.g. 8 mL/min,16 mL/min); to compare names use 'porolines compare "
                         f"--vary'"]) from None
    return x, (f" [{first:~}]" if str(first) != "dimensionless" else "")


def cmd_sweep(args) -> int:
    from .studies import parse_vary

    if args.vary is None:
        return _fail("sweep needs --vary FIELD=v1,v2,...", EXIT_INPUT)
    field, values = parse_vary(args.vary, args.case[0])
    items, out = _prepare_study(args, "sweep")
    x, unit = _sweep_axis(args.case[0], field, values)
    results_ = _run_study(args, items, out)
    steady = {}
    for k, item in enumerate(items):
        try:
            states = porolines.steady_states(item.case)
            L = item.case.parameters().scales.length or 1.0
            steady[k] = {"steady_area": states[0].cavity_area * L**2} if states else {}
        except SteadyStateError:
            steady[k] = {}
    rows, failed = _study_table(items, results_, out, "sweep", steady)
    area_units = "m^2" if items[0].case.physical else "1"
    plots.sweep(x, [steady[k].get("steady_area", np.nan) for k in range(len(items))], area_units,
                f"{field}{unit}", out / "sweep.png", [r.get("largest_area", np.nan) for r in rows])
    print(f"wrote {out / 'sweep.csv'}, {out / 'sweep.png'} and the result files")
    return EXIT_FAILED if failed else 0


def cmd_fit(args) -> int:
    from . import fit

    from .studies import Mapper

    times, areas = fit.read_data(Path(args.data))
    load_case(args.case, args.set)  # validate before fitting
    out = Path(args.output) if args.output else Path(args.case).with_name(Path(args.case).stem + "_fitted.yaml")
    problem = _unwritable(out, (".yaml", ".yml"), args.force)
    if problem:
        return _fail(problem, EXIT_INPUT)
    with Mapper(args.workers, args.scheduler) as pool:
        result = fit.fit(args.case, args.set, times, areas, args.method, pool)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(fit.fitted_case_text(args.case, args.set, result))
    tmp.replace(out)
    plots.fit(result, out.with_suffix(".png"))
    rms = float(np.sqrt(np.mean(result.residuals**2)))
    print(f"K k   = {result.Kk:.5g} +- {result.Kk_error:.2g} Pa m^2")
    print(f"eta k = {result.etak:.5g} +- {result.etak_error:.2g} Pa s m^2")
    print(f"rms residual {rms * 1e6:.3g} mm^2 over {times.size} points ({result.method}); "
          f"wrote {out} and {out.with_suffix('.png')}")
    return 0


def cmd_plugins(args) -> int:
    from .plugins import laws, permeabilities

    for title, found in (("stress laws", laws()), ("permeability laws", permeabilities())):
        print(f"{title}:")
        for name, law in sorted(found.items()):
            summary = (law.__doc__ or "").strip().split("\n")[0]
            print(f"  {name}  [{law.origin}]  {summary}".rstrip())
            for field, info in law.Parameters.model_fields.items():
                default = "required" if info.is_required() else f"default {info.default!r}"
                note = f"  {info.description}" if info.description else ""
                print(f"      {field}: {default}{note}")
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="porolines", description="Fluid-driven deformation of a "
                                "soft porous packing (MacMinn, Dufresne & Wettlaufer, PRX 2015).")
    p.add_argument("--version", action="version", version=f"porolines {porolines.__version__}")
    p.add_argument("--traceback", action="store_true",
                   help="show the Python traceback of an error (for plugin authors)")
    sub = p.add_subparsers(dest="command", required=True)

    def with_case(name, help_text):
        s = sub.add_parser(name, help=help_text, description=help_text)
        s.add_argument("case", help="case file (YAML)")
        s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a case field by its dotted path, e.g. "
                            "schedule.phases.0.rate='8 mL/min'")
        return s

    run = with_case("run", "validate and solve a case; write HDF5 results and plots")
    run.add_argument("-o", "--output", help="result file (default: the case's output.path, "
                     "or the case file's name with .h5)")
    run.add_argument("--force", action="store_true", help="overwrite an existing result")
    run.set_defaults(func=cmd_run)
    with_case("validate", "check a case and print its dimensionless numbers").set_defaults(func=cmd_validate)
    steady = with_case("steady", "semi-analytic steady cavity for each injection rate")
    steady.add_argument("--json", action="store_true", help="one JSON object on stdout (SI values)")
    steady.set_defaults(func=cmd_steady)
    plot = sub.add_parser("plot", help="remake the plots of a result file",
                          description="remake the plots of a result file")
    plot.add_argument("result", help="result file (HDF5)")
    plot.set_defaults(func=cmd_plot)
    def study(name, help_text):
        s = sub.add_parser(name, help=help_text, description=help_text)
        s.add_argument("case", nargs="+", help="case file(s) (YAML)")
        s.add_argument("--vary", metavar="FIELD=V1,V2,...",
                       help="one run per value of a case field (dotted path, units allowed)")
        s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a case field in every run")
        s.add_argument("-o", "--output", default="study", help="folder for the results (default: study)")
        s.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                       help="local processes (default: the machine's cores)")
        s.add_argument("--force", action="store_true", help="overwrite an existing study")
        return s

    study("compare", "overlay the cavity area of several runs; table of largest area, "
          "relaxation half-time and final area").set_defaults(func=cmd_compare)
    sweep = study("sweep", "runs over the values of one field, with the steady cavity area "
                  "against the swept value")
    sweep.add_argument("--scheduler", help="address of a Dask distributed scheduler "
                       "(default: a local process pool)")
    sweep.set_defaults(func=cmd_sweep)
    fit_parser = with_case("fit", "fit K k and eta k to a measured cavity area against time")
    fit_parser.add_argument("--data", required=True,
                            help="CSV with a header naming columns and units, e.g. 'time [s], area [mm^2]'")
    fit_parser.add_argument("--method", choices=["sequential", "joint"], default="sequential",
                            help="K k to the steady area then eta k (the paper's way), or both at once")
    fit_parser.add_argument("-o", "--output", help="fitted case file (default: CASE_fitted.yaml)")
    fit_parser.add_argument("--force", action="store_true", help="overwrite an existing fitted case")
    fit_parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                            help="local processes for the model runs of each Jacobian")
    fit_parser.add_argument("--scheduler", help="address of a Dask distributed scheduler")
    fit_parser.set_defaults(func=cmd_fit)
    sub.add_parser("plugins", help="list every law, where it comes from, and its parameters",
                   description="list every law, where it comes from, and its parameters"
                   ).set_defaults(func=cmd_plugins)
    return p


def main(argv=None) -> int:
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (CaseError, results.ResultFileError) as exc:
        if args.traceback:
            raise
        return _fail(str(exc), EXIT_INPUT)
    except PorolinesError as exc:
        if args.traceback:
            raise
        return _fail(str(exc), EXIT_FAILED)
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_INTERRUPTED)
    except Exception as exc:  # a bug, ours or a plugin's: one line, the rest on request
        if args.traceback:
            raise
        return _fail(f"unexpected {type(exc).__name__}: {exc} (run with --traceback for "
                     "details; if a plugin is involved, check it first)", EXIT_FAILED)


if __name__ == "__main__":
    sys.exit(main())
