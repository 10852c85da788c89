"""Failures raise porolines errors that say where and why, and keep what was
computed."""

import re

import numpy as np
import pytest

import porolines
from porolines import SolverError, StressLaw, hookimpl
from porolines.builtin.hertz import Hertz
from porolines.errors import LawError
from porolines.materials import materials
from porolines.plugins import load_file, plugin_manager

from helpers import ALPHA, dimensionless_case, q16_phases


class BreaksUnderLoad(Hertz):
    """Hertzian until compaction passes 1 %, then NaN (a law with a bug)."""

    name = "test-breaks-under-load"
    rate_dependent = True

    def stress(self, phi, rate):
        sigma = self.elastic(phi) + self.beta * rate
        return np.where(phi < -0.01, np.nan, sigma)


class Softening(Hertz):
    """Kelvin-Voigt whose viscosity turns negative past 1 % compaction: the
    model stops being well posed there, and IDA cannot continue."""

    name = "test-softening"
    rate_dependent = True

    def viscous(self, phi, rate):
        return np.where(phi < -0.01, -10.0, 1.0) * self.beta * rate


class RaisesUnderLoad(Hertz):
    """Kelvin-Voigt that raises a plain ValueError past 1 % compaction (a
    plugin with a bug that does not know about porolines' errors)."""

    name = "test-raises-under-load"
    rate_dependent = True

    def viscous(self, phi, rate):
        if phi.min() < -0.01:
            raise ValueError("table lookup out of range")
        return self.beta * rate


class WrongShape(StressLaw):
    name = "test-wrong-shape"

    def elastic(self, phi):
        return phi[:-1]


class NegativeViscosity(Hertz):
    """Kelvin-Voigt whose viscosity turns negative past 0.5 % compaction."""

    name = "test-negative-viscosity"
    rate_dependent = True

    def viscosity(self, phi):
        return np.where(phi < -0.005, -1.0, self.beta)


class BrokenLaws:
    @hookimpl
    def porolines_register_laws(self, register):
        register(BreaksUnderLoad)
        register(Softening)
        register(RaisesUnderLoad)
        register(WrongShape)
        register(NegativeViscosity)


@pytest.fixture(scope="module", autouse=True)
def broken_laws():
    plugin, manager = BrokenLaws(), plugin_manager()
    manager.register(plugin, name="test-laws")
    yield
    manager.unregister(plugin)


def test_nan_from_law_names_phase_time_law_and_keeps_partial_solution():
    case = dimensionless_case(q16_phases(), beta=5.0, law="test-breaks-under-load")
    with pytest.raises(SolverError) as info:
        porolines.solve(case)
    err = info.value
    assert err.phase == "injection" and err.law == "test-breaks-under-load"
    assert "nan" in err.cause.lower() and "cell" in err.cause
    assert "injection" in str(err) and "test-breaks-under-load" in str(err)
    partial = err.solution
    assert not partial.completed and len(partial) > 1
    assert 0 < err.time <= 90.0
    # what was kept is real: compaction grew up to the failure, below the 1 % bound
    assert partial["porosity change"][-1].min() > -0.0105
    assert partial["cavity radius"][-1] > partial["cavity radius"][0]


def test_exception_from_a_law_names_it_and_keeps_partial_solution():
    case = dimensionless_case(q16_phases(), beta=5.0, law="test-raises-under-load")
    with pytest.raises(SolverError, match="raised ValueError: table lookup") as info:
        porolines.solve(case)
    assert info.value.law == "test-raises-under-load" and 0 < info.value.time <= 90.0
    assert len(info.value.solution) > 1
    assert isinstance(info.value.__cause__.__cause__, ValueError)  # for --traceback


def test_a_negative_viscosity_is_an_error_naming_the_law_and_the_cell():
    """The explicit integrator's elimination assumes a viscosity >= 0 (and a
    negative one is anti-damping): it is refused where it first appears."""
    case = dimensionless_case(q16_phases(), beta=5.0, law="test-negative-viscosity",
                              integrator="explicit", cells=40)
    with pytest.raises(SolverError, match=r"returned viscosity = -1 < 0 in cell \d+") as info:
        porolines.solve(case)
    assert info.value.law == "test-negative-viscosity" and len(info.value.solution) > 1


def test_wrong_shape_from_law_is_an_error_before_the_run():
    with pytest.raises(LawError, match="'test-wrong-shape' .* returned elastic of shape"):
        porolines.solve(dimensionless_case(q16_phases(), law="test-wrong-shape"))


@pytest.mark.parametrize("integrator, cap", [("ida", 20), ("explicit", 3), ("compiled", 3)])
def test_step_cap_stops_a_run_instead_of_hanging(integrator, cap):
    case = dimensionless_case(q16_phases(), beta=5.0, output_interval=50.0,
                              max_steps_per_output=cap, integrator=integrator)
    with pytest.raises(SolverError, match=f"more than {cap} steps") as info:
        porolines.solve(case)
    assert info.value.solution["time"].size >= 1


