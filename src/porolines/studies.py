"""Studies over several runs: variants of a case, running them, and what
each run says about relaxation.

A variant is a case with one field changed (``--vary FIELD=v1,v2,...``,
the same dotted paths and units as ``--set``), or one of several case
files. Every variant is validated, and every file the study would write is
checked, before any run starts. Runs go through
:class:`porolines.executor.Executor`.

Per run and per cycle (an injection phase followed by a relaxation phase)
a study reports the largest cavity area, the relaxation half-time (from the
end of injection until the area is half way back to the port area), the
time to 90 % closure, and the area at the end of the relaxation; a time
that is not reached within the relaxation is left empty, with a note.
"""

import csv
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq

from . import results
from .casefile import CaseError, load_built
from .errors import Interrupted, SolverError, SteadyStateError
from .export import cell
from .files import identity, replacing, writable_folder
from .scales import display
from .simulation import Simulation
from .solution import Solution


@dataclass
class Variant:
    """One run of a study: its label, case and the laws that checking the
    case built (:func:`porolines.casefile.load_built`)."""

    label: str
    case: object
    laws: tuple | None

    @cached_property
    def simulation(self) -> Simulation:
        return Simulation(self.case, self.laws)

    def __getstate__(self) -> dict:
        """Pickled to a worker without its laws (built again there, from the
        case: a single-file plugin's law classes need not pickle) or its
        Simulation."""
        state = dict(self.__dict__)
        state.pop("simulation", None)
        state["laws"] = None
        return state


def parse_vary(text: str, source: str) -> tuple[str, list[str]]:
    """``FIELD=v1,v2,...`` -> (FIELD, [v1, v2, ...])."""
    field, sep, values = text.partition("=")
    items = [v.strip() for v in values.split(",") if v.strip()]
    if not sep or not field.strip() or not items:
        raise CaseError([f"{source}: --vary {text}: expected FIELD=v1,v2,..."])
    return field.strip(), items


def variants(paths: list[Path], vary: str | None, overrides: list[str]) -> list[Variant]:
    """All variants, validated: one per case file, or one per value of
    ``vary`` for a single case file. Raises CaseError before any run."""
    if vary is None:
        found = [Variant(p.stem, *load_built(p, overrides)) for p in paths]
        if len({item.case.physical for item in found}) > 1:
            raise CaseError([f"{paths[0]}: a study compares physical cases or dimensionless "
                             "ones, not both"])
        return _unique_labels(found)
    if len(paths) != 1:
        raise CaseError([f"{paths[0]}: --vary takes a single case file"])
    field, values = parse_vary(vary, str(paths[0]))
    found, failed = [], {}
    for value in values:
        varied = f"{field}={value}"
        try:
            found.append(Variant(varied, *load_built(paths[0], overrides, varied)))
        except CaseError as exc:
            failed[varied] = exc.problems
    if failed:
        raise CaseError(_variant_problems(failed, len(values)))
    return _unique_labels(found)


def _variant_problems(failed: dict[str, list[str]], count: int) -> list[str]:
    """The problems of the variants that failed (variant -> its lines), each
    line once: a line that every one of the ``count`` variants has and that
    is not about the varied value (the case's own, or a --set's) as it is,
    the others naming their variant."""
    lines = [line for problems in failed.values() for line in problems]
    common = {line for line in lines if len(failed) == count and "--vary " not in line
              and all(line in problems for problems in failed.values())}
    said = [line for line in dict.fromkeys(lines) if line in common]
    said += [f"{line} (variant {varied})" for varied, problems in failed.items()
             for line in problems if line not in common]
    return said


def file_stem(label: str) -> str:
    """The file name (without suffix) of the run ``label``."""
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in label)


def _unique_labels(found: list[Variant]) -> list[Variant]:
    """Number labels whose files would clash (two files named case.yaml in
    different folders, a value given twice): each run gets its own file."""
    used = set()
    for item in found:
        base, n = item.label, 1
        while file_stem(item.label) in used:
            n += 1
            item.label = f"{base}-{n}"
        used.add(file_stem(item.label))
    return found


