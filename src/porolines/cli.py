"""The ``porolines`` command: it parses arguments and prints; the work is
done by :mod:`porolines.simulation`, :mod:`porolines.results`,
:mod:`porolines.studies`, :mod:`porolines.fit` and :mod:`porolines.plots`.

Each command imports what it needs (pint, scipy, h5py and matplotlib take
most of a command's start-up): ``--version`` imports none of them, and
``validate`` neither h5py nor matplotlib.
"""

from __future__ import annotations

import argparse
import enum
import json
import os
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import porolines

from .errors import (CaseError, ExportError, Interrupted, PluginError, PorolinesError,
                     RestartError, ResultFileError, SolverError, SteadyStateError)
from .files import FileFault, fault
from .scales import display

if TYPE_CHECKING:
    from .simulation import Simulation

class ExitCode(enum.IntEnum):
    """The exit status of a ``porolines`` command."""

    OK = 0
    FAILED = 1  # a solve (or a study's run) failed, or another porolines error
    BAD_INPUT = 2  # a case, result file, restart or export asked for cannot be used (argparse's 2)
    INTERRUPTED = 130  # Ctrl-C or kill, as a shell reports SIGINT
    BROKEN_PIPE = 141  # the reader of stdout went away, as if killed by SIGPIPE


def _fail(message: str, status: ExitCode) -> ExitCode:
    for line in message.splitlines():
        print(f"porolines: {line}", file=sys.stderr)
    return status


def _describe(sim: Simulation) -> str:
    """The distinct alpha of the rates (P of the pressures or loads held, V
    of the velocities), each symbol once, beta, T_pe and the geometry, for a
    one-line summary."""
    held = {}
    for p in sim.parameters.phases:
        symbol, value = ("P", sim.scales.format("stress", p.pressure)) if p.pressure is not None \
            else ("V", sim.scales.format("velocity", p.velocity)) if p.velocity is not None \
            else ("alpha", f"{p.alpha:.4g}")
        held.setdefault(symbol, dict.fromkeys([]))[value] = None
    t_pe = sim.scales.format("time", 1.0) if sim.scales.time else "1 (dimensionless case)"
    said = "; ".join(f"{symbol} = {', '.join(values)}" for symbol, values in held.items())
    return (f"{said}; beta = {sim.parameters.beta:.4g}; T_pe = {t_pe}; "
            f"{sim.parameters.geometry.name} cell"
            + (f", {sim.parameters.piston} piston" if sim.parameters.piston else ""))


def _warn_limits(sim: Simulation) -> None:
    """Say before solving which rates the steady state shows to be too much."""
    from .limits import steady_warnings

    for message in steady_warnings(sim):
        print(f"porolines: warning: {message}", file=sys.stderr)


# shown on a terminal while a run starts: numba compiles porolines' machine
# code in the first run after an install (README, "On a new machine"); short
# enough not to wrap on 80 columns, where the next line could not erase it
FIRST_RUN = "starting (the first run after an install compiles: 25-30 s)"


class _Progress:
    """One line per phase on a terminal (stderr), in the case's time units,
    with an estimate of the wall time left; silent otherwise
    (:class:`porolines.progress.Line`). Until the first, a line saying what
    the start may cost (:data:`FIRST_RUN`), erased if the run ends first."""

    def __init__(self, stream, sim: Simulation):
        from .progress import Line, Progress

        self.line, self.current, self.progress = Line(stream), None, Progress(sim.parameters)
        self.line.show(FIRST_RUN)  # the first progress line takes its place

    def __call__(self, index, phase, elapsed):
        if not self.line.live:
            return
        if self.current not in (None, index):
            self.line.close()  # a phase's last line stays
        self.current = index
        self.line.show(self.progress.line(index, elapsed))

    def close(self):
        if self.current is None:
            self.line.erase()
        self.line.close()


