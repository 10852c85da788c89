"""Physical quantities in case files: parsed by pint, stored in SI.

A dimensional field of a case takes a string with units (``"16 mL/min"``,
``"105.25 mm"``, ``"0.012 Pa*s"``); its value is converted to SI. A case
loaded from a file declares whether it is physical, and then:

- in a physical case, a dimensional field needs units (a bare number other
  than 0 is an error, since "105.25" could mean metres or millimetres);
- in a dimensionless case, the same fields (rates, durations, output
  intervals) take plain numbers in units of b, T_pe and alpha.

Cases built in Python without that declaration accept both: strings with
units, or numbers already in SI.
"""

import math
import re
from dataclasses import dataclass
from typing import Annotated

import pint
from pydantic import BeforeValidator, ValidationInfo

UNITS = pint.UnitRegistry()
# a quantity string starts with one plain decimal number; pint alone would
# read "1,44 mm" as 144 mm and "1 000 mL/min" as 0 mL/min
NUMBER = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*")


def quantity(unit: str, example: str) -> BeforeValidator:
    """A pydantic validator that turns a quantity string into SI ``unit``."""
    dimension = str(UNITS.Quantity(1, unit).dimensionality)

    def parse(value, info: ValidationInfo):
        physical = (info.context or {}).get("physical")
        if isinstance(value, str) and physical is False:
            try:  # YAML reads 4e-3 (no dot) as a string
                value = float(value)
            except ValueError:
                raise ValueError(f"a dimensionless case takes a plain number here, "
                                 f"not '{value}'") from None
        if isinstance(value, str):
            return _parse(value, unit, dimension, example)
        if isinstance(value, bool):
            expected = "a number" if physical is False else f"a quantity such as '{example}'"
            raise ValueError(f"expected {expected}, not {value}")
        if isinstance(value, (int, float)) and not math.isfinite(value):
            raise ValueError(f"expected a finite number, not {value}")
        if physical and isinstance(value, (int, float)) and value != 0:
            raise ValueError(f"give units, e.g. '{example}' (a bare {value} is ambiguous)")
        return value

    return BeforeValidator(parse)


def _parse(text: str, unit: str, dimension: str, example: str) -> float:
    """The value of quantity string ``text`` in SI ``unit``; ValueError if it
    does not start with one plain finite number or has the wrong dimension."""
    number = NUMBER.match(text)
    rest = text[number.end():] if number else text
    if number is None or rest[:1].isdigit() or rest[:1] in ",._":
        raise ValueError(f"'{text}' is not a quantity: write one plain number, then units, "
                         f"e.g. '{example}' (no decimal commas, thousands separators or inf)")
    try:
        q = UNITS.Quantity(text)
    except Exception:
        raise ValueError(f"'{text}' is not a quantity (expected e.g. '{example}')") from None
    try:
        value = float(q.to(unit).magnitude)
    except pint.DimensionalityError:
        raise ValueError(f"'{text}' has dimension {q.dimensionality}, expected "
                         f"{dimension} (e.g. '{example}')") from None
    if not math.isfinite(value):
        raise ValueError(f"'{text}' is not a finite quantity")
    return value


@dataclass(frozen=True)
class SIUnit:
    """The SI unit a dimensional field stores its value in (a marker in the
    field's annotation, read by :mod:`porolines.fields`)."""

    unit: str


def si(unit: str, example: str, base=float):
    """``Annotated[base, quantity(unit, example), SIUnit(unit)]``: a dimensional field."""
    return Annotated[base, quantity(unit, example), SIUnit(unit)]


def rate_value(rate, physical: bool) -> float:
    """An injection rate given in Python as the case file would give it: in
    a physical case a quantity string ('16 mL/min'), a pint quantity, or a
    number in m^3/s; in a dimensionless case alpha, a number."""
    if isinstance(rate, pint.Quantity):
        rate = f"{rate:~}" if physical else rate.to("").magnitude
    if isinstance(rate, str):
        if not physical:
            raise ValueError(f"a dimensionless case takes alpha, a number, not '{rate}'")
        return _parse(rate, "m^3/s", "[length] ** 3 / [time]", "16 mL/min")
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate):
        raise ValueError(f"expected a rate such as '16 mL/min' or a number, not {rate!r}")
    return float(rate)
