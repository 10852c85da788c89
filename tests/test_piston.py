"""Mechanical driving: a rigid piston at the wall under a held load or a
held velocity (MODEL.md, Mechanical driving; porolines.residual), checked
against Terzaghi's series, the closed-form rest states, exact kinematics,
solid volume, and the independent solver of tests/piston_reference.py."""

import numpy as np
import pytest

import porolines
from helpers import dimensionless_case, run
from piston_reference import terzaghi_degree
from porolines.casefile import load_case
from porolines.errors import CaseError

DIMENSION = {"planar": 1, "cylindrical": 2, "spherical": 3}


def rest_radius(a0, phi, d):
    """The wall at rest with a uniform porosity change phi: a^d = (a0^d - phi) / (1 - phi)."""
    return ((a0**d - phi) / (1 - phi)) ** (1 / d)


def terzaghi_error(load, cells=400, integrator="auto", law="linear", beta=0.0, a0=0.1):
    """max |U - U_Terzaghi| over a planar run under ``load`` (P/K) on an
    impermeable piston, U = (a - a0) / (a_inf - a0), T_v = t / (1 - a0)^2."""
    case = dimensionless_case([dict(load=load, duration=2.0)], beta=beta, law=law,
                              law_parameters={"elastic": "linear"} if law == "kelvin-voigt" else None,
                              geometry="planar", a0=a0, piston="impermeable", cells=cells,
                              rtol=1e-9, output_interval=0.01, integrator=integrator)
    sol = porolines.solve(case)
    a_inf = rest_radius(a0, -load, 1)
    U = (sol["cavity radius"] - a0) / (a_inf - a0)
    return float(np.max(np.abs(U - terzaghi_degree(sol["time"] / (1 - a0) ** 2))))


def test_terzaghi_consolidation_to_1e_3_shrinking_with_the_load():
    """Goal 1: the small-load limit is Terzaghi's, and the difference is the
    large-deformation correction, O(P/K): 6.1e-5, 6.2e-4, 6.2e-3 at P/K =
    1e-4, 1e-3, 1e-2 (README, Mechanical driving)."""
    errors = [terzaghi_error(load) for load in (1e-4, 1e-3, 1e-2)]
    assert errors[0] < 1e-3 / 10
    for small, large in zip(errors, errors[1:]):
        assert 9 < large / small < 11  # in proportion to P/K
    # converged in the grid: doubling the cells moves it by 1 % (the early
    # times' boundary layer at the drained rim: 6.08, 6.14, 6.16e-5 at 400, 800, 1600)
    assert abs(terzaghi_error(1e-4, cells=800) - errors[0]) < 0.02 * errors[0]


def test_terzaghi_with_a_little_viscosity_on_both_integrators():
    """A Kelvin-Voigt packing with beta -> 0 consolidates as the elastic one:
    DOP853 on the reduced ODE and IDA on the DAE agree with each other to
    the tolerance and with Terzaghi to the viscous delay, O(beta)."""
    explicit = terzaghi_error(1e-4, cells=200, integrator="explicit", law="kelvin-voigt", beta=1e-4)
    ida = terzaghi_error(1e-4, cells=200, integrator="ida", law="kelvin-voigt", beta=1e-4)
    assert explicit < 1e-3 and ida < 1e-3
    assert abs(explicit - ida) < 1e-5


@pytest.mark.parametrize("geometry", DIMENSION)
@pytest.mark.parametrize("piston", ["impermeable", "drained"])
def test_rest_under_load_is_the_closed_form(geometry, piston):
    """Goal 2: under a load P the packing comes to rest with sigma = -P and
    phi = f^-1(-P) = -P^(2/3) (Hertz) throughout, and the wall at a^d =
    (a0^d - phi)/(1 - phi), to 1e-10; the solid volume is conserved to
    round-off at every output; then unloaded, it returns to a0."""
    load, a0, d = 0.2, 0.1, DIMENSION[geometry]
    case = dimensionless_case([dict(load=load, duration=400.0), dict(load=0.0, duration=3000.0)],
                              beta=1.0, geometry=geometry, a0=a0, piston=piston, cells=100,
                              rtol=1e-10, atol=1e-13, output_interval=50.0)
    sol = porolines.solve(case)
    loaded = sol.phase_slice(0).stop - 1
    phi = -load ** (2 / 3)
    assert abs(sol["cavity radius"][loaded] / rest_radius(a0, phi, d) - 1) < 1e-10
    # the fields to the integration error that the many steps of a long rest accumulate
    assert np.max(np.abs(sol["porosity change"][loaded] - phi)) < 1e-8
    assert np.max(np.abs(sol["stress"][loaded] + load)) < 1e-8
    assert abs(sol["piston load"][loaded] - load) < 1e-12
    state = sol.history.state(sol.kinematics, slice(None))
    solid = state.geometry.inner_volume(1.0) - state.geometry.inner_volume(state.a) \
        - np.sum(state.phi * state.volumes, axis=-1)
    assert np.max(np.abs(solid / solid[0] - 1)) < 1e-12
    assert abs(sol["cavity radius"][-1] / a0 - 1) < 1e-3  # recovering: Hertz is soft near 0


