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

What a fit says of itself (issue 25):

- Before it runs (:func:`preflight`): a warning when the data cannot
  constrain a field: no data during injection with K k fitted, or fewer
  points than fields + 2.
- Its work is capped: at most ``leastsq.MAX_RUNS`` (200) model runs per
  experiment for the fit itself (beyond, it stops: RunLimit, exit 1), and
  ``intervals.PROFILE_RUNS`` (100) for each end of a profile interval
  (beyond, that end is open: a flat or one-sided profile).
- Identifiability (:func:`identification`): a field whose 95 % interval spans
  more than a factor ``DECADE`` (10; for a field fitted as itself, more than
  10 times its size), is open (its profile did not close), ends at a bound
  of the field, or ends more than a factor ``FAR`` (1000) from its start,
  is reported as not identified by these data, with why, its value and
  interval not to be trusted. A field that changes none of the model's
  areas at the start (the unloading viscosity without data in relaxation)
  is held there and so reported, the others fitted (:func:`_without`;
  joint fits). When no field is determined, nothing is: NotDetermined (a
  CaseError, exit 2), nothing written.
- Lack of fit (:func:`lack_of_fit`): the rms residual against the noise
  estimated from the data alone (the median absolute pseudo-residual of
  Gasser, Sroka & Jennen-Steinmetz 1986, :func:`porolines.experiments.noise_level`),
  and the lag-1 autocorrelation of the residuals. The fit is flagged when the
  rms exceeds ``RMS_RATIO`` (2) times the noise, or when the autocorrelation
  exceeds ``LAG1_LIMIT`` (0.5) and 3 / sqrt(n) (three standard errors of a
  white residual's, n the number of pairs): on the shipped hysteretic
  example fitted with Kelvin-Voigt, 3.7 and 0.94; on Kelvin-Voigt data with
  1 % noise, 1.1 and -0.10.
- Degeneracy (:func:`degeneracy_warnings`): every fit reports the
  correlation matrix of its fields (from the covariance of its intervals)
  and the condition number of its Jacobian, columns scaled to unit length
  (:func:`porolines.intervals.condition_number`); a pair of fields whose
  correlation exceeds ``DEGENERATE`` (0.99) in size is warned of by name,
  and both are marked not identified (:func:`mark_degenerate`; no profile
  interval is computed for them): the data then determine a combination
  of the two, not each. Kelvin-Voigt data of one q16 cycle give K k and eta
  k a correlation of 0.26 (condition number 1.3); the late relaxation alone
  (t > 200 s), 0.9995 (66); issue 25's four points in relaxation, 0.9986.
  With no such pair, a condition number beyond ``CONDITION_LIMIT`` (14.1,
  that of two fields correlated at 0.99: below it no pair of a joint fit
  can correlate beyond 0.99) is warned of, naming the combination of fields
  the data determine least (:func:`weakest_line`); the fields stay
  identified, their intervals, which the combination widens, honest.
"""

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .casefile import CaseError, load_built, read_yaml, set_field
from .errors import SteadyStateError
from .executor import Executor
from .experiments import (EARLY_OUTPUTS, PISTON_MEASURES, Experiment, early_points, experiment,
                          noise_level, parsed, phase_starts, simulation)
from .fields import FieldOverflow, fit_field
from .files import replacing
from .intervals import (check_points, condition_number, correlation_bound,
                        correlations, joint_map, linearised, nonlinear, profile_job, quantile,
                        sequential_map, weakest_combination)
from . import leastsq
from .leastsq import Model, Problem, RunLimit, Unchanged, difference_step, minimise
from .scales import display
from .version import __version__

DEFAULT_FIELDS = ("packing.Kk", "packing.etak")
APPROACH = 0.02  # of the opening (steady area - port area)
FIRST_STAGE = ("packing.Kk", "packing.etak")  # the sequential fit's stage one
DECADE = 10.0  # an interval wider than this factor leaves its field not identified
FAR = 1000.0  # nor is a field this factor or more from its start
RMS_RATIO = 2.0  # lack of fit: the rms residual over the noise estimated from the data
LAG1_LIMIT = 0.5  # lack of fit: the residuals' lag-1 autocorrelation (and 3 / sqrt(n))
CHECK_POINTS = 10  # the fewest points on which the lack of fit is tested
DEGENERATE = 0.99  # two fields whose correlation exceeds this in size are nearly degenerate
# the condition number beyond which a fit warns even when no pair exceeds
# DEGENERATE: that of two fields correlated at DEGENERATE, sqrt(1.99 / 0.01) =
# 14.1; below it no pair of a joint fit can correlate beyond DEGENERATE
# (intervals.correlation_bound), beyond it some combination of the fields is
# determined as poorly, relative to the best one, as such a pair's difference
CONDITION_LIMIT = math.sqrt((1 + DEGENERATE) / (1 - DEGENERATE))
PARTICIPATES = 0.1  # a field's share of the weakest combination for it to be named
NOISE_ESTIMATOR = ("1.4826 x the median absolute pseudo-residual (Gasser, Sroka & "
                   "Jennen-Steinmetz 1986) within each phase")


def problem(cases: list[Path], data: list[Path], overrides: list[str], fields: list[str],
            method: str = "joint", load=load_built) -> Problem:
    """The fit of ``fields`` (dotted paths) to the data files, each with its
    case (one case for all, or one each), every case with ``overrides``
    (``load(path, overrides)`` gives it and its laws, as
    :func:`porolines.casefile.load_built` does); checked before anything
    runs (CaseError)."""
    if len(cases) not in (1, len(data)):
        raise CaseError([f"{cases[0]}: give one case for all the data files or one case per data "
                         f"file ({len(cases)} cases, {len(data)} data files)"])
    pairs = list(zip(cases * len(data) if len(cases) == 1 else cases, data))
    found = [experiment(case, overrides, path, load) for case, path in pairs]
    source = str(cases[0])
    if len({e.measure for e in found}) > 1:
        raise CaseError([f"{source}: the data files give the cavity's area in some cells and its "
                         "volume in others: fit experiments of one geometry together"])
    if not fields:
        raise CaseError([f"{source}: --fit: no field given (expected e.g. --fit packing.Kk,packing.etak)"])
    repeated = sorted({f for f in fields if fields.count(f) > 1})
    if repeated:
        raise CaseError([f"{source}: --fit {repeated[0]}: given twice"])
    first = {}  # the first experiment of each distinct case, whose case was parsed
    for item in found:
        first.setdefault(item.case_path, item)
    loaded = {case: first[Path(case)] for case in dict.fromkeys(cases)}
    # every case must have the fields; the first case's values are the start
    chosen = [tuple(fit_field(item.case, item.laws, path, str(case)) for path in fields)
              for case, item in loaded.items()][0]
    if method == "sequential" and "packing.Kk" not in fields:
        raise CaseError([f"{source}: --method sequential fits packing.Kk first: add it to --fit, "
                         "or use --method joint"])
    points = sum(e.times.size for e in found)
    if points <= len(fields):
        raise CaseError([f"{data[0]}: {points} data points cannot determine {len(fields)} fields"])
    rtol = max(item.case.numerics.rtol for item in loaded.values())
    result = Problem(tuple(found), chosen, difference_step(rtol))
    for item in first.values():  # the starting values must make valid cases
        simulation(item, result.changes(result.start))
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
    identified: bool = True
    why: str = ""  # why it is not identified
    combined: tuple[str, ...] = ()  # the fields it is nearly degenerate with

    @property
    def shown_unit(self) -> str:
        """' Pa*m^2', or nothing for a pure number."""
        return "" if self.unit == "1" else f" {self.unit}"


@dataclass
class FitResult:
    """The fitted fields, the model at the optimum (``model``, m^2, shape
    (M,), experiment after experiment), x (fit coordinates, shape (P,)),
    the number of model runs (solves), the warnings, the fields'
    correlation matrix (shape (P, P)) and the condition number of the
    Jacobian (:func:`porolines.intervals.condition_number`)."""

    problem: Problem
    method: str
    x: np.ndarray
    estimates: list[Estimate]
    model: np.ndarray
    model_runs: int
    warnings: list[str]
    correlations: np.ndarray
    condition: float
    check: dict | None = None  # the lack-of-fit test (:func:`lack_of_fit`)
    weakest: np.ndarray | None = None  # (P,): intervals.weakest_combination of the Jacobian

    @property
    def lack_of_fit(self) -> bool:
        """Whether the model fails to describe the data (:func:`lack_of_fit`)."""
        return bool(self.check and self.check["lack_of_fit"])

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


def given_noise(text: str, problem: Problem) -> float:
    """The noise of the data given as ``--noise`` (``text``, a quantity in
    units of the measured size, e.g. '3 mm^2'), in SI (m^2, m^3, ...);
    CaseError, naming the first data file, unless it is positive."""
    from .units import UNITS, parse

    measure, si_unit = problem.measure
    example = f"3 {display(si_unit, measure)[1]}"
    source = problem.experiments[0].data_path
    try:
        value = parse(text, si_unit, str(UNITS.Quantity(1, si_unit).dimensionality), example)
    except ValueError as exc:
        raise CaseError([f"{source}: --noise: {exc}"]) from None
    if not value > 0:
        raise CaseError([f"{source}: --noise '{text}': the noise must be positive"])
    return value


def run_limit(text: str, source: str) -> int:
    """``--max-runs`` (``text``): the most model runs per experiment a fit
    may make, a whole number of 1 or more; CaseError naming ``source``."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise CaseError([f"{source}: --max-runs '{text}': give a whole number of model runs, "
                         f"1 or more (default {leastsq.MAX_RUNS})"])
    return value


