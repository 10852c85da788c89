"""Fitting case fields to measured cavity areas, with 95 % intervals.

Any numeric field of the case can be fitted by its dotted path
(:mod:`porolines.fields`; by default K k and eta k), to one or several
experiments at once (:mod:`porolines.experiments`: a case file and its data
each); one value of each field serves every experiment. Two methods:

- ``joint`` (the default): every field at once, by least squares over all
  the data (:mod:`porolines.leastsq`).
- ``sequential``, the paper's way (Appendix B): K k from the approach to
  steady state, then the rest with K k held. Stage one fits K k (and eta k,
  if fitted) to the points measured during injection, so that the steady
  area is the model's own, fitted to the whole approach, not the largest
  measured area (which falls short of steady); stage two fits every other
  field to all the data.

Both report standard errors and 95 % intervals (:mod:`porolines.intervals`).
A fit warns when the injections end more than ``APPROACH`` short of the
fitted model's steady area: K k then rests on the dynamics, not on a plateau.
"""

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import porolines

from .casefile import CaseError, load_case, read_yaml, set_field
from .errors import SteadyStateError
from .executor import Executor
from .experiments import EARLY_OUTPUTS, Experiment, early_points, experiment
from .fields import fit_field
from .files import replacing
from .intervals import (check_points, joint_map, linearised, nonlinear, profile_job, quantile,
                        sequential_map)
from .leastsq import Model, Problem, difference_step, minimise
from .scales import display
from .simulation import Simulation

DEFAULT_FIELDS = ("packing.Kk", "packing.etak")
APPROACH = 0.02  # of the opening (steady area - port area)
FIRST_STAGE = ("packing.Kk", "packing.etak")  # the sequential fit's stage one


def problem(cases: list[Path], data: list[Path], overrides: list[str], fields: list[str],
            method: str = "joint") -> Problem:
    """The fit of ``fields`` (dotted paths) to the data files, each with its
    case (one case for all, or one each), every case with ``overrides``;
    checked before anything runs (CaseError)."""
    if len(cases) not in (1, len(data)):
        raise CaseError([f"{cases[0]}: give one case for all the data files or one case per data "
                         f"file ({len(cases)} cases, {len(data)} data files)"])
    pairs = list(zip(cases * len(data) if len(cases) == 1 else cases, data))
    found = [experiment(case, overrides, path) for case, path in pairs]
    source = str(cases[0])
    if len({e.measure for e in found}) > 1:
        raise CaseError([f"{source}: the data files give the cavity's area in some cells and its "
                         "volume in others: fit experiments of one geometry together"])
    if not fields:
        raise CaseError([f"{source}: --fit: no field given (expected e.g. --fit packing.Kk,packing.etak)"])
    repeated = sorted({f for f in fields if fields.count(f) > 1})
    if repeated:
        raise CaseError([f"{source}: --fit {repeated[0]}: given twice"])
    loaded = {case: load_case(case, overrides) for case in dict.fromkeys(cases)}
    # every case must have the fields; the first case's values are the start
    chosen = [tuple(fit_field(c, path, str(case)) for path in fields) for case, c in loaded.items()][0]
    if method == "sequential" and "packing.Kk" not in fields:
        raise CaseError([f"{source}: --method sequential fits packing.Kk first: add it to --fit, "
                         "or use --method joint"])
    points = sum(e.times.size for e in found)
    if points <= len(fields):
        raise CaseError([f"{data[0]}: {points} data points cannot determine {len(fields)} fields"])
    rtol = max(c.numerics.rtol for c in loaded.values())
    result = Problem(tuple(found), chosen, difference_step(rtol))
    for case in loaded:  # the starting values must make valid cases
        load_case(case, [*overrides, *result.settings(result.start)])
    return result


@dataclass(frozen=True)
class Estimate:
    """A fitted field: its value, standard error and 95 % interval (SI, the
    field's unit); ``interval_method`` is 'linearised' or 'profile'."""

    path: str
    unit: str
    value: float
    standard_error: float
    interval: tuple[float, float]
    interval_method: str

    @property
    def shown_unit(self) -> str:
        """' Pa*m^2', or nothing for a pure number."""
        return "" if self.unit == "1" else f" {self.unit}"


