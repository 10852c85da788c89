"""The compiled integrator (porolines.compiled, porolines.dop853) and the
compiled form of laws (porolines.lawkernels).

The compiled integrator is scipy's DOP853 written out in numba: against
the explicit integrator (scipy's DOP853 on the same right-hand side) it
takes the same number of steps and agrees to well within 10 rtol (its
step sizes differ from scipy's only through round-off in the stages); its
own accuracy is checked against the independent solvers wherever ``auto``
picks it (tests/test_geometry.py, test_piston.py, test_accuracy.py, ...).
"""

from pathlib import Path

import numpy as np
import pytest

import porolines
from porolines import StressLaw, law_kernel
from helpers import ALPHA, beside, dimensionless_case, q16_phases, ran_during


def with_integrator(case, integrator):
    return case.model_copy(update={"numerics": case.numerics.model_copy(
        update={"integrator": integrator})})


def both(case):
    """(compiled, explicit) solutions of ``case``."""
    return (porolines.solve(with_integrator(case, "compiled")),
            porolines.solve(with_integrator(case, "explicit")))


def assert_same_run(compiled, explicit, rtol, names=("compiled", "explicit")):
    """The same outputs (times within 10 rtol where an event ended a
    phase), phase ends and steps, the radius and stresses within 10 rtol;
    ``names``: the integrators of the two runs."""
    assert compiled.stats["integrator"] == names[0]
    assert explicit.stats["integrator"] == names[1]
    np.testing.assert_allclose(compiled["time"], explicit["time"], rtol=10 * rtol, atol=0)
    assert [p.reason for p in compiled.phases] == [p.reason for p in explicit.phases]
    for ours, theirs in zip(compiled.phases, explicit.phases):
        assert ours.end == pytest.approx(theirs.end, rel=10 * rtol, abs=1e-9)
    assert abs(compiled.stats["steps"] - explicit.stats["steps"]) <= 2
    error = np.max(np.abs(compiled["cavity radius"] / explicit["cavity radius"] - 1))
    assert error <= 10 * rtol
    stress = np.max(np.abs(compiled.field("stress") - explicit.field("stress")))
    assert stress <= 10 * rtol * np.max(np.abs(explicit.field("stress")))


@pytest.mark.parametrize("geometry", ["planar", "cylindrical", "spherical"])
def test_the_compiled_integrator_is_the_explicit_one(geometry):
    """q16's schedule (two cycles) in each geometry: the run of scipy's DOP853."""
    case = dimensionless_case(q16_phases(60.0, 60.0), beta=5.0, cycles=2, geometry=geometry,
                              cells=80, output_interval=1.0, rtol=1e-7)
    compiled, explicit = both(case)
    assert_same_run(compiled, explicit, 1e-7)


SWITCHING = [dict(rate=ALPHA / (1 + k % 2), duration=20 / 3) for k in range(12)]


@pytest.mark.parametrize("geometry, law, parameters, phases", [
    ("cylindrical", "kelvin-voigt", None, q16_phases(60.0, 60.0)),
    ("spherical", "kelvin-voigt", None, q16_phases(60.0, 60.0)),
    ("cylindrical", "hysteretic", {"unloading": 0.2}, SWITCHING)])