class NotDetermined(CaseError):
    """A fit none of whose fields the data determine (exit 2): every one is
    not identified by its own interval (:func:`identification`), not only
    for a correlation. ``result``: the fit (its values are no results)."""

    def __init__(self, problems: list[str], result: "FitResult"):
        super().__init__(problems)
        self.result = result


class FitProgress:
    """The progress line of a fit: ``line(runs, rms, limit)`` (rms in m^2),
    e.g. ``fit: 24 model runs, best rms 8.64 mm^2; at most 30 s left (limit
    200 runs)``. The time left is a bound: the wall time per run so far
    times the runs left to the limit (a fit that converges stops sooner)."""

    def __init__(self, problem: Problem, clock=None, name: str = "fit"):
        import time

        self.clock = clock or time.perf_counter
        self.start = self.clock()
        self.name = name  # what the line starts with
        measure, si_unit = problem.measure
        self.factor, self.unit = display(si_unit, measure)

    def line(self, runs: int, rms: float, limit: int) -> str:
        from .progress import wall_time

        text = (f"{self.name}: {runs} model run{'' if runs == 1 else 's'}, best rms "
                f"{rms * self.factor:.3g} {self.unit}")
        left = (self.clock() - self.start) / runs * max(limit - runs, 0) if runs else None
        if left is None:
            return text
        bound = "less than 1 s" if left < 1 else f"at most {wall_time(left)}"
        return f"{text}; {bound} left (limit {limit} runs)"


