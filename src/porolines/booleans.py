"""A yes or no given where a number is expected.

pydantic reads ``true`` as 1 for a number field (its lax mode), so that
``law.parameters.unloading: true`` would be a ratio of 1.0 and
``schedule.cycles: true`` one cycle, silently. These are refused before a
model validates them, in the case (:func:`porolines.casefile.parse_case`)
and in a law's parameters (:mod:`porolines.plugins`) alike.
"""

from typing import Any, get_args

from pydantic import BaseModel, ValidationError
from pydantic_core import PydanticCustomError

from .units import SIUnit


def refuse_yes_no(model: type[BaseModel], data) -> None:
    """A ValidationError (as ``model.model_validate`` raises, one error per
    place) if ``data`` gives a yes/no to a number field of ``model``."""
    places = yes_no_numbers(model, data)
    if places:
        raise ValidationError.from_exception_data(model.__name__, [
            {"type": PydanticCustomError("yes_no", "expected a number, not a yes/no ({value})",
                                         {"value": str(value).lower()}),
             "loc": loc, "input": value} for loc, value in places])


def yes_no_numbers(model: type[BaseModel], data, loc: tuple = ()) -> list[tuple]:
    """Each place (its pydantic location) in ``data`` of a yes/no (a bool)
    given to a number field of ``model``, or of the models inside it, with
    the value there."""
    if not isinstance(data, dict):
        return []
    found = []
    for name, value in data.items():
        info = model.model_fields.get(name)
        if info is None:
            continue
        found += _in(info.annotation, value, (*loc, name))
    return found


def _in(annotation, value, loc: tuple) -> list[tuple]:
    if isinstance(value, bool):
        return [(loc, value)] if _numeric(annotation) and not _reads_bool(annotation) else []
    if isinstance(value, dict):
        return [found for model in _models(annotation)
                for found in yes_no_numbers(model, value, loc)]
    if isinstance(value, list):
        return [found for k, item in enumerate(value) for found in _in(annotation, item, (*loc, k))]
    return []


def _numeric(annotation) -> bool:
    return annotation in (int, float) or any(_numeric(a) for a in get_args(annotation))


def _reads_bool(annotation) -> bool:
    """Whether a field takes a yes/no as it is, or reads it itself: a
    quantity (:func:`porolines.units.si`, whose validator refuses one)."""
    return annotation in (bool, Any, object) or isinstance(annotation, SIUnit) \
        or any(_reads_bool(a) for a in get_args(annotation))


def _models(annotation) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [model for inner in get_args(annotation) for model in _models(inner)]