def test_compiled_rk45_is_scipys_rk45(geometry, law, parameters, phases):
    """compiled-rk45 (the march with RK45's tableau: its error norm,
    exponent, initial step and 4th-order dense output in DOP853's form)
    against scipy's RK45 on the same right-hand side (``rk45``): the same
    steps and right-hand sides, outputs, switches inside the phases (the
    hysteretic law under changes of rate, as in
    test_switches_located_as_the_explicit_integrator_does) and a phase
    ended on its steady event of more than BUFFER outputs, to round-off;
    and it is not DOP853 (fewer right-hand sides a step)."""
    from porolines.compiled import BUFFER

    phases = phases + [dict(rate=ALPHA, until=["steady"])]
    case = dimensionless_case(phases, beta=5.0, geometry=geometry, law=law,
                              law_parameters=parameters, cells=80, output_interval=0.05,
                              rtol=1e-7, events=dict(steady_tolerance=1e-4))
    ours, scipys, dop = (porolines.solve(with_integrator(case, name))
                         for name in ("compiled-rk45", "rk45", "compiled"))
    assert_same_run(ours, scipys, 1e-7, names=("compiled-rk45", "rk45"))
    assert ours.phases[-1].reason == "steady"
    assert np.sum(ours.phase == len(phases) - 1) > BUFFER
    assert ours.stats["residual_calls"] == scipys.stats["residual_calls"]
    assert ours.stats["switches"] == scipys.stats["switches"]
    if law == "hysteretic":
        assert ours.stats["switches"] >= 3  # located inside the phases
    assert ours.stats["residual_calls"] / ours.stats["steps"] < 8
    assert dop.stats["residual_calls"] / dop.stats["steps"] > 12


@pytest.mark.parametrize("law, parameters", [
    ("stress-dependent", {"sigma_ref": 0.05, "exponent": 2.0}),
    ("kelvin-voigt", {"elastic": "linear"}),
    ("hysteretic", {"unloading": 1.0})])
def test_every_built_in_kernel(law, parameters):
    """Each built-in law's compiled form, on the whole run: a viscosity
    that depends on the elastic stress, linear elasticity, and the
    loading/unloading law with one viscosity (no switches)."""
    case = dimensionless_case(q16_phases(40.0, 40.0), beta=2.0, law=law,
                              law_parameters=parameters, cells=60, output_interval=0.5,
                              rtol=1e-7)
    assert porolines.Simulation(case).integrator == "compiled"
    assert_same_run(*both(case), 1e-7)


@pytest.mark.parametrize("piston, control", [("impermeable", "load"), ("drained", "load"),
                                             ("impermeable", "wall_velocity"),
                                             ("drained", "wall_velocity")])
def test_pistons(piston, control):
    """The walls of the kernel, held load and held velocity."""
    value = 0.02 if control == "load" else 2e-4
    phases = [{control: value, "duration": 10.0}, {control: 0.0, "duration": 10.0}]
    case = dimensionless_case(phases, beta=1.0, piston=piston, geometry="planar", cells=60,
                              output_interval=0.25, rtol=1e-8, a0=0.2)
    assert_same_run(*both(case), 1e-8)


def test_end_events_and_a_held_pressure():
    """A phase that ends steady, one that ends closed, and a held pressure:
    the events located on the compiled step's dense output, at the times
    the explicit integrator finds."""
    phases = [dict(rate=ALPHA, duration=1e4, until=["steady"]),
              dict(rate=0.0, duration=1e4, until=["closed"]),
              dict(pressure=0.05, duration=20.0)]
    case = dimensionless_case(phases, beta=5.0, cells=60, output_interval=5.0, rtol=1e-7,
                              events={"steady_tolerance": 1e-5, "closed_fraction": 0.05})
    compiled, explicit = both(case)
    assert [p.reason for p in compiled.phases] == ["steady", "closed", "duration"]
    assert_same_run(compiled, explicit, 1e-7)


def test_more_outputs_in_a_step_than_the_buffer_holds():
    """Long relaxation steps with many outputs each (more than
    porolines.compiled.BUFFER in one step): every output, as the explicit
    integrator gives them."""
    from porolines.compiled import BUFFER

    case = dimensionless_case(q16_phases(20.0, 200.0), beta=5.0, cells=40,
                              output_interval=0.01, rtol=1e-6)
    compiled, explicit = both(case)
    assert len(compiled["time"]) > 2 * BUFFER
    # more outputs than BUFFER times the steps: some step holds more than BUFFER of them
    assert len(compiled["time"]) > BUFFER * compiled.stats["steps"]
    assert_same_run(compiled, explicit, 1e-6)