def preflight(problem: Problem) -> list[str]:
    """Warnings, before anything runs, of fields the data cannot constrain:
    K k without data during injection; every field with fewer points than
    fields + 2."""
    files = ", ".join(str(e.data_path) for e in problem.experiments)
    fields = [f.path for f in problem.fields]
    warnings = []
    if "packing.Kk" in fields and not problem.injecting.any():
        warnings.append(f"{files}: no data during injection: packing.Kk is not determined "
                        "(it sets the approach to steady state while injecting), expect it "
                        "not to be identified")
    points, p = problem.data.size, len(fields)
    if points < p + 2:
        warnings.append(f"{files}: {points} points for {p} fields (fewer than fields + 2 = "
                        f"{p + 2}): {', '.join(fields)} are barely determined, and neither the "
                        "noise nor the fit can be checked")
    return warnings


def fit(problem: Problem, method: str = "joint", intervals: str = "auto",
        executor: Executor | None = None, on_warning=None, noise: float | None = None,
        max_runs: int | None = None, on_progress=None) -> FitResult:
    """Fit the problem's fields to its data by ``method`` (joint or sequential);
    ``intervals``: 'auto' (linearised, profiled where the check finds them
    poor), 'linearised' or 'profile' (every field). ``executor`` runs the
    model (serial by default). ``on_warning`` (a function of one line), if
    given, gets each warning as soon as it is known (those of
    :func:`preflight` before the fit runs); all are in the result's warnings.
    ``noise`` (m^2, or m^3): the data's noise if known, else estimated from
    them. At most ``max_runs`` model runs per experiment for the fit (and
    ``intervals.PROFILE_RUNS`` for each profile end; ``max_runs`` defaults
    to ``leastsq.MAX_RUNS``): RunLimit beyond. ``on_progress`` (if given)
    gets (model runs, the smallest rms residual so far in m^2, the run
    limit) after each batch of the fit's own runs (the profile intervals'
    runs are told as each end is found, each model run where the ends are
    found in this process; the limit then counts the profiles' too).

    Fields the data do not determine are marked (:func:`identification`,
    :func:`mark_degenerate`) and warned of; when no field is determined by
    itself, NotDetermined (a CaseError: exit 2) after the other warnings."""
    early = preflight(problem)
    for line in early:
        if on_warning:
            on_warning(line)
    executor = executor or Executor()
    limit = (leastsq.MAX_RUNS if max_runs is None else max_runs) * len(problem.experiments)
    told = None
    if on_progress:
        scale = problem.area_scale / math.sqrt(problem.data.size)
        def told(runs, best, shown=limit):
            on_progress(runs, math.sqrt(best) * scale, shown)
    model = Model(problem, executor, limit, told)
    try:
        try:
            result = _fit(model, method, intervals)
        except Unchanged as exc:  # fields that change nothing from the start: set aside
            if method != "joint" or not np.array_equal(exc.x, problem.start):
                raise
            result = _without(model, exc.fields, intervals)
    except RunLimit as exc:  # one line: why the fit could not converge, if known
        raise RunLimit("; ".join([str(exc), *early])) from None
    result.warnings[:0] = early
    result.check = lack_of_fit(result, noise)
    late = [f"{e.path} is not identified by these data: {e.why}" for e in result.estimates
            if not e.identified]
    if late and len(late) == len(result.estimates):
        for line in result.warnings[len(early):]:
            if on_warning:
                on_warning(line)
        files = ", ".join(str(e.data_path) for e in problem.experiments)
        reasons = "; ".join(f"{e.path}: {e.why}" for e in result.estimates)
        raise NotDetermined([f"{files}: nothing is determined by these data: {reasons}; fit "
                             "fewer fields, or give data that constrain them; nothing written"],
                            result)
    result.estimates = mark_degenerate(result)
    late += degeneracy_warnings(result)
    if result.check["lack_of_fit"]:
        late.append(_lack_of_fit_line(result))
    for line in result.warnings[len(early):] + late:
        if on_warning:
            on_warning(line)
    result.warnings += late
    return result


