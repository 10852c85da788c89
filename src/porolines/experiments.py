"""An experiment to fit: a case file and its measured cavity area against
time, and the model's area at the measured times.

Data files are CSV: lines starting with ``#`` are comments, then a header
naming the columns and their units (``time [s], area [mm^2]``), then one
row per measurement. A cell driven by a piston is fitted to the piston's
position (``position [mm]``) or to the load on it (``load [Pa]``). Times count from the start of the case's schedule,
which must consist of phases of fixed duration, so that every measured
time falls in a known phase whatever the parameters.
"""

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ValidationError
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from .casefile import CaseError, check_case, load_built, load_case
from .errors import SolverError
from .scales import DISPLAY
from .units import UNITS


ROUND_OFF = 1e-9  # relative: how far a measured time may lie past the schedule's or a phase's end
# what data may give of the cavity, and its SI unit: its area (the paper's
# cell) or its volume (spherical and planar cells; porolines.geometry); of a
# piston, its position or the load on it
MEASURES = {"area": "m^2", "volume": "m^3", "position": "m", "load": "Pa"}
PISTON_MEASURES = ("position", "load")
# the model's variable and quantity (porolines.scales) of each measure but the cavity's size
VARIABLES = {"position": ("cavity radius", "length"), "load": ("piston load", "stress")}


def read_data(path: Path) -> tuple[np.ndarray, np.ndarray, str]:
    """Times (s, shape (M,)), the cavity's areas (m^2) or volumes (m^3)
    (shape (M,)) from a CSV file, and which ("area" or "volume");
    CaseError if it is malformed, or if an area or volume is zero or
    negative (naming its line)."""
    return _read(path)[:3]