@pytest.mark.parametrize("integrator", ["compiled", "explicit", "ida"])
@pytest.mark.parametrize("piston", ["impermeable", "drained"])
def test_a_held_velocity_moves_the_wall_exactly(integrator, piston):
    """Under displacement control a = a0 + V t exactly (the kinematic
    condition is the control), and held still the packing relaxes to the
    uniform compaction its volume allows, phi = -(a^d - a0^d)/(1 - a^d),
    the load on the piston to -f(phi)."""
    a0, V, d = 0.1, 0.05, 2
    case = dimensionless_case([dict(wall_velocity=V, duration=2.0),
                               dict(wall_velocity=0.0, duration=600.0)], beta=1.0, a0=a0,
                              piston=piston, cells=100, rtol=1e-10, atol=1e-13,
                              output_interval=0.5, integrator=integrator)
    sol = porolines.solve(case)
    t, a = sol["time"], sol["cavity radius"]
    assert np.max(np.abs(a - (a0 + V * np.minimum(t, 2.0)))) < 1e-9
    end = a0 + 2 * V
    phi = -(end**d - a0**d) / (1 - end**d)
    assert abs(sol["piston load"][-1] / abs(phi) ** 1.5 - 1) < 1e-8


def test_hysteretic_recovery_slows_with_the_unloading_viscosity(tmp_path, capsys):
    """Goal 3: load, then unload; a hysteretic packing (the exact switch)
    recovers more slowly the larger its unloading viscosity, and
    ``porolines compare`` reports each run's half-time of recovery."""
    made = []
    for ratio in (0.2, 2.0):
        path = tmp_path / f"u{ratio}.yaml"
        path.write_text(f"""dimensionless: {{a0: 0.1, beta: 1.0, geometry: planar, piston: impermeable}}
law: {{name: hysteretic, parameters: {{elastic: hertz, unloading: {ratio}}}}}
schedule:
  phases:
    - {{load: 0.05, duration: 60}}
    - {{load: 0, duration: 300}}
numerics: {{cells: 100, output_interval: 0.5}}
""")
        made.append(path)
    status, out, err = run(capsys, "compare", *made, "-o", tmp_path / "study", "--workers", 1)
    assert status == 0, err
    rows = [line.split(",") for line in (tmp_path / "study" / "compare.csv").read_text().splitlines()]
    header = rows[0]
    column = next(k for k, name in enumerate(header) if name.startswith("half_time"))
    fast, slow = (float(rows[k][column]) for k in (1, 2))
    assert 0 < fast < slow


BAD = [
    ("piston: impermeable", "- {wall_velocity: 0.5, duration: 2}",
     "schedule.phases.0.wall_velocity: the piston would be driven through the rim"),
    ("piston: impermeable", "- {load: 2.0, duration: 2}",
     "schedule.phases.0.load: 2 K would compact the packing to zero porosity"),
    ("piston: impermeable", "- {rate: 0.004, duration: 2}",
     "schedule.phases.0: Value error, 'rate' does not drive an impermeable piston"),
    ("", "- {load: 0.01, duration: 2}",
     "schedule.phases.0: Value error, 'load' does not drive a fluid-filled cavity"),
    ("piston: drained", "- {wall_velocity: 0.01, duration: 2, until: [steady]}",
     "line 5: schedule.phases.0: Value error, a phase that holds the wall's velocity ends on its duration"),
]


@pytest.mark.parametrize("piston, phase, message", BAD)
def test_bad_piston_input_is_one_line_exit_2(tmp_path, capsys, piston, phase, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"""dimensionless: {{a0: 0.1, beta: 1, geometry: planar, porosity: 0.5, {piston}}}
law: {{name: kelvin-voigt, parameters: {{elastic: hertz}}}}
schedule:
  phases:
    {phase}
""".replace(", }", "}"))
    status, out, err = run(capsys, "validate", path)
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{path}: {message}" in err, err


def test_a_drained_piston_needs_a_constant_permeability(tmp_path):
    path = tmp_path / "kc.yaml"
    path.write_text("""dimensionless: {a0: 0.1, beta: 1, geometry: planar, piston: drained, porosity: 0.5}
permeability: {name: kozeny-carman}
schedule: {phases: [{load: 0.01, duration: 2}]}
""")
    with pytest.raises(CaseError, match="a drained piston is modelled with a constant permeability"):
        load_case(path)


