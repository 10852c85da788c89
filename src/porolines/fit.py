"""Fitting K k and eta k to a measured cavity area against time.

As the paper did (Appendix B): K k to the steady cavity area (here the
largest measured area), then eta k to the dynamics by least squares; or
both jointly by least squares (scipy.optimize.least_squares, in log K k and
log eta k). Standard errors come from the Jacobian at the optimum,
cov = s^2 (J^T J)^-1 with s^2 the residual variance.

Data files are CSV with a header naming the columns and their units, for
example ``time [s], area [mm^2]``.
"""

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, least_squares

import porolines

from .casefile import CaseError, load_case
from .errors import PorolinesError, SteadyStateError
from .executor import Executor
from .scales import DISPLAY
from .units import UNITS


def read_data(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and areas (m^2) from a CSV file; CaseError if malformed."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:  # -sig: Excel's byte-order mark
            rows = [row for row in csv.reader(f) if row and any(c.strip() for c in row)]
    except (OSError, UnicodeDecodeError) as exc:
        raise CaseError([f"{path}: cannot read the data ({exc})"]) from None
    if len(rows) < 4:
        raise CaseError([f"{path}: expected a header row and at least 3 data rows"])
    columns = {}
    for k, name in enumerate(rows[0]):
        label, _, unit = name.strip().partition("[")
        columns[label.strip().lower()] = (k, unit.rstrip("] ").strip() or "1")
    missing = [c for c in ("time", "area") if c not in columns]
    if missing:
        raise CaseError([f"{path}: missing column(s) {', '.join(missing)} "
                         f"(header: {', '.join(rows[0])}; expected e.g. 'time [s], area [mm^2]')"])
    values = {}
    for name, target in (("time", "s"), ("area", "m^2")):
        k, unit = columns[name]
        try:
            factor = UNITS.Quantity(1, unit).to(target).magnitude
        except Exception:
            raise CaseError([f"{path}: column '{name}': unit '{unit}' is not a {target} unit"]) from None
        try:
            values[name] = np.array([float(row[k]) for row in rows[1:]]) * factor
        except (ValueError, IndexError):
            bad = next(i for i, row in enumerate(rows[1:], 2) if not _number(row, k))
            raise CaseError([f"{path}: line {bad}: '{name}' is not a number"]) from None
    t, area = values["time"], values["area"]
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(area)):
        raise CaseError([f"{path}: times and areas must be finite numbers"])
    if np.any(np.diff(t) <= 0):
        line = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 3
        raise CaseError([f"{path}: line {line}: times must increase"])
    return t, area


def _number(row, k) -> bool:
    try:
        float(row[k])
        return True
    except (ValueError, IndexError):
        return False


@dataclass
class FitResult:
    Kk: float  # Pa m^2
    etak: float  # Pa s m^2
    Kk_error: float  # standard errors
    etak_error: float
    times: np.ndarray  # s
    data: np.ndarray  # m^2
    model: np.ndarray  # m^2, at the data times
    method: str

    @property
    def residuals(self) -> np.ndarray:
        return self.data - self.model


def _case_with(path, overrides, Kk, etak):
    return load_case(path, [*overrides, f"packing.Kk={float(Kk)!r} Pa*m^2",
                            f"packing.etak={float(etak)!r} Pa*s*m^2"])


def model_area(path, overrides, Kk, etak, times) -> np.ndarray:
    """The case's cavity area (m^2) at ``times`` (s) for K k and eta k."""
    sol = porolines.solve(_case_with(path, overrides, Kk, etak))
    keep = sol.distinct
    return np.interp(times, sol["time"][keep], sol["cavity area"][keep])


class _Residuals:
    """Residuals and their forward-difference Jacobian in log parameters;
    the perturbed runs of a Jacobian go out together through ``executor``
    (:class:`porolines.executor.Executor`), so they run in parallel."""

    def __init__(self, path, overrides, times, areas, executor, fixed_kk=None, step=1e-4):
        self.args = path, overrides, times
        self.areas, self.executor, self.fixed_kk, self.step = areas, executor, fixed_kk, step
        self._cache = {}

    def _parameters(self, q):
        values = np.exp(q)
        return (self.fixed_kk, values[0]) if self.fixed_kk is not None else tuple(values)

    def _models(self, qs):
        todo = [q for q in qs if tuple(q) not in self._cache]
        jobs = [(*self.args[:2], *self._parameters(q), self.args[2]) for q in todo]
        for q, model in zip(todo, self.executor.map(_model_job, jobs)):
            self._cache[tuple(q)] = model
        return [self._cache[tuple(q)] for q in qs]

    def __call__(self, q):
        return self._models([np.asarray(q)])[0] - self.areas

    def jacobian(self, q):
        q = np.asarray(q)
        shifted = [q + self.step * np.eye(q.size)[k] for k in range(q.size)]
        base, *moved = self._models([q, *shifted])
        return np.column_stack([(m - base) / self.step for m in moved])