def _fit(model: Model, method: str, intervals: str) -> FitResult:
    problem = model.problem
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
    cov = (cov + cov.T) / 2  # symmetric to the last bit (L L^T is so only to round-off)
    t = quantile(dof)
    ends = linearised(x, cov, t)
    kinds = ["linearised"] * p
    # a field whose linearised interval spans a factor DECADE^2 (or runs FAR
    # from its start) is not identified, whatever a profile would say: no
    # profile then, whose runs far out are slow and many (issue 25)
    hopeless = [_hopeless(f, x[k], ends[k]) for k, f in enumerate(problem.fields)]
    # nor for a field nearly degenerate with another (mark_degenerate): its
    # profile follows a curved ridge, in many runs, to an interval that says
    # nothing of the field alone (issue 25's four points in relaxation: 414)
    r = correlations(cov)
    ridge = {k for k in range(p) for j in range(p) if j != k and abs(r[k, j]) > DEGENERATE}
    notes = {}
    if method == "joint" and intervals != "linearised" and not any(hopeless):
        ends, kinds, notes = _profiled(model, x, cov, t, s2, intervals == "profile", ends, kinds,
                                       ridge)
    estimates = [identification(_estimate(f, x[k], cov[k, k], ends[k], kinds[k]), f,
                                notes.get(k, ()))
                 for k, f in enumerate(problem.fields)]
    fitted = model.areas([x])[0]
    warnings += _approach_warnings(problem, x, fitted) + _early_warnings(problem)
    return FitResult(problem, method, x, estimates, fitted, model.runs, warnings,
                     r, condition_number(jac), weakest=weakest_combination(jac))


def _without(model: Model, flat: list[int], intervals: str) -> FitResult:
    """The joint fit of the problem's fields but ``flat`` (indices), which
    change none of the model's areas at the start: those are held there
    (the case's value) and reported not identified, their interval the
    field's bounds, their correlations NaN. The result's problem is that of
    the fields fitted; its estimates, correlations and weakest combination
    are of every field, in their order."""
    problem = model.problem
    fields = problem.fields
    kept = [k for k in range(len(fields)) if k not in flat]
    held = [Estimate(f.path, f.unit, f.start, math.inf, (f.lower, f.upper), "none", False,
                     "the model's areas at the measured times do not change with it")
            for f in (fields[k] for k in flat)]
    if not kept:
        return FitResult(problem, "joint", problem.start, held, model.areas([problem.start])[0],
                         model.runs, [], np.full((len(fields),) * 2, np.nan), math.inf)
    reduced = Problem(problem.experiments, tuple(fields[k] for k in kept), problem.step)
    sub = model.continuing(reduced)
    result = _fit(sub, "joint", intervals)
    every = len(fields)
    matrix = np.full((every, every), np.nan)
    matrix[np.ix_(kept, kept)] = result.correlations
    weakest = None
    if result.weakest is not None:
        weakest = np.zeros(every)
        weakest[kept] = result.weakest
    estimates = dict(zip(kept, result.estimates)) | dict(zip(flat, held))
    result.estimates = [estimates[k] for k in range(every)]
    result.correlations, result.weakest = matrix, weakest
    return result