class _Signals:
    """Ctrl-C or kill (SIGINT, SIGTERM), for the whole command (installed by
    :func:`main`, even when the shell started us with SIGINT ignored, as a
    background job). The first raises KeyboardInterrupt, or during a solve
    (:meth:`solving`) asks the solver to stop at its next step (it keeps
    what it computed), the next one then raising. Once one has raised, the
    others are ignored: the command is ending, and a second
    KeyboardInterrupt in its clean-up would lose its line (and the
    temporary files it removes) to a traceback, and the default action
    of a signal (once Python's exit has reset its handlers) the exit status."""

    def __init__(self):
        self.requested = self.raised = self.gentle = False
        self.previous = {signum: signal.signal(signum, self._handle)
                         for signum in (signal.SIGINT, signal.SIGTERM)}
        self.unraisable, sys.unraisablehook = sys.unraisablehook, self._unraisable

    def _unraisable(self, info):
        """Python prints an exception raised where it cannot propagate (a
        weakref callback, a destructor): not ours, which :meth:`swallowed`
        reports instead, nor its note of a signal that came as we began to
        ignore it ('Signal 15 ignored due to race condition')."""
        ours = info.exc_type is KeyboardInterrupt or (
            self.raised and "ignored due to race condition" in str(info.exc_value))
        if not ours:
            self.unraisable(info)

    def _handle(self, signum, frame):
        if self.gentle and not self.requested:
            self.requested = True
            return
        self.requested = self.raised = True
        for ignored in self.previous:  # SIG_IGN itself: Python's exit resets its own handlers
            signal.signal(ignored, signal.SIG_IGN)
        raise KeyboardInterrupt

    def __call__(self) -> bool:
        """Whether the solve is asked to stop (the solver's ``stop``)."""
        return self.requested

    def solving(self) -> "_Signals":
        """From now on, the first signal asks the solve to stop (see :meth:`__call__`)."""
        self.gentle = True
        return self

    def release(self):
        """After the solve: a signal interrupts at once again (plotting)."""
        self.gentle = False

    def swallowed(self) -> bool:
        """Whether a signal raised KeyboardInterrupt, asked where the work
        goes on: Python lost it (raised in a weakref callback or a
        destructor, it is only printed, and :meth:`_unraisable` not even that)."""
        return self.raised

    def restore(self):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        sys.unraisablehook = self.unraisable


_signals: _Signals | None = None  # while main() runs
STARTING = "nothing done (porolines was starting)"  # an interrupt before the command's work


def cmd_run(args) -> ExitCode:
    """One run at a time per output: the run holds its output's lock (the
    result, its partial file and its plots) from before its checks to its
    end, and the lock of the result it continues, shared (see
    :func:`porolines.files.locked`); a second run is refused at once."""
    from contextlib import ExitStack

    from . import files, results
    from .casefile import load_built

    case, laws = load_built(args.case, args.set)
    out = results.output_path(Path(args.case), case, args.output)
    restart = None if args.restart is None else Path(args.restart)
    with ExitStack() as held:
        held.enter_context(files.locked(out, busy="wait for it to end, or give -o another file"))
        source = None if restart is None else results.output_of(restart)
        if source is not None and files.lock_path(source) != files.lock_path(out):
            held.enter_context(files.locked(source, shared=True,
                                            busy=f"continue from {restart} once it has ended"))
        return _run(args, case, laws, out, restart)


def _run(args, case, laws: tuple, out: Path, restart: Path | None) -> ExitCode:
    """The run of ``case`` (with the ``laws`` its check built) to ``out``,
    its output locked (:func:`cmd_run`)."""
    from . import results
    from .simulation import Simulation

    given = str(args.output or case.output.path or "")
    problem = results.unwritable_run(out, args.force, given.endswith(("/", os.sep)), restart)
    if problem:
        return _fail(problem, ExitCode.BAD_INPUT)
    partial = results.partial_path(out)
    sim = Simulation(case, laws)
    plan = None
    if restart is not None:  # checked before anything is written
        plan = sim.continuation(_read(restart, lazy=True)[0], str(restart))
    _warn_limits(sim)
    print(f"porolines {porolines.__version__}: {args.case}: {_describe(sim)}", flush=True)
    try:
        steady = results.steady_block(sim)
    except SteadyStateError as exc:
        print(f"porolines: warning: no semi-analytic steady state ({exc})", file=sys.stderr)
        steady = {}
    progress = _Progress(sys.stderr, sim)
    started = time.perf_counter()
    stop = _signals.solving()
    try:
        solution = sim.solve(progress, plan, out, steady, case.output.fields, stop)
        solved = time.perf_counter()
    except SolverError as exc:
        stop.release()
        progress.close()
        if args.traceback and exc.__cause__ is not None:
            raise  # a plugin's (or our) exception inside the solve, for its author
        if isinstance(exc.__cause__, FileFault):  # the result file could not be written
            return _fail(str(exc.__cause__), ExitCode.FAILED)  # it says what is kept
        status = ExitCode.INTERRUPTED if exc.reason == "interrupted" else ExitCode.FAILED
        again = "" if exc.reason.startswith("limit") else \
            f"; {_restart_command(args, out, partial)} continues it"  # a limit would stop it again
        return _fail(f"{exc}\nwhat was computed is in {partial} (completed = false{again})", status)
    stop.release()
    progress.close()
    try:
        made = [] if args.no_plots else _plots(solution, steady, out)
    except KeyboardInterrupt as exc:
        kept = f" ({exc})" if isinstance(exc, Interrupted) else ""
        return _fail(f"interrupted while plotting{kept}; {out} is complete "
                     f"(porolines plot {out} makes the plots)", ExitCode.INTERRUPTED)
    name = "cavity radius" if sim.parameters.piston else solution.size_name
    size, quantity = solution[name], solution.quantity(name)
    show = lambda value: sim.scales.format(quantity, sim.scales.to_model(quantity, value))  # noqa: E731
    said = "piston position" if sim.parameters.piston else name
    if plan is not None:
        print(_continued_line(sim, plan.resume, restart))
    print(f"  largest {said} {show(size.max())}, final {show(size[-1])}")
    for line in _phase_lines(solution):
        print(line)
    plotting = f", plots {time.perf_counter() - solved:.2f} s" if made else ""
    print(f"  wall time: solve and result file {solved - started:.2f} s "
          f"({solution.stats['steps']} steps){plotting}; start-up and checks not counted")
    if "estimated_error" in solution.stats:
        print(accuracy_line(solution.stats))
    print("  wrote " + ", ".join(str(path) for path in (out, *made)))
    return ExitCode.OK


