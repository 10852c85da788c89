import shutil

import pytest

from helpers import CASES, dimensionless_case, q16_phases


@pytest.fixture(scope="session")
def q16_solution():
    """The q16 schedule (three cycles, beta = 5) at the default grid."""
    import porolines

    return porolines.solve(dimensionless_case(q16_phases(), beta=5.0, cycles=3, output_interval=1.0))


@pytest.fixture
def workdir(tmp_path):
    """A folder holding copies of the shipped cases."""
    for case in CASES.glob("*.yaml"):
        shutil.copy(case, tmp_path)
    return tmp_path


@pytest.fixture
def fresh_plugins():
    """A plugin manager rebuilt from scratch, and again afterwards."""
    from porolines.plugins import plugin_manager

    plugin_manager.cache_clear()
    yield
    plugin_manager.cache_clear()