@dataclass
class FitResult:
    """The fitted fields, the model at the optimum (``model``, m^2, shape
    (M,), experiment after experiment), x (fit coordinates, shape (P,)),
    the number of model runs (solves) and the warnings."""

    problem: Problem
    method: str
    x: np.ndarray
    estimates: list[Estimate]
    model: np.ndarray
    model_runs: int
    warnings: list[str]

    @property
    def residuals(self) -> np.ndarray:
        """Measured minus model area (m^2), shape (M,)."""
        return self.problem.data - self.model

    @property
    def rms(self) -> float:
        """Root-mean-square residual (m^2)."""
        return float(np.sqrt(np.mean(self.residuals**2)))

    def split(self, values: np.ndarray) -> list[np.ndarray]:
        """``values`` (M,) cut into one array per experiment."""
        ends = np.cumsum([e.times.size for e in self.problem.experiments])
        return np.split(values, ends[:-1])

    def settings(self) -> list[str]:
        """The ``--set`` texts that give the fields their fitted values."""
        return self.problem.settings(self.x)


def fit(problem: Problem, method: str = "joint", intervals: str = "auto",
        executor: Executor | None = None) -> FitResult:
    """Fit the problem's fields to its data by ``method`` (joint or sequential);
    ``intervals``: 'auto' (linearised, profiled where the check finds them
    poor), 'linearised' or 'profile' (every field). ``executor`` runs the
    model (serial by default)."""
    executor = executor or Executor()
    model = Model(problem, executor)
    p = len(problem.fields)
    if method == "joint":
        x, result = minimise(model, problem.start, range(p))
        results = [result]
    else:
        x, results = _sequential(model)
    warnings = [f"the least-squares fit stopped after {r.nfev} model evaluations without "
                "converging" for r in results if r.status == 0]
    jac = model.jacobian(x, list(range(p)))
    dof = problem.data.size - p
    s2 = float(model.rss([x])[0]) / dof
    if method == "joint":
        L = joint_map(jac)
    else:
        fields = [f.path for f in problem.fields]
        first = [fields.index(f) for f in FIRST_STAGE if f in fields]
        L = sequential_map(jac, problem.injecting, first, fields.index("packing.Kk"))
    cov = s2 * L @ L.T
    t = quantile(dof)
    ends = linearised(x, cov, t)
    kinds = ["linearised"] * p
    if method == "joint" and intervals != "linearised":
        ends, kinds = _profiled(model, x, cov, t, s2, intervals == "profile", ends, kinds)
    estimates = [_estimate(f, x[k], cov[k, k], ends[k], kinds[k])
                 for k, f in enumerate(problem.fields)]
    fitted = model.areas([x])[0]
    warnings += _approach_warnings(problem, x, fitted) + _early_warnings(problem)
    return FitResult(problem, method, x, estimates, fitted, model.runs, warnings)


def _sequential(model: Model):
    """Stage one: K k (and eta k) to the injection data; stage two: the
    other fields to all data, K k held. (x, [scipy's results])."""
    fields = [f.path for f in model.problem.fields]
    first = [fields.index(f) for f in FIRST_STAGE if f in fields]
    if not model.problem.injecting.sum() > len(first):
        raise CaseError([f"{model.problem.experiments[0].data_path}: the sequential fit needs "
                         "points measured during injection"])
    x, one = minimise(model, model.problem.start, first, model.problem.injecting)
    rest = [j for j in range(len(fields)) if fields[j] != "packing.Kk"]
    if not rest:
        return x, [one]
    x, two = minimise(model, x, rest)
    return x, [one, two]