def _continued_line(sim: Simulation, resume, source: Path) -> str:
    """Where a run took up the result ``source`` (a
    :class:`porolines.restart.Resume`): the time, and the phase that went
    on or started there, named as --set counts it."""
    from .restart import phase_place

    how = "went on" if resume.within else "started"
    return (f"  continued from {source} at t = {sim.scales.format('time', resume.time, 6)}: "
            f"phase {phase_place(sim.case, resume.index)} {how} there")


def _phase_lines(solution) -> list[str]:
    """Each phase that ran, when and why it ended; a name that several
    phases share (unnamed phases are all 'injection') followed by what
    each held ('injection at 8 mL/min'); a line more where its injection
    rate went negative (a held pressure of 0 Pa draws fluid back)."""
    from .scales import HELD

    factor, label = display(solution.units("time"), "time")  # s, or T_pe
    names = [record.name for record in solution.phases]
    lines = []
    for index, record in enumerate(solution.phases):
        control, value = solution.held(index)
        at = f" at {solution.scales.format(HELD[control], value, 3)}" \
            if names.count(record.name) > 1 else ""
        lines.append(f"  {record.name}{at}: {record.start * factor:.4g} to "
                     f"{record.end * factor:.4g} {label}, ended by {record.reason}")
        for name, quantity, meaning in NEGATIVE:
            found = solution.lowest(index, name)
            if found is not None:
                value = solution.scales.to_model(quantity, found[1])
                lines.append(f"    {name} negative, down to "
                             f"{solution.scales.format(quantity, value, 3)} at t = "
                             f"{found[0] * factor:.4g} {label}: {meaning}")
    return lines


# scalars that the run summary reports where they go negative, and what that means
NEGATIVE = (("injection rate", "rate", "fluid drawn back through the port"),
            ("piston load", "stress", "the packing in tension, pulled after the piston "
             "(a packing without cohesion would leave it)"))


def accuracy_line(stats: dict) -> str:
    """What a run with numerics.accuracy reached, in one line."""
    half, cells = stats["accuracy_half_cells"], stats["cells"]
    met = "met" if stats["accuracy_met"] else "NOT met"
    return (f"  accuracy {stats['accuracy']:.1e} {met}: estimated error of a(t) "
            f"{stats['estimated_error']:.2e} on {cells} cells (against {half})")


def _simulation(args) -> Simulation:
    """The case of ``args``, validated and built, with its limit warnings said."""
    from .casefile import load_built
    from .simulation import Simulation

    sim = Simulation(*load_built(args.case, args.set))
    _warn_limits(sim)
    return sim


def _plots(solution, steady: dict, out: Path) -> list[Path]:
    """The plots of a finished run beside its result file ``out``."""
    from . import plots

    return plots.all_plots(solution, {k: v for k, (v, _) in steady.items()}, out.with_suffix(""))


def _restart_command(args, out: Path, partial: Path) -> str:
    """The command that continues the run of ``args`` from ``partial``:
    the same case, --set values, result file and --force."""
    words = ["porolines", "run", str(args.case), *(w for item in args.set for w in ("--set", item)),
             "-o", str(out), *(["--force"] if args.force else []), "--restart", str(partial)]
    return " ".join(shlex.quote(w) for w in words)


def cmd_validate(args) -> ExitCode:
    sim = _simulation(args)
    print(f"{args.case}: valid ({'physical' if sim.case.physical else 'dimensionless'} case, "
          f"{len(sim.parameters.phases)} phases)")
    print(f"  {_describe(sim)}; a0 = {sim.parameters.a0:.5g} b")
    return ExitCode.OK


