"""The result of a solve: variables indexed by name, with units, and a
record of each phase: when it started and ended, and why it ended.

A solution keeps the solver's state at each output (:class:`History`),
the same thing a result file stores, and derives the scalars and fields
(porosity, stress, displacement, ...) from it when asked, as the entries
of :mod:`porolines.outputs` say, through
:class:`porolines.residual.Kinematics`: a solution read back from a file
gives the very numbers the solver gave.
"""

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from . import outputs
from .outputs import VARIABLES, field_names, scalar_names
from .residual import Kinematics, State
from .scales import HELD, Scales

# why a phase ended
REASONS = ("duration", "steady", "closed", "limit: zero porosity", "limit: rim",
           "interrupted", "failed")


@dataclass(frozen=True)
class PhaseRecord:
    """One phase of a run: its name, start and end (in the solution's time
    units) and the reason it ended (one of ``REASONS``)."""

    name: str
    start: float
    end: float
    reason: str


class History:
    """The solver's state at each of T outputs, dimensionless: all a
    solution's fields derive from it, and a run can restart from any of it.

    ``y`` (T, 2N + 1): the unknowns; ``area_rate`` (T,): dA/dt, the y' of
    the area; ``alpha`` (T,): the injection rate; ``kappa`` (T, N): k/k0 at
    the N - 1 interior faces and in the last cell, or None for a constant
    permeability; ``branch`` (T, switches, N): the branches of a law with
    kinks, or None. Arrays, or datasets of an open result file.

    Outputs made on demand: ``pending()``, if given, returns (y,
    area_rate, alpha, kappa), all complete; it is called the first time
    any is read. Until then ``measure`` (T,) gives the cavity measure of
    each output (:meth:`measure` needs no more).
    """

    def __init__(self, y, area_rate, alpha, kappa=None, branch=None, pending=None,
                 measure=None):
        self._y, self._area_rate, self._alpha, self._kappa = y, area_rate, alpha, kappa
        self.branch, self._pending, self._measure = branch, pending, measure

    def _resolved(self) -> "History":
        if self._pending is not None:  # cleared only once made: a failure can be retried
            self._y, self._area_rate, self._alpha, self._kappa = self._pending()
            self._pending = None
        return self

    def __getstate__(self) -> dict:
        """Pickled complete (a study sends solutions between processes)."""
        return dict(self._resolved().__dict__)

    y = property(lambda self: self._resolved()._y)
    area_rate = property(lambda self: self._resolved()._area_rate)
    alpha = property(lambda self: self._resolved()._alpha)
    kappa = property(lambda self: self._resolved()._kappa)

    def measure(self, rows=slice(None)) -> np.ndarray:
        """The cavity measure A = (a/a0)^d of outputs ``rows`` (a slice), shape (rows,)."""
        if self._pending is not None:
            return np.asarray(self._measure[rows])
        return np.asarray(self._y[rows, -1])

    def state(self, kinematics: Kinematics, rows) -> State:
        """The discrete fields of outputs ``rows`` (an index array or slice)."""
        y = np.asarray(self.y[rows])
        yp = np.zeros_like(y)
        yp[..., -1] = self.area_rate[rows]
        alpha = np.asarray(self.alpha[rows])
        kappa = None
        if self.kappa is not None:
            stored = np.asarray(self.kappa[rows])
            kappa = lambda phi_face, phi: (stored[..., :-1], stored[..., -1])  # noqa: E731
        return kinematics.state_at(y, yp, alpha, kappa)


