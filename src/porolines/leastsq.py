"""Least squares on case fields: the model's residuals against measured
areas, their finite-difference Jacobian, and scipy's ``least_squares`` on
them.

The parameters are the fitted fields in their fit coordinates x
(:class:`porolines.fields.FitField`: log of a positive field, else the
value). A residual is (model area - measured area) / the largest measured
area, over every point of every experiment, in order. The runs of one
Jacobian (and those of any batch of parameter vectors) go out together
through :class:`porolines.executor.Executor`, so they run in parallel;
porolines' solves are deterministic, so a parameter vector is run once.

Forward differences in x with step ``step`` times the field's scale: the
solver's error sets the noise of a difference quotient, so the step grows
with the cases' rtol (:func:`difference_step`).
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .errors import PorolinesError
from .executor import Executor
from .experiments import MEASURES, Experiment, model_areas
from .fields import FitField

# scipy.optimize.least_squares tolerances: tight enough that a fit to
# noise-free data stops at the solver's noise floor (tests/test_fit.py)
XTOL, FTOL, GTOL = 1e-10, 1e-12, 1e-12
MAX_EVALUATIONS = 60  # residual evaluations of one least-squares fit (each Jacobian: P runs more)
# model runs (solves) per experiment of a whole fit,
# but for its profile intervals (intervals.PROFILE_RUNS for each end): a
# well-posed fit of two or three fields to one q16 cycle takes 28 to 37 (a
# profile end 25 to 55 more); the ill-posed ones of issue 25 took 639 and 805
# in all before they stopped. A fit that would exceed it stops (RunLimit).
MAX_RUNS = 200


class RunLimit(PorolinesError):
    """A fit reached its limit of model runs."""


class Unchanged(PorolinesError):
    """The model's areas do not change with some fields at x: ``fields``
    (their indices), ``x`` (shape (P,))."""

    def __init__(self, message: str, fields: list[int], x: np.ndarray):
        super().__init__(message)
        self.fields, self.x = fields, x


def difference_step(rtol: float) -> float:
    """The forward-difference step in x for a solver tolerance ``rtol``:
    about the square root of the relative noise of a model area (taken as
    rtol / 100), between 1e-5 and 1e-2. At rtol 1e-6 it is 1e-4, where the
    difference quotients agree with central differences at rtol 1e-10 to
    5e-5 (K k, eta k, unloading; measured for the hysteretic law at N = 200;
    tests/test_fit.py asserts 2e-4)."""
    return float(np.clip(math.sqrt(rtol / 100), 1e-5, 1e-2))


@dataclass(frozen=True)
class Problem:
    """The experiments to fit and the fields to fit; ``step`` is the
    difference step (:func:`difference_step` of the loosest rtol)."""

    experiments: tuple[Experiment, ...]
    fields: tuple[FitField, ...]
    step: float

    @property
    def data(self) -> np.ndarray:
        """Every measured area (m^2; or volume, m^3), experiment after
        experiment, shape (M,)."""
        return np.concatenate([e.areas for e in self.experiments])

    @property
    def measure(self) -> tuple[str, str]:
        """What the data give of the cavity ("area" or "volume"; the same
        in every experiment) and its SI unit (m^2, m^3)."""
        measure = self.experiments[0].measure
        return measure, MEASURES[measure]

    @property
    def injecting(self) -> np.ndarray:
        """(M,) bool: the points measured during an injection."""
        return np.concatenate([e.injecting for e in self.experiments])

    @property
    def area_scale(self) -> float:
        """The unit of the residuals: the largest measured area (m^2)."""
        return float(np.max(np.abs(self.data)))

    @property
    def start(self) -> np.ndarray:
        """The fields' starting values in x, shape (P,)."""
        return np.array([f.to_x(f.start) for f in self.fields])

    @property
    def scales(self) -> np.ndarray:
        return np.array([f.scale for f in self.fields])

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = zip(*(f.x_bounds() for f in self.fields))
        return np.array(lo), np.array(hi)

    def values(self, x) -> list[float]:
        """The fields' values (SI) at x."""
        return [f.from_x(float(v)) for f, v in zip(self.fields, x)]

    def settings(self, x) -> list[str]:
        """The ``--set`` texts that give the fields their values at x."""
        return [f.override(v) for f, v in zip(self.fields, self.values(x))]

    def changes(self, x) -> list[tuple[FitField, float]]:
        """(field, value SI) at x, as :func:`porolines.experiments.varied` sets them."""
        return list(zip(self.fields, self.values(x)))


def _run(job):
    """One model run in a worker: the areas of an experiment, or a message."""
    return model_areas(*job)