def cmd_steady(args) -> ExitCode:
    from . import results

    sim = _simulation(args)
    if not sim.steady_states:
        print("porolines: warning: no phase injects or loads: there is no steady state to report",
              file=sys.stderr)
    report = results.steady_report(sim)
    if args.json:
        print(json.dumps(report))
        return ExitCode.OK
    phases = sim.parameters.phases
    scales = sim.scales.in_case_units(sim.case.as_yaml(), [p.rate for p in phases],
                                      [p.control for p in phases])
    for entry, state in zip(report["phases"], sim.steady_states):
        if entry["control"] == "load":
            print(f"load {scales.format('stress', entry['pressure'])}: the piston at rest at "
                  f"r = {scales.format('length', state.cavity_radius)}, "
                  f"porosity change {float(state.phi(1.0)):.6g} throughout")
            continue
        held = "" if entry["control"] == "rate" else \
            f"{scales.format('stress', entry['pressure'])} held, "
        print(f"{held}{scales.format('rate', state.alpha)}: cavity radius "
              f"{scales.format('length', state.cavity_radius)}, "
              f"{sim.parameters.geometry.measure} "
              f"{scales.format(results.size_of(sim)[1], state.size)}")
    return ExitCode.OK


def _read(path: Path, lazy: bool = False):
    """The result file ``path`` (:func:`porolines.results.read`), once it is
    known to be readable (FileFault naming it otherwise)."""
    from . import files, results

    files.readable(path)
    return results.read(path, lazy=lazy)


def cmd_plot(args) -> ExitCode:
    from . import files, plots

    result = Path(args.result)
    try:
        solution, attrs = _read(result)
        files.writable_folder(result.parent, f"the plots go beside {result}: copy it to a "
                              "folder you can write in")
        made = plots.all_plots(solution, attrs["steady"], result.with_suffix(""), args.format)
    except Interrupted:
        raise
    except KeyboardInterrupt:  # before the first plot
        raise Interrupted("no plot made") from None
    print("wrote " + ", ".join(str(p) for p in made))
    return ExitCode.OK


def cmd_export(args) -> ExitCode:
    from . import export, files, results

    result = Path(args.result)
    out = Path(args.output) if args.output else result.with_suffix(".csv")
    targets = [out] + ([export.profiles_path(out)] if args.profiles else [])
    for target in targets:  # before anything is read: --force never replaces the result
        if files.same_file(target, result):
            same = "" if str(target) == str(result) else f" (the same file as {result})"
            return _fail(f"{target} is the result being exported{same}: refused, it would "
                         "be replaced by its own CSV; give -o another file", ExitCode.BAD_INPUT)
    before = {target: files.identity(target) for target in targets}
    try:
        solution, _ = _read(result, lazy=True)
        times = export.parse_times(args.profiles, solution) if args.profiles else None
        for target in targets:
            problem = results.unwritable(target, (".csv",), args.force)
            if problem:
                return _fail(problem, ExitCode.BAD_INPUT)
        tables = [export.series(solution)] + ([export.profiles(solution, times)] if times else [])
        written = export.write_all(list(zip(targets, tables)))
    except KeyboardInterrupt:
        raise Interrupted(files.fate(before)) from None
    print("wrote " + ", ".join(map(str, written)))
    return ExitCode.OK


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


def _prepare(args, name):
    """The study's variants, all validated, and its files, all checked."""
    from .studies import Study, variants

    return Study(name, variants([Path(c) for c in args.case], args.vary, args.set),
                 Path(args.output), args.force)


def _lock_study(study):
    """The locks of a study's table (and plot) and of every run's result
    (:func:`porolines.files.locked`), held from before its runs to its end,
    so that a second study, or any run, on the same files is refused at
    once; its folder is made for them. An ExitStack to hold them with."""
    from contextlib import ExitStack

    from . import files

    study.folder.mkdir(parents=True, exist_ok=True)
    held = ExitStack()
    try:
        for path in (study.table_path, *(study.result_path(item) for item in study.items)):
            held.enter_context(files.locked(path, busy="wait for it to end, or give -o "
                                                        "another folder"))
    except BaseException:
        held.close()
        raise
    return held


def _run_study(args, study, extra=None):
    """The study's runs (a progress bar on a terminal), their result files,
    and its table, written and printed; ``extra``: more columns per run.
    Returns the runs and the files written (the table, then the results)."""
    from .executor import Executor

    bar = _Bar(sys.stderr)
    try:
        scheduler = getattr(args, "scheduler", None)
        with Executor(args.workers, scheduler, _signals.swallowed) as executor:
            runs, written = study.run(executor, bar)
    finally:
        bar.close()
    for item, (_, error) in zip(study.items, runs):
        if error is not None:
            print(f"porolines: run {item.label} failed: {error}", file=sys.stderr)
    rows = study.rows(runs, written, extra)
    table = study.write_table(rows)
    _print_table(rows)
    return runs, [table, *(path for path in written if path.exists())]


