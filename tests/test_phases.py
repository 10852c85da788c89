"""The record of why each phase ended, in the Solution and in the result
file's /phases group, for every reason a phase can end."""

import h5py
import numpy as np
import pytest

import porolines
from porolines import results
from porolines.case import Case
from porolines.solution import REASONS

from helpers import A0, ALPHA, dimensionless_case, q16_phases
from helpers import CASES as CASE_FILES


def stopped(case, progress=None):
    """The solution of ``case``, or the partial one of a run that stopped."""
    try:
        return porolines.solve(case, progress)
    except porolines.SolverError as exc:
        return exc.solution


def recorded(sol, case, tmp_path):
    """The phase records of ``sol`` as written to and read from a result file."""
    path = results.write(tmp_path / "r.h5", sol, porolines.Simulation(case))
    with h5py.File(path) as f:
        assert f["phases/start"].attrs["units"] == sol.units("time")
        assert f["phases/name"].shape == f["phases/reason"].shape == f["phases/end"].shape
    return results.read(path)[0].phases


def interrupt_after(elapsed):
    """A progress callback that stops the run like Ctrl-C, ``elapsed`` T_pe into a phase."""
    def progress(index, phase, t):
        if t >= elapsed:
            raise KeyboardInterrupt
    return progress


def thin(rate, porosity=0.05, **phase):
    return Case(dimensionless=dict(a0=A0, beta=5.0, porosity=porosity),
                schedule=dict(phases=[dict(rate=rate, **phase)]), numerics=dict(output_interval=5.0))


CASES = {  # reason -> (case, progress callback, the phase records' names and reasons)
    "duration": (dimensionless_case(q16_phases(20.0, 10.0), beta=5.0, output_interval=5.0), None,
                 [("injection", "duration"), ("relaxation", "duration")]),
    "steady": (dimensionless_case([dict(rate=ALPHA, until=["steady"])], beta=5.0,
                                  events=dict(steady_tolerance=1e-4), output_interval=5.0), None,
               [("injection", "steady")]),
    "closed": (dimensionless_case([dict(rate=ALPHA, duration=10.0), dict(rate=0.0, until=["closed"])],
                                  beta=5.0, events=dict(closed_fraction=3.0), cells=100,
                                  output_interval=5.0), None,
               [("injection", "duration"), ("relaxation", "closed")]),
    "limit: zero porosity": (thin(0.01, until=["steady"]), None, [("injection", "limit: zero porosity")]),
    # a port at 0.9985 b and alpha = 1000: the steady cavity, 0.99900040 b, lies past the
    # rim guard (porolines.limits.RIM)
    "limit: rim": (Case(dimensionless=dict(a0=0.9985), law=dict(name="linear"),
                        schedule=dict(phases=[dict(rate=1000.0, until=["steady"])]),
                        numerics=dict(output_interval=1e-4, cells=20)), None,
                   [("injection", "limit: rim")]),
    "interrupted": (dimensionless_case(q16_phases(20.0, 10.0), beta=5.0, output_interval=1.0),
                    interrupt_after(3.0), [("injection", "interrupted")]),
    "failed": (dimensionless_case(q16_phases(20.0, 10.0), beta=5.0, output_interval=1.0,
                                  max_steps_per_output=3), None, [("injection", "failed")]),
}


def test_every_reason_is_tested():
    assert set(CASES) == set(REASONS)


@pytest.mark.parametrize("reason", CASES)
def test_the_phase_record_says_why_each_phase_ended(reason, tmp_path):
    case, progress, expected = CASES[reason]
    sol = stopped(case, progress)
    for phases in (sol.phases, recorded(sol, case, tmp_path)):
        assert [(p.name, p.reason) for p in phases] == expected
        starts, ends = np.array([p.start for p in phases]), np.array([p.end for p in phases])
        assert starts[0] == 0 and np.all(ends >= starts) and np.all(starts[1:] == ends[:-1])
        # a phase ends at its last output, or later for a run that stopped between outputs
        assert ends[-1] >= sol["time"][-1] - 1e-12
    assert sol.completed == (reason in ("duration", "steady", "closed"))


def test_phase_times_are_in_seconds_in_a_physical_case(workdir):
    from porolines.casefile import load_case

    case = load_case(workdir / "q16.yaml", ["schedule.cycles=1", "numerics.cells=50"])
    sol = porolines.solve(case)
    assert sol.units("time") == "s"
    assert [(p.start, p.end) for p in sol.phases] == [(0.0, pytest.approx(135.0)),
                                                      (pytest.approx(135.0), pytest.approx(270.0))]


def test_distinct_and_phase_slices_split_the_outputs(q16_solution):
    sol = q16_solution
    t = sol["time"][sol.distinct]
    assert np.all(np.diff(t) > 0) and t.size == len(sol) - (len(sol.phase_names) - 1)
    for k in range(len(sol.phase_names)):
        assert np.all(sol.phase[sol.phase_slice(k)] == k)


def test_a_simulation_takes_the_laws_its_case_check_built_and_refuses_another_cases():
    """Simulation(case, laws) keeps the laws given (none built again); laws
    built for a case of another law are refused, naming both."""
    from porolines.casefile import load_built

    case, laws = load_built(CASE_FILES / "q16.yaml")
    sim = porolines.Simulation(case, laws)
    assert sim.law is laws[0] and sim.permeability is laws[1]
    _, other = load_built(CASE_FILES / "q16.yaml", ["law.name=hysteretic"])
    with pytest.raises(ValueError, match="the laws given are for law 'hysteretic', not for "
                       "this case's 'kelvin-voigt'"):
        porolines.Simulation(case, other)
