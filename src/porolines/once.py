"""Checks of a law made once: a law is checked when a case's laws are
made (:mod:`porolines.lawcheck`) and when a run compiles it
(:mod:`porolines.lawkernels`), and a fit's, a study's or a script's runs
make the same law again and again. A check that passed is not made again
for a law of the same :func:`identity` (and the same other inputs).
"""

_PASSED: set = set()  # the keys of the checks that passed


def identity(law) -> tuple | None:
    """What a law is made of (a stress or a permeability law): its class,
    its parameters (exactly: :func:`_exact`), its viscosity ``beta`` (a
    stress law's) or relaxed porosity (a permeability law's), and its
    spring's identity (a law on a spring): everything
    :func:`porolines.plugins.create_law` makes a law from. None where the
    parameters are not a pydantic model of numbers, strings, lists and
    dicts (a law's own types, an array): such a law is checked every time."""
    dump = getattr(law.parameters, "model_dump", None)
    try:
        given = None if dump is None else _exact(dump())
    except TypeError:
        given = None
    spring = getattr(law, "spring", None)
    inner = None if spring is None else identity(spring)
    if given is None or (spring is not None and inner is None):
        return None
    return type(law), given, getattr(law, "beta", None), getattr(law, "porosity", None), inner


def _exact(value):
    """``value`` (a pydantic model's dump) as a hashable key that tells
    any two different values apart (floats by their hex digits: inf from
    -inf, 0.1 from its neighbours); TypeError for anything else."""
    if value is None or isinstance(value, (bool, int, str)):
        return type(value).__name__, value
    if isinstance(value, float):
        return "float", value.hex()
    if isinstance(value, (list, tuple)):
        return "list", tuple(_exact(item) for item in value)
    if isinstance(value, dict):
        return "dict", tuple(sorted((str(key), _exact(item)) for key, item in value.items()))
    raise TypeError(f"no exact key for {type(value).__name__}")


def once(law, inputs: tuple, check) -> None:
    """``check()`` (which raises where the check fails) unless a check of
    ``law`` (its :func:`identity`) with the same ``inputs`` (hashable:
    whatever else the check depends on) passed before."""
    found = identity(law)
    key = None if found is None else (found, *inputs)
    if key is not None and key in _PASSED:
        return
    check()
    if key is not None:
        _PASSED.add(key)