def _hopeless(field, x: float, ends) -> bool:
    """Whether the linearised interval ``ends`` (in x) of a field spans more
    than a factor DECADE^2 (a field fitted as itself: DECADE^2 times its
    size), is not finite, or x lies a factor FAR or more from the start."""
    low, high = ends
    if not (math.isfinite(low) and math.isfinite(high)):
        return True
    if field.log:
        start = field.to_x(field.start)
        return high - low > 2 * math.log(DECADE) or abs(x - start) >= math.log(FAR)
    size = max(abs(x), abs(field.start), 1e-300)
    return high - low > DECADE**2 * size or abs(x - field.start) >= FAR * size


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


def _profiled(model, x, cov, t, s2, every, ends, kinds, skip=()):
    """The intervals with those of poorly linearised fields (or of every
    field but those ``skip``) replaced by profile-likelihood ones: (ends,
    kinds, why: {field index: [why its profile did not close]}). The
    progress (``model.on_progress``) is told as each end is found (and at
    each model run, where the ends are found in this process), with a
    limit of the runs so far and PROFILE_RUNS per experiment for each end."""
    rss_min = float(model.rss([x])[0])
    if every:
        poor = [True] * x.size
    else:
        rises = model.rss(check_points(x, cov, t)) - rss_min
        resolved = t * np.sqrt(np.diag(cov)) > model.problem.step * model.problem.scales
        poor = nonlinear(rises, t**2 * s2, resolved)
    jobs = [(model.problem, x, cov, k, side, rss_min, t, s2)
            for k in range(x.size) if poor[k] and k not in skip for side in (-1, 1)]
    from . import intervals as module  # its PROFILE_RUNS as profile_job will find it

    limit = model.runs + len(jobs) * module.PROFILE_RUNS * len(model.problem.experiments)
    tell = model.on_progress or (lambda runs, best, shown: None)

    def each(_, found):
        model.runs += found[1]
        tell(model.runs, model.best, limit)

    executor = model.executor
    if executor.scheduler is None and executor.workers <= 1:  # here: each run told
        done = []
        for job in jobs:
            runs = model.runs
            done.append(profile_job(job, lambda n, _, runs=runs: tell(runs + n, model.best,
                                                                      limit)))
            each(None, done[-1])
            if executor.stopped():  # as Executor.map checks after each job
                raise KeyboardInterrupt
    else:
        done = executor.map(profile_job, jobs, each=each)
    ends, kinds, why = list(ends), list(kinds), {}
    for (_, _, _, k, side, *_), (end, _, message) in zip(jobs, done):
        low, high = ends[k]
        ends[k] = (end, high) if side < 0 else (low, end)
        kinds[k] = "profile"
        if message:
            why.setdefault(k, []).append(message)
    return ends, kinds, why


def _estimate(field, x, variance, ends, kind) -> Estimate:
    """A field's estimate from x, its variance in x and its interval in x."""
    value = field.from_x(float(x))
    slope = value if field.log else 1.0  # d value / d x
    low, high = (min(max(_value(field, e), field.lower), field.upper) for e in ends)
    return Estimate(field.path, field.unit, value, abs(slope) * float(np.sqrt(variance)),
                    (low, high), kind)


def _value(field, x: float) -> float:
    """The field's value at x, inf beyond the largest number (an interval's end)."""
    try:
        return field.from_x(float(x))
    except FieldOverflow:
        return math.inf if not x < 0 else -math.inf