def test_ill_posed_law_stops_at_the_step_cap_where_it_breaks():
    """Negative viscosity past 1 % compaction: IDA crawls with ever smaller
    steps; the cap ends it there, with the partial solution."""
    case = dimensionless_case(q16_phases(), beta=5.0, law="test-softening",
                              max_steps_per_output=2000)
    with pytest.raises(SolverError, match="more than 2000 steps") as info:
        porolines.solve(case)
    err = info.value
    assert err.phase == "injection" and 0 < err.time < 90
    assert err.solution["porosity change"][-1].min() == pytest.approx(-0.01, abs=1e-3)


@pytest.mark.parametrize("integrator", ["ida", "explicit"])
def test_a_phase_too_short_to_tell_from_its_start_ends_there(integrator):
    """A second phase whose end rounds to its start (1e-300 T_pe after 90)
    ends at once, by its duration (IDA would fail on it)."""
    phases = [dict(rate=ALPHA, duration=90.0), dict(rate=0.0, duration=1e-300),
              dict(rate=ALPHA, duration=5.0)]
    sol = porolines.solve(dimensionless_case(phases, beta=5.0, integrator=integrator))
    assert [p.reason for p in sol.phases] == ["duration"] * 3
    assert sol.phases[1].start == sol.phases[1].end == pytest.approx(90.0)


@pytest.mark.parametrize("through", ["C API", "scikit-sundae"])
def test_ida_failure_is_a_solver_error(monkeypatch, through):
    """When IDA itself fails (here made to fail at a call in the first
    phase, as it does on error-test or convergence failures), porolines
    says so with the phase and the time, and keeps what was computed: IDA
    driven through its C API (porolines.sundials), a call per output, or,
    where that cannot be, through scikit-sundae's step, a call per step."""
    import sksundae

    from porolines import sundials

    calls, failing_call = [0], {"C API": 20, "scikit-sundae": 250}[through]
    if through == "C API":
        solve = sundials.IDA.solve

        def failing(self, t):
            flag, reached = solve(self, t)
            calls[0] += 1
            return (flag, reached) if calls[0] < failing_call else (-3, reached)

        monkeypatch.setattr(sundials.IDA, "solve", failing)
    else:
        class FailingIDA(sksundae.ida.IDA):
            def step(self, *args, **kwargs):
                result = super().step(*args, **kwargs)
                calls[0] += 1
                if calls[0] < failing_call:
                    return result
                return type("Failed", (), dict(success=False, t=result.t, status=-3,
                                               message="error test failed repeatedly"))()

        monkeypatch.setattr(sksundae.ida, "IDA", FailingIDA)
        monkeypatch.setattr(sundials, "available", lambda: False)
    case = dimensionless_case(q16_phases(), beta=5.0, integrator="ida")
    with pytest.raises(SolverError, match="IDA failed: Error tests failed too many times"
                       if through == "C API" else "IDA failed: error test failed") as info:
        porolines.solve(case)
    assert calls[0] == failing_call
    assert info.value.phase == "injection" and 0 < info.value.time < 90.0
    kept = info.value.solution
    assert len(kept) > 1 and kept["time"][-1] <= info.value.time


def test_no_consistent_start_is_a_solver_error():
    """An impossible tolerance: IDA's stresses cannot be made consistent by
    Newton's method (the explicit integrator solves its linear system
    exactly, and then fails for the step cap, as the next line shows)."""
    case = dimensionless_case(q16_phases(), beta=5.0, rtol=1e-17, atol=1e-30, integrator="ida")
    with pytest.raises(SolverError, match="at the start of the phase") as info:
        porolines.solve(case)
    assert info.value.phase == "injection" and info.value.time == 0
    explicit = case.model_copy(update={"numerics": case.numerics.model_copy(
        update={"integrator": "explicit"})})
    with pytest.raises(SolverError, match="steps without reaching the next output time"):
        porolines.solve(explicit)


def test_unknown_law_and_bad_parameters_are_law_errors():
    with pytest.raises(LawError, match="unknown stress law 'nope'"):
        porolines.create_law("nope")
    with pytest.raises(LawError, match="kelvin-voigt.*colour"):
        porolines.create_law("kelvin-voigt", {"colour": "red"}, beta=1.0)
    with pytest.raises(LawError, match="purely elastic"):
        porolines.create_law("hertz", beta=5.0)


