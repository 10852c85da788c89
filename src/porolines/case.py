"""The case: everything a run needs, validated by pydantic.

A case is either *physical* (``cell``, ``fluid`` and ``packing`` given, with
units; see :mod:`porolines.units`) or *dimensionless* (``dimensionless``
given: a0 in units of b, beta; phase rates are alpha, durations and output
intervals in units of T_pe). Both reduce to the same :class:`Parameters`.
Dimensional values are stored in SI units once validated.
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import (BaseModel, ConfigDict, Field, PositiveFloat, PositiveInt, PrivateAttr,
                      model_validator)

from .geometry import GEOMETRIES, Geometry
from .integrators import CHOICES
from .outputs import FIELDS as OUTPUT_FIELDS, stored_name
from .scales import HELD, Scales
from .units import context_of, si

Length = si("m", "105.25 mm", PositiveFloat)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


GeometryName = Literal["cylindrical", "spherical", "planar"]
# a rigid piston in place of the fluid-filled cavity (porolines.residual):
# impermeable (no fluid crosses it) or drained (a porous platen, p = 0 there)
PistonName = Literal["impermeable", "drained"]
# the fields of a cell that only some geometries use
USES = {"gap": ("cylindrical",), "area": ("planar",)}


class Cell(Strict):
    """The cell: its geometry, the rigid rim at r = b (``outer_radius``),
    the injection port at r = a0 (``port_radius``; the inlet position in a
    planar cell), and the gap h between the plates of the paper's
    (cylindrical) Hele-Shaw cell or the cross-section A of a planar one.
    ``piston``: a rigid piston at the wall instead of the fluid-filled
    cavity, driven by a load or a velocity (phases with ``load`` or
    ``wall_velocity``); none by default."""

    geometry: GeometryName = "cylindrical"
    piston: PistonName | None = None
    outer_radius: Length
    port_radius: Length
    gap: Length | None = None
    area: si("m^2", "1 cm^2", PositiveFloat) | None = None

    @model_validator(mode="after")
    def _fields_of_the_geometry(self):
        for name, users in USES.items():
            given = getattr(self, name) is not None
            if given and self.geometry not in users:
                raise ValueError(f"'{name}' is not used by a {self.geometry} cell "
                                 f"(only by {' and '.join(users)}): remove it")
            if not given and self.geometry in users:
                raise ValueError(f"a {self.geometry} cell needs '{name}'")
        if self.port_radius >= self.outer_radius:
            raise ValueError("port_radius must be smaller than outer_radius")
        return self

    @property
    def shape(self) -> Geometry:
        return GEOMETRIES[self.geometry]

    def rate_scale(self, Kk: float, mu: float) -> float:
        """The injection rate Q (m^3/s) of alpha = 1: 2 pi h K k / mu
        (cylindrical), 4 pi b K k / mu (spherical), A K k / (mu b) (planar)."""
        extent = {"cylindrical": self.gap, "spherical": self.outer_radius,
                  "planar": self.area and self.area / self.outer_radius}[self.geometry]
        return self.shape.flux_angle * extent * Kk / mu

    @property
    def volume_scale(self) -> float:
        """The volume (m^3) of a unit of the model's volumes: h b^2, b^3, A b."""
        b = self.outer_radius
        return {"cylindrical": self.gap and self.gap * b**2, "spherical": b**3,
                "planar": self.area and self.area * b}[self.geometry]


class Fluid(Strict):
    viscosity: si("Pa*s", "0.012 Pa*s", PositiveFloat)  # mu


class Packing(Strict):
    """The bead packing: relaxed porosity phi_f0, and either the products
    K k and eta k (all the model needs) or K, k and eta separately. With K
    known, stresses and pressures come out in Pa."""

    porosity: float = Field(gt=0, lt=1)
    Kk: si("Pa*m^2", "8.86e-5 Pa*m^2", PositiveFloat) | None = None
    etak: si("Pa*s*m^2", "6.65e-4 Pa*s*m^2", float) | None = Field(default=None, ge=0)
    bulk_modulus: si("Pa", "2 kPa", PositiveFloat) | None = None  # K
    permeability: si("m^2", "4.4e-8 m^2", PositiveFloat) | None = None  # k
    skeleton_viscosity: si("Pa*s", "1e4 Pa*s", float) | None = Field(default=None, ge=0)  # eta

    @model_validator(mode="after")
    def _products(self):
        k, K, eta = self.permeability, self.bulk_modulus, self.skeleton_viscosity
        if (self.Kk is None) == (K is None or k is None):
            raise ValueError("give either Kk, or bulk_modulus and permeability")
        if self.etak is not None and eta is not None:
            raise ValueError("give either etak, or skeleton_viscosity (with permeability)")
        if eta is not None and k is None:
            raise ValueError("skeleton_viscosity needs permeability too")
        return self

    @property
    def modulus_permeability(self) -> float:
        """K k in Pa m^2."""
        return self.Kk if self.Kk is not None else self.bulk_modulus * self.permeability

    @property
    def viscosity_permeability(self) -> float:
        """eta k in Pa s m^2 (0 without a viscosity)."""
        if self.etak is not None:
            return self.etak
        if self.skeleton_viscosity is not None:
            return self.skeleton_viscosity * self.permeability
        return 0.0


