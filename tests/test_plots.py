"""The plots: what each figure shows, read back from its matplotlib objects
(legend texts, colour norms, tick labels, panels, the plotted numbers)
and checked against values computed here from the case."""

import math

import numpy as np
import pytest
from matplotlib.collections import LineCollection, PolyCollection, QuadMesh
from matplotlib import colormaps
from matplotlib.colors import to_rgb

import porolines
from porolines import plots, results
from porolines.casefile import load_case
from porolines.simulation import Simulation
from porolines.studies import relaxation_cycles

from helpers import A0, ALPHA, CASES, dimensionless_case, run

B_MM, A0_MM = 105.25, 1.25  # the cell of the shipped cases


def solved(case):
    """(solution, steady block without units) of a case, as ``porolines run``."""
    sim = Simulation(case)
    steady = {k: v for k, (v, _) in results.steady_block(sim).items()}
    return sim.solve(), steady


@pytest.fixture(scope="module")
def q16():
    """cases/q16.yaml, one cycle, on a coarser grid."""
    return solved(load_case(CASES / "q16.yaml", ["schedule.cycles=1", "numerics.cells=100"]))


@pytest.fixture(scope="module")
def staircase():
    """cases/rates.yaml: seven rates, each held until steady."""
    return solved(load_case(CASES / "rates.yaml", ["numerics.cells=100"]))


def legend_texts(legend):
    return [t.get_text() for t in legend.get_texts()]


def bands(ax):
    """The phase bands of a time plot: [(start, end, colour)] in time order."""
    found = []
    for patch in ax.patches:
        x = patch.get_x() if hasattr(patch, "get_x") else patch.get_xy()[:, 0].min()
        found.append((x, x + patch.get_width(), to_rgb(patch.get_facecolor())))
    return sorted(found)


def key_colours(legend):
    """Legend label -> colour of its patch (the bands' key)."""
    return {t.get_text(): to_rgb(h.get_facecolor())
            for t, h in zip(legend.get_texts(), legend.legend_handles) if hasattr(h, "get_width")}


def test_area_plot_keys_rates_in_a_legend_and_marks_the_port_area(q16):
    sol, steady = q16
    ax = plots.area_figure(sol, steady).axes[0]
    legend = ax.get_legend()
    port = math.pi * A0_MM**2  # mm^2, from the case's 1.25 mm
    assert legend_texts(legend) == ["injection, 16 mL/min", "no injection (relaxation)",
                                    "semi-analytic steady state",
                                    f"port area $\\pi a_0^2$ = {port:.3g} mm$^2$"]
    port_line = [line for line in ax.lines if line.get_linestyle() == "--"]
    assert np.allclose(port_line[0].get_ydata(), port, rtol=1e-9)
    assert [t.get_text() for t in ax.texts] == ["16 mL/min"]
    # the injection band is blue, the relaxation band orange, as the key says
    key = key_colours(legend)
    (s0, e0, c0), (s1, e1, c1) = bands(ax)
    assert (s0, e0, s1, e1) == pytest.approx((0, 135, 135, 270))
    assert c0 == key["injection, 16 mL/min"] and c1 == key["no injection (relaxation)"]
    assert c0 != c1
    assert ax.get_ylabel() == "cavity area [mm$^2$]" and ax.get_xlabel() == "time [s]"


def test_injection_phases_are_told_by_their_rate_not_their_name():
    case = dimensionless_case([dict(name="relaxation", rate=ALPHA, duration=10.0),
                               dict(name="injection", rate=0.0, duration=10.0)], cells=60)
    sol, steady = solved(case)
    ax = plots.area_figure(sol, steady).axes[0]
    key = key_colours(ax.get_legend())
    assert set(key) == {f"injection, alpha = {ALPHA:.3g}", "no injection (relaxation)"}
    (s0, e0, c0), (s1, e1, c1) = bands(ax)
    assert (s0, e0, s1, e1) == pytest.approx((0, 10, 10, 20))
    assert c0 == key[f"injection, alpha = {ALPHA:.3g}"]  # the phase named "relaxation"
    assert c1 == key["no injection (relaxation)"]
    assert [t.get_text() for t in ax.texts] == [f"alpha = {ALPHA:.3g}"]
    assert ax.get_ylabel() == "cavity area [$b^2$]"
    port = [line for line in ax.lines if line.get_linestyle() == "--"][0]
    assert port.get_ydata()[0] == pytest.approx(math.pi * A0**2, rel=1e-12)