def _profiled(model, x, cov, t, s2, every, ends, kinds):
    """The intervals with those of poorly linearised fields (or of every
    field) replaced by profile-likelihood ones: (ends, kinds)."""
    rss_min = float(model.rss([x])[0])
    if every:
        poor = [True] * x.size
    else:
        rises = model.rss(check_points(x, cov, t)) - rss_min
        resolved = t * np.sqrt(np.diag(cov)) > model.problem.step * model.problem.scales
        poor = nonlinear(rises, t**2 * s2, resolved)
    jobs = [(model.problem, x, cov, k, side, rss_min, t, s2)
            for k in range(x.size) if poor[k] for side in (-1, 1)]
    done = model.executor.map(profile_job, jobs)
    model.runs += sum(runs for _, runs in done)
    ends, kinds = list(ends), list(kinds)
    for (_, _, _, k, side, *_), (end, _) in zip(jobs, done):
        low, high = ends[k]
        ends[k] = (end, high) if side < 0 else (low, end)
        kinds[k] = "profile"
    return ends, kinds


def _estimate(field, x, variance, ends, kind) -> Estimate:
    """A field's estimate from x, its variance in x and its interval in x."""
    value = field.from_x(float(x))
    slope = value if field.log else 1.0  # d value / d x
    low, high = (min(max(field.from_x(e), field.lower), field.upper) for e in ends)
    return Estimate(field.path, field.unit, value, abs(slope) * float(np.sqrt(variance)),
                    (low, high), kind)


def _approach_warnings(problem: Problem, x, fitted: np.ndarray) -> list[str]:
    """One warning per experiment whose injections all end more than
    APPROACH of the opening short of the fitted model's steady area."""
    warnings, start = [], 0
    for item in problem.experiments:
        areas = fitted[start:start + item.times.size]
        start += item.times.size
        shortfall = _shortfall(item, problem.settings(x), areas)
        if shortfall is not None and shortfall > APPROACH:
            warnings.append(f"{item.data_path}: the data never approach steady state: the "
                            f"injections end {100 * shortfall:.1f} % of the opening short of "
                            "the fitted model's steady area, so K k rests on the dynamics, "
                            "not on a plateau")
    return warnings


def _early_warnings(problem: Problem) -> list[str]:
    """One warning per experiment with times between the model's outputs
    just after a phase starts, where its interpolated area is coarse."""
    warnings = []
    for item in problem.experiments:
        case = load_case(item.case_path, list(item.overrides))
        count = early_points(item, case)
        if count:
            step = case.numerics.output_interval
            warnings.append(f"{item.data_path}: {count} times lie between the model's outputs "
                            f"within {EARLY_OUTPUTS} output intervals ({step:g} s) of a phase's "
                            "start, where the model's area is interpolated to only about 1e-2 "
                            "to 1e-4; a smaller numerics.output_interval resolves them")
    return warnings


def _shortfall(item: Experiment, settings: list[str], areas: np.ndarray) -> float | None:
    """The smallest (steady area - model area at the last measured time of an
    injection phase) / (steady area - port area) over the experiment's
    injection phases; None without injection data or steady state."""
    sim = Simulation(load_case(item.case_path, [*item.overrides, *settings]))
    area_unit = sim.scales.unit(item.measure)[0]
    ends = np.concatenate([[0.0], np.cumsum([p.duration * sim.scales.time
                                             for p in sim.parameters.phases])])
    best = None
    for k, phase in enumerate(sim.parameters.phases):
        inside = np.flatnonzero((item.times >= ends[k]) & (item.times <= ends[k + 1]))
        if phase.rate <= 0 or inside.size == 0:
            continue
        try:
            steady = (sim.steady_state(phase.rate) if phase.pressure is None
                      else sim.steady_under_pressure(phase.rate)).size * area_unit
        except SteadyStateError:
            continue
        short = (steady - areas[inside[-1]]) / (steady - item.port_area)
        best = short if best is None else min(best, short)
    return best


