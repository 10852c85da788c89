"""What the tests share: the paper's numbers, small cases built in Python,
and the command line run in-process (fixtures are in conftest.py)."""

from pathlib import Path

from porolines.case import Case

A0 = 1.25 / 105.25  # the paper's port radius over the cell radius
ALPHA = 0.004  # 16 mL/min with the paper's fitted K k
CASES = Path(__file__).resolve().parent.parent / "cases"


def dimensionless_case(phases, beta=0.0, law="kelvin-voigt", law_parameters=None, cycles=1,
                       events=None, geometry="cylindrical", a0=None, permeability="constant",
                       porosity=None, **numerics):
    """A dimensionless case with the paper's a0 (or ``a0``); ``phases`` as dicts."""
    if law == "kelvin-voigt" and beta == 0.0 and law_parameters is None:
        law = "hertz"
    return Case(
        dimensionless=dict(a0=A0 if a0 is None else a0, beta=beta, geometry=geometry,
                           porosity=porosity),
        permeability=dict(name=permeability),
        law=dict(name=law, parameters=law_parameters or {}),
        schedule=dict(phases=phases, cycles=cycles),
        events=events or {},
        numerics=numerics,
    )


def q16_phases(injection=90.0, relaxation=90.0):
    return [dict(rate=ALPHA, duration=injection), dict(rate=0.0, duration=relaxation)]


def run(capsys, *args):
    """``porolines ARGS`` in this process: (exit status, stdout, stderr)."""
    from porolines import cli

    status = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err