def test_a_run_stopped_and_an_exhausted_step_budget():
    """stop() is heard between calls of the march (the run ends
    'interrupted' with what it had); too many steps between outputs fail
    as with every integrator."""
    from porolines.errors import SolverError

    case = with_integrator(dimensionless_case(q16_phases(60.0, 60.0), beta=5.0, cells=60,
                                              output_interval=30.0, rtol=1e-10,
                                              max_steps_per_output=3), "compiled")
    with pytest.raises(SolverError, match="more than 3 steps"):
        porolines.solve(case)
    calls = []
    sim = porolines.Simulation(with_integrator(dimensionless_case(
        q16_phases(60.0, 60.0), beta=5.0, cells=60, output_interval=0.001), "compiled"))
    with pytest.raises(SolverError) as raised:
        sim.solve(stop=lambda: calls.append(1) or len(calls) > 2)
    assert raised.value.reason == "interrupted"


LAWS = '''
import numpy as np
from porolines import StressLaw, hookimpl, law_kernel


@law_kernel
def soft_elastic(phi, params, out):
    for i in range(phi.size):
        out[i] = params[0] * phi[i] * (1 + phi[i] * phi[i])


@law_kernel
def soft_viscosity(phi, f, branch, params, out):
    for i in range(phi.size):
        out[i] = params[0] * (1 - phi[i])


class Soft(StressLaw):
    """A third party's law with a compiled form."""
    name = "soft"
    rate_dependent = True
    stiffness = 2.0
    def elastic(self, phi):
        return self.stiffness * phi * (1 + phi * phi)
    def viscosity(self, phi):
        return self.beta * (1 - phi)
    def elastic_kernel(self):
        return soft_elastic, np.array([{kernel_stiffness}])
    def viscosity_kernel(self):
        return soft_viscosity, np.array([self.beta])


@hookimpl
def porolines_register_laws(register):
    register(Soft)
'''


def soft_case(tmp_path, kernel_stiffness):
    """A case of the law above, its kernel's stiffness as given."""
    plugin = tmp_path / "soft.py"
    plugin.write_text(LAWS.replace("{kernel_stiffness}", repr(kernel_stiffness)))
    case = dimensionless_case(q16_phases(30.0, 30.0), beta=3.0, law="soft", cells=50,
                              output_interval=0.5, rtol=1e-7)
    return case.model_copy(update={"plugins": [str(plugin)]})


def test_a_third_party_law_with_a_compiled_form(tmp_path, fresh_plugins):
    """A plugin's own kernels run in the compiled integrator, which auto
    chooses for it, and give the run of its Python form."""
    case = soft_case(tmp_path, 2.0)
    assert porolines.Simulation(case).integrator == "compiled"
    assert_same_run(*both(case), 1e-7)


def test_a_compiled_form_that_disagrees_is_refused(tmp_path, fresh_plugins):
    """A kernel that computes another law than its Python method is an
    error naming the law and the value, before anything runs."""
    case = soft_case(tmp_path, 2.000001)
    with pytest.raises(porolines.LawError, match="law 'soft'.*elastic_kernel gives"):
        porolines.solve(case)