class Dimensionless(Strict):
    """A dimensionless case: lengths in b, times in T_pe, stresses in K."""

    a0: float = Field(gt=0, lt=1)
    beta: float = Field(default=0.0, ge=0)
    porosity: float | None = Field(default=None, gt=0, lt=1)
    geometry: GeometryName = "cylindrical"
    piston: PistonName | None = None


class LawChoice(Strict):
    """A law by its registered name, with that law's parameters."""

    name: str
    parameters: dict = {}


FLUID_CONTROLS, PISTON_CONTROLS = ("rate", "pressure"), ("load", "wall_velocity")


class Phase(Strict):
    """One step of the schedule: one thing held until a duration or an
    event.

    Fluid-driven cells: ``rate`` is Q (physical case, e.g. ``16 mL/min``)
    or alpha (dimensionless); ``pressure``, instead of a rate, the injection
    pressure p(a) - p(b) held (``2 kPa``, or in units of K in a
    dimensionless case), the rate then following from it. A piston
    (``cell.piston``): ``load``, the total stress P = p(a) - sigma(a) on
    the piston (``50 Pa``, or P/K), or ``wall_velocity``, its speed da/dt
    (``0.01 mm/s``, or in b / T_pe; negative draws it back), the load then
    following. ``duration`` a time (``135 s``) or a number of T_pe.
    ``until`` lists the events that end the phase early: ``steady`` (|da/dt|
    below ``events.steady_tolerance``) and ``closed`` (a within
    ``events.closed_fraction`` of a0); a phase that holds the wall's
    velocity ends on its duration only.
    """

    name: str | None = None
    rate: si("m^3/s", "16 mL/min", float) | None = Field(default=None, ge=0)
    pressure: si("Pa", "2 kPa", float) | None = Field(default=None, ge=0)
    load: si("Pa", "50 Pa", float) | None = Field(default=None, ge=0)
    wall_velocity: si("m/s", "0.01 mm/s", float) | None = None
    duration: si("s", "135 s", PositiveFloat) | None = None
    until: list[Literal["steady", "closed"]] = []

    @model_validator(mode="after")
    def _ends(self):
        held = [name for name in HELD if getattr(self, name) is not None]
        if len(held) != 1:
            raise ValueError("a phase needs exactly one of 'rate' and 'pressure' (or, with a "
                             "piston, 'load' and 'wall_velocity')")
        if self.duration is None and not self.until:
            raise ValueError("a phase needs a duration or an end event ('until')")
        if self.control == "wall_velocity" and self.until:
            raise ValueError("a phase that holds the wall's velocity ends on its duration: "
                             "remove 'until'")
        if self.duration is None and self.given > 0 and self.until == ["closed"]:
            raise ValueError("an injection or loading phase never closes the cavity: give it a "
                             "duration or 'until: [steady]'")
        return self

    @property
    def control(self) -> str:
        """What the phase holds: "rate", "pressure", "load" or "wall_velocity"."""
        return next(name for name in HELD if getattr(self, name) is not None)

    @property
    def given(self) -> float:
        """The value held, as given (SI, or dimensionless)."""
        return getattr(self, self.control)

    @property
    def quantity(self) -> str:
        """The quantity of the value held (porolines.scales): rate, stress or velocity."""
        return HELD[self.control]

    @property
    def default_name(self) -> str:
        """The phase's name when the case gives none."""
        if self.control in FLUID_CONTROLS:
            return "injection" if self.given > 0 else "relaxation"
        if self.control == "load":
            return "loading" if self.given > 0 else "unloading"
        return "compression" if self.given > 0 else "hold" if self.given == 0 else "retraction"


class Schedule(Strict):
    phases: list[Phase] = Field(min_length=1)
    cycles: PositiveInt = 1


class Events(Strict):
    steady_tolerance: PositiveFloat = 1e-6  # |da/dt| in b / T_pe
    closed_fraction: PositiveFloat = 0.01  # (a - a0) / a0


