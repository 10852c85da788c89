"""The result of a solve: variables indexed by name, with units and phases."""

from dataclasses import dataclass, field

import numpy as np

from .case import Scales
from .residual import Discretisation


@dataclass(frozen=True)
class Variable:
    """One output variable: values (time first) and their units."""

    values: np.ndarray
    units: str
    description: str


def _unit(scale, si: str, scaled: str = "1") -> tuple[float, str]:
    """The factor and unit string for a variable scaled by ``scale``."""
    return (1.0, scaled) if scale is None else (scale, si)


@dataclass
class Solution:
    """Outputs of a solve, indexed by variable name: ``solution["cavity area"]``.

    Scalars have shape ``(T,)``, fields ``(T, N)`` (cell centres), for the T
    output times. ``phase[k]`` is the index in ``phase_names`` of the phase
    output k belongs to; a phase switch appears twice (end of the old phase,
    start of the new one, at the same time), since stresses jump there.
    """

    variables: dict[str, Variable]
    phase: np.ndarray
    phase_names: list[str]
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

    @classmethod
    def from_states(cls, disc: Discretisation, alphas, times, states, rates,
                    phase, phase_names, scales: Scales, stats, completed) -> "Solution":
        """Build the variables from raw solver states (dimensionless)."""
        T = len(times)
        N = disc.grid.cells
        cols = {k: np.empty((T, N)) for k in ("r", "phi", "sigma", "pressure", "u", "v")}
        a, da_dt, p_a = np.empty(T), np.empty(T), np.empty(T)
        faces = np.empty((T, N + 1))
        for k in range(T):
            disc.alpha = alphas[k]
            f = disc.fields(states[k], rates[k])
            sigma_rim = f.sigma[-1] + f.gradient[-1] * (1 - f.r_centres[-1])
            a[k], da_dt[k], p_a[k] = f.a, f.da_dt, -sigma_rim  # p(a) = 0 - sigma(1)
            integral = _integral_at_centres(f)
            rho = f.r_centres
            cols["r"][k], faces[k] = rho, f.r_faces
            cols["phi"][k] = f.phi
            cols["sigma"][k] = f.sigma
            cols["pressure"][k] = f.sigma - sigma_rim
            cols["u"][k] = 2 * integral / (rho + np.sqrt(rho**2 - 2 * integral))
            w = (rho - f.r_faces[:-1]) / (f.r_faces[1:] - f.r_faces[:-1])
            cols["v"][k] = f.velocity[:-1] + w * (f.velocity[1:] - f.velocity[:-1])

        L, L_u = _unit(scales.length, "m")
        t_s, t_u = _unit(scales.time, "s")
        K, K_u = _unit(scales.stress, "Pa", "1" if scales.length is None else "K")
        vel = (L / t_s, "m/s" if scales.time else "1")
        area_u = "m^2" if scales.length else "1"

        v = {
            "time": Variable(np.asarray(times) * t_s, t_u, "time since the start of the run"),
            "cavity radius": Variable(a * L, L_u, "radius a of the cavity"),
            "cavity area": Variable(np.pi * (a * L) ** 2, area_u, "cavity area pi a^2"),
            "cavity velocity": Variable(da_dt * vel[0], vel[1], "da/dt"),
            "injection pressure": Variable(p_a * K, K_u, "fluid pressure at the wall, p(a)"),
            "r": Variable(cols["r"] * L, L_u, "radius of the cell centres"),
            "r faces": Variable(faces * L, L_u, "radius of the cell faces, shape (time, N + 1)"),
            "porosity change": Variable(cols["phi"], "1", "phi = (phi_f - phi_f0)/(1 - phi_f0)"),
            "stress": Variable(cols["sigma"] * K, K_u, "effective stress sigma'"),
            "pressure": Variable(cols["pressure"] * K, K_u, "fluid pressure, 0 at the rim"),
            "displacement": Variable(cols["u"] * L, L_u, "radial solid displacement u_r"),
            "solid velocity": Variable(cols["v"] * vel[0], vel[1], "radial solid velocity v_s"),
        }
        if scales.porosity is not None:
            phi_f = scales.porosity + (1 - scales.porosity) * cols["phi"]
            v["porosity"] = Variable(phi_f, "1", "porosity phi_f")
        return cls(v, np.asarray(phase, dtype=int), list(phase_names), stats, completed)


def _integral_at_centres(f) -> np.ndarray:
    """I(rho_i) = -integral_{rho_i}^1 s phi ds with phi piecewise constant."""
    cell = f.phi * f.volumes
    beyond = np.concatenate([np.cumsum(cell[::-1])[::-1][1:], [0.0]])
    return -(beyond + f.phi * (f.r_faces[1:] ** 2 - f.r_centres**2) / 2)