def test_a_staircase_of_rates_is_shaded_and_labelled_per_rate(staircase):
    sol, steady = staircase
    rates = [f"{q} mL/min" for q in (4, 8, 12, 16, 20, 24, 28)]  # cases/rates.yaml
    ax = plots.area_figure(sol, steady).axes[0]
    assert [t.get_text() for t in ax.texts] == rates
    texts = legend_texts(ax.get_legend())
    assert texts[:7] == [f"injection, {q}" for q in rates]
    assert not any("relaxation" in t for t in texts)
    colours = [c for _, _, c in bands(ax)]
    key = key_colours(ax.get_legend())
    assert colours == [key[f"injection, {q}"] for q in rates]
    assert np.all(np.diff([sum(c) for c in colours]) < 0)  # darker for a higher rate
    # each band's label sits inside the band
    fig = ax.figure
    fig.draw_without_rendering()
    for (start, end, _), text in zip(bands(ax), ax.texts):
        extent = text.get_window_extent()
        (x0, _), (x1, _) = ax.transData.transform([(start, 0), (end, 0)])
        assert x0 < extent.x0 and extent.x1 < x1


def test_injection_pressure_plot_approaches_the_steady_wall_pressure(staircase):
    """The steady marks are p(a_ss) = alpha ln(b / a_ss) (steady sigma =
    -alpha ln(r / a_ss), p(b) = 0), and the run ends each phase on them."""
    sol, steady = staircase
    ax = plots.pressure_figure(sol, steady).axes[0]
    assert ax.get_ylabel() == "injection pressure $p(a)$ [$\\mathcal{K}$]"
    marks = [seg[0, 1] for c in ax.collections if isinstance(c, LineCollection)
             for seg in c.get_segments()]
    a_ss = steady["cavity_radius"] / (B_MM * 1e-3)
    expected = steady["alpha"] * np.log(1 / a_ss)
    np.testing.assert_allclose(marks, expected, rtol=1e-9)
    curve = ax.lines[0]
    np.testing.assert_array_equal(curve.get_ydata(), sol["injection pressure"])
    ends = [span.last for span in plots.phase_spans(sol)]
    np.testing.assert_allclose(sol["injection pressure"][ends], expected, rtol=2e-3)
    assert [t.get_text() for t in ax.texts][0] == "4 mL/min"


def test_injection_pressure_in_pascal_when_the_case_gives_the_modulus(tmp_path):
    """K = 2 kPa and k = K k / K: the pressure is shown in Pa, K times the
    dimensionless value."""
    text = (CASES / "q16.yaml").read_text().replace(
        "Kk: 8.862e-5 Pa*m^2", "bulk_modulus: 2 kPa\n  permeability: 4.431e-8 m^2")
    (tmp_path / "k.yaml").write_text(text)
    sol, steady = solved(load_case(tmp_path / "k.yaml", ["schedule.cycles=1",
                                                         "numerics.cells=60"]))
    ax = plots.pressure_figure(sol, steady).axes[0]
    assert ax.get_ylabel() == "injection pressure $p(a)$ [Pa]"
    mark = [c for c in ax.collections if isinstance(c, LineCollection)][0].get_segments()[0][0, 1]
    a_ss = steady["cavity_radius"][0] / (B_MM * 1e-3)
    assert mark == pytest.approx(2000 * steady["alpha"][0] * math.log(1 / a_ss), rel=1e-9)
    assert 10 < mark < 20  # about 14 Pa at 16 mL/min


def test_porosity_colours_are_one_sided_when_phi_has_one_sign():
    assert plots.porosity_colours(np.array([-0.02, 0.0])) == ("Reds_r", -0.02, 0.0)
    assert plots.porosity_colours(np.array([0.0, 0.03])) == ("Blues", 0.0, 0.03)