def _print_table(rows: list[dict]) -> None:
    """The study's table on stdout: one line per run and cycle."""
    keys = list(dict.fromkeys(k for row in rows for k in row if k not in ("file", "completed")))
    widths = {k: max(len(k), *(len(_cell(row.get(k, ""))) for row in rows)) for k in keys}
    print("  ".join(k.ljust(widths[k]) for k in keys).rstrip())
    for row in rows:
        print("  ".join(_cell(row.get(k, "")).ljust(widths[k]) for k in keys).rstrip())


def _cell(value) -> str:
    return f"{value:.5g}" if isinstance(value, float) else str(value)


def cmd_compare(args) -> ExitCode:
    study = _prepare(args, "compare")
    with _lock_study(study):
        return _compare(args, study)


def _compare(args, study) -> ExitCode:
    from . import plots

    runs, written = _run_study(args, study)
    finished = [(item.label, sol, [(c.start + c.half_time, c.half_area)
                                   for c in study.cycles(item, sol) if c.half_time is not None])
                for item, (sol, _) in zip(study.items, runs) if len(sol)]
    if finished:
        plots.overlay(finished, study.plot_path)
        written.insert(1, study.plot_path)
    print("wrote " + ", ".join(map(str, written)))
    return ExitCode.FAILED if any(error for _, error in runs) else ExitCode.OK


def cmd_sweep(args) -> ExitCode:
    from .studies import parse_vary, sweep_axis

    if args.vary is None:
        return _fail("sweep needs --vary FIELD=v1,v2,...", ExitCode.BAD_INPUT)
    field, values = parse_vary(args.vary, args.case[0])
    study = _prepare(args, "sweep")
    x, unit = sweep_axis(args.case[0], field, values)
    with _lock_study(study):
        return _sweep(args, study, field, x, unit)


def _sweep(args, study, field, x, unit) -> ExitCode:
    from . import plots
    from .studies import field_name

    steady = study.steady_areas()
    runs, written = _run_study(args, study, study.sweep_columns(field, x, unit))
    plots.sweep(x, steady, study.area_unit, f"{field_name(field)}{unit}", study.plot_path,
                study.largest_areas(runs), study.measure)
    written.insert(1, study.plot_path)
    print("wrote " + ", ".join(map(str, written)))
    return ExitCode.FAILED if any(error for _, error in runs) else ExitCode.OK


def cmd_fit(args) -> ExitCode:
    from . import fit
    from .executor import Executor

    fields = list(fit.DEFAULT_FIELDS) if args.fit is None else _names(args.fit)
    cases = [Path(c) for c in args.case]
    if args.compare_laws is not None:
        return _compare_laws(args, cases, fields)
    if args.fixed is not None:
        raise CaseError([f"{cases[0]}: --fixed holds law parameters in a comparison: give "
                         "--compare-laws too"])
    problem = fit.problem(cases, [Path(d) for d in args.data], args.set, fields, args.method)
    noise, max_runs = _fit_limits(args, problem)
    files, plot = fit.outputs(cases, args.output, args.force)
    progress = _FitLine(sys.stderr, fit.FitProgress(problem))
    try:
        with Executor(args.workers, args.scheduler, _signals.swallowed) as executor:
            result = fit.fit(problem, args.method, args.intervals, executor,  # warnings as
                             on_warning=progress.warn, noise=noise,  # soon as known
                             max_runs=max_runs, on_progress=progress)
    except KeyboardInterrupt:
        raise Interrupted(f"nothing written (the fit writes "
                          f"{', '.join(map(str, files.values()))} once it has finished)") from None
    finally:
        progress.close()
    written = fit.write_outputs(result, files, plot)
    if args.json:
        print(json.dumps(fit.report(result)))
        return ExitCode.OK
    for line in [*fit.summary_lines(result), fit.identifiability_line(result)]:
        print(line)
    measure, si_unit = problem.measure
    area, area_unit = display(si_unit, measure)
    print(f"rms residual {result.rms * area:.3g} {area_unit} over {problem.data.size} points "
          f"({result.method}, {result.model_runs} model runs); wrote "
          + ", ".join(str(p) for p in written))
    return ExitCode.OK