def sweep_axis(source: str, field: str, values: list[str]) -> tuple[list[float], str]:
    """The swept values as numbers in the units of the first, and that unit
    (" [mL/min]", or "" for plain numbers); CaseError if they are not numbers
    of one dimension."""
    import pint

    from .units import NUMBER, UNITS

    try:
        quantities = [UNITS.Quantity(v) for v in values]
        first = quantities[0].units
        x = [float(q.to(first).magnitude) for q in quantities]
    except (pint.PintError, ValueError, TypeError, AttributeError):
        raise CaseError([f"{source}: --vary {field}: sweep takes numbers of one dimension "
                         f"(e.g. 8 mL/min,16 mL/min); to compare names use 'porolines compare "
                         f"--vary'"]) from None
    if str(first) == "dimensionless":
        return x, ""
    number = NUMBER.match(values[0])  # the unit as the user wrote it: mL/min, not ml / min
    return x, f" [{values[0][number.end():].strip() if number else f'{first:~}'}]"


# what people call the fields a sweep varies most, for its plot's axis
FIELD_NAMES = {"rate": "injection rate Q", "pressure": "injection pressure P",
               "load": "load P on the piston", "wall_velocity": "wall velocity",
               "duration": "phase duration", "packing.Kk": "K k", "packing.etak": "eta k",
               "packing.porosity": "porosity phi_f0", "packing.bulk_modulus": "bulk modulus K",
               "packing.permeability": "permeability k",
               "packing.skeleton_viscosity": "skeleton viscosity eta",
               "fluid.viscosity": "fluid viscosity mu", "cell.outer_radius": "cell radius b",
               "cell.port_radius": "port radius a0", "cell.gap": "gap h",
               "dimensionless.beta": "beta", "dimensionless.a0": "port radius a0 / b",
               "law.parameters.unloading": "unloading / loading viscosity",
               "law.parameters.sigma_ref": "sigma_ref", "law.parameters.exponent": "exponent m"}


def field_name(field: str) -> str:
    """A swept field as people name it ('injection rate Q' for
    schedule.phases.K.rate, with the phase when the sweep is not of the
    first); the dotted path itself where it has no such name."""
    parts = field.split(".")
    if len(parts) == 4 and parts[:2] == ["schedule", "phases"] and parts[3] in FIELD_NAMES:
        phase = "" if parts[2] == "0" else f" of schedule.phases.{parts[2]}"
        return FIELD_NAMES[parts[3]] + phase
    return FIELD_NAMES.get(field, field)


@dataclass
class Cycle:
    """What one injection and the relaxation after it did, in the
    solution's units; a time is None when the relaxation ended before it.
    Areas are the cavity's measure: its area, or its volume in a spherical
    or planar cell."""

    index: int  # 1, 2, ...
    start: float  # of the relaxation
    largest_area: float
    half_time: float | None  # after start
    half_area: float  # the area half way back to the port's
    closure_90_time: float | None
    final_area: float
    relaxation: float  # how long the relaxation phase ran


def relaxation_cycles(sol: Solution, port_area: float) -> list[Cycle]:
    """Every injection phase followed by a relaxation phase (rate 0), in
    order; ``port_area`` is the port's measure (pi a0^2, or its volume) in
    the solution's units. Crossing times come from cubic Hermite
    interpolation of a(t) with the output da/dt (fourth order in the output
    interval)."""
    cycles, held = [], [sol.held(k)[1] for k in range(len(sol.phase_names))]
    for k in range(len(held) - 1):
        inject, relax = sol.phase_slice(k), sol.phase_slice(k + 1)
        if not _is_cycle(held[k], held[k + 1]) or relax.stop - relax.start < 2:
            continue
        t, size = sol["time"][relax], sol[sol.size_name]
        a, da_dt = sol["cavity radius"][relax], sol["cavity velocity"][relax]
        d = sol.kinematics.geometry.dimension
        scale = size[relax][0] / a[0] ** d  # size = scale a^d (pi a^2: pi, in its units)
        opened = scale * a[0] ** d
        levels = [port_area + f * (opened - port_area) for f in (0.5, 0.1)]
        times = [_crossing(t, a, da_dt, (level / scale) ** (1 / d)) for level in levels]
        cycles.append(Cycle(len(cycles) + 1, float(t[0]), float(np.max(size[inject])),
                            times[0], levels[0], times[1], float(scale * a[-1] ** d),
                            float(t[-1] - t[0])))
    return cycles


