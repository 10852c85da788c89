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

from typing import Annotated

import pint
from pydantic import BeforeValidator, ValidationInfo

UNITS = pint.UnitRegistry()


def quantity(unit: str, example: str) -> BeforeValidator:
    """A pydantic validator that turns a quantity string into SI ``unit``."""
    dimension = str(UNITS.Quantity(1, unit).dimensionality)

    def parse(value, info: ValidationInfo):
        physical = (info.context or {}).get("physical")
        if isinstance(value, str):
            if physical is False:
                raise ValueError(f"a dimensionless case takes a plain number here, not '{value}'")
            try:
                q = UNITS.Quantity(value)
            except Exception:
                raise ValueError(f"'{value}' is not a quantity (expected e.g. '{example}')") from None
            try:
                return float(q.to(unit).magnitude)
            except pint.DimensionalityError:
                raise ValueError(f"'{value}' has dimension {q.dimensionality}, expected "
                                 f"{dimension} (e.g. '{example}')") from None
        if physical and isinstance(value, (int, float)) and not isinstance(value, bool) and value != 0:
            raise ValueError(f"give units, e.g. '{example}' (a bare {value} is ambiguous)")
        return value

    return BeforeValidator(parse)


def si(unit: str, example: str, base=float):
    """``Annotated[base, quantity(unit, example)]``: a dimensional field."""
    return Annotated[base, quantity(unit, example)]