def identification(estimate: Estimate, field, profile=()) -> Estimate:
    """The estimate, marked not identified (with why) when its interval is
    not finite, spans more than a factor DECADE (for a field fitted as
    itself: is wider than DECADE times its size), ends at a bound of the
    field, or when the value or an end lies a factor FAR or more from the
    start (for a field fitted as itself: FAR times its size away).
    ``profile``: why an end of its profile interval was not found, said
    instead of 'unbounded'."""
    low, high = estimate.interval
    value, start = estimate.value, field.start
    unit = estimate.shown_unit
    reasons = list(profile)
    if not (math.isfinite(low) and math.isfinite(high) and math.isfinite(estimate.standard_error)):
        if not reasons:
            reasons.append("its 95 % interval is unbounded")
    elif field.log and (low <= 0 or high / low > DECADE):
        reasons.append(f"its 95 % interval {low:.3g} to {high:.3g}{unit} spans more than a "
                       f"factor {DECADE:g}")
    elif not field.log and high - low > DECADE * max(abs(value), abs(start), 1e-300):
        reasons.append(f"its 95 % interval {low:.3g} to {high:.3g}{unit} is more than "
                       f"{DECADE:g} times as wide as its value")
    bounds = [b for b in (field.lower, field.upper) if math.isfinite(b) and b != 0]
    touched = [b for b in bounds if any(abs(e - b) <= 1e-6 * max(abs(b), 1e-300)
                                        for e in (low, high, value))]
    if touched:
        reasons.append(f"it runs to its bound {touched[0]:g}{unit}")
    if field.log and start > 0 and value > 0:
        factor = max(value / start, start / value)
        if factor >= FAR:
            reasons.append(f"it ran to {value:.3g}{unit}, {factor:.3g} times "
                           f"{'above' if value > start else 'below'} its start {start:.3g}")
    elif not field.log and abs(value - start) >= FAR * max(abs(start), 1e-300):
        reasons.append(f"it ran to {value:.3g}{unit}, far from its start {start:.3g}")
    if not reasons:
        return estimate
    return Estimate(estimate.path, estimate.unit, value, estimate.standard_error,
                    estimate.interval, estimate.interval_method, False, "; ".join(reasons))


def lack_of_fit(result: FitResult, noise: float | None = None) -> dict:
    """Whether the fit explains its data: the rms residual over the noise
    (``noise``, or estimated from the data by NOISE_ESTIMATOR), and the lag-1
    autocorrelation r1 of the residuals (over successive points of each
    experiment). Lack of fit when the rms exceeds RMS_RATIO times the noise,
    or r1 exceeds both LAG1_LIMIT and 3 / sqrt(n) (n pairs); untested (no
    lack of fit) under CHECK_POINTS points. A dict of these numbers (the
    noise and rms in the display unit of the areas)."""
    measure, si_unit = result.problem.measure
    factor, unit = display(si_unit, measure)
    estimated, _ = noise_level(result.problem.experiments)
    sigma = noise if noise is not None else estimated
    pieces = result.split(result.residuals)
    pairs = sum(max(r.size - 1, 0) for r in pieces)
    across = sum(float(np.sum(r[1:] * r[:-1])) for r in pieces)
    squares = float(np.sum(result.residuals**2))
    r1 = across / squares if squares > 0 and pairs else None
    ratio = result.rms / sigma if sigma else None
    tested = result.problem.data.size >= CHECK_POINTS
    too_large = bool(tested and ratio is not None and ratio > RMS_RATIO)
    structured = bool(tested and r1 is not None and r1 > max(LAG1_LIMIT, 3 / math.sqrt(pairs)))
    return {"lack_of_fit": too_large or structured, "tested": tested,
            "rms": result.rms * factor, "noise": None if sigma is None else sigma * factor,
            "units": unit, "noise_estimator": "given" if noise is not None else NOISE_ESTIMATOR,
            "rms_over_noise": ratio, "rms_over_noise_limit": RMS_RATIO,
            "lag1_autocorrelation": r1, "lag1_limit": max(LAG1_LIMIT, 3 / math.sqrt(max(pairs, 1))),
            "rms_too_large": too_large, "residuals_structured": structured}


def degenerate_pairs(result: FitResult) -> list[tuple[str, str, float]]:
    """The pairs of fields (path, path, correlation) whose correlation
    exceeds DEGENERATE in size, the strongest first."""
    fields = [e.path for e in result.estimates]
    pairs = [(fields[i], fields[j], float(result.correlations[i, j]))
             for i in range(len(fields)) for j in range(i + 1, len(fields))
             if abs(result.correlations[i, j]) > DEGENERATE]
    return sorted(pairs, key=lambda pair: -abs(pair[2]))