def outputs(cases: list[Path], output: str | None, force: bool) -> tuple[dict, Path]:
    """Where the fit writes: (fitted case file of each distinct case, plot).
    One case: ``output`` (default CASE_fitted.yaml beside it) and the same
    name with .png. Several: the folder ``output`` (default ``fitted``),
    with STEM_fitted.yaml for each case and fit.png. CaseError if one of
    them cannot be written (see :func:`porolines.results.unwritable`)."""
    from .results import unwritable

    distinct = list(dict.fromkeys(Path(c) for c in cases))
    if len(distinct) == 1:
        case = distinct[0]
        out = Path(output) if output else case.with_name(f"{case.stem}_fitted.yaml")
        files, plot = {case: out}, out.with_suffix(".png")
    else:
        folder = Path(output or "fitted")
        stems = [c.stem for c in distinct]
        clash = next((s for s in stems if stems.count(s) > 1), None)
        if clash:
            raise CaseError([f"{distinct[0]}: two cases are named {clash}.yaml; their fitted "
                             "files would clash: rename one"])
        if folder.exists() and not folder.is_dir():
            raise CaseError([f"{folder}: with several cases -o names a folder"])
        files = {c: folder / f"{c.stem}_fitted.yaml" for c in distinct}
        plot = folder / "fit.png"
    for path in files.values():
        problem = unwritable(path, (".yaml", ".yml"), force)
        if problem and len(distinct) > 1 and not path.parent.exists() and \
                os.access(path.parent.parent, os.W_OK):
            problem = None  # the folder is made after the fit
        if problem:
            raise CaseError([problem])
    return files, plot


def write_outputs(result: FitResult, files: dict, plot: Path) -> list[Path]:
    """The fitted case files and the plot (each file written whole, then renamed)."""
    from . import plots

    for case, path in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path) as tmp:
            tmp.write_text(fitted_case_text(result, case))
    plots.fit(result, plot)
    return [*files.values(), plot]


def report(result: FitResult) -> dict:
    """The fit as a JSON-ready dict: parameters (field, value, units,
    standard_error, interval_95 (None for an unbounded end), interval),
    rms (display area units) and rms_units, model_runs, method, points,
    warnings."""
    measure, si_unit = result.problem.measure
    factor, unit = display(si_unit, measure)
    finite = lambda v: float(v) if np.isfinite(v) else None  # noqa: E731
    return {"parameters": [{"field": e.path, "units": e.unit, "value": e.value,
                            "standard_error": e.standard_error,
                            "interval_95": [finite(e.interval[0]), finite(e.interval[1])],
                            "interval": e.interval_method} for e in result.estimates],
            "rms": result.rms * factor, "rms_units": unit, "model_runs": result.model_runs,
            "method": result.method, "points": int(result.problem.data.size),
            "warnings": result.warnings}


def summary_lines(result: FitResult) -> list[str]:
    """One line per fitted field: value +- standard error, 95 % interval."""
    return [f"{e.path} = {e.value:.6g} +- {e.standard_error:.2g}{e.shown_unit} (95 %: "
            f"{e.interval[0]:.5g} to {e.interval[1]:.5g}, {e.interval_method})"
            for e in result.estimates]


def fitted_case_text(result: FitResult, case: Path) -> str:
    """The case file ``case`` (with the fit's overrides) as YAML, with the
    fitted values, and the values and intervals in its header comment."""
    import yaml

    item = next(e for e in result.problem.experiments if e.case_path == Path(case))
    data = read_yaml(load_case(item.case_path, list(item.overrides)).as_yaml())
    for setting in result.settings():
        key, _, value = setting.partition("=")
        set_field(data, key, value, str(case))
    measure, si_unit = result.problem.measure
    factor, unit = display(si_unit, measure)
    files = ", ".join(str(e.data_path) for e in result.problem.experiments)
    header = [f"# fitted by porolines {porolines.__version__} ({result.method}) to {files}: "
              f"rms residual {result.rms * factor:.3g} {unit} over {result.problem.data.size} "
              "points", "# value +- standard error (95 % interval):"]
    header += [f"#   {line}" for line in summary_lines(result)]
    return "\n".join(header) + "\n" + yaml.safe_dump(data, sort_keys=False)