def _model_job(job):
    return model_area(*job)


def _errors(result, log_params):
    """Standard errors of exp(log_params) from a least_squares result."""
    m, p = result.fun.size, result.x.size
    s2 = 2 * result.cost / max(m - p, 1)
    cov = s2 * np.linalg.pinv(result.jac.T @ result.jac)
    return np.exp(log_params) * np.sqrt(np.diag(cov))


def fit(path, overrides, times, areas, method: str = "sequential", executor=None) -> FitResult:
    """Fit K k and eta k of the case at ``path`` to (times, areas).

    ``executor`` (:class:`porolines.executor.Executor`, serial by default)
    runs the model evaluations, possibly in parallel."""
    executor = executor or Executor()
    case = load_case(path, overrides)
    if not case.physical or case.packing.Kk is None:
        raise CaseError([f"{path}: fitting needs a physical case with packing.Kk and packing.etak"])
    params = case.parameters()
    end = sum(p.duration for p in params.phases) * params.scales.time  # s
    if times[-1] > end * (1 + 1e-9):
        raise CaseError([f"{path}: the data run to t = {times[-1]:.4g} s but the schedule ends at "
                         f"{end:.4g} s; shorten the data or lengthen the schedule"])
    Kk0, etak0 = case.packing.Kk, case.packing.viscosity_permeability or 1e-3
    if method == "sequential":
        target = float(np.max(areas))

        def steady_mismatch(log_kk):
            c = _case_with(path, overrides, math.exp(log_kk), etak0)
            try:
                return porolines.steady_states(c)[0].cavity_area * c.cell.outer_radius**2 - target
            except SteadyStateError:  # K k so small that the cavity reaches the rim
                return 1.0

        low, high = math.log(Kk0) - 5, math.log(Kk0) + 5
        if steady_mismatch(low) * steady_mismatch(high) > 0:
            raise PorolinesError(
                f"{path}: no K k within e^5 of the case's {Kk0:.3g} Pa m^2 gives a steady cavity "
                f"of the largest measured area, {target * DISPLAY['m^2'][0]:.4g} mm^2 (are the data's area units "
                "right? is the area above the port's?)")
        log_kk = brentq(steady_mismatch, low, high, xtol=1e-10)
        Kk = math.exp(log_kk)
        residuals = _Residuals(path, overrides, times, areas, executor, fixed_kk=Kk)
        res = least_squares(residuals, [math.log(etak0)], jac=residuals.jacobian)
        etak = math.exp(res.x[0])
        (etak_err,) = _errors(res, res.x)
        # K k's error from the noise on the plateau: sigma / |d A_ss / d K k|
        sigma = math.sqrt(2 * res.cost / max(res.fun.size - 1, 1))
        h = 1e-4
        slope = (steady_mismatch(log_kk + h) - steady_mismatch(log_kk - h)) / (2 * h * Kk)
        Kk_err = sigma / abs(slope)
    elif method == "joint":
        residuals = _Residuals(path, overrides, times, areas, executor)
        res = least_squares(residuals, np.log([Kk0, etak0]), jac=residuals.jacobian)
        Kk, etak = np.exp(res.x)
        Kk_err, etak_err = _errors(res, res.x)
    else:
        raise PorolinesError(f"unknown fit method '{method}' (sequential or joint)")
    model = model_area(path, overrides, Kk, etak, times)
    return FitResult(float(Kk), float(etak), float(Kk_err), float(etak_err), times, areas, model, method)


def fitted_case_text(path, overrides, result: FitResult) -> str:
    """The case file's data, with its overrides applied and the fitted K k
    and eta k, as YAML."""
    import yaml

    data = yaml.safe_load(load_case(path, overrides).as_yaml())
    data["packing"]["Kk"] = f"{result.Kk:.6g} Pa*m^2"
    data["packing"]["etak"] = f"{result.etak:.6g} Pa*s*m^2"
    header = (f"# fitted by porolines {porolines.__version__} ({result.method}): "
              f"K k = {result.Kk:.4g} +- {result.Kk_error:.2g} Pa m^2, "
              f"eta k = {result.etak:.4g} +- {result.etak_error:.2g} Pa s m^2\n")
    return header + yaml.safe_dump(data, sort_keys=False)