def test_porosity_colours_span_the_data_white_at_zero_when_phi_has_both_signs():
    cmap, low, high = plots.porosity_colours(np.array([-0.037, 0.0, 5.8e-6]))
    assert (low, high) == (-0.037, 5.8e-6)  # no empty half of the bar for the dilation
    full = colormaps["RdBu"]
    assert np.allclose(cmap(0.0), full(0.0))  # the largest compaction: the darkest red
    zero = -low / (high - low)  # where phi = 0 sits on the bar
    assert np.allclose(cmap(zero)[:3], full(0.5)[:3], atol=0.01)  # white
    assert np.allclose(cmap(1.0)[:3], full(0.5)[:3], atol=0.01)  # a tiny dilation: pale
    cmap, low, high = plots.porosity_colours(np.array([-0.01, 0.03]))
    assert (low, high) == (-0.01, 0.03)
    assert np.allclose(cmap(1.0), full(1.0)) and np.allclose(cmap(0.0), full(1 / 3), atol=0.01)


def test_spacetime_scale_of_a_run_with_a_trace_of_dilation_is_sized_to_it():
    sol = porolines.solve(load_case(CASES / "relaxation_unloading_0.2.yaml"))
    mesh = [c for c in plots.spacetime_figure(sol).axes[0].collections
            if isinstance(c, QuadMesh)][0]
    shown = mesh.get_array()
    assert 0 < shown.max() < 1e-4 and shown.min() < -0.03  # dilation 6e-6 at 400 cells
    assert (mesh.norm.vmin, mesh.norm.vmax) == (shown.min(), shown.max())


def test_spacetime_map_has_one_sided_colours_a_grey_cavity_and_plain_log_ticks(q16):
    sol, _ = q16
    fig = plots.spacetime_figure(sol)
    ax = fig.axes[0]
    mesh = [c for c in ax.collections if isinstance(c, QuadMesh)][0]
    phi = sol["porosity change"]
    assert phi.max() <= 0  # compaction only: the scale ends at phi = 0
    assert mesh.norm.vmax == 0 and mesh.norm.vmin == pytest.approx(phi.min(), rel=0.05)
    zero = np.array(mesh.cmap(mesh.norm(0.0))[:3])
    assert np.all(zero > 0.9)  # phi = 0 is (nearly) white
    cavity = [c for c in ax.collections if isinstance(c, PolyCollection)
              and not isinstance(c, QuadMesh)][0]
    grey = np.array(cavity.get_facecolor()[0][:3])
    assert np.abs(grey - zero).max() > 0.3  # the cavity is not the colour of phi = 0
    for value in np.linspace(mesh.norm.vmin, 0, 11):  # nor of any phi
        assert np.abs(grey - np.array(mesh.cmap(mesh.norm(value))[:3])).max() > 0.1
    fig.draw_without_rendering()
    low, high = ax.get_ylim()
    assert (low, high) == pytest.approx((A0_MM, B_MM), rel=1e-6)
    shown = [t.get_text() for t in ax.get_yticklabels() if low <= t.get_position()[1] <= high]
    assert shown == ["2", "5", "10", "20", "50", "100"]
    assert ax.get_ylabel() == "radius r [mm]"