class Solution:
    """Outputs of a solve, indexed by variable name: ``solution["cavity area"]``.

    Scalars have shape ``(T,)``, fields ``(T, N)`` (cell centres), for the T
    output times; ``solution.field(name, rows)`` derives a field at some
    outputs only. ``phase[k]`` is the index in ``phase_names`` of the phase
    output k belongs to; a phase switch appears twice (end of the old phase,
    start of the new one, at the same time), since stresses jump there.
    ``phase_rates`` is each phase's injection rate as the case gives it
    (m^3/s, or alpha in a dimensionless case), or for a phase that holds a
    pressure that pressure as given (so > 0 means injecting), and
    ``phase_controls`` says which ("rate" or "pressure"); ``phases`` records
    each phase that ran and why it ended; ``case`` is the case as YAML;
    ``scales`` show rates in the unit the case gives them in
    (:meth:`porolines.scales.Scales.in_case_units`).
    """

    def __init__(self, scalars: dict[str, np.ndarray], history: History | None,
                 kinematics: Kinematics | None, scales: Scales, phase, phase_names,
                 phase_rates=(), phases=(), stats=None, completed=True, case: str = "",
                 phase_controls=None):
        self.history, self.kinematics = history, kinematics
        self.case = case  # the case as YAML, for a run that continues this one
        self._scalars = {name: np.asarray(values) for name, values in scalars.items()}
        # scalars the history gives, derived when first asked for
        self._derivable = [] if history is None else [
            name for name in scalar_names(kinematics.geometry, kinematics.piston)
            if name not in self._scalars]
        self.phase = np.asarray(phase, dtype=int)
        self.phase_names, self.phase_rates = list(phase_names), list(phase_rates)
        self.phase_controls = list(phase_controls or ["rate"] * len(self.phase_names))
        self._model_scales = scales
        self.phases = list(phases)
        self.stats, self.completed = dict(stats or {}), completed
        self._cache = {}

    @functools.cached_property
    def scales(self) -> Scales:
        """The scales, rates shown in the case's unit (read from the case's
        YAML when first needed: a solve that is never shown does not pay it)."""
        return self._model_scales.in_case_units(self.case, self.phase_rates,
                                                self.phase_controls)

    @property
    def names(self) -> list[str]:
        """The variables this solution has."""
        fields = field_names(self.scales) if self.history is not None else []
        return [*self._scalars, *self._derivable, *fields]

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def __len__(self) -> int:
        return self.phase.size

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._scalars:
            return self._scalars[name]
        if name not in self.names:
            raise KeyError(f"no variable '{name}' (known: {', '.join(self.names)})")
        if name not in self._cache:  # derived once, as its entry of porolines.outputs says
            self._cache[name] = outputs.scalar(name, self.history, self.kinematics, self.scales) \
                if name in self._derivable else self.field(name)
        return self._cache[name]

    def units(self, name: str) -> str:
        return self.scales.unit(VARIABLES[name].quantity)[1]

    def quantity(self, name: str) -> str:
        return VARIABLES[name].quantity

    def field(self, name: str, rows=slice(None)) -> np.ndarray:
        """Field ``name`` at outputs ``rows``, in result units, shape (rows, N)."""
        if len(self) == 0:
            return np.zeros((0, self.kinematics.grid.cells))
        return outputs.field(name, self.history.state(self.kinematics, rows), self.scales)

    @property
    def size_name(self) -> str:
        """The cavity's measure that this geometry reports: "cavity area"
        (the paper's cell) or "cavity volume"."""
        return self.kinematics.geometry.size_name

    @property
    def measure(self) -> str:
        """"area" or "volume" (:attr:`porolines.geometry.Geometry.measure`)."""
        return self.kinematics.geometry.measure

    @property
    def distinct(self) -> np.ndarray:
        """Mask (T,) of one output per time: a phase's first output is left
        out where it repeats the time at which the phase before ended."""
        t = self["time"]
        return np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)

    def held(self, index: int) -> tuple[str, float]:
        """What phase ``index`` held, as the case gives it, dimensionless:
        ("rate", alpha) or ("pressure", P/K); > 0 means it injected. (The
        state's injection pressure equals P only to round-off: a held 0
        must not read as an injection at 1e-18 Pa.)"""
        control = self.phase_controls[index]
        return control, self.scales.to_model(HELD[control], self.phase_rates[index])

    def lowest(self, index: int, name: str) -> tuple[float, float] | None:
        """Where scalar ``name`` is most negative in phase ``index``: (time,
        value) in the solution's units; None where it stays >= 0 (to 1e-9
        of its largest magnitude in the run) or the run has no such scalar.
        The injection rate of a phase that holds a pressure below the
        cavity's (0 Pa, say) goes negative: fluid drawn back out through
        the port; a piston drawn back faster than the packing follows pulls
        on it: the load goes negative, a tension."""
        here = self.phase_slice(index)
        if name not in self.names or here.stop == here.start:
            return None
        values = self[name]
        k = here.start + int(np.argmin(values[here]))
        if values[k] >= -1e-9 * np.max(np.abs(values)):
            return None
        return float(self["time"][k]), float(values[k])

    def phase_slice(self, index: int) -> slice:
        """The outputs of phase ``index`` (its start and end included)."""
        where = np.flatnonzero(self.phase == index)
        return slice(where[0], where[-1] + 1) if where.size else slice(0, 0)