def _is_cycle(before: float, after: float) -> bool:
    """Whether a phase holding ``before`` and the next, holding ``after``,
    are an injection and its relaxation (a cycle with a half-time)."""
    return before > 0 and after == 0


def asks_for_half_time(sim: Simulation) -> bool:
    """Whether the schedule has an injection followed by a relaxation."""
    phases = sim.parameters.phases
    return any(_is_cycle(a.rate, b.rate) for a, b in zip(phases, phases[1:]))


def relaxation_half_time(sol: Solution, port_area: float) -> float | None:
    """The half-time of the first cycle (None if it never half closes)."""
    cycles = relaxation_cycles(sol, port_area)
    return cycles[0].half_time if cycles else None


def _crossing(t: np.ndarray, a: np.ndarray, da_dt: np.ndarray, level: float) -> float | None:
    """The time after t[0] at which a first falls to ``level``, or None."""
    below = np.flatnonzero(a <= level)
    if below.size == 0:
        return None
    i = below[0]
    if i == 0:
        return 0.0
    spline = CubicHermiteSpline(t[i - 1:i + 1], a[i - 1:i + 1] - level, da_dt[i - 1:i + 1])
    return float(brentq(spline, t[i - 1], t[i], xtol=1e-12 * max(abs(t[i]), 1.0)) - t[0])


def _solve(variant: Variant):
    """One run of ``variant`` (pickled to a worker without its laws):
    (solution, None) or (the partial solution, message)."""
    try:
        return variant.simulation.solve(), None
    except SolverError as exc:
        if exc.reason == "interrupted":  # Ctrl-C (in this process or a worker) stops the study
            raise KeyboardInterrupt from None
        return exc.solution, str(exc)