def test_steady_report_of_a_load(capsys):
    """``steady --json``: the load held, the wall's rest position, the force
    per unit area on the piston."""
    import json

    from helpers import CASES

    status, out, err = run(capsys, "steady", "--json", CASES / "consolidation.yaml")
    assert status == 0, err
    (entry,) = json.loads(out)["phases"]
    phi = -0.01 ** (2 / 3)
    assert entry["control"] == "load" and entry["load_Pa"] == pytest.approx(20.0, rel=1e-12)
    assert entry["cavity_radius"] == pytest.approx(rest_radius(0.05, phi, 1), rel=1e-12)


def test_a_piston_run_continued_from_its_file_equals_the_whole_run(tmp_path):
    """Restart: the consolidation case's loading alone, written to a file
    (its piston stored with the grid), continued through the unloading:
    the outputs of the whole run, bit for bit; and the file read back knows
    its piston (its load, its fields)."""
    from helpers import CASES
    from porolines import results

    text = (CASES / "consolidation.yaml").read_text()
    whole_path, loading_path = tmp_path / "whole.yaml", tmp_path / "loading.yaml"
    whole_path.write_text(text)
    loading_path.write_text("\n".join(line for line in text.splitlines()
                                      if "name: unloading" not in line) + "\n")
    fast = ["numerics.cells=100"]
    first = porolines.Simulation(load_case(loading_path, fast)).solve(output=tmp_path / "one.h5")
    assert first.completed and first.kinematics.piston == "impermeable"
    stored, _ = results.read(tmp_path / "one.h5")
    assert "piston load" in stored and "injection pressure" not in stored
    np.testing.assert_array_equal(stored["piston load"], first["piston load"])
    np.testing.assert_array_equal(stored["solid velocity"], first["solid velocity"])
    whole = load_case(whole_path, fast)
    continued, direct = porolines.solve(whole, restart=tmp_path / "one.h5"), porolines.solve(whole)
    for name in ("cavity radius", "piston load", "stress"):
        np.testing.assert_array_equal(continued[name], direct[name], err_msg=name)


@pytest.mark.parametrize("geometry", DIMENSION)
@pytest.mark.parametrize("piston", ["impermeable", "drained"])
@pytest.mark.parametrize("control, value", [("load", 0.2), ("wall_velocity", 0.05)])
@pytest.mark.parametrize("integrator", ["compiled", "explicit", "ida"])
def test_second_order_against_an_independent_solver(geometry, piston, control, value, integrator):
    """Goal 2: the transient (Kelvin-Voigt on Hertz, beta = 1; driven for 2
    T_pe, then the load removed or the piston stopped for 2 T_pe) converges
    at second order to tests/piston_reference.py (Lagrangian nodes, sharing
    nothing with the core; Richardson-extrapolated from 200 and 400 nodes):
    in the wall's position under a load, in the load under a velocity, on
    both integrators.
    Measured: errors 2.6e-5 / 6.5e-6 / 1.6e-6 at N = 50 / 100 / 200
    (cylindrical, impermeable, load), every ratio 4.00; the largest at N =
    100, 2.5e-5 (spherical, impermeable, velocity)."""
    import piston_reference

    d, times = DIMENSION[geometry], np.arange(0, 4.0001, 0.25)
    elastic = lambda phi: phi * np.abs(phi) ** 0.5  # noqa: E731  (Hertz)
    kind = "load" if control == "load" else "velocity"
    reference = piston_reference.solve_piston_phases(
        d, 0.1, elastic, 1.0, [(kind, value, 2.0), (kind, 0.0, 2.0)], times, piston=piston,
        cells=200, richardson=True)
    errors = []
    for cells in (50, 100):
        case = dimensionless_case([{control: value, "duration": 2.0}, {control: 0.0, "duration": 2.0}],
                                  beta=1.0, geometry=geometry, a0=0.1, piston=piston, cells=cells,
                                  rtol=1e-10, atol=1e-13, output_interval=0.25,
                                  integrator=integrator)
        sol = porolines.solve(case)
        keep = sol.distinct
        if control == "load":
            errors.append(np.max(np.abs(sol["cavity radius"][keep] / reference.a - 1)))
        else:
            errors.append(np.max(np.abs(sol["piston load"][keep] - reference.load))
                          / np.max(np.abs(reference.load)))
    assert errors[1] < 3e-5
    assert 3.8 < errors[0] / errors[1] < 4.2


