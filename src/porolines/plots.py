"""Plots of a result (matplotlib, Agg backend: no display needed).

- ``*_area.png``: cavity area against time, phases shaded (as Fig. 2a);
- ``*_profiles.png``: steady radial displacement and porosity (as Fig. 4),
  semi-analytic, with the transient's profiles at the end of each injection;
- ``*_spacetime.png``: the porosity change against radius and time;
- ``*_rates.png``: steady cavity area against injection rate (as Fig. 2c),
  when the case has several injection rates.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .scales import display  # noqa: E402
from .solution import Solution  # noqa: E402

TEX = {"mm^2": "mm$^2$", "b^2": "$b^2$", "b": "$b$", "T_pe": "$T_{pe}$", "alpha": r"$\alpha$"}


def _shown(sol: Solution, name: str) -> tuple[float, str]:
    """The factor from a variable's stored values to display units, and the
    unit as an axis label."""
    factor, unit = display(sol.units(name), sol.quantity(name))
    return factor, TEX.get(unit, unit)


def cavity_area(sol: Solution, path: Path) -> Path:
    t, area = sol["time"], sol["cavity area"]
    k, label = _shown(sol, "cavity area")
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t, area * k, color="k", lw=1.5)
    for index, name in enumerate(sol.phase_names):
        mask = sol.phase == index
        if not mask.any():
            continue
        injecting = sol.phase_rates[index] > 0 if sol.phase_rates else "relax" not in name
        ax.axvspan(t[mask][0], t[mask][-1], color="tab:blue" if injecting else "tab:orange",
                   alpha=0.12, lw=0)
    ax.set_xlabel(f"time [{_shown(sol, 'time')[1]}]")
    ax.set_ylabel(f"cavity area [{label}]")
    ax.set_title("Cavity area (blue: injection, orange: relaxation)")
    if t[-1] > t[0]:  # a run whose only phase ended at its start has one time
        ax.set_xlim(t[0], t[-1])
    ax.set_ylim(bottom=0)
    return _save(fig, path)


def profiles(sol: Solution, steady: dict, path: Path) -> Path:
    """Steady u_r(r) and porosity (semi-analytic) and the transient's profile
    at the last output of the first injection phase."""
    kr, r_label = _shown(sol, "r")
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    have_porosity = "porosity" in sol
    for k in range(len(steady.get("alpha", []))):
        r = steady["r"][k] * kr
        top.plot(r, steady["displacement"][k] * kr, lw=1.5, label=f"steady, alpha = {steady['alpha'][k]:.3g}")
        key = "porosity" if have_porosity and "porosity" in steady else "porosity_change"
        bottom.plot(r, steady[key][k], lw=1.5)
    injection = np.flatnonzero(sol.phase == 0)
    if injection.size:
        last = [injection[-1]]
        r = sol.field("r", last)[0] * kr
        top.plot(r, sol.field("displacement", last)[0] * kr, "k--", lw=1,
                 label=f"transient, end of {sol.phase_names[0]}")
        y = sol.field("porosity" if have_porosity else "porosity change", last)[0]
        bottom.plot(r, y, "k--", lw=1)
    top.set_ylabel(f"radial displacement $u_r$ [{r_label}]")
    bottom.set_ylabel("porosity $\\phi_f$" if have_porosity else "porosity change $\\phi$")
    bottom.set_xlabel(f"radius r [{r_label}]")
    top.legend(fontsize=8)
    top.set_title("Steady-state profiles")
    return _save(fig, path)


def spacetime(sol: Solution, path: Path, times: int = 600, cells: int = 400) -> Path:
    """The porosity change against radius and time, at most ``times``
    outputs by ``cells`` cells, about the figure's resolution (a long run's
    outputs are sampled, a fine grid's cells merged in groups, each group's
    mean shown), derived a block of outputs at a time so that memory stays
    small."""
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
    fig, ax = plt.subplots(figsize=(7, 4))
    limit = max(np.abs(phi).max(), 1e-12)
    mesh = ax.pcolormesh(np.broadcast_to(t_edges[:, None], r_edges.shape), r_edges, phi,
                         cmap="RdBu", vmin=-limit, vmax=limit, shading="flat")
    fig.colorbar(mesh, ax=ax, label="porosity change $\\phi$ (< 0: compaction)")
    ax.plot(t, sol["cavity radius"][rows] * kr, "k", lw=1, label="cavity wall")
    ax.set_xlabel(f"time [{_shown(sol, 'time')[1]}]")
    ax.set_ylabel(f"radius r [{r_label}]")
    ax.set_yscale("log")
    ax.set_ylim(faces.min(), faces.max())
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def rate_series(steady: dict, sol: Solution, path: Path, reached=None) -> Path:
    """Steady cavity area against injection rate; ``reached``: (rates, areas)
    the transient run reached at the end of each injection phase, if any."""
    ka, a_label = _shown(sol, "cavity area")
    per_rate, rate_label = display("m^3/s" if sol.units("time") == "s" else "1", "rate")
    rate = steady["rate"] * per_rate
    fig, ax = plt.subplots(figsize=(6, 4))
    order = np.argsort(rate)
    ax.plot(rate[order], steady["cavity_area"][order] * ka, "k-o", ms=4, label="semi-analytic steady state")
    if reached is not None:
        ax.plot(reached[0] * per_rate, reached[1] * ka, "x", color="tab:red",
                label="transient run, end of phase")
    ax.set_xlabel(f"injection rate Q [{rate_label}]" if rate_label != "alpha" else "alpha")
    ax.set_ylabel(f"steady cavity area [{a_label}]")
    ax.legend(fontsize=8)
    ax.set_ylim(bottom=0)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def all_plots(sol: Solution, steady: dict, stem: Path) -> list[Path]:
    """Every plot that applies, named after ``stem`` (``out/q16`` ->
    ``out/q16_area.png``)."""
    phase_rates = sol.phase_rates
    made = [cavity_area(sol, stem.with_name(stem.name + "_area.png")),
            spacetime(sol, stem.with_name(stem.name + "_spacetime.png"))]
    if "displacement" in sol and len(steady.get("alpha", [])):
        made.append(profiles(sol, steady, stem.with_name(stem.name + "_profiles.png")))
    if len(steady.get("alpha", [])) > 1:
        ends = [(k, np.flatnonzero(sol.phase == k)[-1]) for k in range(len(sol.phase_names))
                if np.any(sol.phase == k) and phase_rates[k] > 0]
        reached = (np.array([phase_rates[k] for k, _ in ends]),
                   sol["cavity area"][[i for _, i in ends]])
        made.append(rate_series(steady, sol, stem.with_name(stem.name + "_rates.png"), reached))
    return made


def overlay(runs: list[tuple[str, Solution, list]], path: Path) -> Path:
    """Cavity area against time for several runs ``(label, solution,
    half-times)``, each half-time a point (time, area) marked on its curve;
    below, each run normalised by its largest area, unless that would only
    repeat the panel above (all runs open to the same area within 1 %)."""
    largest = [sol["cavity area"].max() for _, sol, _ in runs]
    normalised = max(largest) > 1.01 * min(largest)
    fig, axes = plt.subplots(2 if normalised else 1, 1, figsize=(7, 6 if normalised else 4),
                             sharex=True, squeeze=False)
    top = axes[0, 0]
    for (label, sol, marks), peak in zip(runs, largest):
        k, a_label = _shown(sol, "cavity area")
        line, = top.plot(sol["time"], sol["cavity area"] * k, lw=1.3, label=label)
        if marks:
            t, area = np.array(marks).T
            top.plot(t, area * k, "o", ms=5, mfc="none", color=line.get_color())
        if normalised:
            axes[1, 0].plot(sol["time"], sol["cavity area"] / peak, lw=1.3, color=line.get_color())
    top.plot([], [], "o", ms=5, mfc="none", color="0.3", label="relaxation half-time")
    top.set_ylabel(f"cavity area [{a_label}]")
    if normalised:
        axes[1, 0].set_ylabel("area / largest area")
    sol = runs[0][1]
    axes[-1, 0].set_xlabel(f"time [{_shown(sol, 'time')[1]}]")
    top.legend(fontsize=8)
    top.set_title("Comparison of runs")
    return _save(fig, path)


def sweep(values, steady_areas, area_unit: str, xlabel: str, path: Path, reached=None) -> Path:
    """Steady cavity area against the swept value (and the largest area each
    transient run reached), areas in ``area_unit`` ('' or None where unknown)."""
    def numbers(areas):
        return np.array([np.nan if a in ("", None) else a for a in areas], dtype=float)

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(values, numbers(steady_areas), "k-o", ms=4, label="semi-analytic steady state")
    if reached is not None:
        ax.plot(values, numbers(reached), "x", color="tab:red", label="largest area of the run")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"steady cavity area [{TEX.get(area_unit, area_unit)}]")
    ax.legend(fontsize=8)
    return _save(fig, path)


def fit(result, path: Path) -> Path:
    """Measured and fitted cavity area of each experiment of a
    :class:`porolines.fit.FitResult`, and the residuals; the fitted values
    in the title."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 1]})
    k, unit = display("m^2", "area")
    pieces = zip(result.problem.experiments, result.split(result.model),
                 result.split(result.residuals))
    for index, (item, model, residual) in enumerate(pieces):
        colour = f"C{index}"
        top.plot(item.times, item.areas * k, ".", ms=3, color=colour, alpha=0.5,
                 label=f"{item.data_path.name}")
        top.plot(item.times, model * k, "-", lw=1.2, color=colour,
                 label=f"model fitted ({result.method}) to {item.data_path.name}")
        bottom.plot(item.times, residual * k, ".", ms=3, color=colour)
    top.set_ylabel(f"cavity area [{TEX[unit]}]")
    top.legend(fontsize=8)
    top.set_title("\n".join(f"{e.path} = {e.value:.4g}{e.shown_unit}" for e in result.estimates),
                  fontsize=8)
    bottom.axhline(0, color="k", lw=0.8)
    bottom.set_ylabel(f"data - model [{TEX[unit]}]")
    bottom.set_xlabel("time [s]")
    return _save(fig, path)
