"""Plots of a result, built as matplotlib figures (no display needed) and
written by :func:`save` as PNG, PDF or SVG (``FORMATS``).

Of a run (:func:`figures`, written by :func:`all_plots`):

- ``area``: cavity area against time (as Fig. 2a; its volume in a
  spherical or planar cell), each phase shaded by its injection rate or
  held pressure, the semi-analytic steady area of each and the port's
  marked;
- ``pressure``: the injection pressure p(a) against time, shaded alike,
  with the steady injection pressure of each rate;
- ``injection_rate``: the injection rate against time, when phases hold a
  pressure (the rate then follows), with the steady rate under each;
- ``spacetime``: the porosity change against radius and time, the cavity
  (or the piston's travel) drawn in grey;
- ``profiles``: steady radial displacement and porosity (as Fig. 4),
  effective stress and fluid pressure against r, semi-analytic, with the
  transient's profiles at the end of the first phase of each rate;
- ``rates``: steady cavity area against injection rate (as Fig. 2c), when
  the case has several injection rates.

Of a run driven by a piston, in place of ``area``, ``pressure`` and
``profiles``: ``position``, the piston's position a(t), and ``load``, the
load on it, each shaded by the load or the velocity held, with the rest
position and load under each load marked.

Of a study: :func:`overlay_figure` (compare), :func:`sweep`, :func:`fit`, :func:`laws`
(a fit's comparison of laws).
Every value is shown in the units :mod:`porolines.scales` gives people.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps, ticker
from matplotlib.colors import ListedColormap, to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .errors import Interrupted
from .files import replacing
from .scales import HELD, display
from .outputs import stored_name
from .solution import Solution

FORMATS = ("png", "pdf", "svg")
TEX = {"mm^2": "mm$^2$", "b^2": "$b^2$", "b": "$b$", "T_pe": "$T_{pe}$", "alpha": r"$\alpha$",
       "K": r"$\mathcal{K}$", "b^3": "$b^3$", "A b": "$A b$"}
RELAXATION = "tab:orange"  # phases without injection
CAVITY = "0.6"  # the cavity (fluid only) in the space-time map
SHADE = 0.3  # how much of a phase's colour its band shows (the rest white)


def _shown(sol: Solution, name: str) -> tuple[float, str]:
    """The factor from a variable's stored values to display units, and the
    unit as an axis label."""
    factor, unit = sol.scales.shown(sol.units(name), sol.quantity(name))
    return factor, TEX.get(unit, unit)


@dataclass(frozen=True)
class Span:
    """The outputs of one phase: first and last time (the solution's time
    units), its dimensionless injection rate alpha at its end, its name,
    the index of its last output, and what it held: ``("rate", alpha)``,
    ``("pressure", P/K)``, ``("load", P/K)`` or ``("wall_velocity", V)``."""

    start: float
    end: float
    alpha: float
    name: str
    last: int
    held: tuple = ("rate", 0.0)

    @property
    def injecting(self) -> bool:
        """Whether the phase drives the packing: injects, loads or moves the piston."""
        return self.held[1] != 0

    def label(self, sol: Solution) -> str:
        """What the phase held, in the case's units: '16 mL/min', '14 Pa'."""
        control, value = self.held
        return sol.scales.format(HELD[control], value, 3)


def phase_spans(sol: Solution) -> list[Span]:
    """Every phase that has outputs, with the rate it injected at (read
    from the solver's state), and what it held (:meth:`Solution.held`)."""
    t, spans = sol["time"], []
    for index, name in enumerate(sol.phase_names):
        rows = np.flatnonzero(sol.phase == index)
        if rows.size:
            alpha = float(sol.history.alpha[rows[-1]])
            spans.append(Span(float(t[rows[0]]), float(t[rows[-1]]), alpha, name,
                              int(rows[-1]), sol.held(index)))
    return spans