def mark_degenerate(result: FitResult) -> list[Estimate]:
    """The estimates, each field of a nearly degenerate pair
    (:func:`degenerate_pairs`) marked not identified, with the fields it is
    degenerate with (``combined``) and why: its value and interval alone
    are not to be trusted."""
    partners: dict[str, list[tuple[str, float]]] = {}
    for a, b, r in degenerate_pairs(result):
        partners.setdefault(a, []).append((b, r))
        partners.setdefault(b, []).append((a, r))
    marked = []
    for e in result.estimates:
        if e.path not in partners:
            marked.append(e)
            continue
        why = [e.why] if e.why else []
        why += [f"its correlation with {other} is {r:.4g}, beyond +-{DEGENERATE:g}: these data "
                "determine a combination of the two, not each" for other, r in partners[e.path]]
        marked.append(dataclasses.replace(e, identified=False, why="; ".join(why),
                                          combined=tuple(other for other, _ in partners[e.path])))
    return marked


def degeneracy_warnings(result: FitResult) -> list[str]:
    """One warning per nearly degenerate pair of fields (:func:`degenerate_pairs`);
    with none, one if the condition number exceeds CONDITION_LIMIT, naming
    the weakest combination (:func:`weakest_line`)."""
    pairs = degenerate_pairs(result)
    lines = [f"{a} and {b} are nearly degenerate: their correlation is {r:.4g} (beyond "
             f"+-{DEGENERATE:g}; condition number {result.condition:.3g}): these data determine a "
             f"combination of the two, not each: neither is identified, their values and "
             f"intervals are not to be trusted; hold one, or give data that tell them apart"
             for a, b, r in pairs]
    if not pairs and result.condition > CONDITION_LIMIT and result.weakest is not None:
        lines.append(weakest_line(result))
    return lines


def weakest_line(result: FitResult) -> str:
    """The warning of a condition number beyond CONDITION_LIMIT: the
    combination of fields the data determine least (the Jacobian's weakest
    direction, its components in units of each field's effect on the
    residuals; fields of share PARTICIPATES or more named)."""
    paths = [e.path for e in result.estimates]
    parts = [(v, paths[k]) for k, v in enumerate(result.weakest) if abs(v) >= PARTICIPATES]
    combination = " ".join(f"{'-' if v < 0 else '+'} {abs(v):.2f} {path}" for v, path in parts)
    combination = combination.removeprefix("+ ")
    names = ", ".join(path for _, path in parts)
    return (f"the condition number {result.condition:.3g} exceeds {CONDITION_LIMIT:.3g} (that of "
            f"two fields correlated at {DEGENERATE:g}): these data hardly determine the "
            f"combination {combination} (each field in units of its effect on the areas): "
            f"{names} are poorly told apart, their intervals wide for it; hold one, or give "
            "data that tell them apart")


def identifiability_line(result: FitResult) -> str:
    """The correlation of each pair of fields and the condition number, one line."""
    fields = [e.path for e in result.estimates]
    pairs = [f"{fields[i]} with {fields[j]} {result.correlations[i, j]:.4g}"
             for i in range(len(fields)) for j in range(i + 1, len(fields))
             if np.isfinite(result.correlations[i, j])]  # not of a field held (_without)
    text = f"correlations: {', '.join(pairs)}; " if pairs else ""
    return text + (f"condition number {result.condition:.3g} (of the Jacobian, columns scaled "
                   "to unit length)")


def _lack_of_fit_line(result: FitResult) -> str:
    c = result.check
    source = "given" if c["noise_estimator"] == "given" else "estimated from the data"
    parts = []
    if c["rms_over_noise"] is not None:
        parts.append(f"the rms residual, {c['rms']:.3g} {c['units']}, is {c['rms_over_noise']:.2g} "
                     f"times the noise {source}, {c['noise']:.3g} {c['units']} (limit {RMS_RATIO:g})")
    if c["lag1_autocorrelation"] is not None:
        parts.append(f"the residuals' lag-1 autocorrelation is {c['lag1_autocorrelation']:.2f} "
                     f"(limit {c['lag1_limit']:.2f})")
    return ("lack of fit: the model does not describe these data: " + ", and ".join(parts) +
            "; its values and intervals are not to be trusted")


def _approach_warnings(problem: Problem, x, fitted: np.ndarray) -> list[str]:
    """One warning per experiment whose injections all end more than
    APPROACH of the opening short of the fitted model's steady area."""
    warnings, start = [], 0
    for item in problem.experiments:
        areas = fitted[start:start + item.times.size]
        start += item.times.size
        if not item.injecting.any():  # no data while injecting: preflight says so
            continue
        shortfall = _shortfall(item, problem.changes(x), areas)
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
        case = parsed(item)
        count = early_points(item, case)
        if count:
            step = case.numerics.output_interval
            warnings.append(f"{item.data_path}: {count} times lie between the model's outputs "
                            f"within {EARLY_OUTPUTS} output intervals ({step:g} s) of a phase's "
                            "start, where the model's area is interpolated to only about 1e-2 "
                            "to 1e-4; a smaller numerics.output_interval resolves them")
    return warnings