def _read(path: Path):
    """:func:`read_data`, and the file's line number of each row and the
    header's unit of the areas: (times, areas, measure, lines, unit)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:  # -sig: Excel's byte-order mark
            reader = csv.reader(f)
            rows = [(reader.line_num, row) for row in reader if any(c.strip() for c in row)
                    and not row[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise CaseError([f"{path}: cannot read the data ({exc})"]) from None
    if len(rows) < 4:
        raise CaseError([f"{path}: expected a header row and at least 3 data rows"])
    header = rows[0][1]
    columns = {}
    for k, name in enumerate(header):
        label, _, unit = name.strip().partition("[")
        columns[label.strip().lower()] = (k, unit.rstrip("] ").strip() or "1")
    measure = next((m for m in MEASURES if m in columns), "area")
    missing = [c for c in ("time", measure) if c not in columns]
    if missing:
        raise CaseError([f"{path}: missing column(s) {', '.join(missing)} "
                         f"(header: {', '.join(header)}; expected e.g. 'time [s], area [mm^2]', "
                         "or 'volume [mL]' in a spherical or planar cell)"])
    values = {name: _column(path, rows[1:], name, *columns[name], target)
              for name, target in (("time", "s"), (measure, MEASURES[measure]))}
    t, area = values["time"], values[measure]
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(area)):
        raise CaseError([f"{path}: times and areas must be finite numbers"])
    if np.any(np.diff(t) <= 0):
        line = rows[1 + int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1][0]
        raise CaseError([f"{path}: line {line}: times must increase"])
    lines = np.array([line for line, _ in rows[1:]])
    unit = columns[measure][1]
    if measure != "load" and np.any(area <= 0):  # a piston's load may be 0
        k = int(np.flatnonzero(area <= 0)[0])
        raise CaseError([f"{path}: line {lines[k]}: column '{measure}': {rows[1 + k][1][columns[measure][0]].strip()} "
                         f"{unit} is not positive: a cavity's {measure} is more than zero"])
    return t, area, measure, lines, unit


def _column(path, rows, name, k, unit, target) -> np.ndarray:
    """Column ``k`` (``name`` in ``unit``) of the (line number, row) pairs
    ``rows``, in ``target`` units."""
    if unit == "1":
        raise CaseError([f"{path}: column '{name}' has no unit; write it in the header, e.g. "
                         f"'{name} [{target}]'"])
    try:
        factor = UNITS.Quantity(1, unit).to(target).magnitude
    except Exception:
        raise CaseError([f"{path}: column '{name}': unit '{unit}' is not a {target} unit"]) from None
    numbers = []
    for line, row in rows:
        try:
            numbers.append(float(row[k]))
        except (ValueError, IndexError):
            raise CaseError([f"{path}: line {line}: '{name}' is not a number"]) from None
    return np.array(numbers) * factor


def write_data(path: Path, times: np.ndarray, areas: np.ndarray, comments: list[str] = (),
               measure: str = "area") -> Path:
    """A data file that :func:`read_data` reads: ``comments`` (lines after
    '# '), then times (s) and areas (m^2; or volumes, m^3, for ``measure``
    "volume"; written in display units), each to full precision."""
    factor, unit = DISPLAY[MEASURES[measure]]
    lines = [f"# {c}" for c in comments] + [f"time [s], {measure} [{unit}]"]
    lines += [f"{float(t)!r}, {float(a * factor)!r}" for t, a in zip(times, areas)]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


@dataclass(frozen=True)
class Experiment:
    """A case (file and ``--set`` overrides) and the data measured in it:
    ``times`` (s) and ``areas`` (m^2; volumes, m^3, where ``measure`` is
    "volume"), shape (M,); ``injecting`` (M,) marks the times inside an
    injection phase; ``port_area`` the port's (pi a0^2, m^2, or its volume).
    ``case``: the case file parsed once with its overrides (None: read
    again where needed), which a fit varies (:func:`varied`); ``laws``:
    the laws that checking it built (:func:`porolines.casefile.check_case`),
    kept in this process: a pickled experiment leaves them behind (a law
    need not pickle; a worker's runs build their own)."""

    case_path: Path
    overrides: tuple[str, ...]
    data_path: Path
    times: np.ndarray
    areas: np.ndarray
    injecting: np.ndarray
    port_area: float
    measure: str = "area"
    case: object = field(default=None, compare=False, repr=False)
    laws: tuple | None = field(default=None, compare=False, repr=False)

    def __getstate__(self) -> dict:
        """Pickled without its laws (see the class's doc)."""
        return {**self.__dict__, "laws": None}


def experiment(case_path: Path, overrides: list[str], data_path: Path,
               load=load_built) -> Experiment:
    """The experiment of a case file and a data file, checked: a physical
    case, phases of fixed duration, measured times inside the schedule, the
    data giving what the cell's geometry reports (the cavity's area in the
    paper's cell, its volume otherwise). ``load(case_path, overrides)``
    gives the case and its laws, as :func:`porolines.casefile.load_built`
    does (reading the file). Raises CaseError before anything runs."""
    times, areas, measure, lines, unit = _read(data_path)
    case, laws = load(case_path, overrides)
    if not case.physical:
        raise CaseError([f"{case_path}: a fit needs a physical case (cell, fluid, packing), "
                         "since the data are in physical units"])
    geometry = case.geometry
    if case.piston is not None or measure in PISTON_MEASURES:
        return _piston_experiment(case, laws, case_path, overrides, data_path, times, areas,
                                  measure)
    wanted = geometry.measure
    if measure != wanted:
        raise CaseError([f"{data_path}: the data give the cavity's {measure}, but a "
                         f"{geometry.name} cell reports its {wanted}: give a column "
                         f"'{wanted} [{DISPLAY[MEASURES[wanted]][1]}]'"])
    starts, rates = _fixed_phases(case, case_path, data_path, times)
    scales = case.scales()
    cell = scales.from_model(measure, float(geometry.size(1.0)))  # m^2 or m^3
    if np.max(areas) >= cell:
        factor, unit = DISPLAY[MEASURES[measure]]
        raise CaseError([f"{data_path}: column '{measure}': {measure}s up to "
                         f"{np.max(areas) * factor:.4g} {unit} exceed the cell of {case_path} "
                         f"({cell * factor:.4g} {unit}); are the {measure}'s units right?"])
    phase = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(rates) - 1)
    port = scales.from_model(measure, float(geometry.size(case.parameters().a0)))
    if np.min(areas) <= port * (1 + ROUND_OFF):
        below = np.flatnonzero(areas <= port * (1 + ROUND_OFF))
        factor = UNITS.Quantity(1, MEASURES[measure]).to(unit).magnitude
        others = f" (and {below.size - 1} more)" if below.size > 1 else ""
        raise CaseError([f"{data_path}: line {lines[below[0]]}: column '{measure}': "
                         f"{areas[below[0]] * factor:.4g} {unit}{others} is at or below the port's "
                         f"{measure} of {case_path} ({port * factor:.4g} {unit}, the cavity's "
                         f"smallest): are the {measure}'s units right?"])
    return Experiment(Path(case_path), tuple(overrides), Path(data_path), times, areas,
                      np.asarray(rates)[phase] > 0, port, measure, case, laws)