def test_kernels_against_their_methods():
    """porolines.lawkernels.check on every built-in law with a compiled
    form, over the porosities a run can reach; and the kernels are what
    the methods give, at phi < 0 and phi > 0."""
    from porolines import lawkernels
    from porolines.laws import constant_viscosity
    from porolines.plugins import create_law

    phi = np.linspace(-0.9, 0.5, 141)
    for name in ("hertz", "linear"):  # elastic laws: their kernel alone
        law = create_law(name, {}, beta=0.0)
        assert lawkernels.kernels(law) is None  # no viscosity: not for the compiled march
        kernel, params = law.elastic_kernel()
        out = np.empty_like(phi)
        kernel(phi, params, out)
        np.testing.assert_allclose(out, law.elastic(phi), rtol=1e-15, atol=0)
    for name, parameters in [("kelvin-voigt", {}), ("kelvin-voigt", {"elastic": "linear"}),
                             ("stress-dependent", {"sigma_ref": 0.1, "exponent": 1.5}),
                             ("hysteretic", {"unloading": 1.0})]:
        law = create_law(name, parameters, beta=2.0)
        lawkernels.check(law, lawkernels.kernels(law), phi)
        _, (viscosity, p_viscosity), _ = lawkernels.kernels(law)
        b, f = np.empty_like(phi), law.elastic(phi)
        viscosity(phi, f, np.zeros((0, phi.size)), p_viscosity, b)
        np.testing.assert_allclose(b, law.viscosity(phi), rtol=1e-14, atol=0)
    law = create_law("hysteretic", {"unloading": 0.3}, beta=2.0)  # with its switch
    lawkernels.check(law, lawkernels.kernels(law), phi)
    _, (viscosity, p_viscosity), (switching, p_switching) = lawkernels.kernels(law)
    branch = (np.arange(phi.size) % 3 == 0)[None, :]
    b, values, rate = np.empty_like(phi), np.empty((1, phi.size)), np.sin(7 * phi)
    viscosity(phi, law.elastic(phi), branch.astype(float), p_viscosity, b)
    np.testing.assert_array_equal(b, law.viscosity(phi, branch))
    switching(phi, rate, p_switching, values)
    np.testing.assert_array_equal(values, law.switching(phi, rate))
    # a viscosity kernel that ignores the branches is right on loading only: refused
    elastic, _, switches = lawkernels.kernels(law)
    blind = (elastic, (constant_viscosity.compiled, np.array([2.0])), switches)
    with pytest.raises(porolines.LawError, match="viscosity_kernel gives"):
        lawkernels.check(law, blind, phi)


def test_a_check_made_once_is_made_again_for_another_law(monkeypatch):
    """porolines.lawkernels.check is made once for a law (porolines.once):
    a law of the same class with other parameters, or another beta, is
    checked again. Here the kernels ignore both (a law's bug): they agree
    at the values they were written for, and are refused at others."""
    from pydantic import BaseModel, ConfigDict

    from porolines import lawkernels
    from porolines.laws import constant_viscosity

    class Stiff(StressLaw):
        name = "stiff"
        rate_dependent = True

        class Parameters(BaseModel):
            model_config = ConfigDict(extra="forbid")
            stiffness: float = 2.0

        def elastic(self, phi):
            return self.parameters.stiffness * phi

        def viscosity(self, phi):
            return np.full_like(phi, self.beta)

        def elastic_kernel(self):
            return scaled_elastic, np.array([2.0])  # the parameter forgotten

        def viscosity_kernel(self):
            return constant_viscosity, np.array([2.0])  # beta forgotten

    phi = np.linspace(-0.9, 0.5, 141)
    made, compare = [], lawkernels._check
    monkeypatch.setattr(lawkernels, "_check", lambda *args: (made.append(1), compare(*args)))

    def check(stiffness, beta):
        law = Stiff(Stiff.Parameters(stiffness=stiffness), beta)
        lawkernels.check(law, lawkernels.kernels(law), phi)
    check(2.0, 2.0)
    check(2.0, 2.0)  # passed before: not made again
    assert len(made) == 1
    with pytest.raises(porolines.LawError, match="elastic_kernel gives"):
        check(3.0, 2.0)
    with pytest.raises(porolines.LawError, match="viscosity_kernel gives"):
        check(2.0, 5.0)


