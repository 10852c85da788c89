"""Property-based tests over the parameter space, loader fuzzing, and
determinism. Profiles: the default "ci" runs few examples; set
HYPOTHESIS_PROFILE=long for a longer local run."""

import multiprocessing
import os

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import porolines
from porolines.case import Case
from porolines.casefile import CaseError, parse_case
from porolines.limits import steady_warnings
from porolines.simulation import Simulation

from helpers import A0

settings.register_profile("ci", max_examples=12, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("medium", max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

LAWS = [("hertz", {}, False), ("linear", {}, False), ("kelvin-voigt", {}, True),
        ("kelvin-voigt", {"elastic": "linear"}, True), ("hysteretic", {"unloading": 0.5}, True)]


@st.composite
def cases(draw):
    name, params, viscous = draw(st.sampled_from(LAWS))
    beta = draw(st.floats(0.0, 50.0)) if viscous else 0.0
    phases = []
    for _ in range(draw(st.integers(1, 4))):
        alpha = draw(st.one_of(st.just(0.0), st.floats(1e-5, 0.05)))
        phases.append(dict(rate=alpha, duration=draw(st.floats(1.0, 40.0))))
    numerics = dict(cells=draw(st.integers(20, 800)), stretching=draw(st.floats(1.0, 4.0)),
                    output_interval=5.0, max_steps_per_output=20000)
    return Case(dimensionless=dict(a0=A0, beta=beta, porosity=0.51),
                law=dict(name=name, parameters=params),
                schedule=dict(phases=phases), numerics=numerics)


@given(cases())
def test_every_draw_inside_the_limits_solves_conserving_and_the_others_stop_at_one(case):
    """A draw whose steady states stay inside the physical limits (no
    warning from the steady state) must solve; the others may stop, but
    only at a limit, with their partial result."""
    sim = Simulation(case)
    inside = not steady_warnings(sim)
    try:
        sol = sim.solve()
    except porolines.SolverError as exc:
        assert not inside, f"a draw inside the physical limits failed: {exc}"
        assert exc.reason.startswith("limit"), exc
        assert exc.solution is not None and exc.solution.phases[-1].reason == exc.reason
        return
    r = sol["r faces"]
    volumes = (r[:, 1:] ** 2 - r[:, :-1] ** 2) / 2
    solid = np.sum((1 - sol["porosity change"]) * volumes, axis=1)
    assert np.max(np.abs(solid / ((1 - A0**2) / 2) - 1)) <= 1e-10
    assert sol.stats["steps"] <= 3000 * len(sol)  # bounded work
    # relaxation after injection closes the cavity monotonically, to within
    # the integration tolerance once it is back at the port
    for k, phase in enumerate(case.parameters().phases):
        a = sol["cavity radius"][sol.phase == k]
        if phase.alpha == 0 and a.size > 2 and a[0] > 1.01 * A0:
            assert np.all(np.diff(a) <= case.numerics.rtol * A0)


CASES = sorted(os.path.join(os.path.dirname(__file__), "..", "cases", name)
               for name in os.listdir(os.path.join(os.path.dirname(__file__), "..", "cases"))
               if name.endswith(".yaml"))
Q16 = [c for c in CASES if c.endswith("q16.yaml")][0]
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.text(max_size=12), st.sampled_from(["16 mL/min", "1 m", "-3 s", "0.5 Pa*s", "nan"]))
DOCUMENTS = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=10), inner, max_size=4)),
    max_leaves=12)


def shipped(path):
    with open(path) as f:
        return yaml.safe_load(f)


@given(DOCUMENTS)
def test_arbitrary_documents_never_raise_anything_but_case_errors(data):
    try:
        parse_case(data, "fuzz.yaml")
    except CaseError as exc:
        assert all(line.startswith("fuzz.yaml: ") for line in exc.problems)


@given(st.sampled_from(CASES),
       st.lists(st.tuples(st.sampled_from(["cell", "fluid", "packing", "schedule", "numerics", "law"]),
                          st.text(max_size=12), SCALARS), min_size=1, max_size=3))
def test_mutated_shipped_cases_validate_or_report(path, mutations):
    data = shipped(path)
    for section, key, value in mutations:
        node = data.setdefault(section, {})
        if isinstance(node, dict):
            node[key or "x"] = value
        else:
            data[section] = value
    try:
        parse_case(data, "q16.yaml")
    except CaseError as exc:
        assert exc.problems and all(line.startswith("q16.yaml: ") for line in exc.problems)


def _solve_in_child(queue):
    from porolines.casefile import load_case

    sol = porolines.solve(load_case(Q16, ["schedule.cycles=1", "numerics.cells=100"]))
    queue.put((sol["cavity radius"], sol["porosity change"]))


def test_results_are_bit_identical_run_to_run_and_in_another_process():
    from porolines.casefile import load_case

    case = load_case(Q16, ["schedule.cycles=1", "numerics.cells=100"])
    first, second = porolines.solve(case), porolines.solve(case)
    np.testing.assert_array_equal(first["cavity radius"], second["cavity radius"])
    np.testing.assert_array_equal(first["porosity change"], second["porosity change"])
    queue = multiprocessing.get_context("spawn").Queue()
    child = multiprocessing.get_context("spawn").Process(target=_solve_in_child, args=(queue,))
    child.start()
    radius, phi = queue.get(timeout=120)
    child.join(timeout=60)
    np.testing.assert_array_equal(radius, first["cavity radius"])
    np.testing.assert_array_equal(phi, first["porosity change"])