# what a phase holds -> the colour map of its bands, the colour of one, its label
BANDS = {"rate": ("Blues", "tab:blue", "injection, {}"),
         "pressure": ("Greens", "tab:green", "injection at {}"),
         "load": ("Purples", "tab:purple", "load {}"),
         "wall_velocity": ("Greens", "tab:green", "piston moving at {}")}


def rate_key(sol: Solution, spans: list[Span]) -> dict[tuple, tuple[tuple, str]]:
    """What a phase held -> (band colour, legend label) for each of
    ``spans``: relaxation (no injection, no load, the piston still) orange,
    one injection rate (or pressure, load, velocity) blue (green, purple,
    green), several in shades darkening with the value, each labelled in
    the case's units."""
    key = {}
    for control, (colours, base, words) in BANDS.items():
        held = sorted({s.held for s in spans if s.injecting and s.held[0] == control})
        for i, target in enumerate(held):
            colour = _light(base) if len(held) == 1 else \
                colormaps[colours](0.1 + 0.45 * i / (len(held) - 1))[:3]  # the lighter half
            key[target] = (colour, words.format(next(s for s in spans if s.held == target)
                                                .label(sol)))
    if any(not s.injecting for s in spans):
        key["relaxation"] = (_light(RELAXATION), "unloaded, or the piston still"
                             if sol.kinematics.piston else "no injection (relaxation)")
    return key


def _key_of(span: Span):
    return span.held if span.injecting else "relaxation"


def _light(colour) -> tuple:
    """``colour`` blended with white, a band behind curves (opaque, so that
    its legend patch shows the same colour)."""
    return tuple(1 - SHADE * (1 - c) for c in to_rgb(colour))


def _time_axes(sol: Solution, steady: dict, variable: str, steady_values, ylabel: str):
    """A figure of ``variable`` against time with its phases shaded by rate
    and ``steady_values`` (one per alpha of ``steady``, result units) marked
    over the phases of that rate. Returns the figure, its axes and its
    legend handles so far (:func:`_finish` completes it)."""
    t, k = sol["time"], _shown(sol, variable)[0]
    shown, spans = sol[variable] * k, phase_spans(sol)
    key = rate_key(sol, spans)
    fig = Figure(figsize=(7, 4.2), layout="constrained")
    ax = fig.subplots()
    for s in spans:
        ax.axvspan(s.start, s.end, color=key[_key_of(s)][0], lw=0)
    ax.plot(t, shown, color="k", lw=1.5)
    handles = [Patch(color=colour, label=label) for colour, label in key.values()]
    held_stress = [-sol.scales.to_model("stress", profile[-1])  # -sigma(b), the profile's end
                   for profile in steady.get("stress", [])]
    targets = {"rate": list(steady.get("alpha", [])), "pressure": held_stress,
               "load": held_stress}
    marked = False
    for s in spans:
        control, value = s.held
        match = [i for i, v in enumerate(targets.get(control, []))
                 if s.injecting and np.isclose(v, value, rtol=1e-9, atol=0)]
        if match:
            ax.hlines(steady_values[match[0]] * k, s.start, s.end, colors="0.25", lw=1,
                      linestyles=(0, (1, 2)))
            marked = True
    if marked:
        handles.append(Line2D([], [], color="0.25", lw=1, ls=(0, (1, 2)),
                              label="semi-analytic steady state"))
    ax.set_xlabel(f"time [{_shown(sol, 'time')[1]}]")
    ax.set_ylabel(ylabel)
    if t[-1] > t[0]:  # a run whose only phase ended at its start has one time
        ax.set_xlim(t[0], t[-1])
    low, top = min(0.0, shown.min()), max([shown.max(), *(v * k for v in steady_values)])
    ax.set_ylim(1.15 * low, 1.15 * top if top > 0 else 1)  # room for the band labels
    return fig, ax, handles