class Numerics(Strict):
    """Grid, tolerances and output. The defaults: at N = 400 and stretching
    1.5 the cavity radius of q16 is within 2.7e-6 of the converged one at its
    worst output (t = 1 s, as the cavity opens; 2e-7 in the later phases)
    and within 1e-7 of the semi-analytic steady state. Stretching 2 halves
    that worst error for 10 % more explicit steps, but costs the elastic
    case on IDA 40 % more steps at rtol 1e-6 and 5x at 1e-10, and makes a
    fit's difference Jacobian noisier, hence not the default (README,
    Convergence)."""

    cells: int = Field(default=400, ge=8)
    stretching: float = Field(default=1.5, ge=1, le=4)
    rtol: float = Field(default=1e-6, gt=0, lt=1)
    atol: float = Field(default=1e-9, gt=0)  # on phi and sigma
    max_order: int = Field(default=5, ge=1, le=5)  # of IDA's BDF; see README
    integrator: Literal[CHOICES] = "auto"  # see porolines.integrators
    # the error of the cavity radius to reach instead of cells and rtol (porolines.accuracy)
    accuracy: float | None = Field(default=None, gt=0, lt=0.1)
    output_interval: si("s", "1 s", PositiveFloat) = 1.0
    max_steps_per_output: PositiveInt = 5000

    @model_validator(mode="after")
    def _accuracy_or_grid(self):
        given = sorted({"cells", "rtol"} & self.model_fields_set)
        if self.accuracy is not None and given:
            raise ValueError(f"'accuracy' chooses cells and rtol: remove {' and '.join(given)}, "
                             "or the accuracy")
        return self


FIELDS = tuple(stored_name(name) for name in OUTPUT_FIELDS)  # as output.fields names them


class Output(Strict):
    """Where results go: ``path`` relative to the case file (default: the
    case's name with ``.h5``, beside it), and which radial fields to store
    in the file as datasets of their own (float32), for readers other than
    porolines: by default all of them (``porosity`` only where the case
    gives the packing's porosity); ``[]`` stores none, since porolines
    itself derives every field from the stored state."""

    path: str | None = None
    fields: list[Literal[FIELDS]] = list(FIELDS)


@dataclass(frozen=True)
class PhaseSpec:
    """A phase in dimensionless form (what the solver runs). The model
    holds one of: a rate ``alpha``; a stress ``pressure`` P/K = -sigma(1),
    the injection pressure of a fluid-driven cell or the load on a piston;
    a wall ``velocity`` da/dt (b / T_pe) of a piston."""

    name: str
    alpha: float  # NaN where something else is held
    duration: float  # T_pe; math.inf when only events end it
    until: tuple[str, ...]
    rate: float  # the value held, as given: m^3/s, Pa or m/s (physical), or dimensionless
    pressure: float | None = None  # P/K where a pressure or a load is held
    control: str = "rate"  # as Phase.control
    velocity: float | None = None  # da/dt where the wall's velocity is held


@dataclass(frozen=True)
class Parameters:
    """A case reduced to the dimensionless model; ``piston`` None for the
    fluid-filled cavity, else "impermeable" or "drained"."""

    a0: float
    beta: float
    phases: tuple[PhaseSpec, ...]
    scales: Scales
    geometry: Geometry
    piston: str | None = None


