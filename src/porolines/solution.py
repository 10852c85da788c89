"""The result of a solve: variables indexed by name, with units, and a
record of each phase: when it started and ended, and why it ended."""

from dataclasses import dataclass, field

import numpy as np

from .residual import Discretisation
from .scales import Scales

# name -> (quantity, description); quantities as in porolines.scales
VARIABLES = {
    "time": ("time", "time since the start of the run"),
    "cavity radius": ("length", "radius a of the cavity"),
    "cavity area": ("area", "cavity area pi a^2"),
    "cavity velocity": ("velocity", "da/dt"),
    "injection pressure": ("stress", "fluid pressure at the wall, p(a)"),
    "r": ("length", "radius of the cell centres"),
    "r faces": ("length", "radius of the cell faces, shape (time, N + 1)"),
    "porosity change": ("1", "phi = (phi_f - phi_f0)/(1 - phi_f0)"),
    "porosity": ("1", "porosity phi_f"),
    "stress": ("stress", "effective stress sigma'"),
    "pressure": ("stress", "fluid pressure, 0 at the rim"),
    "displacement": ("length", "radial solid displacement u_r"),
    "solid velocity": ("velocity", "radial solid velocity v_s"),
}
# why a phase ended
REASONS = ("duration", "steady", "closed", "limit: zero porosity", "limit: rim",
           "interrupted", "failed")


@dataclass(frozen=True)
class Variable:
    """One output variable: values (time first) and their units."""

    values: np.ndarray
    units: str
    description: str
    quantity: str = "1"  # length, area, time, ... (porolines.scales)


@dataclass(frozen=True)
class PhaseRecord:
    """One phase of a run: its name, start and end (in the solution's time
    units) and the reason it ended (one of ``REASONS``)."""

    name: str
    start: float
    end: float
    reason: str


@dataclass
class Solution:
    """Outputs of a solve, indexed by variable name: ``solution["cavity area"]``.

    Scalars have shape ``(T,)``, fields ``(T, N)`` (cell centres), for the T
    output times. ``phase[k]`` is the index in ``phase_names`` of the phase
    output k belongs to; a phase switch appears twice (end of the old phase,
    start of the new one, at the same time), since stresses jump there.
    ``phase_rates`` is each phase's injection rate as the case gives it
    (m^3/s, or alpha in a dimensionless case); ``phases`` records each phase
    that ran and why it ended.
    """

    variables: dict[str, Variable]
    phase: np.ndarray
    phase_names: list[str]
    phase_rates: list[float] = field(default_factory=list)
    phases: list[PhaseRecord] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    completed: bool = True

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.variables[name].values
        except KeyError:
            known = ", ".join(self.variables)
            raise KeyError(f"no variable '{name}' (known: {known})") from None

    def units(self, name: str) -> str:
        return self.variables[name].units

    def __contains__(self, name: str) -> bool:
        return name in self.variables

    def __len__(self) -> int:
        return self.phase.size

    @property
    def distinct(self) -> np.ndarray:
        """Mask (T,) of one output per time: a phase's first output is left
        out where it repeats the time at which the phase before ended."""
        t = self["time"]
        return np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)

    def phase_slice(self, index: int) -> slice:
        """The outputs of phase ``index`` (its start and end included)."""
        where = np.flatnonzero(self.phase == index)
        return slice(where[0], where[-1] + 1) if where.size else slice(0, 0)

    @classmethod
    def from_states(cls, disc: Discretisation, alphas, times, states, rates, phase,
                    phase_names, phase_rates, scales: Scales, stats, completed,
                    phases=()) -> "Solution":
        """Build the variables from raw solver states (dimensionless);
        ``phases`` as :class:`PhaseRecord` with times in T_pe."""
        rows = [output_fields(disc, alpha, y, yp) for alpha, y, yp in zip(alphas, states, rates)]
        values = {name: np.array([row[name] for row in rows]) for name in rows[0]} if rows else {}
        values["time"] = np.asarray(times, dtype=float)
        if scales.porosity is not None and rows:
            values["porosity"] = scales.porosity + (1 - scales.porosity) * values["porosity change"]
        variables = {name: scaled(scales, name, data) for name, data in values.items()}
        time_factor, _ = scales.unit("time")
        records = [PhaseRecord(p.name, p.start * time_factor, p.end * time_factor, p.reason)
                   for p in phases]
        return cls(variables, np.asarray(phase, dtype=int), list(phase_names), list(phase_rates),
                   records, stats, completed)


def scaled(scales: Scales, name: str, dimensionless: np.ndarray) -> Variable:
    """The variable ``name`` from its dimensionless values, in result units."""
    quantity, description = VARIABLES[name]
    factor, unit = scales.unit(quantity)
    return Variable(dimensionless * factor, unit, description, quantity)


def output_fields(disc: Discretisation, alpha: float, y: np.ndarray, yp: np.ndarray) -> dict:
    """The output variables of one state (y, y') at injection rate alpha,
    dimensionless, by name (all but time and porosity)."""
    disc.alpha = alpha
    f = disc.state(y, yp)
    sigma_rim = f.sigma[-1] + f.gradient[-1] * (1 - f.r_centres[-1])
    rho = f.r_centres
    integral = _integral_at_centres(f)
    w = (rho - f.r_faces[:-1]) / (f.r_faces[1:] - f.r_faces[:-1])
    velocity = f.velocity
    return {
        "cavity radius": f.a,
        "cavity area": np.pi * f.a**2,
        "cavity velocity": f.da_dt,
        "injection pressure": -sigma_rim,  # p(a) = 0 - sigma(1)
        "r": rho,
        "r faces": f.r_faces,
        "porosity change": f.phi,
        "stress": f.sigma,
        "pressure": f.sigma - sigma_rim,
        "displacement": 2 * integral / (rho + np.sqrt(rho**2 - 2 * integral)),
        "solid velocity": velocity[:-1] + w * (velocity[1:] - velocity[:-1]),
    }


def _integral_at_centres(f) -> np.ndarray:
    """I(rho_i) = -integral_{rho_i}^1 s phi ds with phi piecewise constant."""
    cell = f.phi * f.volumes
    beyond = np.concatenate([np.cumsum(cell[::-1])[::-1][1:], [0.0]])
    return -(beyond + f.phi * (f.r_faces[1:] ** 2 - f.r_centres**2) / 2)