def _finish(fig: Figure, ax, sol: Solution, handles) -> Figure:
    """The colour key above the axes, clear of the data; then each
    injection band's rate written at the top of the band, where it fits in
    the band's width (a short phase stays unlabelled; the key gives its
    colour)."""
    ax.legend(handles=handles, loc="lower left", bbox_to_anchor=(0, 1.01, 1, 0.1),
              mode="expand", ncol=min(3, len(handles)), fontsize=8, frameon=False,
              borderaxespad=0)
    labels = [(s, ax.text((s.start + s.end) / 2, 0.98, s.label(sol),
                          transform=ax.get_xaxis_transform(), ha="center", va="top",
                          fontsize=7, color="0.15"))
              for s in phase_spans(sol) if s.injecting]
    fig.draw_without_rendering()  # lays the figure out: the bands' final widths
    fig.set_layout_engine("none")  # and keeps that layout: saving need not redo it
    for s, text in labels:
        (x0, _), (x1, _) = ax.transData.transform([(s.start, 0), (s.end, 0)])
        if text.get_window_extent().width > 0.95 * (x1 - x0):
            text.remove()
    return fig


def area_figure(sol: Solution, steady: dict) -> Figure:
    """Cavity area against time (Fig. 2a), phases shaded by rate, the steady
    area of each rate and the port area pi a0^2 marked (the cavity's volume
    and the port's in a spherical or planar cell)."""
    name = sol.size_name
    k, label = _shown(sol, name)
    fig, ax, handles = _time_axes(sol, steady, name, steady.get(stored_name(name), []),
                                  f"{name} [{label}]")
    geometry = sol.kinematics.geometry
    port = sol.scales.from_model(sol.quantity(name), float(geometry.size(sol.kinematics.a0))) * k
    ax.axhline(port, color="tab:red", lw=1.2, ls="--")
    formula = geometry.size_formula("a_0")
    handles.append(Line2D([], [], color="tab:red", lw=1.2, ls="--",
                          label=f"port {sol.measure} ${formula}$ = {port:.3g} {label}"))
    return _finish(fig, ax, sol, handles)


def position_figure(sol: Solution, steady: dict) -> Figure:
    """The piston's position a(t) against time, phases shaded by the load
    or velocity held, the rest position under each load and the start a0
    marked."""
    k, label = _shown(sol, "cavity radius")
    fig, ax, handles = _time_axes(sol, steady, "cavity radius", steady.get("cavity_radius", []),
                                  f"piston position $a$ [{label}]")
    start = sol.scales.from_model("length", sol.kinematics.a0) * k
    ax.axhline(start, color="tab:red", lw=1.2, ls="--")
    handles.append(Line2D([], [], color="tab:red", lw=1.2, ls="--",
                          label=f"start $a_0$ = {start:.3g} {label}"))
    ax.set_ylim(0.95 * start, None)
    return _finish(fig, ax, sol, handles)


def load_figure(sol: Solution, steady: dict) -> Figure:
    """The load on the piston P = p(a) - sigma(a) against time, phases
    shaded by what they held, with each load held marked over its phases
    (the packing at rest under it)."""
    label = _shown(sol, "piston load")[1]
    loads = [-profile[-1] for profile in steady.get("stress", [])]
    fig, ax, handles = _time_axes(sol, steady, "piston load", loads,
                                  f"load on the piston $P$ [{label}]")
    return _finish(fig, ax, sol, handles)


def pressure_figure(sol: Solution, steady: dict) -> Figure:
    """The injection pressure p(a) against time, phases shaded by rate, with
    the steady injection pressure of each rate (the steady p at the wall)."""
    label = _shown(sol, "injection pressure")[1]
    walls = [profile[0] for profile in steady.get("pressure", [])]
    fig, ax, handles = _time_axes(sol, steady, "injection pressure", walls,
                                  f"injection pressure $p(a)$ [{label}]")
    return _finish(fig, ax, sol, handles)


def rate_figure(sol: Solution, steady: dict) -> Figure:
    """The injection rate against time (of a run in which phases hold a
    pressure, so that the rate follows), phases shaded by what they held,
    with the steady rate under each pressure."""
    label = _shown(sol, "injection rate")[1]
    fig, ax, handles = _time_axes(sol, steady, "injection rate", list(steady.get("rate", [])),
                                  f"injection rate Q [{label}]")
    return _finish(fig, ax, sol, handles)


