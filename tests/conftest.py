import shutil
from pathlib import Path

import pytest

from porolines.case import Case

A0 = 1.25 / 105.25  # the paper's port radius over the cell radius
ALPHA = 0.004  # 16 mL/min with the paper's fitted K k


def dimensionless_case(phases, beta=0.0, law="kelvin-voigt", law_parameters=None, cycles=1,
                       events=None, **numerics):
    """A dimensionless case with the paper's a0; ``phases`` as dicts."""
    if law == "kelvin-voigt" and beta == 0.0 and law_parameters is None:
        law = "hertz"
    return Case(
        dimensionless=dict(a0=A0, beta=beta),
        law=dict(name=law, parameters=law_parameters or {}),
        schedule=dict(phases=phases, cycles=cycles),
        events=events or {},
        numerics=numerics,
    )


def q16_phases(injection=90.0, relaxation=90.0):
    return [dict(rate=ALPHA, duration=injection), dict(rate=0.0, duration=relaxation)]


@pytest.fixture(scope="session")
def q16_solution():
    """The q16 schedule (three cycles, beta = 5) at the default grid."""
    import porolines

    return porolines.solve(dimensionless_case(q16_phases(), beta=5.0, cycles=3, output_interval=1.0))


CASES = Path(__file__).resolve().parent.parent / "cases"


@pytest.fixture
def workdir(tmp_path):
    """A folder holding copies of the shipped cases."""
    for case in CASES.glob("*.yaml"):
        shutil.copy(case, tmp_path)
    return tmp_path


def run(capsys, *args):
    """``porolines ARGS`` in this process: (exit status, stdout, stderr)."""
    from porolines import cli

    status = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err