def test_a_law_is_known_again_only_by_all_it_is_made_of(monkeypatch):
    """porolines.once.identity tells apart laws whose parameters differ in
    the last bit, are inf and -inf, a tuple and a list, a dict's key 1 and
    "1", or a field that pydantic's dump leaves out, and whose beta,
    spring or methods differ; a law whose parameters have no exact key (an
    array) has none, so that its checks are made every time."""
    from pydantic import BaseModel, ConfigDict, Field

    from porolines import lawkernels
    from porolines.laws import constant_viscosity
    from porolines.once import identity
    from porolines.plugins import create_law

    class Weighted(StressLaw):
        name = "weighted"
        rate_dependent = True

        class Parameters(BaseModel):
            model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True)
            weight: float = 2.0
            weights: np.ndarray | None = None
            table: tuple | list | dict = ()
            hidden: float = Field(0.0, exclude=True)

        def elastic(self, phi):
            w = self.parameters.weight if self.parameters.weights is None else \
                self.parameters.weights[0]
            return w * phi

        def viscosity(self, phi):
            return np.full_like(phi, self.beta)

        def elastic_kernel(self):
            return scaled_elastic, np.array([2.0])

        def viscosity_kernel(self):
            return constant_viscosity, np.array([self.beta])

    def law(beta=1.0, **given):
        return Weighted(Weighted.Parameters(**given), beta)
    assert identity(law(weight=0.1)) == identity(law(weight=0.1))
    assert identity(law(weight=0.1)) != identity(law(weight=np.nextafter(0.1, 1.0)))
    assert identity(law(weight=np.inf)) != identity(law(weight=-np.inf))
    assert identity(law(beta=1.0)) != identity(law(beta=2.0))
    assert identity(create_law("kelvin-voigt", {}, beta=1.0)) != identity(
        create_law("kelvin-voigt", {"elastic": "linear"}, beta=1.0))
    assert identity(law(table=(1.0,))) != identity(law(table=[1.0]))
    assert identity(law(table={1: 2.0})) != identity(law(table={"1": 2.0}))
    assert identity(law(hidden=1.0)) != identity(law(hidden=5.0))
    before = identity(law())
    monkeypatch.setattr(Weighted, "elastic", lambda self, phi: 3.0 * phi)
    assert identity(law()) != before
    monkeypatch.undo()
    patched = law()
    patched.elastic = lambda phi: 3.0 * phi  # set on the instance
    assert identity(patched) != before
    assert identity(law(weights=np.array([2.0]))) is None
    phi = np.linspace(-0.9, 0.5, 141)
    made, compare = [], lawkernels._check
    monkeypatch.setattr(lawkernels, "_check", lambda *args: (made.append(1), compare(*args)))
    agreeing, other = law(weights=np.array([2.0])), law(weights=np.array([3.0]))
    for _ in range(2):
        lawkernels.check(agreeing, lawkernels.kernels(agreeing), phi)
    assert len(made) == 2  # no identity: checked every time
    with pytest.raises(porolines.LawError, match="elastic_kernel gives"):
        lawkernels.check(other, lawkernels.kernels(other), phi)


@law_kernel
def scaled_elastic(phi, params, out):
    for i in range(phi.size):
        out[i] = params[0] * phi[i]


def test_the_march_lets_other_threads_run(monkeypatch):
    """The compiled march runs without the GIL (numba's nogil): a thread
    that waits for the GIL runs at once during a call of it (this phase is
    a call or two of about 60 ms here), where holding it would keep the
    thread waiting to the call's end (tests/helpers.beside)."""
    from porolines import dop853

    calls = []
    monkeypatch.setattr(dop853, "run", beside(dop853.run, calls))
    case = dimensionless_case([{"rate": ALPHA, "duration": 200.0}], beta=5.0, cells=3200,
                              output_interval=5.0, rtol=1e-6)
    assert porolines.solve(case).stats["integrator"] == "compiled"
    assert ran_during(calls), calls


def test_choice_of_integrator(tmp_path, fresh_plugins):
    """auto takes the compiled integrator where it applies, the explicit
    one for a law without a compiled form, and says why the compiled one
    cannot be asked for there."""
    base = dict(beta=5.0, cells=40)
    assert porolines.Simulation(dimensionless_case(q16_phases(), **base)).integrator == "compiled"
    switches = dimensionless_case(q16_phases(), law="hysteretic",
                                  law_parameters={"unloading": 0.3}, **base)
    assert porolines.Simulation(switches).integrator == "compiled"
    kozeny = dimensionless_case(q16_phases(), permeability="kozeny-carman", porosity=0.5, **base)
    assert porolines.Simulation(kozeny).integrator == "compiled"
    plain = tmp_path / "plain.py"  # the law of LAWS without its kernels
    plain.write_text(LAWS.replace("def elastic_kernel", "def _elastic_kernel"))
    case = soft_case(tmp_path, 2.0).model_copy(update={"plugins": [str(plain)]})
    assert porolines.Simulation(case).integrator == "explicit"
    with pytest.raises(porolines.PorolinesError, match="compiled cannot be used: law 'soft' "
                                                       "has no compiled form"):
        porolines.Simulation(with_integrator(case, "compiled"))