def _piston_experiment(case, laws, case_path, overrides, data_path, times, values, measure):
    """:func:`experiment` of data measured on a piston: its position
    (inside the cell) or the load on it; ``port_area`` the start a0 (m), or
    0 for loads."""
    if case.piston is None or measure not in PISTON_MEASURES:
        wanted = "'position [mm]' or 'load [Pa]'" if case.piston else \
            f"'{case.geometry.measure} [{DISPLAY[MEASURES[case.geometry.measure]][1]}]'"
        raise CaseError([f"{data_path}: the data give the {measure}, but the cell of "
                         f"{case_path} {'has a piston' if case.piston else 'has no piston'}: give "
                         f"a column {wanted}"])
    starts, rates = _fixed_phases(case, case_path, data_path, times)
    b = case.scales().length
    if measure == "position" and np.max(values) >= b:
        raise CaseError([f"{data_path}: column 'position': positions up to "
                         f"{np.max(values) * 1e3:.4g} mm reach the rim of {case_path} "
                         f"({b * 1e3:.4g} mm); are the units right?"])
    phase = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(rates) - 1)
    start = case.parameters().a0 * b if measure == "position" else 0.0
    return Experiment(Path(case_path), tuple(overrides), Path(data_path), times, values,
                      np.asarray(rates)[phase] != 0, start, measure, case, laws)


def _fixed_phases(case, case_path, data_path, times):
    """The phase starts and what each holds (:func:`phase_starts`), once
    every phase is known to have a fixed duration and the times to lie
    inside the schedule (CaseError otherwise)."""
    for k, phase in enumerate(case.schedule.phases):
        if phase.until or phase.duration is None:
            raise CaseError([f"{case_path}: schedule.phases.{k}.until: a fit needs phases of fixed "
                             "duration (the measured times must fall in known phases); give a "
                             "duration and no 'until'"])
    starts, rates = phase_starts(case)
    if times[0] < 0 or times[-1] > starts[-1] * (1 + ROUND_OFF):
        raise CaseError([f"{data_path}: the data run from t = {times[0]:.4g} s to "
                         f"{times[-1]:.4g} s but the schedule of {case_path} runs from 0 to "
                         f"{starts[-1]:.4g} s; the times must lie inside it"])
    return starts, rates


def phase_starts(case) -> tuple[np.ndarray, list[float]]:
    """The start time (s) of each phase of the whole schedule, then its end
    (shape (P + 1,)); the rate of each phase (m^3/s; the pressure held, Pa,
    for a phase that holds one: > 0 while injecting)."""
    params = case.parameters()
    durations = [params.scales.from_model("time", p.duration) for p in params.phases]
    return np.concatenate([[0.0], np.cumsum(durations)]), [p.rate for p in params.phases]


def parsed(experiment: Experiment):
    """The experiment's case with its overrides: the one parsed when the
    experiment was made, else read again."""
    if experiment.case is not None:
        return experiment.case
    return load_case(experiment.case_path, list(experiment.overrides))


def varied(case, changes):
    """``case`` with each field of ``changes`` ((FitField, value SI) pairs)
    set to its value, by ``model_copy(update=...)`` along the field's dotted
    path (a list item by index, a law's parameters in its dict, as ``--set``
    puts them), without reading the case file again. Each section changed
    is validated again (in SI); ValidationError if a value is refused."""
    for item, value in changes:
        parts = item.path.split(".")
        section = _set(getattr(case, parts[0]), parts[1:], value)
        if isinstance(section, BaseModel):  # its constraints across fields (the port's radius)
            type(section).model_validate(section.model_dump())
        case = case.varied({parts[0]: section})
    return case


