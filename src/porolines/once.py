"""Checks of a law made once: a law is checked when a case's laws are
made (:mod:`porolines.lawcheck`) and when a run compiles it
(:mod:`porolines.lawkernels`), and a fit's, a study's or a script's runs
make the same law again and again. A check that passed is not made again
for a law of the same :func:`identity` (and the same other inputs).
"""

_PASSED: set = set()  # the keys of the checks that passed


def identity(law) -> tuple:
    """What a law is made of (a stress or a permeability law): its class,
    its parameters (as JSON, or their repr), its viscosity ``beta`` (a
    stress law's) or relaxed porosity (a permeability law's), and its
    spring's identity (a law on a spring). Everything
    :func:`porolines.plugins.create_law` makes a law from."""
    given = law.parameters
    text = given.model_dump_json() if hasattr(given, "model_dump_json") else repr(given)
    spring = getattr(law, "spring", None)
    return (type(law), text, getattr(law, "beta", None), getattr(law, "porosity", None),
            None if spring is None else identity(spring))


def once(key: tuple, check) -> None:
    """``check()`` (which raises where the check fails) unless a check of
    ``key`` passed before; ``key``: the law's :func:`identity` and whatever
    else the check depends on (hashable)."""
    if key in _PASSED:
        return
    check()
    _PASSED.add(key)
