"""Numeric case fields by their dotted path: what a fit may vary.

A path is the one ``--set`` takes: ``packing.Kk``, ``packing.etak``,
``law.parameters.unloading`` (a parameter of the case's stress law, checked
against that law's own pydantic model), ``law.parameters.elastic_parameters.X``
(its spring's), ``permeability.parameters.X``, ``schedule.phases.0.rate``,
``cell.gap``. A field's value, unit and bounds come from the validated case:
the value in SI (its starting point), the unit from the field's annotation
(:class:`porolines.units.SIUnit`, else a pure number), the bounds from its
pydantic constraints (gt, ge, lt, le). A field whose lower bound is 0 or more
must be positive and is fitted as its logarithm.
"""

import math
import typing
from dataclasses import dataclass

from annotated_types import Ge, Gt, Le, Lt
from pydantic import BaseModel

from .casefile import CaseError
from .errors import PorolinesError
from .units import SIUnit

NOT_MODEL = ("numerics", "events", "output")  # sections of settings, not of the model
OPEN_MARGIN = 1e-9  # how far inside an open bound (relative, in the fitted coordinate) a fit stays


class FieldOverflow(PorolinesError):
    """A fitted field's coordinate beyond what its value can hold."""


@dataclass(frozen=True)
class FitField:
    """One fitted field: its dotted ``path``, the case's value ``start`` (SI),
    its ``unit`` (SI, "1" for a pure number) and the bounds on its value,
    ``lower`` and ``upper`` (-inf, inf where there are none), each open or not.

    The fit works in the coordinate x: log(value) for a field that must be
    positive (``log``), else the value itself."""

    path: str
    start: float
    unit: str
    lower: float = -math.inf
    upper: float = math.inf
    lower_open: bool = False
    upper_open: bool = False

    @property
    def log(self) -> bool:
        return self.lower >= 0

    def to_x(self, value: float) -> float:
        return math.log(value) if self.log else value

    def from_x(self, x: float) -> float:
        """The value at x; :class:`FieldOverflow` (a PorolinesError) where
        exp(x) is beyond the largest float (x > 709.78) or x is not a number:
        a fit whose parameter runs off there has failed."""
        if not self.log:
            return x
        try:
            value = math.exp(x)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            unit = "" if self.unit == "1" else f" {self.unit}"
            raise FieldOverflow(f"the fit failed: {self.path} ran off to exp({x:.4g}){unit}, "
                                f"beyond the largest number: these data do not determine it")
        return value

    @property
    def scale(self) -> float:
        """A natural size of a change in x: 1 in log space (a factor e), else
        the size of the starting value (1 for a start at 0)."""
        return 1.0 if self.log else (abs(self.start) or 1.0)

    def x_bounds(self) -> tuple[float, float]:
        """The bounds in x, kept a little inside the open ones."""
        lo = -math.inf if self.log and self.lower == 0 else self.to_x(self.lower)
        hi = self.to_x(self.upper)  # log(inf) = inf
        if self.lower_open and math.isfinite(lo):
            lo += OPEN_MARGIN * max(1.0, abs(lo))
        if self.upper_open and math.isfinite(hi):
            hi -= OPEN_MARGIN * max(1.0, abs(hi))
        return lo, hi

    def override(self, value: float) -> str:
        """The ``--set`` text that gives the field ``value`` (SI)."""
        number = repr(float(value))
        return f"{self.path}={number} {self.unit}" if self.unit != "1" else f"{self.path}={number}"


def fit_field(case, laws: tuple, path: str, source: str) -> FitField:
    """The field at dotted ``path`` of the validated ``case`` (read from
    ``source``), whose laws are ``laws`` (stress law, permeability law: as
    :func:`porolines.casefile.check_case` builds them, a Simulation holds
    them), or a :class:`CaseError` saying why it cannot be fitted."""
    problem = lambda why: CaseError([f"{source}: --fit {path}: {why}"])  # noqa: E731
    parts = path.split(".")
    if not path or not all(parts):
        raise problem("expected a dotted path such as packing.Kk")
    if parts[0] in NOT_MODEL:
        raise problem(f"'{parts[0]}' holds settings of the solver or the output, "
                      "not parameters of the model")
    node, info, law = case, None, None
    for depth, part in enumerate(parts):
        where = ".".join(parts[:depth]) or "the case"
        node, info, law = _child(case, laws, node, part, law, where, problem)
    if isinstance(node, (BaseModel, list, dict)):
        raise problem("is a section, not a number")
    if node is None:
        raise problem("has no value in the case to start from; give one with --set")
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise problem(f"is not a number (it is {node!r})")
    if isinstance(node, int):
        raise problem("takes whole numbers; a fit varies continuous numbers")
    found = _constraints(info)
    lower, lower_open = found.get("lower", (-math.inf, False))
    upper, upper_open = found.get("upper", (math.inf, False))
    field = FitField(path, float(node), found.get("unit", "1"), lower, upper, lower_open, upper_open)
    if field.log and not field.start > 0:
        raise problem(f"must be positive (it is fitted as its logarithm), but the case has "
                      f"{field.start:g}; give a positive starting value with --set")
    return field


def _child(case, laws, node, part: str, law, where: str, problem):
    """One step down the path: (the value, its pydantic field info or None,
    the law whose parameters the value belongs to)."""
    if isinstance(node, list):
        if not part.isdigit() or int(part) >= len(node):
            raise problem(f"no item {part} in {where} ({len(node)} items)")
        return node[int(part)], None, law
    if not isinstance(node, BaseModel):
        raise problem(f"{where} is a number, not a section")
    fields = type(node).model_fields
    if part not in fields:
        raise problem(f"no field '{part}' in {where} (fields: {', '.join(fields)})")
    if node is case.law and part == "parameters":  # the law's validated parameters
        return laws[0].parameters, None, laws[0]
    if node is case.permeability and part == "parameters":
        return laws[1].parameters, None, laws[1]
    if law is not None and part == "elastic_parameters" and hasattr(law, "spring"):
        return law.spring.parameters, None, law.spring
    return getattr(node, part), fields[part], law


def _constraints(info) -> dict:
    """The unit ('unit') and bounds ('lower', 'upper': (value, open)) in a
    field's metadata and in the Annotated types of its annotation."""
    found = {}
    if info is None:
        return found
    for item in [*info.metadata, *_annotated_metadata(info.annotation)]:
        if isinstance(item, SIUnit):
            found["unit"] = item.unit
        elif isinstance(item, Gt):
            found["lower"] = (float(item.gt), True)
        elif isinstance(item, Ge):
            found["lower"] = (float(item.ge), False)
        elif isinstance(item, Lt):
            found["upper"] = (float(item.lt), True)
        elif isinstance(item, Le):
            found["upper"] = (float(item.le), False)
    return found


def _annotated_metadata(annotation) -> list:
    """Every metadata item of the Annotated types inside ``annotation``
    (``Annotated[float, Gt(0), ...] | None``)."""
    if typing.get_origin(annotation) is typing.Annotated:
        return list(annotation.__metadata__) + _annotated_metadata(typing.get_args(annotation)[0])
    return [item for arg in typing.get_args(annotation) for item in _annotated_metadata(arg)]
