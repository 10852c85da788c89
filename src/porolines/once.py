"""Checks of a law made once: a law is checked when a case's laws are
made (:mod:`porolines.lawcheck`) and when a run compiles it
(:mod:`porolines.lawkernels`), and a fit's, a study's or a script's runs
make the same law again and again. A check that passed is not made again
for a law of the same :func:`identity` (and the same other inputs), among
the last :data:`KEPT` that passed.
"""

import hashlib
from itertools import repeat

from pydantic import BaseModel

KEPT = 4096  # checks that passed, kept (a fit that varies a law's parameters makes new ones)
# what computes a law: its methods, found on the instance or its class
METHODS = ("elastic", "elastic_inverse", "viscous", "viscosity", "stress", "switching",
           "relative", "elastic_kernel", "viscosity_kernel", "switching_kernel",
           "relative_kernel", "__init__")
_PASSED: dict = {}  # the keys of the checks that passed, oldest first


def identity(law) -> tuple | None:
    """What a law is made of (a stress or a permeability law): its class
    and the functions of :data:`METHODS` it computes with (a method
    changed on the class or set on the instance makes another law), its
    parameters (exactly: :func:`_exact`), its viscosity ``beta`` (a stress
    law's) or relaxed porosity (a permeability law's), and its spring's
    identity (a law on a spring). None where the parameters are not a
    pydantic model of numbers, strings, lists, tuples, dicts and models
    (a law's own types, an array): such a law is checked every time."""
    try:
        given = _exact(law.parameters)
    except Exception:  # noqa: BLE001 (anything a parameter's type raises: no identity)
        return None
    spring = getattr(law, "spring", None)
    inner = None if spring is None else identity(spring)
    if spring is not None and inner is None:
        return None
    kind, own = type(law), getattr(law, "__dict__", {})
    methods = tuple(map(getattr, repeat(kind), METHODS, repeat(None)))  # (map: 3x a loop's speed)
    if not own.keys().isdisjoint(METHODS):  # a method set on the instance
        methods = tuple(own.get(name, found) for name, found in zip(METHODS, methods))
    return (kind, methods, given, getattr(law, "beta", None), getattr(law, "porosity", None),
            inner)


def _exact(value):
    """``value`` as a hashable key that tells any two different values
    apart: floats by their hex digits (inf from -inf, 0.1 from its
    neighbours), a pydantic model by its class and each of its fields (and
    extra fields) read from it, tuples from lists; TypeError for anything
    else."""
    if value is None or isinstance(value, (bool, int, str)):
        return type(value), value
    if isinstance(value, float):
        return float, value.hex()
    if isinstance(value, BaseModel):
        fields = [(name, _exact(getattr(value, name))) for name in type(value).model_fields]
        fields += [(name, _exact(item)) for name, item in (value.model_extra or {}).items()]
        return type(value), tuple(fields)
    if isinstance(value, (list, tuple)):
        return type(value), tuple(_exact(item) for item in value)
    if isinstance(value, dict):
        return dict, tuple(sorted((_exact(key), _exact(item)) for key, item in value.items()))
    raise TypeError(f"no exact key for {type(value).__name__}")


def digest(data: bytes) -> bytes:
    """A short key of ``data`` (an array's bytes) for :func:`once`'s inputs."""
    return hashlib.blake2b(data, digest_size=16).digest()


def once(law, inputs: tuple, check) -> None:
    """``check()`` (which raises where the check fails) unless a check of
    ``law`` (its :func:`identity`) with the same ``inputs`` (hashable:
    whatever else the check depends on; arrays by their :func:`digest`)
    passed before."""
    found = identity(law)
    key = None if found is None else (found, *inputs)
    if key is not None and key in _PASSED:
        return
    check()
    if key is not None:
        _PASSED[key] = None
        if len(_PASSED) > KEPT:
            del _PASSED[next(iter(_PASSED))]