def test_switches_located_as_the_explicit_integrator_does():
    """The hysteretic law at unloading 0.2 under twenty changes of rate
    (tests/test_viscous_laws.py's many-switches schedule, shortened): the
    cells near the wall switch inside the phases; the compiled margins
    (porolines.dop853.events_at) are those of
    Discretisation.branch_margins, and the switches are found at the
    same moments, in the same number, as by the explicit integrator."""
    phases = [dict(rate=ALPHA / (1 + k % 2), duration=20 / 3) for k in range(12)]
    phases.append(dict(rate=0.0, duration=30.0))
    case = dimensionless_case(phases, beta=5.0, law="hysteretic",
                              law_parameters={"unloading": 0.2}, cells=120,
                              output_interval=1.0, rtol=1e-8)
    compiled, explicit = both(case)
    assert compiled.stats["switches"] == explicit.stats["switches"] > 5
    assert_same_run(compiled, explicit, 1e-8)
    from porolines import dop853
    from porolines.compiled import CompiledIntegrator
    from porolines.solution import Recording

    integrator = CompiledIntegrator(porolines.Simulation(case), Recording())
    disc = integrator.disc
    mixed = []
    for index in range(len(phases)):  # the states of the run on mixed branches
        rows = range(*explicit.phase_slice(index).indices(len(explicit["time"])))
        for k in [k for k in rows if 0 < np.sum(explicit.history.branch[k])
                  < np.size(explicit.history.branch[k])][:2]:
            disc.hold(integrator.params.phases[index])
            z = integrator.model.z_of(explicit.history.y[k])
            disc.branch = np.asarray(explicit.history.branch[k], bool)
            integrator._hold_branches()
            c = integrator.constants
            c[dop853.ALPHA], c[dop853.PRESSURE], c[dop853.VELOCITY] = disc.kernel_held
            values = integrator._event_values(z)
            python = integrator._events(None, z)[0]
            np.testing.assert_allclose(values, python, rtol=1e-9, atol=1e-15)
            mixed.append(k)
    assert len(mixed) >= 4  # some cells dilating, some compacting


def test_a_law_error_inside_the_compiled_march(tmp_path, fresh_plugins):
    """A law whose values stop being finite inside a step: the run fails
    with the Python form's message naming the law, as on the explicit
    integrator, and keeps the outputs before."""
    plugin = tmp_path / "brittle.py"
    plugin.write_text(LAWS.replace("{kernel_stiffness}", "2.0")
                      .replace("out[i] = params[0] * (1 - phi[i])",
                               "out[i] = params[0] * (1 - phi[i]) if phi[i] > -0.005 "
                               "else np.nan")
                      .replace("return self.beta * (1 - phi)",
                               "return np.where(phi > -0.005, self.beta * (1 - phi), np.nan)"))
    case = dimensionless_case(q16_phases(60.0, 30.0), beta=3.0, law="soft", cells=50,
                              output_interval=0.5)
    case = case.model_copy(update={"plugins": [str(plugin)]})
    messages = []
    for integrator in ("compiled", "explicit"):
        with pytest.raises(porolines.SolverError) as raised:
            porolines.solve(with_integrator(case, integrator))
        messages.append(str(raised.value))
    said = [message.split("): ", 1)[1].split(" for (phi")[0] for message in messages]
    assert said[0] == said[1] and "returned viscosity = nan" in said[0]  # the Python form's
    times = [float(message.split("at t = ")[1].split()[0]) for message in messages]
    assert times[0] == pytest.approx(times[1], rel=1e-4)  # the failing stage's time