class Study:
    """The runs of ``items``, their files in ``folder`` (``name``.csv and
    ``name``.png, and one result file per run)."""

    def __init__(self, name: str, items: list[Variant], folder: Path, force: bool = False):
        self.name, self.items, self.folder = name, items, Path(folder)
        writable_folder(self.folder)  # before any run: a folder, or one that can be made
        mine = [self.table_path, self.plot_path]
        for item in items:
            mine += [self.result_path(item), results.partial_path(self.result_path(item))]
        existing = [path for path in mine if path.exists()]
        if existing and not force:
            raise CaseError([f"{existing[0]} exists; use --force to overwrite it, or another -o"])

    @property
    def table_path(self) -> Path:
        return self.folder / f"{self.name}.csv"

    @property
    def plot_path(self) -> Path:
        return self.folder / f"{self.name}.png"

    def result_path(self, item: Variant) -> Path:
        return self.folder / f"{file_stem(item.label)}.h5"

    def run(self, executor, progress=None) -> tuple[list[tuple[Solution, str | None]], list[Path]]:
        """Solve every variant through ``executor``: (solution, error) each,
        and each run's result file (a partial one for a failed run), written
        as soon as the run has finished, so that an interrupt keeps the
        finished runs' files; :class:`Interrupted` names the files written."""
        self.folder.mkdir(parents=True, exist_ok=True)
        paths = [path for item in self.items
                 for path in (self.result_path(item), results.partial_path(self.result_path(item)))]
        before = {path: identity(path) for path in paths}
        written: dict[int, Path] = {}

        def keep(k, run):
            written[k] = self._write(self.items[k], run)

        try:
            runs = executor.map(_solve, self.items, progress, keep)
        except KeyboardInterrupt:
            made = [path for path in paths if identity(path) not in (None, before[path])]
            said = f"wrote {', '.join(map(str, made))}" if made else "nothing written"
            raise Interrupted(f"{len(written)} of {len(self.items)} runs finished, {said} "
                              f"(no {self.table_path.name} or {self.plot_path.name})") from None
        return runs, [written[k] for k in range(len(self.items))]

    def _write(self, item: Variant, run) -> Path:
        """The result file of the run of ``item``: a partial one for a failed
        run; the path where there is none (a run that failed at its start)."""
        sol, error = run
        target = self.result_path(item)
        if len(sol):
            return results.write(target, sol, item.simulation)
        return results.partial_path(target) if error is not None else target

    @property
    def measure(self) -> str:
        """What the study reports of the cavity: "area", or "volume" in a
        spherical or planar cell (also its quantity in porolines.scales)."""
        return self.items[0].simulation.parameters.geometry.measure

    @property
    def area_unit(self) -> str:
        """The unit in which the study shows areas (mm^2, or b^2; mL for volumes)."""
        return self.items[0].case.scales().display(self.measure)[1]

    def largest_areas(self, runs) -> list[float | None]:
        """The largest cavity area (or volume; in :attr:`area_unit`) of each run."""
        return [sol[sol.size_name].max() * display(sol.units(sol.size_name), self.measure)[0]
                if len(sol) else None for sol, _ in runs]

    def cycles(self, item: Variant, sol: Solution) -> list[Cycle]:
        """The relaxation cycles of the run of ``item``."""
        if not len(sol):
            return []
        parameters = item.simulation.parameters
        port = parameters.scales.from_model(self.measure,
                                            float(parameters.geometry.size(parameters.a0)))
        return relaxation_cycles(sol, port)

    def rows(self, runs, written, extra=None) -> list[dict]:
        """One row per run and cycle, headers with units (display units:
        mm^2 and s, or b^2 and T_pe); a time not reached is empty, and the
        row's note says why. ``extra``: more columns for each run."""
        rows = []
        word = quantity = self.measure
        for k, (item, (sol, error), path) in enumerate(zip(self.items, runs, written)):
            row = {"run": item.label, **(extra[k] if extra else {})}
            cycles = self.cycles(item, sol)
            if len(sol):
                area, area_unit = display(sol.units(sol.size_name), quantity)
            if cycles:
                time, time_unit = display(sol.units("time"), "time")
            for cycle in cycles:
                times = {f"{key} [{time_unit}]": "" if value is None else value * time
                         for key, value in (("half_time", cycle.half_time),
                                            ("closure_90_time", cycle.closure_90_time))}
                rows.append({**row, "cycle": cycle.index,
                             f"largest_{word} [{area_unit}]": cycle.largest_area * area, **times,
                             f"final_{word} [{area_unit}]": cycle.final_area * area,
                             "note": _note(cycle, time, time_unit), "file": str(path),
                             "completed": error is None})
            if not cycles and len(sol):  # the whole run's areas; why no half-time, if one was due
                size = sol[sol.size_name]
                note = {"note": "ended before a relaxation followed an injection: no half-time"}
                rows.append({**row, f"largest_{word} [{area_unit}]": size.max() * area,
                             f"final_{word} [{area_unit}]": size[-1] * area,
                             **(note if asks_for_half_time(item.simulation) else {}),
                             "file": str(path), "completed": error is None})
            elif not cycles:
                rows.append({**row, "note": "no outputs", "file": str(path),
                             "completed": error is None})
        return rows

    def sweep_columns(self, field: str, x: list[float], unit: str) -> list[dict]:
        """The columns a sweep adds to each run's rows: the swept value (in
        ``unit``, the first value's) and the semi-analytic steady area."""
        return [{f"{field}{unit}": value, f"steady_{self.measure} [{self.area_unit}]": area}
                for value, area in zip(x, self.steady_areas())]

    def steady_areas(self) -> list[float | str]:
        """The semi-analytic steady area (or volume; in :attr:`area_unit`)
        of each variant's first injecting phase (at its rate or its held
        pressure), '' where there is none."""
        found = []
        for item in self.items:
            sim = item.simulation
            first = next((p for p in sim.case.schedule.phases if p.given > 0), None)
            try:
                state = None if first is None else sim.steady_held(first.control, first.given)
            except SteadyStateError:
                state = None
            found.append(state.size * sim.scales.display(self.measure)[0] if state else "")
        return found

    def write_table(self, rows: list[dict]) -> Path:
        """The CSV table of ``rows``, written whole or not at all."""
        fields = list(dict.fromkeys(key for row in rows for key in row))
        with replacing(self.table_path) as tmp, open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows({key: cell(value) for key, value in row.items()} for row in rows)
        return self.table_path


def _note(cycle: Cycle, time_factor: float, time_unit: str) -> str:
    """Why a cycle's times are missing, or ''."""
    missing = [name for name, value in (("half-closed", cycle.half_time),
                                        ("90 % closed", cycle.closure_90_time)) if value is None]
    if not missing:
        return ""
    return (f"not {' or '.join(missing)} within the {cycle.relaxation * time_factor:.4g} "
            f"{time_unit} of relaxation")