def test_errors_declare_the_attributes_set_on_them_later():
    """LawError.section (set when a case's laws are built) and
    SolverError.stats (set by the solver) exist from construction: None and
    {} until they are set."""
    from porolines.errors import PluginError

    assert LawError("x").section is None and PluginError("x").section is None
    assert LawError("x", section="law").section == "law" and str(LawError("x")) == "x"
    error = SolverError("injection", 1.5, "hertz", "boom", None)
    assert error.stats == {} and error.when == "1.5 T_pe"
    assert SolverError("injection", 1.5, "hertz", "boom", None, stats={"steps": 3}).stats == {"steps": 3}
    with pytest.raises(LawError) as info:
        materials(dimensionless_case(q16_phases(), law="nope"))
    assert info.value.section == "law"


def test_phase_without_an_end_is_rejected():
    with pytest.raises(ValueError, match="duration or an end event"):
        dimensionless_case([dict(rate=ALPHA)])
    with pytest.raises(ValueError, match="never closes"):  # it would run for ever
        dimensionless_case([dict(rate=ALPHA, until=["closed"])])
    dimensionless_case([dict(rate=0.0, until=["closed"]), dict(rate=ALPHA, until=["steady"])])


SPRING_WITH_A_BUG = """
import re

import numpy as np
import porolines

class Spring(porolines.StressLaw):
    '''Hertzian, with a bug that shows only in a long run: NaN past 1 %
    compaction once it has been called 200 times.'''
    name = "test-spring-with-a-bug"
    calls = 0

    def elastic(self, phi):
        Spring.calls += 1
        sigma = phi * np.sqrt(np.abs(phi))
        return np.where((phi < -0.01) & (Spring.calls > 200), np.nan, sigma)

    def elastic_inverse(self, sigma):
        return np.sign(sigma) * np.abs(sigma) ** (2 / 3)

class Raiser(porolines.StressLaw):
    name = "test-spring-that-raises"

    def elastic(self, phi):
        if phi.min() < -0.5:
            raise ValueError("table lookup out of range")
        return phi

@porolines.hookimpl
def porolines_register_laws(register):
    register(Spring)
    register(Raiser)
"""


@pytest.fixture(scope="module")
def spring_file(tmp_path_factory):
    """The file of the spring with a bug (loaded once, then known by its path)."""
    path = tmp_path_factory.mktemp("spring") / "spring.py"
    path.write_text(SPRING_WITH_A_BUG)
    return path


@pytest.mark.parametrize("integrator", ["ida", "explicit"])
def test_nan_from_the_spring_inside_kelvin_voigt_names_the_spring_and_its_file(
        spring_file, integrator):
    path = spring_file
    case = dimensionless_case(q16_phases(), beta=5.0, integrator=integrator,
                              law_parameters={"elastic": "test-spring-with-a-bug"})
    case.plugins = [str(path)]
    load_file(path)
    porolines.laws()["test-spring-with-a-bug"].cls.calls = 0  # the bug waits again
    with pytest.raises(SolverError) as info:
        porolines.solve(case)
    cause = info.value.cause
    assert cause.startswith(f"law 'test-spring-with-a-bug' (file {path}) returned elastic = nan")
    assert "kelvin-voigt" not in cause


@pytest.mark.parametrize("integrator", ["ida", "explicit"])
def test_an_interrupted_solve_says_when_in_the_case_units(integrator):
    """Ctrl-C (here from the progress callback, 3 s into the run) is not a
    failure: 'interrupted at t = ... s in phase ...', no law named."""
    from porolines.casefile import load_case
    from helpers import CASES

    case = load_case(CASES / "q16.yaml", ["numerics.cells=100", f"numerics.integrator={integrator}"])
    t_pe = case.scales().time

    def progress(index, phase, elapsed):
        if elapsed * t_pe >= 3.0:
            raise KeyboardInterrupt

    with pytest.raises(SolverError) as info:
        porolines.solve(case, progress)
    message = str(info.value)
    assert re.fullmatch(r"interrupted at t = [0-9.]+ s in phase 'injection 1'", message), message
    seconds = float(message.split("t = ")[1].split(" s")[0])
    assert 3.0 <= seconds < 4.0 and seconds == pytest.approx(info.value.time * t_pe, rel=1e-5)


def test_an_exception_in_the_spring_of_kelvin_voigt_names_the_spring(spring_file):
    """Whichever of the law's methods the core calls (the stress, the
    elastic part), the spring that raised is named, with its file."""
    from porolines.laws import evaluate

    load_file(spring_file)
    law = porolines.create_law("kelvin-voigt", {"elastic": "test-spring-that-raises"}, beta=1.0)
    phi, rate = np.array([-0.1, -0.6]), np.zeros(2)
    for method, args in ((law.stress, (phi, rate)), (law.elastic, (phi,))):
        with pytest.raises(LawError, match=f"law 'test-spring-that-raises' \\(file {spring_file}\\) "
                                           "raised ValueError: table lookup"):
            evaluate(method, *args, expected=(2,))
    assert evaluate(law.stress, phi[:1], rate[:1], expected=(1,)) == pytest.approx([-0.1])