def fitted_viscosity(tmp_path, capsys, name: str, truth: str, d: int, measure: str,
                     times: np.ndarray, noise: float, seed: int) -> list[float]:
    """The 95 % interval (Pa s) of the skeleton's viscosity fitted to data
    of the shipped case ``name`` that tests/piston_reference.py made at
    ``truth`` (a --set value) in d dimensions, at ``times`` (s), with
    Gaussian noise of ``noise`` of the largest value: the piston's
    ``measure``, "position" (written in mm) or "load" (Pa)."""
    import json

    import piston_reference
    from helpers import CASES

    case = load_case(CASES / name, [f"packing.skeleton_viscosity={truth}"])
    params, scales = case.parameters(), case.scales()
    elastic = lambda phi: phi * np.abs(phi) ** 0.5  # noqa: E731  (Hertz)
    phases = [("load", p.pressure, p.duration) if p.control == "load"
              else ("velocity", p.velocity, p.duration) for p in params.phases]
    made = piston_reference.solve_piston_phases(d, params.a0, elastic, params.beta, phases,
                                                times / scales.time, cells=200, richardson=True)
    values, unit, shown = ((made.a * scales.length, "mm", 1e3) if measure == "position"
                           else (made.load * scales.stress, "Pa", 1.0))
    noisy = values + np.random.default_rng(seed).normal(0, noise * values.max(), times.size)
    data = tmp_path / f"{measure}.csv"
    data.write_text(f"# made by tests/piston_reference.py\ntime [s], {measure} [{unit}]\n" +
                    "".join(f"{float(t)!r}, {float(x) * shown!r}\n" for t, x in zip(times, noisy)))
    status, out, err = run(capsys, "fit", CASES / name, "--data", data,
                           "--fit", "packing.skeleton_viscosity", "--set", "numerics.cells=100",
                           "--intervals", "linearised", "--workers", 1, "--json",
                           "-o", tmp_path / "fitted.yaml")
    assert status == 0, err
    (estimate,) = json.loads(out)["parameters"]
    return estimate["interval_95"]


def test_a_fit_to_piston_positions_made_by_the_independent_solver(tmp_path, capsys):
    """Goal 4: fit the skeleton's viscosity to the piston's positions in
    cases/consolidation.yaml, data made by tests/piston_reference.py (not
    porolines) at eta = 2e4 Pa s with 0.2 % noise: the 95 % interval holds
    the truth (measured: 20008 +- 43); positions beyond the rim, and a
    piston's data for a fluid cell, are refused in one line."""
    from helpers import CASES

    low, high = fitted_viscosity(tmp_path, capsys, "consolidation.yaml", "2e4 Pa*s", 1,
                                 "position", np.arange(2.0, 600.0, 6.0), 2e-3, 5)
    assert low < 2e4 < high and high - low < 0.1 * 2e4
    data = tmp_path / "bad.csv"
    data.write_text("time [s], position [mm]\n1, 5\n2, 120\n3, 6\n")
    status, _, err = run(capsys, "fit", CASES / "consolidation.yaml", "--data", data)
    assert status == 2 and "reach the rim" in err and len(err.strip().splitlines()) == 1
    status, _, err = run(capsys, "fit", CASES / "planar.yaml", "--data", data)
    assert status == 2 and "has no piston" in err, err


def test_a_fit_to_piston_loads_made_by_the_independent_solver(tmp_path, capsys):
    """Goal 4, under displacement control: fit the skeleton's viscosity to
    the load on the pressuremeter's probe (cases/pressuremeter.yaml), loads
    made by tests/piston_reference.py at eta = 1e4 Pa s with noise of 0.5 %
    of the largest: the 95 % interval holds the truth (measured: 9983 +- 23)."""
    times = np.concatenate([np.arange(0.5, 6.0, 0.5), np.arange(8.0, 300.0, 8.0)])  # s
    low, high = fitted_viscosity(tmp_path, capsys, "pressuremeter.yaml", "1e4 Pa*s", 2,
                                 "load", times, 5e-3, 8)
    assert low < 1e4 < high and high - low < 0.05 * 1e4


def test_a_piston_drawn_back_faster_than_the_packing_follows_is_said_to_pull(tmp_path, capsys):
    """Drawn back quickly after a compression, the piston pulls the viscous
    packing after it: the load goes negative, a tension that a packing
    without cohesion cannot bear; the run summary says so, once, under
    that phase, and not under the others."""
    path = tmp_path / "pull.yaml"
    path.write_text("""dimensionless: {a0: 0.1, beta: 1.0, geometry: planar, piston: impermeable}
law: {name: kelvin-voigt, parameters: {elastic: hertz}}
schedule:
  phases:
    - {name: push, wall_velocity: 0.05, duration: 1}
    - {name: pull, wall_velocity: -0.05, duration: 1}
numerics: {cells: 60, output_interval: 0.1}
""")
    status, out, err = run(capsys, "run", path, "--no-plots")
    assert status == 0, err
    lines = out.splitlines()
    said = [k for k, line in enumerate(lines) if "piston load negative" in line]
    assert len(said) == 1 and lines[said[0] - 1].startswith("  pull:"), out
    sol = porolines.solve(load_case(path))
    assert "the packing in tension" in lines[said[0]]
    assert f"{sol['piston load'].min():.3g}" in lines[said[0]]