class _FitLine:
    """A fit's progress (:class:`porolines.fit.FitProgress`) on one line
    kept current on a terminal (:class:`porolines.progress.Line`);
    warnings go on lines of their own."""

    def __init__(self, stream, progress):
        from .progress import Line

        self.line, self.progress = Line(stream), progress

    def __call__(self, runs, rms, limit):
        self.line.show(self.progress.line(runs, rms, limit))

    def warn(self, line: str):
        self.line.close()
        print(f"porolines: warning: {line}", file=self.line.stream)

    def close(self):
        self.line.close()


def _fit_limits(args, problem) -> tuple[float | None, int | None]:
    """``--noise`` (SI) and ``--max-runs``, each None when not given."""
    from . import fit

    noise = None if args.noise is None else fit.given_noise(args.noise, problem)
    runs = None if args.max_runs is None else fit.run_limit(args.max_runs, args.case[0])
    return noise, runs


def _names(text: str) -> list[str]:
    """The names in a comma-separated option value, stripped, empty ones dropped."""
    return [name.strip() for name in text.split(",") if name.strip()]


def _compare_laws(args, cases: list[Path], fields: list[str]) -> ExitCode:
    """``fit --compare-laws``: each law fitted, the table and verdict printed
    (or the JSON report), the table written as CSV and the fits plotted."""
    from . import selection
    from .executor import Executor

    problems = selection.problems(cases, [Path(d) for d in args.data], args.set, fields,
                                  _names(args.compare_laws), _names(args.fixed or ""),
                                  args.method)
    noise, max_runs = _fit_limits(args, next(iter(problems.values())))
    table, plot = selection.outputs(cases, args.output, args.force)
    try:
        with Executor(args.workers, args.scheduler, _signals.swallowed) as executor:
            comparison = selection.compare(
                problems, args.method, args.intervals, executor,
                on_warning=lambda w: print(f"porolines: warning: {w}", file=sys.stderr),
                noise=noise, max_runs=max_runs)
    except KeyboardInterrupt:
        raise Interrupted(f"nothing written (the comparison writes {table} once it has "
                          "finished)") from None
    if comparison.preferred is None:
        return _fail(comparison.verdict, ExitCode.FAILED)
    written = selection.write_outputs(comparison, table, plot)
    if args.json:
        print(json.dumps(selection.report(comparison)))
        return ExitCode.OK
    for line in selection.lines(comparison):
        print(line)
    print("wrote " + ", ".join(map(str, written)))
    return ExitCode.OK


def cmd_plugins(args) -> ExitCode:
    from .casefile import load_plugins
    from .plugins import laws, permeabilities

    files = load_plugins(args.case) if args.case else []
    for title, found in (("stress laws", laws()), ("permeability laws", permeabilities())):
        print(f"{title}:")
        for name, entry in sorted(found.items()):
            summary = " ".join((entry.cls.__doc__ or "").strip().split("\n\n")[0].split())
            print(f"  {name}  [{entry.origin}]  {summary}".rstrip())
            for field, info in entry.cls.Parameters.model_fields.items():
                default = "required" if info.is_required() else f"default {info.default!r}"
                note = f"  {info.description}" if info.description else ""
                print(f"      {field}: {default}{note}")
    if args.case:
        print(f"{args.case} loads: {', '.join(map(str, files)) or 'no single-file plugins'}")
    return ExitCode.OK