@dataclass
class Recording:
    """Outputs gathered in memory while a run goes on (the sink of
    :func:`porolines.phases.integrate` for ``porolines.solve``).

    An integrator that can make its outputs on demand gives them through
    :meth:`defer`: only their porosity volumes and areas, and a
    ``resolve`` that solves for the rest of all of them at once when the
    solution first needs it (a stress, a rate, a field). The states are
    kept as the blocks they came in (an output's row, or a deferred run of
    them), not row by row: a q16 run defers 816 outputs in a few blocks."""

    times: list = field(default_factory=list)
    phase: list = field(default_factory=list)
    # (rows, deferred) in the outputs' order: states (K, 2N + 1), or the (x, A)
    # (K, N + 1) of K deferred outputs
    blocks: list = field(default_factory=list)
    area_rate: list = field(default_factory=list)
    alpha: list = field(default_factory=list)
    kappa: list = field(default_factory=list)  # None where not known (yet)
    branch: list = field(default_factory=list)
    phases: list = field(default_factory=list)  # PhaseRecord, times in T_pe
    resolve: object = None

    def output(self, t, index, y, yp, alpha, kappa, branch) -> None:
        self.times.append(t)
        self.phase.append(index)
        self.blocks.append((np.array(y)[None, :], False))
        self.area_rate.append(yp[-1])
        self.alpha.append(alpha)
        self.kappa.append(kappa)
        if branch is not None:
            self.branch.append(branch.copy())

    def defer(self, times, index, z, branch, resolve) -> None:
        """Outputs at ``times`` (K,) of phase ``index`` of which only z =
        (x_1 .. x_N, A) (K, N + 1) is known yet, on ``branch`` (or None);
        z is kept as it is, not copied (the integrators give arrays of their
        own). ``resolve(z (K, N + 1), phase indices (K,), branches (K,
        switches, N) or None)`` returns the outputs' (y, area_rate, alpha,
        kappa or None) when the solution first needs them."""
        count = len(times)
        self.resolve = resolve
        self.times.extend(np.asarray(times, dtype=float).tolist())
        self.phase.extend([index] * count)
        self.blocks.append((np.asarray(z), True))
        self.area_rate.extend([math.nan] * count)
        self.alpha.extend([math.nan] * count)
        self.kappa.extend([None] * count)
        if branch is not None:
            self.branch.extend([branch.copy()] * count)

    @property
    def deferred(self) -> np.ndarray:
        """The rows of the deferred outputs, ascending (K,)."""
        rows, start = [], 0
        for block, deferred in self.blocks:
            if deferred:
                rows.append(np.arange(start, start + block.shape[0]))
            start += block.shape[0]
        return np.concatenate(rows) if rows else np.empty(0, int)

    def phase_ended(self, record: PhaseRecord) -> None:
        self.phases.append(record)

    def history(self, kinematics: Kinematics) -> History:
        """The outputs as a :class:`History`, deferred ones made when first needed."""
        if not any(deferred for _, deferred in self.blocks):
            return History(*self._arrays(kinematics.size))
        measure = np.concatenate([block[:, -1] for block, _ in self.blocks])

        def pending():
            y, area_rate, alpha, kappa, branch = self._arrays(kinematics.size)
            rows = self.deferred
            z = np.concatenate([block for block, deferred in self.blocks if deferred])
            made = self.resolve(z, np.array(self.phase)[rows],
                                None if branch is None else branch[rows])
            y[rows], area_rate[rows], alpha[rows] = made[:3]
            if made[3] is not None:
                if kappa is None:
                    kappa = np.full((y.shape[0], made[3].shape[1]), math.nan)
                kappa[rows] = made[3]
            return y, area_rate, alpha, kappa

        branch = np.array(self.branch) if self.branch else None
        return History(None, None, None, None, branch, pending, measure)

    def _arrays(self, n: int) -> tuple:
        """y (T, n), area rates, alpha, kappa (or None) and branches (or
        None) as recorded; deferred outputs have their (x, A) in y and NaN
        elsewhere."""
        y, start = np.full((len(self.times), n), math.nan), 0
        for block, deferred in self.blocks:
            rows = slice(start, start + block.shape[0])
            if deferred:
                y[rows, 0:-1:2], y[rows, -1] = block[:, :-1], block[:, -1]
            else:
                y[rows] = block
            start = rows.stop
        known = [k for k in self.kappa if k is not None]
        kappa = None
        if known:
            kappa = np.full((len(self.times), known[0].size), math.nan)
            kappa[[k for k, v in enumerate(self.kappa) if v is not None]] = known
        return (y, np.array(self.area_rate, float), np.array(self.alpha, float), kappa,
                np.array(self.branch) if self.branch else None)

    def solution(self, kinematics: Kinematics, scales: Scales, phase_names, phase_rates,
                 stats, completed, case: str = "", phase_controls=None) -> Solution:
        """The outputs as a :class:`Solution` (its scalars derived when asked for)."""
        seconds = functools.partial(scales.from_model, "time")  # or T_pe, dimensionless
        records = [PhaseRecord(p.name, seconds(p.start), seconds(p.end), p.reason)
                   for p in self.phases]
        return Solution({"time": seconds(np.array(self.times, float))},
                        self.history(kinematics), kinematics, scales, self.phase, phase_names,
                        phase_rates, records, stats, completed, case, phase_controls)


def replay(solution: Solution, sink, records, names=None) -> None:
    """Send the outputs of ``solution`` and its phase ``records`` to a sink
    (porolines.phases.Sink), times back in T_pe: a run that continues
    ``solution`` starts with them. ``names``: the phase names of the run
    that continues it (a schedule of more cycles numbers its phases)."""
    h, in_t_pe = solution.history, functools.partial(solution.scales.to_model, "time")
    times = in_t_pe(solution["time"])
    yp = np.zeros(solution.kinematics.size)
    for k, t in enumerate(times):
        yp[-1] = h.area_rate[k]
        sink.output(float(t), int(solution.phase[k]), np.asarray(h.y[k]), yp, float(h.alpha[k]),
                    None if h.kappa is None else np.asarray(h.kappa[k]),
                    None if h.branch is None else np.asarray(h.branch[k]))
    for k, record in enumerate(records):
        sink.phase_ended(PhaseRecord(names[k] if names else record.name, in_t_pe(record.start),
                                     in_t_pe(record.end), record.reason))