def _set(node, parts: list[str], value):
    """A copy of ``node`` (a model, list or dict) with the item at ``parts`` set to ``value``."""
    if not parts:
        return float(value)
    head, rest = parts[0], parts[1:]
    if isinstance(node, BaseModel):
        return node.model_copy(update={head: _set(getattr(node, head), rest, value)})
    if isinstance(node, list):
        items = list(node)
        items[int(head)] = _set(items[int(head)], rest, value)
        return items
    found = dict(node or {})
    found[head] = _set(found.get(head, {}), rest, value)
    return found


def simulation(experiment: Experiment, changes=()):
    """The :class:`porolines.simulation.Simulation` of the experiment's case
    with ``changes`` ((FitField, value) pairs, :func:`varied`), checked as a
    case file is (:func:`porolines.casefile.check_case`: its laws, a
    piston's limits, the integrator; CaseError). A value that a section
    refuses is said as loading the case file with the changes as ``--set``
    texts says it (its line, the --set text): the file is read for that."""
    from .simulation import Simulation

    try:
        case = varied(parsed(experiment), changes)
    except ValidationError:
        sets = [item.override(value) for item, value in changes]
        return Simulation(*load_built(experiment.case_path, [*experiment.overrides, *sets]))
    return Simulation(case, check_case(case, str(experiment.case_path)))


def model_areas(experiment: Experiment, changes) -> np.ndarray | str:
    """The model's cavity area (m^2, shape (M,)) at the experiment's times,
    with the fields ``changes`` ((FitField, value SI) pairs) set in its case
    (:func:`simulation`); the solver's message if the run fails."""
    sim = simulation(experiment, changes)
    try:
        solution = sim.solve()
    except SolverError as exc:
        if exc.reason == "interrupted":  # Ctrl-C (here or in a worker) stops the fit
            raise KeyboardInterrupt from None
        return str(exc)
    if experiment.measure in PISTON_MEASURES:
        return piston_values_at(solution, experiment.times, experiment.measure)
    return areas_at(solution, experiment.times)


def areas_at(solution, times: np.ndarray) -> np.ndarray:
    """The cavity area (m^2; its volume, m^3, in a spherical or planar cell)
    of a physical solution at ``times`` (s, sorted): in each phase, a cubic
    Hermite spline of the area A = c a^d through its outputs with the output
    dA/dt = d A a'/a (2 pi a da/dt in the paper's cell; fourth order in the output
    interval where the solution is smooth on that interval; the area, the
    cavity's volume over the gap, is nearly linear in t at an injection's
    start, where the radius is not). A time at a phase switch belongs to
    either phase (a is continuous); the outputs of a phase cover its times
    to ROUND_OFF (relative), as the solver's time at a phase's end can fall
    short of it by round-off. An output that repeats the time of the one
    before is left out (the solver can put a regular output within
    round-off of a phase's end)."""
    out = np.full(times.size, np.nan)
    time = solution["time"]
    for rows in _phase_rows(solution):
        t = time[rows]
        radius, velocity = solution["cavity radius"][rows], solution["cavity velocity"][rows]
        size = solution[solution.size_name][rows]
        inside = _inside(times, t)
        d = solution.kinematics.geometry.dimension
        spline = CubicHermiteSpline(t, size, d * size / radius * velocity)
        out[inside] = spline(times[inside])
    return out


def piston_values_at(solution, times: np.ndarray, measure: str) -> np.ndarray:
    """The piston's position (m) or load (Pa) of a physical solution at
    ``times`` (s, sorted), phase by phase (:func:`areas_at`'s rules of
    phase ends and repeated times): the position by a cubic Hermite spline
    with the output da/dt, the load by a cubic spline through the outputs
    (not-a-knot; the outputs carry no rate of the load)."""
    out = np.full(times.size, np.nan)
    time, name = solution["time"], VARIABLES[measure][0]
    for rows in _phase_rows(solution):
        t, values = time[rows], solution[name][rows]
        inside = _inside(times, t)
        if measure == "position":
            spline = CubicHermiteSpline(t, values, solution["cavity velocity"][rows])
        else:
            spline = CubicSpline(t, values) if t.size > 3 else \
                (lambda x, t=t, v=values: np.interp(x, t, v))
        out[inside] = spline(times[inside])
    return out


