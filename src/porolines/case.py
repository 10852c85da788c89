"""The case: everything a run needs, validated by pydantic.

A case is either *physical* (``cell``, ``fluid`` and ``packing`` given, in SI
units: m, Pa s, Pa m^2; rates in m^3/s, durations in s) or *dimensionless*
(``dimensionless`` given: a0 in units of b, beta; rates are alpha, durations
in units of T_pe). Both reduce to the same :class:`Parameters`.
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, PositiveInt, model_validator

NonNegativeFloat = Field(ge=0)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Cell(Strict):
    """The Hele-Shaw cell (SI units)."""

    outer_radius: PositiveFloat  # b, m
    gap: PositiveFloat  # h, m
    port_radius: PositiveFloat  # a0, m

    @model_validator(mode="after")
    def _port_inside(self):
        if self.port_radius >= self.outer_radius:
            raise ValueError("port_radius must be smaller than outer_radius")
        return self


class Fluid(Strict):
    viscosity: PositiveFloat  # mu, Pa s


class Packing(Strict):
    """The bead packing. K and k enter only as the product K k (eta k likewise);
    give ``bulk_modulus`` too to have stresses and pressures in Pa."""

    porosity: float = Field(gt=0, lt=1)  # phi_f0
    Kk: PositiveFloat  # K k, Pa m^2
    etak: float = Field(default=0.0, ge=0)  # eta k, Pa s m^2
    bulk_modulus: PositiveFloat | None = None  # K, Pa


class Dimensionless(Strict):
    """A dimensionless case: lengths in b, times in T_pe, stresses in K."""

    a0: float = Field(gt=0, lt=1)
    beta: float = Field(default=0.0, ge=0)
    porosity: float | None = Field(default=None, gt=0, lt=1)


class LawChoice(Strict):
    """A law by its registered name, with that law's parameters."""

    name: str
    parameters: dict = {}


class Phase(Strict):
    """One step of the schedule: a rate held until a duration or an event.

    ``rate`` is Q in m^3/s (physical case) or alpha (dimensionless case);
    ``duration`` in s or T_pe. ``until`` lists the events that end the phase
    early: ``steady`` (|da/dt| below ``Events.steady_tolerance``) and
    ``closed`` (a within ``Events.closed_fraction`` of a0).
    """

    name: str | None = None
    rate: float = Field(ge=0)
    duration: PositiveFloat | None = None
    until: list[Literal["steady", "closed"]] = []

    @model_validator(mode="after")
    def _ends(self):
        if self.duration is None and not self.until:
            raise ValueError("a phase needs a duration or an end event ('until')")
        return self


class Schedule(Strict):
    phases: list[Phase] = Field(min_length=1)
    cycles: PositiveInt = 1


class Events(Strict):
    steady_tolerance: PositiveFloat = 1e-6  # |da/dt| in b / T_pe
    closed_fraction: PositiveFloat = 0.01  # (a - a0) / a0


class Numerics(Strict):
    """Grid, tolerances and output. The defaults come from the convergence
    study (``benchmarks/convergence.py``, README): at N = 400 and stretching
    1.5 the cavity radius is within 3e-7 of the converged one and within
    1e-7 of the semi-analytic steady state."""

    cells: int = Field(default=400, ge=8)
    stretching: float = Field(default=1.5, ge=1, le=4)
    rtol: float = Field(default=1e-6, gt=0, lt=1)
    atol: float = Field(default=1e-9, gt=0)  # on phi and sigma
    max_order: int = Field(default=5, ge=1, le=5)  # of IDA's BDF; see README
    output_interval: PositiveFloat = 1.0  # s or T_pe
    max_steps_per_output: PositiveInt = 5000


@dataclass(frozen=True)
class PhaseSpec:
    """A phase in dimensionless form (what the solver runs)."""

    name: str
    alpha: float
    duration: float  # T_pe; math.inf when only events end it
    until: tuple[str, ...]


@dataclass(frozen=True)
class Scales:
    """Units of the dimensionless variables; ``None`` where unknown."""

    length: float | None  # b, m
    time: float | None  # T_pe, s
    stress: float | None  # K, Pa
    porosity: float | None  # phi_f0


@dataclass(frozen=True)
class Parameters:
    """A case reduced to the dimensionless model."""

    a0: float
    beta: float
    phases: tuple[PhaseSpec, ...]
    scales: Scales


class Case(Strict):
    cell: Cell | None = None
    fluid: Fluid | None = None
    packing: Packing | None = None
    dimensionless: Dimensionless | None = None
    plugins: list[str] = []  # single-file plugins to load (paths)
    law: LawChoice = LawChoice(name="kelvin-voigt")
    permeability: LawChoice = LawChoice(name="constant")
    schedule: Schedule
    events: Events = Events()
    numerics: Numerics = Numerics()

    @model_validator(mode="after")
    def _one_kind(self):
        physical = [self.cell, self.fluid, self.packing]
        if self.dimensionless is not None:
            if any(p is not None for p in physical):
                raise ValueError("give either 'dimensionless' or 'cell', 'fluid' and 'packing', not both")
        elif any(p is None for p in physical):
            raise ValueError("a physical case needs 'cell', 'fluid' and 'packing' (or give 'dimensionless')")
        return self

    @property
    def physical(self) -> bool:
        return self.dimensionless is None

    def materials(self, base: Path | None = None):
        """The stress law and permeability law of this case, created through
        the plugins (single-file plugins resolved against ``base``)."""
        from .plugins import create_law, create_permeability, load_file

        for path in self.plugins:
            load_file(Path(base or ".") / path)
        params = self.parameters()
        law = create_law(self.law.name, self.law.parameters, params.beta)
        permeability = create_permeability(self.permeability.name, self.permeability.parameters,
                                           params.scales.porosity)
        return law, permeability

    def alpha(self, rate: float) -> float:
        """The dimensionless rate alpha = mu Q / (2 pi h K k) of ``rate``
        (Q in m^3/s; a dimensionless case's rates are alpha already)."""
        if not self.physical:
            return rate
        return self.fluid.viscosity * rate / (2 * math.pi * self.cell.gap * self.packing.Kk)

    def parameters(self) -> Parameters:
        """The dimensionless parameters and the scales back to SI."""
        if not self.physical:
            d = self.dimensionless
            scales = Scales(None, None, None, d.porosity)
            return Parameters(d.a0, d.beta, self._phases(1.0), scales)
        b, mu = self.cell.outer_radius, self.fluid.viscosity
        T_pe = mu * b**2 / self.packing.Kk
        scales = Scales(b, T_pe, self.packing.bulk_modulus, self.packing.porosity)
        beta = self.packing.etak / (mu * b**2)
        return Parameters(self.cell.port_radius / b, beta, self._phases(T_pe), scales)

    def _phases(self, time_unit: float) -> tuple[PhaseSpec, ...]:
        specs = []
        for cycle in range(self.schedule.cycles):
            for k, p in enumerate(self.schedule.phases):
                name = p.name or ("injection" if p.rate > 0 else "relaxation")
                if self.schedule.cycles > 1:
                    name = f"{name} {cycle + 1}"
                duration = math.inf if p.duration is None else p.duration / time_unit
                specs.append(PhaseSpec(name, self.alpha(p.rate), duration, tuple(p.until)))
        return tuple(specs)