def profiles_figure(sol: Solution, steady: dict) -> Figure:
    """Steady u_r, porosity, effective stress and fluid pressure against r
    (semi-analytic, one curve per rate), and the transient's profiles at the
    last output of the first phase of each rate."""
    kr, r_label = _shown(sol, "r")
    ks, s_label = _shown(sol, "stress")
    porosity = "porosity" in sol and "porosity" in steady
    moved = "radial displacement $u_r$" if sol.kinematics.geometry.dimension > 1 else "displacement $u$"
    panels = [("displacement", "displacement", kr, f"{moved} [{r_label}]"),
              ("porosity" if porosity else "porosity_change",
               "porosity" if porosity else "porosity change", 1.0,
               "porosity $\\phi_f$" if porosity else "porosity change $\\phi$"),
              ("stress", "stress", ks, f"effective stress $\\sigma'$ [{s_label}]"),
              ("pressure", "pressure", ks, f"fluid pressure $p$ [{s_label}]")]
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    ends = _first_phase_ends(sol)
    for ax, (key, field, factor, ylabel) in zip(axes, panels):
        for i, alpha in enumerate(steady["alpha"]):
            ax.plot(steady["r"][i] * kr, steady[key][i] * factor, lw=1.5,
                    label=f"steady, {sol.scales.format('rate', alpha, 3)}")
        for j, span in enumerate(ends):
            row = [span.last]
            ax.plot(sol.field("r", row)[0] * kr, sol.field(field, row)[0] * factor, "k--", lw=1,
                    label=None if j else (f"transient, end of {span.name}" if len(ends) == 1
                                          else "transient, end of the first phase of each rate"))
        ax.set_ylabel(ylabel)
    for ax in axes[2:]:
        ax.set_xlabel(f"{sol.kinematics.geometry.coordinate} [{r_label}]")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=8,
               frameon=False)
    fig.suptitle("Steady-state profiles")
    return fig


def _first_phase_ends(sol: Solution) -> list[Span]:
    """The first phase of each injection rate."""
    firsts = {}
    for span in phase_spans(sol):
        if span.injecting:
            firsts.setdefault(span.held, span)
    return list(firsts.values())