def _phase_rows(solution):
    """The output rows of each phase with at least two outputs, an output
    that repeats the time of the one before left out (:func:`areas_at`)."""
    time = solution["time"]
    for k in range(len(solution.phase_names)):
        rows = np.arange(time.size)[solution.phase_slice(k)]
        rows = rows[np.concatenate([[True], np.diff(time[rows]) > 0])] if rows.size else rows
        if rows.size >= 2:
            yield rows


def _inside(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Which of ``times`` fall in the phase of outputs ``t``, within
    ROUND_OFF of its ends (a phase's last output can fall short of its end)."""
    slack = ROUND_OFF * max(abs(t[-1]), 1.0)
    return (times >= t[0] - slack) & (times <= t[-1] + slack)


EARLY_OUTPUTS = 2  # output intervals after a phase's start in which the spline is coarse


def early_points(experiment: Experiment, case) -> int:
    """How many of the experiment's times fall between outputs within
    EARLY_OUTPUTS output intervals of a phase's start, where the model's
    area changes faster than the spline of :func:`areas_at` resolves (in
    q16 at 1 s outputs, up to 1.4e-2 of the area in the first interval,
    1e-4 in the second, 1.4e-5 in the third; tests/test_fit.py)."""
    starts, _ = phase_starts(case)
    step = case.numerics.output_interval
    since = experiment.times - starts[np.searchsorted(starts, experiment.times, side="right") - 1]
    outputs = since / step
    between = np.abs(outputs - np.round(outputs)) > 1e-9 * np.maximum(outputs, 1)
    return int(np.sum(between & (outputs < EARLY_OUTPUTS)))


MAD_TO_SIGMA = 1.4826  # the standard deviation of a normal over its median absolute deviation


def pseudo_residuals(experiment: Experiment) -> np.ndarray:
    """The pseudo-residuals of Gasser, Sroka & Jennen-Steinmetz (Biometrika
    73, 625, 1986) of the experiment's data, within each phase (never across
    a phase's switch, where the area has a kink): for three successive
    points, e_i = (a_i y_{i-1} + b_i y_{i+1} - y_i) / sqrt(a_i^2 + b_i^2 + 1),
    a_i = (t_{i+1} - t_i) / (t_{i+1} - t_{i-1}), b_i = 1 - a_i: the distance
    of the middle point from the chord through its neighbours, scaled so
    that independent noise of standard deviation sigma gives e_i of that
    standard deviation whatever the spacing. A smooth area contributes only
    its curvature over two spacings."""
    starts, _ = phase_starts(parsed(experiment))
    phase = np.searchsorted(starts, experiment.times, side="left")  # a time at a switch: the phase it ends
    found = []
    for k in np.unique(phase):
        t, y = experiment.times[phase == k], experiment.areas[phase == k]
        if t.size < 3:
            continue
        a = (t[2:] - t[1:-1]) / (t[2:] - t[:-2])
        b = 1 - a
        found.append((a * y[:-2] + b * y[2:] - y[1:-1]) / np.sqrt(a**2 + b**2 + 1))
    return np.concatenate(found) if found else np.zeros(0)


def noise_level(experiments) -> tuple[float | None, int]:
    """The noise of the measured areas (m^2; volumes, m^3), estimated from
    the data alone: MAD_TO_SIGMA times the median absolute pseudo-residual
    (:func:`pseudo_residuals`) of every experiment (the median, not the
    mean square, so that the few points where the area curves sharply, at
    an injection's start, do not count: on noise-free q16 data at 2 s
    spacing the estimate is 0.1 mm^2, and on 1 % noise of 8.76 mm^2 it is
    8.6); and how many pseudo-residuals it rests on (None under
    NOISE_POINTS)."""
    e = np.concatenate([pseudo_residuals(item) for item in experiments])
    if e.size < NOISE_POINTS:
        return None, int(e.size)
    return float(MAD_TO_SIGMA * np.median(np.abs(e))), int(e.size)


NOISE_POINTS = 10  # the fewest pseudo-residuals a noise estimate rests on
