"""Physical quantities in case files: parsed by pint, stored in SI.

A dimensional field of a case takes a string with units (``"16 mL/min"``,
``"105.25 mm"``, ``"0.012 Pa*s"``) or, in Python, a pint quantity; its
value is converted to SI. A case, from a file or built in Python
(``Case(...)``), is physical unless it has a ``dimensionless`` section
(validation context ``{"physical": ...}``, :func:`context_of`), and then:

- in a physical case, a dimensional field needs units (a bare number other
  than 0 is an error, since "105.25" could mean metres or millimetres);
- in a dimensionless case, the same fields (rates, durations, output
  intervals) take plain numbers in units of b, T_pe and alpha.

Data validated without that context (a case stored with a result, in SI)
takes both.
"""

import math
import re
from dataclasses import dataclass
from typing import Annotated

import pint
from pydantic import BeforeValidator, ValidationInfo



def _registry() -> pint.UnitRegistry:
    """pint's unit registry, its parsed definition files kept in pint's disk
    cache (the user's cache folder): building it then takes about 0.04 s
    instead of 0.2 s, most of a ``porolines validate``. Where the cache cannot
    be read or written (no such folder, a file another process is writing),
    the registry is built from the definitions, as without a cache."""
    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # OSError, or any error unpickling a damaged cache file
        return pint.UnitRegistry()


UNITS = _registry()
# a quantity string starts with one plain decimal number; pint alone would
# read "1,44 mm" as 144 mm and "1 000 mL/min" as 0 mL/min
NUMBER = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*")


def context_of(data) -> dict:
    """The validation context of case data: whether the case is physical."""
    return {"physical": not (isinstance(data, dict) and "dimensionless" in data)}


def quantity(unit: str, example: str) -> BeforeValidator:
    """A pydantic validator that turns a quantity string into SI ``unit``."""
    dimension = str(UNITS.Quantity(1, unit).dimensionality)

    def validate(value, info: ValidationInfo):
        physical = (info.context or {}).get("physical")
        if isinstance(value, pint.Quantity):
            if physical is False:
                raise ValueError(f"a dimensionless case takes a plain number here, not {value:~}")
            return _convert(value, f"{value:~}", unit, dimension, example)
        if isinstance(value, str) and physical is False:
            try:  # YAML reads 4e-3 (no dot) as a string
                value = float(value)
            except ValueError:
                raise ValueError(f"a dimensionless case takes a plain number here, "
                                 f"not '{value}'") from None
        if isinstance(value, str):
            return parse(value, unit, dimension, example)
        if isinstance(value, bool):
            expected = "a number" if physical is False else f"a quantity such as '{example}'"
            raise ValueError(f"expected {expected}, not {value}")
        if isinstance(value, (int, float)) and not math.isfinite(value):
            raise ValueError(f"expected a finite number, not {value}")
        if physical and isinstance(value, (int, float)) and value != 0:
            raise ValueError(f"give units, e.g. '{example}' (a bare {value} is ambiguous)")
        return value

    return BeforeValidator(validate)


def parse(text: str, unit: str, dimension: str, example: str) -> float:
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
    return _convert(q, text, unit, dimension, example)


def to_si(value, unit: str, example: str) -> float:
    """The value of a quantity string or pint quantity in SI ``unit``;
    ValueError if it is neither or has another dimension."""
    dimension = str(UNITS.Quantity(1, unit).dimensionality)
    if isinstance(value, pint.Quantity):
        return _convert(value, f"{value:~}", unit, dimension, example)
    return parse(value, unit, dimension, example)


def _convert(q: pint.Quantity, text: str, unit: str, dimension: str, example: str) -> float:
    """The value of quantity ``q`` (written ``text``) in SI ``unit``."""
    if q._REGISTRY is not UNITS:  # pint's application registry, or the user's own
        q = UNITS.Quantity(q.magnitude, str(q.units))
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
    if isinstance(rate, (str, pint.Quantity)):
        if not physical:
            raise ValueError(f"a dimensionless case takes alpha, a number, not '{rate}'")
        if isinstance(rate, pint.Quantity):
            return _convert(rate, f"{rate:~}", "m^3/s", "[length] ** 3 / [time]", "16 mL/min")
        return parse(rate, "m^3/s", "[length] ** 3 / [time]", "16 mL/min")
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate):
        raise ValueError(f"expected a rate such as '16 mL/min' or a number, not {rate!r}")
    return float(rate)