def _add_set(parser: argparse.ArgumentParser, where: str = "") -> None:
    """The --set option (repeated: a list of KEY=VALUE, applied in order)."""
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override a case field{where} by its dotted path, e.g. "
                             "schedule.phases.0.rate='8 mL/min'")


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
        _add_set(s)
        return s

    run = with_case("run", "validate and solve a case; write HDF5 results and plots")
    run.add_argument("-o", "--output", help="result file (default: the case's output.path, "
                     "or the case file's name with .h5)")
    run.add_argument("--force", action="store_true", help="overwrite an existing result")
    run.add_argument("--restart", metavar="FROM.h5",
                     help="continue the run in a result file (complete or partial) of the same "
                          "physics, whose phases this case's schedule begins with")
    run.add_argument("--no-plots", action="store_true",
                     help="write the result file only (porolines plot RESULT makes the plots later)")
    run.set_defaults(func=cmd_run)
    with_case("validate", "check a case and print its dimensionless numbers").set_defaults(func=cmd_validate)
    steady = with_case("steady", "semi-analytic steady cavity for each injection rate")
    steady.add_argument("--json", action="store_true", help="one JSON object on stdout (SI values)")
    steady.set_defaults(func=cmd_steady)
    plot = sub.add_parser("plot", help="remake the plots of a result file",
                          description="remake the plots of a result file")
    plot.add_argument("result", help="result file (HDF5)")
    plot.add_argument("--format", choices=("png", "pdf", "svg"), default="png",
                      help="file format of the plots (default: png)")
    plot.set_defaults(func=cmd_plot, units=False)
    export = sub.add_parser("export", help="a result file as CSV: the time series, and the "
                            "fields against r at chosen times",
                            description="a result file as CSV, units in the headers: the time "
                            "series (time, cavity radius and area, injection pressure, phase); "
                            "with --profiles, the fields against r at those times in "
                            "OUT_profiles.csv")
    export.add_argument("result", help="result file (HDF5)")
    export.add_argument("-o", "--output", help="CSV file (default: the result's name with .csv)")
    export.add_argument("--profiles", metavar="T1,T2,...",
                        help="output times for the fields against r, in the result's time "
                             "units (s, or T_pe), or with units ('2 min')")
    export.add_argument("--force", action="store_true", help="overwrite existing CSV files")
    export.set_defaults(func=cmd_export)

    def study(name, help_text):
        # help is %-formatted (in porolines --help), a description is not
        s = sub.add_parser(name, help=help_text, description=help_text.replace("%%", "%"))
        s.add_argument("case", nargs="+", help="case file(s) (YAML)")
        s.add_argument("--vary", metavar="FIELD=V1,V2,...",
                       help="one run per value of a case field (dotted path, units allowed)")
        _add_set(s, " in every run")
        s.add_argument("-o", "--output", default="study", help="folder for the results (default: study)")
        s.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                       help="local processes (default: the machine's cores)")
        s.add_argument("--force", action="store_true", help="overwrite an existing study")
        return s

    study("compare", "overlay the cavity area of several runs; per run and cycle, the largest "
          "area, the relaxation half-time, the time to 90 %% closure and the final area"
          ).set_defaults(func=cmd_compare)
    sweep = study("sweep", "runs over the values of one field, with the steady cavity area "
                  "against the swept value")
    sweep.add_argument("--scheduler", help="address of a Dask distributed scheduler "
                       "(default: a local process pool)")
    sweep.set_defaults(func=cmd_sweep)
    fit_parser = sub.add_parser(
        "fit", help="fit case fields to measured cavity areas",
        description="fit any numeric case fields (by dotted path) to measured cavity areas "
                    "against time: one or several experiments, each a case and a data file")
    fit_parser.add_argument("case", nargs="+", help="case file(s) (YAML): one for all the data "
                            "files, or one per data file, in the same order")
    fit_parser.add_argument("--data", nargs="+", required=True, metavar="DATA",
                            help="CSV file(s) with a header naming columns and units, "
                                 "e.g. 'time [s], area [mm^2]'")
    fit_parser.add_argument("--fit", metavar="FIELD[,FIELD...]",
                            help="the fields to fit, by dotted path (default: "
                                 "packing.Kk,packing.etak), e.g. law.parameters.unloading")
    fit_parser.add_argument("--method", choices=["joint", "sequential"], default="joint",
                            help="every field at once (default), or K k first from the "
                                 "approach to steady state and then the rest (the paper's way)")
    fit_parser.add_argument("--intervals", choices=["auto", "linearised", "profile"],
                            default="auto", help="95 %% intervals: linearised, profile likelihood "
                            "where the linearisation is poor (auto, default), or profile for all")
    fit_parser.add_argument("--compare-laws", metavar="LAW,LAW[,...]",
                            help="fit each stress law (the --fit fields and the law's own "
                                 "numeric parameters) and say which the data support, by "
                                 "AICc and BIC; writes the table as CSV (-o, default "
                                 "CASE_laws.csv) and a plot of the fits beside it (.png), "
                                 "not fitted cases")
    fit_parser.add_argument("--fixed", metavar="FIELD[,FIELD...]",
                            help="with --compare-laws: law parameters held at their case (or "
                                 "--set) values, e.g. law.parameters.sigma_ref")
    fit_parser.add_argument("--noise", metavar="QUANTITY",
                            help="the data's noise (one standard deviation, e.g. '3 mm^2'), "
                                 "for the lack-of-fit test (default: estimated from the data)")
    fit_parser.add_argument("--max-runs", metavar="N",
                            help="the most model runs per experiment for the fit, its "
                                 "profile intervals apart (default 200); beyond, it stops, "
                                 "exit 1")
    fit_parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    _add_set(fit_parser, " in every case")
    fit_parser.add_argument("-o", "--output", help="fitted case file (default: CASE_fitted.yaml); "
                            "with several cases a folder (default: fitted); with "
                            "--compare-laws the table (default: CASE_laws.csv)")
    fit_parser.add_argument("--force", action="store_true", help="overwrite existing fitted cases")
    fit_parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                            help="local processes for the model runs (default: the machine's cores)")
    fit_parser.add_argument("--scheduler", help="address of a Dask distributed scheduler")
    fit_parser.set_defaults(func=cmd_fit)
    plugins = sub.add_parser("plugins", help="list every law, where it comes from, and its "
                             "parameters", description="list every law, where it comes from, "
                             "and its parameters; with CASE, the single-file plugins it loads too")
    plugins.add_argument("case", nargs="?", help="a case file whose plugins to load and list")
    plugins.set_defaults(func=cmd_plugins)
    return p