class Model:
    """The model's areas for parameter vectors x (shape (P,)), every
    experiment's run through ``executor``; ``runs`` counts the solves,
    ``best`` is the smallest sum of squared residuals met so far.
    ``on_progress`` (if given) is called with (runs, best) after each batch."""

    def __init__(self, problem: Problem, executor: Executor | None = None,
                 limit: int | None = None, on_progress=None):
        self.problem, self.executor = problem, executor or Executor()
        self.runs = 0
        self.best, self.on_progress = math.inf, on_progress
        self.limit = limit  # the most runs it may make (RunLimit beyond); None: no limit
        self._own = 0
        self._cache: dict[tuple, np.ndarray] = {}
        self.failure: str | None = None  # the last solver message

    def continuing(self, problem: Problem) -> "Model":
        """A model of ``problem`` (the same experiments, other fields) on
        this one's executor, limit and progress, whose runs so far count
        this one's runs."""
        model = Model(problem, self.executor, self.limit, self.on_progress)
        model.runs, model._own = self.runs, self._own
        return model

    def areas(self, xs: list[np.ndarray]) -> list[np.ndarray]:
        """The model areas (m^2, shape (M,); NaN where a run failed) at each x."""
        todo = list(dict.fromkeys(tuple(map(float, x)) for x in xs if self._key(x) not in self._cache))
        experiments = self.problem.experiments
        jobs = [(e, self.problem.changes(x)) for x in todo for e in experiments]
        if jobs and self.limit is not None and self._own + len(jobs) > self.limit:
            raise RunLimit(f"the fit stopped at its limit of {self.limit} model runs without "
                           f"converging (last at {self._describe(np.array(todo[0]))}): these data "
                           "do not determine the fields well; fit fewer fields, or give data "
                           "that constrain them")
        done = self.executor.map(_run, jobs)
        self.runs += len(jobs)
        self._own += len(jobs)  # runs may also count others' (a profile's, in workers)
        for k, x in enumerate(todo):
            parts = done[k * len(experiments):(k + 1) * len(experiments)]
            for part in parts:
                if isinstance(part, str):
                    self.failure = part
            self._cache[x] = np.concatenate([np.full(e.times.size, np.nan) if isinstance(p, str)
                                             else p for e, p in zip(experiments, parts)])
            self.best = min(self.best, self._rss(self._cache[x]))
        if jobs and self.on_progress:
            self.on_progress(self.runs, self.best)
        return [self._cache[self._key(x)] for x in xs]

    @staticmethod
    def _key(x) -> tuple:
        return tuple(map(float, x))

    def residuals(self, x) -> np.ndarray:
        """(model - data) / area_scale at x, shape (M,)."""
        return (self.areas([x])[0] - self.problem.data) / self.problem.area_scale

    def rss(self, xs: list[np.ndarray]) -> np.ndarray:
        """The sum of squared residuals at each x (inf where a run failed)."""
        return np.array([self._rss(a) for a in self.areas(xs)])

    def _rss(self, areas: np.ndarray) -> float:
        """The sum of squared residuals of model ``areas`` (M,), inf if a run failed."""
        total = float(np.sum(((areas - self.problem.data) / self.problem.area_scale) ** 2))
        return total if math.isfinite(total) else math.inf

    def jacobian(self, x, free) -> np.ndarray:
        """d residuals / d x for the fields ``free`` (indices), shape
        (M, len(free)), by forward differences (backward at an upper bound);
        PorolinesError if a run fails, Unchanged if a field changes nothing."""
        x = np.asarray(x, float)
        _, hi = self.problem.bounds
        steps = [self.problem.step * self.problem.scales[j] for j in free]
        steps = [-h if x[j] + h > hi[j] else h for j, h in zip(free, steps)]
        moved = [x + h * np.eye(x.size)[j] for j, h in zip(free, steps)]
        base, *shifted = self.areas([x, *moved])
        jac = np.column_stack([(m - base) / h for m, h in zip(shifted, steps)])
        jac /= self.problem.area_scale
        if not np.all(np.isfinite(jac)):
            raise PorolinesError(f"a model run failed next to {self._describe(x)}: "
                                 f"{self.failure or 'no model area at some measured times'}")
        flat = [j for column, j in zip(jac.T, free) if not np.any(column)]
        if flat:
            raise Unchanged(f"the model's areas at the measured times do not change with "
                            f"{self.problem.fields[flat[0]].path}: these data cannot determine it",
                            flat, x)
        return jac

    def _describe(self, x) -> str:
        return ", ".join(f"{f.path} = {v:.4g}" for f, v in zip(self.problem.fields,
                                                              self.problem.values(x)))


def minimise(model: Model, x0: np.ndarray, free, rows=None):
    """The least-squares fit of the fields ``free`` (indices) over the
    residuals ``rows`` (a mask of shape (M,), all by default), the other
    fields held at x0: (x at the optimum, shape (P,), scipy's result)."""
    x0 = np.asarray(x0, float)
    free = list(free)
    rows = slice(None) if rows is None else rows

    def full(z):
        x = x0.copy()
        x[free] = z
        return x

    first = model.residuals(x0)[rows]
    if not np.all(np.isfinite(first)):
        raise PorolinesError(f"the model run at the start ({model._describe(x0)}) failed: "
                             f"{model.failure}")
    lo, hi = model.problem.bounds
    result = least_squares(lambda z: model.residuals(full(z))[rows], x0[free],
                           jac=lambda z: model.jacobian(full(z), free)[rows],
                           bounds=(lo[free], hi[free]), x_scale=model.problem.scales[free],
                           method="trf", xtol=XTOL, ftol=FTOL, gtol=GTOL,
                           max_nfev=MAX_EVALUATIONS)
    return full(result.x), result