def spacetime_figure(sol: Solution, times: int = 600, cells: int = 400) -> Figure:
    """The porosity change against radius and time, at most ``times``
    outputs by ``cells`` cells, about the figure's resolution (a long run's
    outputs are sampled, a fine grid's cells merged in groups, each group's
    mean shown), derived a block of outputs at a time so that memory stays
    small. Colours spanning the data (:func:`porosity_colours`); the cavity grey."""
    kr, r_label = _shown(sol, "r")
    rows = np.flatnonzero(sol.distinct)
    rows = rows[::max(1, -(-rows.size // times))]
    n = sol.kinematics.grid.cells
    group = -(-n // cells)
    block = max(1, 500_000 // n)
    faces, phi = [], []
    for start in range(0, rows.size, block):
        some = rows[start:start + block]
        f, p = sol.field("r faces", some) * kr, sol.field("porosity change", some)
        if group > 1:
            p = np.pad(p, ((0, 0), (0, -n % group)), mode="edge").reshape(len(some), -1, group)
            p = p.mean(axis=2)
            f = np.concatenate([f[:, ::group], f[:, -1:]], axis=1)[:, :p.shape[1] + 1]
        faces.append(f)
        phi.append(p)
    t, faces, phi = sol["time"][rows], np.concatenate(faces), np.concatenate(phi)
    # each output fills its cells from half way to the previous output to half
    # way to the next; the faces at those times are the mean of the two outputs'
    t_edges = np.concatenate([t[:1], (t[1:] + t[:-1]) / 2, t[-1:]])
    r_edges = np.concatenate([faces[:1], (faces[1:] + faces[:-1]) / 2, faces[-1:]])
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    cmap, vmin, vmax = porosity_colours(phi)
    mesh = ax.pcolormesh(np.broadcast_to(t_edges[:, None], r_edges.shape), r_edges, phi,
                         cmap=cmap, vmin=vmin, vmax=vmax, shading="flat",
                         rasterized=True)  # a raster inside PDF and SVG (not 10^5 polygons)
    fig.colorbar(mesh, ax=ax, label="porosity change $\\phi$ (< 0: compaction)")
    wall = sol["cavity radius"][rows] * kr
    port = sol.scales.from_model("length", sol.kinematics.a0) * kr
    piston = sol.kinematics.piston
    ax.fill_between(t, port, wall, color=CAVITY, lw=0, zorder=0.5,
                    label="the piston's travel" if piston else "cavity")
    ax.plot(t, wall, "k", lw=1, label="piston" if piston else "cavity wall")
    ax.set_xlabel(f"time [{_shown(sol, 'time')[1]}]")
    ax.set_ylabel(f"{sol.kinematics.geometry.coordinate} [{r_label}]")
    if sol.kinematics.geometry.dimension > 1:  # the steep wall layer of a radial cell
        _log_radius(ax)
    ax.set_ylim(port, faces.max())
    ax.legend(loc="lower right", fontsize=8)  # over the cavity, clear of the map
    return fig


def porosity_colours(phi: np.ndarray) -> tuple:
    """Colour map and limits, the bar spanning the data: red for
    compaction, blue for dilation, white at phi = 0; one-sided when phi has
    one sign; when it has both, the part of the diverging map RdBu that the
    data span, so that a dilation of 1e-5 beside a compaction of 0.04 is a
    sliver of pale blue, not half the bar."""
    low, high = min(phi.min(), 0.0), max(phi.max(), 0.0)
    limit = max(-low, high, 1e-12)
    if low < 0 < high:
        span = np.linspace(0.5 * (1 + low / limit), 0.5 * (1 + high / limit), 256)
        return ListedColormap(colormaps["RdBu"](span), name="RdBu, as spanned"), low, high
    if high > 0:
        return "Blues", 0.0, limit
    return "Reds_r", -limit, 0.0


def _log_radius(ax) -> None:
    """A logarithmic radius axis ticked at 1, 2 and 5 of each decade, the
    numbers written plainly (2, 5, 10, 20, ...)."""
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda value, _: f"{value:g}"))
    ax.yaxis.set_minor_formatter(ticker.NullFormatter())


def rates_figure(sol: Solution, steady: dict) -> Figure:
    """Steady cavity area against injection rate (Fig. 2c), and the area the
    transient run reached at the end of each injection phase."""
    name = sol.size_name
    ka, a_label = _shown(sol, name)
    per_alpha, rate_label = sol.scales.display("rate")
    rate = np.asarray(steady["alpha"]) * per_alpha
    ends = [span for span in phase_spans(sol) if span.injecting]
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    order = np.argsort(rate)
    ax.plot(rate[order], steady[stored_name(name)][order] * ka, "k-o", ms=4,
            label="semi-analytic steady state")
    if ends:
        ax.plot(np.array([s.alpha for s in ends]) * per_alpha,
                sol[name][[s.last for s in ends]] * ka, "x",
                color="tab:red", label="transient run, end of phase")
    ax.set_xlabel(f"injection rate Q [{rate_label}]" if rate_label != "alpha" else r"$\alpha$")
    ax.set_ylabel(f"steady {name} [{a_label}]")
    ax.legend(fontsize=8)
    ax.set_ylim(bottom=0)
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` to ``path``, in the format its suffix names, through a
    temporary file beside it: a plot there before is replaced whole or kept."""
    path = Path(path)
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=120, format=path.suffix[1:])
    return path


def figures(sol: Solution, steady: dict):
    """(name, figure) of every plot of a run that applies, one at a time."""
    if sol.kinematics.piston:
        yield "position", position_figure(sol, steady)
        yield "load", load_figure(sol, steady)
        yield "spacetime", spacetime_figure(sol)
        return
    yield sol.measure, area_figure(sol, steady)  # area, or volume
    yield "pressure", pressure_figure(sol, steady)
    if "pressure" in sol.phase_controls and "injection rate" in sol:
        yield "injection_rate", rate_figure(sol, steady)
    yield "spacetime", spacetime_figure(sol)
    if len(steady.get("alpha", [])):
        yield "profiles", profiles_figure(sol, steady)
    if len(steady.get("alpha", [])) > 1:
        yield "rates", rates_figure(sol, steady)


def all_plots(sol: Solution, steady: dict, stem: Path, fmt: str = "png") -> list[Path]:
    """Every plot that applies, named after ``stem`` (``out/q16`` ->
    ``out/q16_area.png``), in format ``fmt`` (one of ``FORMATS``); each
    replaced whole or not at all, so that an interrupt keeps those made
    (:class:`Interrupted` names them)."""
    made = []
    try:
        for name, fig in figures(sol, steady):
            made.append(save(fig, stem.with_name(f"{stem.name}_{name}.{fmt}")))
    except KeyboardInterrupt:
        said = f"wrote {', '.join(map(str, made))}; the other plots not remade" if made \
            else "no plot made"
        raise Interrupted(said) from None
    return made


def overlay_figure(runs: list[tuple[str, Solution, list]]) -> Figure:
    """Cavity area against time for several runs ``(label, solution,
    half-times)``, each half-time a point (time, area) marked on its curve;
    below, each run (and its half-times) normalised by its largest area,
    unless that would only repeat the panel above (all runs open to the same
    area within 1 %). The key below the panels, clear of every curve."""
    name = runs[0][1].size_name
    largest = [sol[name].max() for _, sol, _ in runs]
    normalised = max(largest) > 1.01 * min(largest)
    fig = Figure(figsize=(7, 6 if normalised else 4), layout="constrained")
    axes = fig.subplots(2 if normalised else 1, 1, sharex=True, squeeze=False)
    top = axes[0, 0]
    for (label, sol, marks), peak in zip(runs, largest):
        k, a_label = _shown(sol, name)
        line, = top.plot(sol["time"], sol[name] * k, lw=1.3, label=label)
        t, area = np.array(marks).reshape(-1, 2).T
        top.plot(t, area * k, "o", ms=5, mfc="none", color=line.get_color())
        if normalised:
            axes[1, 0].plot(sol["time"], sol[name] / peak, lw=1.3, color=line.get_color())
            axes[1, 0].plot(t, area / peak, "o", ms=5, mfc="none", color=line.get_color())
    if any(marks for _, _, marks in runs):
        top.plot([], [], "o", ms=5, mfc="none", color="0.3", label="relaxation half-time")
    top.set_ylabel(f"{name} [{a_label}]")
    if normalised:
        axes[1, 0].set_ylabel(f"{runs[0][1].measure} / largest {runs[0][1].measure}")
    sol = runs[0][1]
    axes[-1, 0].set_xlabel(f"time [{_shown(sol, 'time')[1]}]")
    times = [s["time"] for _, s, _ in runs]
    axes[-1, 0].set_xlim(min(t[0] for t in times), max(t[-1] for t in times))
    handles, labels = top.get_legend_handles_labels()  # below the axes: over no curve
    fig.legend(handles, labels, loc="outside lower center", ncol=min(3, len(labels)), fontsize=8)
    top.set_title("Comparison of runs")
    return fig


def overlay(runs: list[tuple[str, Solution, list]], path: Path) -> Path:
    """:func:`overlay_figure` written to ``path``."""
    return save(overlay_figure(runs), path)


def sweep(values, steady_areas, area_unit: str, xlabel: str, path: Path, reached=None,
          measure: str = "area") -> Path:
    """Steady cavity area (or ``measure``) against the swept value (and the
    largest each transient run reached), in ``area_unit`` ('' or None where
    unknown)."""
    def numbers(areas):
        return np.array([np.nan if a in ("", None) else a for a in areas], dtype=float)

    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    ax.plot(values, numbers(steady_areas), "k-o", ms=4, label="semi-analytic steady state")
    if reached is not None:
        ax.plot(values, numbers(reached), "x", color="tab:red", label=f"largest {measure} of the run")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"steady cavity {measure} [{TEX.get(area_unit, area_unit)}]")
    ax.set_ylim(bottom=0)  # as the rates plot: an area's size, not only its change
    ax.legend(fontsize=8)
    return save(fig, path)


def fit(result, path: Path) -> Path:
    """Measured and fitted cavity area of each experiment of a
    :class:`porolines.fit.FitResult`, and the residuals; the fitted values
    in the title."""
    fig = Figure(figsize=(7, 5.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    measure, si_unit = result.problem.measure
    k, unit = display(si_unit, measure)
    pieces = zip(result.problem.experiments, result.split(result.model),
                 result.split(result.residuals))
    for index, (item, model, residual) in enumerate(pieces):
        colour = f"C{index}"
        top.plot(item.times, item.areas * k, ".", ms=3, color=colour, alpha=0.5,
                 label=f"{item.data_path.name}")
        top.plot(item.times, model * k, "-", lw=1.2, color=colour,
                 label=f"model fitted ({result.method}) to {item.data_path.name}")
        bottom.plot(item.times, residual * k, ".", ms=3, color=colour)
    top.set_ylabel(f"cavity {measure} [{TEX.get(unit, unit)}]")
    top.legend(fontsize=8)
    top.set_title("\n".join(f"{e.path} = {e.value:.4g}{e.shown_unit}" for e in result.estimates),
                  fontsize=8)
    bottom.axhline(0, color="k", lw=0.8)
    bottom.set_ylabel(f"data - model [{TEX.get(unit, unit)}]")
    bottom.set_xlabel(f"time [{display('s', 'time')[1]}]")
    return save(fig, path)


def laws(comparison, path: Path) -> Path:
    """The law comparison (:class:`porolines.selection.Comparison`): the
    measured data (grey) with each fitted law's curve, and below each law's
    residuals; a law's key gives its rms and Akaike weight, the preferred
    law is drawn thickest. Laws that could not be fitted are left out."""
    fits = [f for f in comparison.fits if f.result is not None]
    fig = Figure(figsize=(7, 5.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
    measure, si_unit = fits[0].result.problem.measure
    k, unit = display(si_unit, measure)
    for index, item in enumerate(fits[0].result.problem.experiments):
        top.plot(item.times, item.areas * k, ".", ms=3.5, color="0.45", zorder=3,
                 label="measured" if index == 0 else None)
    for index, f in enumerate(fits):
        colour, preferred = f"C{index}", f.law == comparison.preferred
        weight = "" if f.weight is None else f", weight {f.weight:.3g}"
        label = (f"{f.law}{' (preferred)' if preferred else ''}: rms "
                 f"{f.result.check['rms']:.3g} {TEX.get(unit, unit)}{weight}")
        pieces = zip(f.result.problem.experiments, f.result.split(f.result.model),
                     f.result.split(f.result.residuals))
        for number, (item, model, residual) in enumerate(pieces):
            top.plot(item.times, model * k, "-", lw=2.0 if preferred else 1.2, color=colour,
                     label=label if number == 0 else None)
            bottom.plot(item.times, residual * k, ".-", ms=3, lw=0.5, color=colour)
    noise = fits[0].result.check["noise"]
    if noise:
        bottom.axhspan(-noise, noise, color="0.85", lw=0, label="+-1 noise estimated from the data")
        bottom.legend(fontsize=7, loc="upper right")
    bottom.axhline(0, color="k", lw=0.8)
    top.set_ylabel(f"cavity {measure} [{TEX.get(unit, unit)}]")
    top.legend(fontsize=8)
    top.set_title(comparison.verdict.split(";")[0], fontsize=8, wrap=True)
    bottom.set_ylabel(f"data - model [{TEX.get(unit, unit)}]")
    bottom.set_xlabel(f"time [{display('s', 'time')[1]}]")
    return save(fig, path)