def test_a_single_file_plugins_kernels_are_cached_between_processes(tmp_path):
    """A case's plugin file is loaded under a name of its own in
    sys.modules, so numba caches its kernels beside it: a second process
    loads them (its run the same to the last bit) instead of compiling."""
    import subprocess
    import sys

    plugin = tmp_path / "soft.py"
    plugin.write_text(LAWS.replace("{kernel_stiffness}", "2.0"))
    script = ("import sys, numpy as np, porolines\n"
              "sys.path.insert(0, %r)\n"
              "from helpers import dimensionless_case, q16_phases\n"
              "case = dimensionless_case(q16_phases(10.0, 10.0), beta=3.0, law='soft', cells=30,"
              " output_interval=1.0)\n"
              "case = case.model_copy(update={'plugins': [%r]})\n"
              "s = porolines.solve(case)\n"
              "assert s.stats['integrator'] == 'compiled'\n"
              "print(repr(float(s['cavity radius'][-1])))\n") % (
        str(Path(__file__).parent), str(plugin))
    first, second = (subprocess.run([sys.executable, "-c", script], capture_output=True,
                                    text=True, timeout=300) for _ in range(2))
    assert first.returncode == 0, first.stderr
    assert second.returncode == 0, second.stderr
    assert first.stdout == second.stdout
    cached = {p.name.split("-")[0] for p in (tmp_path / "__pycache__").glob("*.nbi")}
    assert {"soft.soft_elastic", "soft.soft_viscosity"} <= cached


PERMEABILITY = '''
import numpy as np
from porolines import PermeabilityLaw, hookimpl, law_kernel


@law_kernel
def open_relative(phi, params, out):
    for i in range(phi.size):
        out[i] = np.exp(params[0] * phi[i])


class Open(PermeabilityLaw):
    """k/k0 = exp(c phi)."""
    name = "open"
    def relative(self, phi):
        return np.exp(3.0 * phi)
    def relative_kernel(self):
        return open_relative, np.array([{rate}])


@hookimpl
def porolines_register_permeabilities(register):
    register(Open)
'''


@pytest.mark.parametrize("permeability", ["kozeny-carman", "open"])
def test_a_permeability_law_in_compiled_code(tmp_path, fresh_plugins, permeability):
    """Kozeny-Carman's compiled k/k0, and a third party's, at the interior
    faces and in the last cell (the rim's conductance under a held
    pressure): the run of the explicit integrator, which asks the Python
    law; a kernel that departs from its law is refused, naming it."""
    plugin = tmp_path / "open.py"
    plugin.write_text(PERMEABILITY.replace("{rate}", "3.0"))
    phases = [dict(rate=ALPHA, duration=40.0), dict(pressure=0.02, duration=20.0),
              dict(rate=0.0, duration=40.0)]
    case = dimensionless_case(phases, beta=5.0, permeability=permeability, porosity=0.5,
                              cells=60, output_interval=0.5, rtol=1e-8)
    case = case.model_copy(update={"plugins": [str(plugin)]})
    assert porolines.Simulation(case).integrator == "compiled"
    compiled, explicit = both(case)
    assert_same_run(compiled, explicit, 1e-8)
    constant = porolines.solve(dimensionless_case(phases, beta=5.0, porosity=0.5, cells=60,
                                                  output_interval=0.5, rtol=1e-8))
    assert np.max(np.abs(compiled["cavity radius"] / constant["cavity radius"] - 1)) > 1e-3
    if permeability == "open":
        plugin.write_text(PERMEABILITY.replace("{rate}", "3.001"))
        from porolines.plugins import plugin_manager

        plugin_manager.cache_clear()
        with pytest.raises(porolines.LawError, match="permeability law 'open'.*relative_kernel"):
            porolines.solve(case)


WARNINGS = """
import warnings
from numba.core.errors import NumbaExperimentalFeatureWarning as Experimental
warnings.simplefilter("error", Experimental)
import porolines
from porolines.casefile import load_case
solution = porolines.solve(load_case(CASE, ["numerics.cells=20", "schedule.cycles=1"]))
assert solution.stats["integrator"] == "compiled"
left = [f for f in warnings.filters if f[2] is Experimental]
assert left == [("error", None, Experimental, None, 0)], left
"""