def test_profiles_show_four_fields_labelled_by_rate(staircase):
    sol, steady = staircase
    fig = plots.profiles_figure(sol, steady)
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == [
        "radial displacement $u_r$ [mm]", "porosity $\\phi_f$",
        "effective stress $\\sigma'$ [$\\mathcal{K}$]", "fluid pressure $p$ [$\\mathcal{K}$]"]
    labels = legend_texts(fig.legends[0])
    assert labels == [f"steady, {q} mL/min" for q in (4, 8, 12, 16, 20, 24, 28)] + [
        "transient, end of the first phase of each rate"]
    assert not any("alpha" in label for label in labels)
    # the steady pressure at the wall is alpha ln(b / a_ss), the stress there 0
    stress, pressure = axes[2].lines[0], axes[3].lines[0]
    a_ss = steady["cavity_radius"][0] / (B_MM * 1e-3)
    assert pressure.get_ydata()[0] == pytest.approx(steady["alpha"][0] * math.log(1 / a_ss))
    assert stress.get_ydata()[0] == pytest.approx(0, abs=1e-12)
    assert pressure.get_xdata()[0] == pytest.approx(a_ss * B_MM)
    # the transient at the end of each rate's phase lies on its steady profile
    for ax in axes:
        steady_lines, transient = ax.lines[:7], ax.lines[7:]
        assert len(transient) == 7
        for s, t in zip(steady_lines, transient):
            y = np.interp(t.get_xdata(), s.get_xdata(), s.get_ydata())
            scale = np.abs(s.get_ydata()).max()
            assert np.abs(t.get_ydata() - y).max() < 0.02 * scale


def test_rates_plot_in_the_case_units(staircase):
    sol, steady = staircase
    ax = plots.rates_figure(sol, steady).axes[0]
    assert ax.get_xlabel() == "injection rate Q [mL/min]"
    np.testing.assert_allclose(ax.lines[0].get_xdata(), [4, 8, 12, 16, 20, 24, 28], rtol=1e-9)
    np.testing.assert_allclose(ax.lines[1].get_xdata(), [4, 8, 12, 16, 20, 24, 28], rtol=1e-9)
    np.testing.assert_allclose(ax.lines[1].get_ydata(), ax.lines[0].get_ydata(), rtol=2e-3)