def _shortfall(item: Experiment, changes, areas: np.ndarray) -> float | None:
    """The smallest (steady area - model area at the last measured time of an
    injection phase) / (steady area - port area) over the experiment's
    injection phases; None without injection data or steady state (or
    for a piston's data: its position and load approach no steady size)."""
    if item.measure in PISTON_MEASURES:
        return None
    sim = simulation(item, changes)
    ends, _ = phase_starts(sim.case)
    best = None
    for k, phase in enumerate(sim.parameters.phases):
        inside = np.flatnonzero((item.times >= ends[k]) & (item.times <= ends[k + 1]))
        if phase.rate <= 0 or inside.size == 0:
            continue
        try:
            steady = sim.scales.from_model(item.measure,
                                           sim.steady_held(phase.control, phase.rate).size)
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
    warnings; per parameter whether it is identified (and why not); and
    lack_of_fit (true or false) with the numbers of its test, fit_check
    (:func:`lack_of_fit`); correlations ({"fields", "matrix"}, None where
    a variance is not finite) and condition_number (None if infinite)."""
    measure, si_unit = result.problem.measure
    factor, unit = display(si_unit, measure)
    finite = lambda v: float(v) if np.isfinite(v) else None  # noqa: E731
    matrix = [[finite(v) for v in row] for row in result.correlations]
    return {"parameters": [{"field": e.path, "units": e.unit, "value": e.value,
                            "standard_error": finite(e.standard_error),
                            "interval_95": [finite(e.interval[0]), finite(e.interval[1])],
                            "interval": e.interval_method, "identified": e.identified,
                            "not_identified_because": e.why or None,
                            "degenerate_with": list(e.combined),
                            "interval_trusted": e.identified and not result.lack_of_fit}
                           for e in result.estimates],
            "rms": result.rms * factor, "rms_units": unit, "model_runs": result.model_runs,
            "method": result.method, "points": int(result.problem.data.size),
            "warnings": result.warnings, "lack_of_fit": result.lack_of_fit,
            "fit_check": result.check,
            "correlations": {"fields": [e.path for e in result.estimates], "matrix": matrix},
            "condition_number": finite(result.condition), "condition_limit": CONDITION_LIMIT,
            "weakest_combination": None if result.weakest is None else
            dict(zip((e.path for e in result.estimates), map(float, result.weakest)))}


def summary_lines(result: FitResult) -> list[str]:
    """One line per fitted field: value +- standard error, 95 % interval; a
    field not identified says so and why first, then where the fit left
    it, not to be trusted."""
    return [f"{e.path} = {e.value:.6g} +- {e.standard_error:.2g}{e.shown_unit} (95 %: "
            f"{e.interval[0]:.5g} to {e.interval[1]:.5g}, {e.interval_method})" if e.identified
            else f"{e.path}: not identified by these data ({e.why}); left at {e.value:.6g}"
            f"{e.shown_unit} (95 %: {e.interval[0]:.5g} to {e.interval[1]:.5g}, "
            f"{e.interval_method}), not to be trusted"
            for e in result.estimates]


def fitted_case_text(result: FitResult, case: Path) -> str:
    """The case file ``case`` (with the fit's overrides) as YAML, with the
    fitted values, and the values and intervals in its header comment."""
    import yaml

    item = next(e for e in result.problem.experiments if e.case_path == Path(case))
    data = read_yaml(parsed(item).as_yaml())
    for setting in result.settings():
        key, _, value = setting.partition("=")
        set_field(data, key, value, str(case))
    measure, si_unit = result.problem.measure
    factor, unit = display(si_unit, measure)
    files = ", ".join(str(e.data_path) for e in result.problem.experiments)
    header = [f"# fitted by porolines {__version__} ({result.method}) to {files}: "
              f"rms residual {result.rms * factor:.3g} {unit} over {result.problem.data.size} "
              "points", "# value +- standard error (95 % interval):"]
    header += [f"#   {line}" for line in summary_lines(result)]
    header.append(f"# {identifiability_line(result)}")
    return "\n".join(header) + "\n" + yaml.safe_dump(data, sort_keys=False)