def test_numbas_experimental_warnings_are_silenced_only_where_it_compiles():
    """The compiled march's first-class functions make numba warn; porolines
    silences that where it makes them, and leaves the process's filters
    as they were (a user's "error" filter stands, and nothing escapes it)."""
    import subprocess
    import sys

    case = Path(__file__).resolve().parent.parent / "cases" / "q16.yaml"
    done = subprocess.run([sys.executable, "-c", f"CASE = {str(case)!r}\n" + WARNINGS],
                          capture_output=True, text=True, env={"OMP_NUM_THREADS": "1",
                                                                "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr


def test_the_march_records_the_kernels_it_builds_in():
    """numba's cache checks only dop853.py's stamp: the march records the
    digest of kernel.py it was compiled against, and compiles afresh (no
    cache) where they differ. Change KERNEL_SOURCE with kernel.py."""
    from porolines import dop853

    assert dop853.kernel_digest() == dop853.KERNEL_SOURCE, (
        "porolines/kernel.py changed: set dop853.KERNEL_SOURCE to "
        f"{dop853.kernel_digest()!r}")
    assert dop853.CACHE


@pytest.mark.parametrize("n", [4, 5, 6, 7, 50, 51, 400])
def test_the_twisted_elimination_solves_the_stress_system(n):
    """kernel.twisted_factor and twisted_solve (elimination from both ends
    to the middle row) against LAPACK's banded solve, on diagonally
    dominant systems of the stresses' form with off-diagonals spanning
    nine decades, as near a thin wall cell, for both parities of N."""
    from scipy.linalg import solve_banded

    from porolines import kernel

    rng = np.random.default_rng(n)
    low, up = (rng.random(n) * 10 ** rng.uniform(-3, 6, n) for _ in range(2))
    band = np.zeros((3, n))
    band[1], band[0, 1:], band[2, :-1] = 1 + low + up, -up[:-1], -low[1:]
    rhs = rng.standard_normal(n)
    pivots, solved = np.empty(n), np.empty(n)
    kernel.twisted_factor(low, up, pivots)
    kernel.twisted_solve(low, up, pivots, rhs, solved)
    exact = solve_banded((1, 1), band, rhs)
    residual = np.abs(rhs - (band[1] * solved + np.r_[band[0, 1:] * solved[1:], 0]
                             + np.r_[0, band[2, :-1] * solved[:-1]]))
    assert np.max(residual) < 1e-9 * np.max(np.abs(rhs) + band[1] * np.abs(solved))
    np.testing.assert_allclose(solved, exact, rtol=0, atol=1e-9 * np.max(np.abs(exact)))
    assert np.all(1 / pivots >= 1.0)  # every pivot at least 1: no growth


def test_outputs_come_in_whole_buffers_and_partial_ones_are_copied(monkeypatch):
    """A phase that ends on its steady event only (no duration) with many
    outputs: the march fills BUFFER of them a call (not one a call once the
    first BUFFER are out), and a block it hands over keeps no more than
    twice its rows alive (a buffer mostly empty is copied)."""
    from porolines.compiled import BUFFER
    from porolines.solution import Recording

    blocks = []
    defer = Recording.defer

    def counted(self, times, index, z, branch, resolve):
        blocks.append(z)
        defer(self, times, index, z, branch, resolve)

    monkeypatch.setattr(Recording, "defer", counted)
    case = dimensionless_case([dict(rate=ALPHA, until=["steady"])], beta=5.0, cells=40,
                              output_interval=0.01)
    sol = porolines.solve(case)
    outputs = len(sol["time"])
    assert outputs > 4 * BUFFER
    assert len(blocks) <= outputs // BUFFER + 2
    for block in blocks:
        owner = block if block.base is None else block.base
        assert owner.size <= 2 * block.size