class Case(Strict):
    """A case. Built in Python, ``Case(cell=dict(gap="1.44 mm", ...), ...)``
    validates as a case file does: a physical case's dimensional fields take
    quantity strings or pint quantities (a bare number other than 0 is
    refused), a dimensionless case's plain numbers."""

    cell: Cell | None = None
    fluid: Fluid | None = None
    packing: Packing | None = None
    dimensionless: Dimensionless | None = None
    plugins: list[str] = []  # single-file plugins, relative to the case file
    law: LawChoice = LawChoice(name="kelvin-voigt")
    permeability: LawChoice = LawChoice(name="constant")
    schedule: Schedule
    events: Events = Events()
    numerics: Numerics = Numerics()
    output: Output = Output()
    # where it was read from (:meth:`read_from`): the case file's folder, and
    # its text or a function that makes it (the data once overridden)
    _directory: Path = PrivateAttr(default_factory=Path)
    _text: object = PrivateAttr(default=None)

    def __init__(self, **data):
        self.__pydantic_validator__.validate_python(data, self_instance=self,
                                                    context=context_of(data))

    @model_validator(mode="after")
    def _one_kind(self):
        physical = [self.cell, self.fluid, self.packing]
        if self.dimensionless is not None:
            if any(p is not None for p in physical):
                raise ValueError("give either 'dimensionless' or 'cell', 'fluid' and 'packing', not both")
        elif any(p is None for p in physical):
            raise ValueError("a physical case needs 'cell', 'fluid' and 'packing' (or give 'dimensionless')")
        elif self.packing.bulk_modulus is None and any(
                p.quantity == "stress" for p in self.schedule.phases):
            raise ValueError("packing.bulk_modulus: a phase that holds a pressure or a load needs "
                             "the bulk modulus K itself (give bulk_modulus and permeability, not Kk)")
        self._controls_of_the_wall()
        return self

    def _controls_of_the_wall(self):
        """A piston holds loads or velocities, a fluid cavity rates or pressures."""
        piston = self.piston
        allowed = PISTON_CONTROLS if piston else FLUID_CONTROLS
        where = "cell" if self.physical else "dimensionless"
        for k, p in enumerate(self.schedule.phases):
            if p.control not in allowed:
                wall = (f"{'an' if piston == 'impermeable' else 'a'} {piston} piston" if piston
                        else "a fluid-filled cavity (no piston)")
                raise ValueError(f"schedule.phases.{k}: '{p.control}' does not drive {wall}: "
                                 f"give {' or '.join(repr(c) for c in allowed)}"
                                 + ("" if piston else f", or set {where}.piston"))
        if piston == "drained" and self.permeability.name != "constant":
            raise ValueError(f"permeability: a drained piston is modelled with a constant "
                             f"permeability only (got '{self.permeability.name}'): the wall's "
                             "porosity is not known before the run")

    @property
    def piston(self) -> str | None:
        """The piston at the wall ("impermeable", "drained"), or None for a fluid cavity."""
        return (self.cell if self.physical else self.dimensionless).piston

    @property
    def physical(self) -> bool:
        return self.dimensionless is None

    def __getstate__(self) -> dict:
        """Pickled with its text made (a study or a fit may send a case)."""
        self.as_yaml()
        return super().__getstate__()

    def read_from(self, directory: Path, text=None) -> "Case":
        """This case, as read from a case file in ``directory`` (see
        :attr:`directory`) whose text is ``text`` (a string, or a function
        that makes it; None: its data), which :meth:`as_yaml` gives; itself."""
        self._directory, self._text = Path(directory), text
        return self

    @property
    def directory(self) -> Path:
        """The folder of the case file, to which its ``plugins`` are
        relative (the working folder for a case built in Python)."""
        return self._directory

    def varied(self, update: dict) -> "Case":
        """A copy with the sections of ``update`` replaced (``model_copy``:
        not validated again), read from the same folder; its
        :meth:`as_yaml` is its data, no longer its file's text."""
        return self.model_copy(update=update).read_from(self.directory)

    def as_yaml(self) -> str:
        """The case as YAML: the file it came from, else its validated data."""
        import yaml

        if callable(self._text):
            self._text = self._text()
        return self._text or yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)

    def alpha(self, rate: float) -> float:
        """The dimensionless rate alpha of ``rate`` (Q in m^3/s; a
        dimensionless case's rates are alpha already): mu Q / (2 pi h K k)
        in the paper's cell, see :meth:`Cell.rate_scale`."""
        return rate / self.scales().rate if self.physical else rate

    @property
    def geometry(self) -> Geometry:
        return self.cell.shape if self.physical else GEOMETRIES[self.dimensionless.geometry]

    def scales(self) -> Scales:
        """The units of the dimensionless model: b, T_pe = mu b^2 / (K k),
        K, phi_f0, the rate Q of alpha = 1 and the unit of volumes."""
        geometry = self.geometry.name
        if not self.physical:
            return Scales(None, None, None, self.dimensionless.porosity, geometry=geometry)
        b, mu, Kk = self.cell.outer_radius, self.fluid.viscosity, self.packing.modulus_permeability
        return Scales(b, mu * b**2 / Kk, self.packing.bulk_modulus, self.packing.porosity,
                      self.cell.rate_scale(Kk, mu), self.cell.volume_scale, geometry)

    def parameters(self) -> Parameters:
        """The dimensionless parameters and the scales back to SI."""
        scales = self.scales()
        if not self.physical:
            d = self.dimensionless
            return Parameters(d.a0, d.beta, self._phases(scales), scales, self.geometry,
                              self.piston)
        b, mu = self.cell.outer_radius, self.fluid.viscosity
        beta = self.packing.viscosity_permeability / (mu * b**2)
        return Parameters(self.cell.port_radius / b, beta, self._phases(scales), scales,
                          self.geometry, self.piston)

    def _phases(self, scales: Scales) -> tuple[PhaseSpec, ...]:
        specs = []
        for cycle in range(self.schedule.cycles):
            for p in self.schedule.phases:
                name = p.name or p.default_name
                if self.schedule.cycles > 1:
                    name = f"{name} {cycle + 1}"
                duration = math.inf if p.duration is None else scales.to_model("time", p.duration)
                held = scales.to_model(p.quantity, p.given)
                alpha = held if p.control == "rate" else math.nan
                specs.append(PhaseSpec(name, alpha, duration, tuple(p.until), p.given,
                                       held if p.quantity == "stress" else None, p.control,
                                       held if p.control == "wall_velocity" else None))
        return tuple(specs)