@pytest.mark.parametrize("fmt, magic", [("png", b"\x89PNG"), ("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_plot_command_writes_every_plot_in_the_chosen_format(workdir, capsys, fmt, magic):
    case = workdir / "q16.yaml"
    assert run(capsys, "run", case, "--set", "schedule.cycles=1", "--set",
               "numerics.cells=60")[0] == 0
    status, out, err = run(capsys, "plot", workdir / "q16.h5", "--format", fmt)
    assert status == 0, err
    names = [f"q16_{kind}.{fmt}" for kind in ("area", "pressure", "spacetime", "profiles")]
    assert out.strip() == "wrote " + ", ".join(str(workdir / n) for n in names)
    for name in names:
        head = (workdir / name).read_bytes()[:200]
        assert head.startswith(magic), name
        # the space-time map is a raster inside PDF and SVG: 119 kB of SVG at
        # 400 cells, 30 MB when its cells were drawn as polygons
        assert (workdir / name).stat().st_size < 1_000_000, name
        if fmt == "svg":
            assert b"<svg" in (workdir / name).read_bytes()[:2000]


def test_plot_command_refuses_an_unknown_format(workdir, capsys):
    with pytest.raises(SystemExit) as stop:
        run(capsys, "plot", workdir / "q16.h5", "--format", "jpg")
    assert stop.value.code == 2
    assert "invalid choice: 'jpg'" in capsys.readouterr().err


def small_run(alpha):
    """A dimensionless injection and relaxation (beta = 5), on a coarse grid."""
    return porolines.solve(dimensionless_case([dict(rate=alpha, duration=30.0),
                                               dict(rate=0.0, duration=60.0)], beta=5.0,
                                              cells=60))


def half_marks(sol):
    port = math.pi * A0**2
    return [(c.start + c.half_time, c.half_area) for c in relaxation_cycles(sol, port)
            if c.half_time is not None]


def test_compare_plot_marks_half_times_and_drops_a_repeated_panel():
    one, two = small_run(ALPHA), small_run(2 * ALPHA)
    same = plots.overlay_figure([("a", one, half_marks(one)), ("b", one, half_marks(one))])
    assert len(same.axes) == 1  # both open to the same area: no normalised panel
    fig = plots.overlay_figure([("a", one, half_marks(one)), ("b", two, half_marks(two))])
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "area / largest area"
    top = fig.axes[0]
    key, = fig.legends
    assert legend_texts(key) == ["a", "b", "relaxation half-time"] and top.get_legend() is None
    fig.draw_without_rendering()  # the key lies below the panels, over none of their curves
    assert all(not key.get_window_extent().overlaps(ax.get_window_extent()) for ax in fig.axes)
    for curve, marker, sol in ((top.lines[0], top.lines[1], one), (top.lines[2], top.lines[3], two)):
        (t_half, area_half), = half_marks(sol)
        assert marker.get_marker() == "o" and marker.get_color() == curve.get_color()
        assert marker.get_xdata()[0] == t_half
        # the mark lies on its curve, half way between the largest and the port area
        assert np.interp(t_half, curve.get_xdata(), curve.get_ydata()) == pytest.approx(
            area_half, rel=2e-3)
        assert area_half == pytest.approx((sol["cavity area"].max() + math.pi * A0**2) / 2,
                                          rel=1e-3)
    # and on the normalised curves below, at the same times
    low = fig.axes[1]
    for curve, marker, sol in ((low.lines[0], low.lines[1], one), (low.lines[2], low.lines[3], two)):
        (t_half, area_half), = half_marks(sol)
        assert marker.get_xdata()[0] == t_half
        assert marker.get_ydata()[0] == pytest.approx(area_half / sol["cavity area"].max())
    assert fig.axes[1].get_xlim() == pytest.approx((0, 90))


def test_a_failed_save_keeps_the_plot_that_was_there(tmp_path, monkeypatch, q16):
    sol, steady = q16
    old = tmp_path / "q16_area.png"
    old.write_bytes(b"the plot before")
    fig = plots.area_figure(sol, steady)

    def fail(self, fname, **kwargs):
        with open(fname, "wb") as f:
            f.write(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(type(fig), "savefig", fail)
    with pytest.raises(KeyboardInterrupt):
        plots.save(fig, old)
    assert old.read_bytes() == b"the plot before"
    assert [p.name for p in tmp_path.iterdir()] == ["q16_area.png"]


def test_a_pressure_phase_is_keyed_by_its_pressure_and_marked_at_its_steady_area():
    """cases/pressure.yaml: the band says what was held (14 Pa), and the
    steady area marked is the one under that pressure."""
    sol, steady = solved(load_case(CASES / "pressure.yaml", ["numerics.cells=100"]))
    fig = plots.area_figure(sol, steady)
    ax = fig.axes[0]
    texts = legend_texts(ax.get_legend())
    assert "injection at 14 Pa" in texts and "no injection (relaxation)" in texts
    (marked,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    level = marked.get_segments()[0][0][1]
    assert level == pytest.approx(steady["cavity_area"][0] * 1e6, rel=1e-12)


def test_a_spherical_cell_plots_the_cavity_volume_and_the_port_volume():
    sol, steady = solved(load_case(CASES / "sphere.yaml", ["numerics.cells=100"]))
    ax = plots.area_figure(sol, steady).axes[0]
    assert ax.get_ylabel() == "cavity volume [mL]"
    port = [t for t in legend_texts(ax.get_legend()) if t.startswith("port volume")]
    expected = 4 / 3 * math.pi * 2.5e-3**3 * 1e6  # mL
    assert port == [f"port volume $\\frac{{4}}{{3}}\\pi a_0^3$ = {expected:.3g} mL"]
    curve = max(ax.get_lines(), key=lambda line: len(line.get_ydata()))
    np.testing.assert_allclose(curve.get_ydata(), sol["cavity volume"] * 1e6, rtol=1e-14)


def test_a_planar_cell_is_plotted_against_position_on_a_linear_axis():
    sol, steady = solved(load_case(CASES / "planar.yaml", ["numerics.cells=100"]))
    ax = plots.spacetime_figure(sol).axes[0]
    assert ax.get_yscale() == "linear" and ax.get_ylabel() == "position x [mm]"
    profiles = plots.profiles_figure(sol, steady).axes
    assert profiles[0].get_ylabel() == "displacement $u$ [mm]"
    assert profiles[-1].get_xlabel() == "position x [mm]"


def test_a_run_that_holds_a_pressure_plots_its_injection_rate():
    """cases/pressure.yaml: the rate against time (it follows the pressure),
    in mL/min, rising to the steady rate under 14 Pa, which is marked."""
    sol, steady = solved(load_case(CASES / "pressure.yaml", ["numerics.cells=100"]))
    assert "injection_rate" in dict(plots.figures(sol, steady))
    ax = plots.rate_figure(sol, steady).axes[0]
    assert ax.get_ylabel() == "injection rate Q [mL/min]"
    curve = max(ax.get_lines(), key=lambda line: len(line.get_ydata()))
    np.testing.assert_allclose(curve.get_ydata(), sol["injection rate"] * 6e7, rtol=1e-14)
    (marked,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert marked.get_segments()[0][0][1] == pytest.approx(steady["rate"][0] * 6e7, rel=1e-12)
    q16, q16_steady = solved(load_case(CASES / "q16.yaml", ["schedule.cycles=1",
                                                            "numerics.cells=50"]))
    assert "injection_rate" not in dict(plots.figures(q16, q16_steady))  # the rate is given


def test_a_held_pressure_of_zero_is_no_injection():
    """cases/pressure.yaml with its relaxation holding 0 Pa at the port: the
    state's injection pressure is 0 only to round-off (1e-21 K), but the band
    is the relaxation's, not an injection at 1e-18 Pa; fluid leaves through
    the port (a negative rate)."""
    sol, steady = solved(load_case(CASES / "pressure.yaml", [
        "numerics.cells=100", "schedule.phases.1.rate=null", "schedule.phases.1.pressure=0 Pa"]))
    assert sol.phase_controls == ["pressure", "pressure"]
    assert sol["injection rate"][sol.phase == 1].min() < 0
    assert [s.held for s in plots.phase_spans(sol)] == [("pressure", 14 / 2000), ("pressure", 0.0)]
    texts = legend_texts(plots.area_figure(sol, steady).axes[0].get_legend())
    assert "injection at 14 Pa" in texts and "no injection (relaxation)" in texts
    assert not [t for t in texts if t.startswith("injection at") and t != "injection at 14 Pa"]


def test_rates_are_shown_in_the_unit_the_case_gives_them_in(tmp_path, capsys):
    """'3.3 L/min' stays 3.3 L/min (not 3.3e+03 mL/min) in plots, steady and export."""
    given = ["--set", "schedule.phases.0.rate=3.3 L/min", "--set", "schedule.cycles=1",
             "--set", "numerics.cells=40"]
    status, out, _ = run(capsys, "steady", CASES / "q16.yaml", *given)
    assert status == 0 and out.startswith("3.3 L/min: cavity radius")
    assert run(capsys, "run", CASES / "q16.yaml", *given, "-o", tmp_path / "l.h5",
               "--no-plots")[0] == 0
    sol, attrs = results.read(tmp_path / "l.h5")
    legend = plots.area_figure(sol, attrs["steady"]).axes[0].get_legend()
    assert "injection, 3.3 L/min" in legend_texts(legend)
    assert run(capsys, "export", tmp_path / "l.h5")[0] == 0
    head, first = (tmp_path / "l.csv").read_text().splitlines()[:2]
    column = head.split(",").index("injection_rate [L/min]")
    assert float(first.split(",")[column]) == pytest.approx(3.3, rel=1e-12)


def test_the_case_unit_of_rates_is_its_first_nonzero_rate_with_units():
    base = load_case(CASES / "q16.yaml").scales()
    text = "schedule:\n  phases:\n    - {rate: 0 L/min}\n    - {rate: 5 uL/s}\n    - {rate: 2 L/min}\n"
    factor, unit = base.in_case_units(text, [0.0, 5e-9, 2 / 60e3], ["rate"] * 3).rate_unit
    assert unit == "uL/s" and factor == pytest.approx(1e9)
    assert base.in_case_units("schedule: {phases: [{rate: 0.004}]}", [0.004], ["rate"]) == base
    assert base.in_case_units("", [], []) == base  # a case built in Python: mL/min
    assert base.in_case_units(text, [0.0, 5e-9, 2 / 60e3], ["rate"] * 3).format(
        "rate", 1e-9 / base.rate) == "1 uL/s"