def _import_pint_without_dask() -> None:
    """Import pint with dask hidden from it. pint imports dask.base when
    dask is installed (0.09 s of a command's 0.7 s start), for quantities
    of dask arrays. In a command's process pint then has no dask support: a
    pint quantity handed to dask (dask.compute, dask.delayed) fails there.
    No command hands it any (studies and fits send case files, texts and
    numbers), and dask itself imports as usual."""
    if "pint" in sys.modules or "dask" in sys.modules:
        return
    sys.modules["dask"] = None  # importlib.util.find_spec("dask") is then None
    try:
        import pint  # noqa: F401
    finally:
        del sys.modules["dask"]


# What the arguments that name a file, folder or address must be given,
# said when one is given empty: Path('') is the current folder, and an
# empty value would be taken for the option left out (by command, or any)
NAMED = {
    "output": {"run": "the result file (OUT.h5)", "export": "the CSV file (OUT.csv)",
               "compare": "a folder for the results", "sweep": "a folder for the results",
               "fit": "the fitted case (a folder with several cases, the table with "
                      "--compare-laws)"},
    "restart": {None: "the result file to continue (FROM.h5)"},
    "profiles": {None: "the output times (T1,T2,...)"},
    "scheduler": {None: "the address of a Dask scheduler"},
    "data": {None: "a data file (CSV)"},
    "case": {None: "a case file (YAML)"},
    "result": {None: "a result file (HDF5)"},
}
OPTIONS = {"output": "-o", "case": "CASE", "result": "RESULT"}  # else --NAME
REQUIRED = {"data", "case", "result"}  # no default to leave them out for


def _empty_name(args) -> str | None:
    """The line that refuses an argument of ``args`` given empty (``-o ''``),
    naming it (see :data:`NAMED`), or None."""
    for dest, what in NAMED.items():
        value = getattr(args, dest, None)
        if value == "" or (isinstance(value, list) and "" in value):
            option = OPTIONS.get(dest, f"--{dest}")
            left_out = "" if dest in REQUIRED else f", or leave {option} out"
            return f"{option} '': give {what.get(args.command, what.get(None))}{left_out}"
    return None


def main(argv=None) -> ExitCode:
    global _signals
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args = parser().parse_args(argv)
    empty = _empty_name(args)
    if empty is not None:
        return _fail(empty, ExitCode.BAD_INPUT)
    _signals = _Signals()
    try:
        if getattr(args, "units", True):  # every command but plot reads quantities
            try:
                _import_pint_without_dask()
            except KeyboardInterrupt:  # as before main (porolines.__main__)
                raise Interrupted(STARTING) from None
        status = args.func(args)
        sys.stdout.flush()  # here, where a closed pipe is caught
        return status
    except BrokenPipeError:  # the reader went away (porolines plugins | head -1): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return ExitCode.BROKEN_PIPE
    except (CaseError, ResultFileError, RestartError, ExportError, PluginError) as exc:
        if args.traceback:
            raise
        return _fail(str(exc), ExitCode.BAD_INPUT)
    except FileFault as exc:  # a file or folder that cannot be used, or a full disk
        if args.traceback:
            raise
        return _fail(str(exc), ExitCode.FAILED if exc.machine else ExitCode.BAD_INPUT)
    except PorolinesError as exc:
        if args.traceback:
            raise
        return _fail(str(exc), ExitCode.FAILED)
    except KeyboardInterrupt as exc:  # an Interrupted says what was kept
        return _fail(f"interrupted{f': {exc}' if isinstance(exc, Interrupted) else ''}",
                     ExitCode.INTERRUPTED)
    except Exception as exc:  # a bug, ours or a plugin's: one line, the rest on request
        if args.traceback:
            raise
        problem = fault(exc) if isinstance(exc, OSError) else None
        if problem is not None:  # a file the checks before the work did not foresee
            return _fail(str(problem),
                         ExitCode.FAILED if problem.machine else ExitCode.BAD_INPUT)
        return _fail(f"unexpected {type(exc).__name__}: {exc} (run with --traceback for "
                     "details; if a plugin is involved, check it first)", ExitCode.FAILED)
    finally:  # after an interrupt, the signals that follow it stay ignored until we exit
        if not _signals.raised:
            _signals.restore()


if __name__ == "__main__":
    sys.exit(main())
