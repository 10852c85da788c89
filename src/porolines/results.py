"""Result files (HDF5): writing atomically, reading back into a Solution.

Layout (every dataset has a ``units`` attribute, "1" when dimensionless):

    /time                      (T,)      s, or T_pe in a dimensionless case
    /cavity/radius             (T,)      m
    /cavity/area               (T,)      m^2
    /cavity/velocity           (T,)      m/s
    /injection_pressure        (T,)      Pa (or units of K)
    /phase                     (T,)      index into the attributes ``names`` and ``rates``
    /fields/r                  (T, N)    cell centres
    /fields/r_faces            (T, N+1)  cell faces
    /fields/porosity_change    (T, N)
    /fields/porosity, stress, pressure, displacement, solid_velocity   (T, N)
    /phases/name, start, end, reason                                     (P,)
    /steady/rate, alpha, cavity_radius, cavity_area                      (R,)
    /steady/r, porosity_change, stress, pressure, displacement          (R, M)

``/phases`` records each phase that ran: its name, its start and end (in
the units of /time) and why it ended (porolines.solution.REASONS).
Root attributes: ``porolines_version``, ``case`` (the case as YAML),
``alpha`` and ``rate`` (per phase), ``beta``, ``T_pe`` (s, NaN if
dimensionless), ``completed`` (bool), and the solver statistics under
``stats_*``.
"""

import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from . import __version__
from .errors import PorolinesError
from .solution import VARIABLES, PhaseRecord, Solution, Variable

STRINGS = h5py.string_dtype()

SCALARS = {  # solution variable -> dataset
    "time": "time",
    "cavity radius": "cavity/radius",
    "cavity area": "cavity/area",
    "cavity velocity": "cavity/velocity",
    "injection pressure": "injection_pressure",
}
FIELDS = {
    "r": "fields/r",
    "r faces": "fields/r_faces",
    "porosity change": "fields/porosity_change",
    "porosity": "fields/porosity",
    "stress": "fields/stress",
    "pressure": "fields/pressure",
    "displacement": "fields/displacement",
    "solid velocity": "fields/solid_velocity",
}
ALWAYS = {"r", "r faces", "porosity change"}


class ResultFileError(PorolinesError):
    """A result file is missing, truncated or not a porolines result."""


def partial_path(path: Path) -> Path:
    """Where an unfinished run's results go: ``q16.partial.h5`` for ``q16.h5``."""
    return path.with_name(path.stem + ".partial" + path.suffix)


def output_path(case_path: Path, case, option: str | None) -> Path:
    """Where a run's result goes: ``-o``, else the case's ``output.path``
    (relative to the case file), else the case file's name with .h5."""
    if option:
        return Path(option)
    if case.output.path:
        return case_path.parent / case.output.path
    return case_path.with_suffix(".h5")


def unwritable(out: Path, suffixes: tuple, force: bool, folder: bool = False) -> str | None:
    """Why the file ``out`` cannot be written (a folder, the wrong suffix,
    already there without --force, no such folder, no permission), or None:
    checked before any work, so that nothing computed is lost at the end."""
    if folder or out.is_dir():
        return f"{out} is a folder; give a file name"
    if out.suffix not in suffixes:
        return f"{out}: give a name ending in {suffixes[0]}"
    if out.exists() and not force:
        return f"{out} exists; use --force to overwrite it"
    if not out.parent.is_dir():
        return f"{out.parent}: no such folder"
    try:
        tempfile.TemporaryFile(dir=out.parent).close()
    except OSError as exc:
        return f"{out.parent}: cannot write there ({exc.strerror})"
    return None


def run_attributes(sim) -> dict:
    """The root attributes of a run's result file, from its
    :class:`porolines.simulation.Simulation`."""
    phases = sim.parameters.phases
    return {"porolines_version": __version__, "case": sim.case.as_yaml(),
            "alpha": [p.alpha for p in phases], "beta": sim.parameters.beta,
            "T_pe": sim.scales.time or float("nan"), "rate": [p.rate for p in phases]}


def steady_block(sim, points: int = 200) -> dict:
    """The semi-analytic steady state of every injection rate of a
    :class:`porolines.simulation.Simulation`, for its result file: name ->
    (array, units), profiles on radii graded toward the wall."""
    states, scales = sim.steady_states, sim.scales
    L, L_u = scales.unit("length")
    A, A_u = scales.unit("area")
    K, K_u = scales.unit("stress")
    block = {
        "rate": (np.array(sim.rates), scales.unit("rate")[1]),
        "alpha": (np.array([s.alpha for s in states]), "1"),
        "cavity_radius": (np.array([s.cavity_radius for s in states]) * L, L_u),
        "cavity_area": (np.array([s.cavity_area for s in states]) * A, A_u),
    }
    if not states:
        return block
    eta = np.linspace(0, 1, points) ** 2
    r = np.array([s.cavity_radius + (1 - s.cavity_radius) * eta for s in states])
    phi = np.array([s.phi(ri) for s, ri in zip(states, r)])
    block.update({
        "r": (r * L, L_u),
        "porosity_change": (phi, "1"),
        "stress": (np.array([s.stress(ri) for s, ri in zip(states, r)]) * K, K_u),
        "pressure": (np.array([s.pressure(ri) for s, ri in zip(states, r)]) * K, K_u),
        "displacement": (np.array([s.displacement(ri) for s, ri in zip(states, r)]) * L, L_u),
    })
    if scales.porosity is not None:
        block["porosity"] = (scales.porosity + (1 - scales.porosity) * phi, "1")
    return block


def steady_report(sim) -> dict:
    """The semi-analytic steady state of each injection rate, as the JSON
    object of ``porolines steady --json`` (SI, and units of b)."""
    L, A = sim.scales.length, sim.scales.length and sim.scales.length**2
    report = {"units": "SI" if sim.case.physical else "dimensionless",
              "beta": sim.parameters.beta, "T_pe_s": sim.scales.time, "phases": []}
    names = {}
    for p in sim.case.schedule.phases:
        names.setdefault(p.rate, p.name or "injection")
    for rate, state in zip(sim.rates, sim.steady_states):
        report["phases"].append({
            "name": names[rate], "alpha": state.alpha, "cavity_radius": state.cavity_radius,
            "cavity_area": state.cavity_area, "rate_m3_s": rate if sim.case.physical else None,
            "cavity_radius_m": state.cavity_radius * L if L else None,
            "cavity_area_m2": state.cavity_area * A if A else None})
    report["alpha"] = [p["alpha"] for p in report["phases"]]
    return report


def write(path: Path, solution: Solution, attrs: dict, steady: dict | None = None,
          keep_fields=None) -> Path:
    """Write ``solution`` to ``path`` through a temporary file in the same
    folder, renamed only when complete. ``keep_fields`` lists the output
    field names to keep (``porosity``, ``solid_velocity``, ...; all if None)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(tmp, "w") as f:
            for name, dataset in {**SCALARS, **FIELDS}.items():
                if name not in solution:
                    continue
                if name not in ALWAYS and name in FIELDS and keep_fields is not None \
                        and dataset.split("/")[1] not in keep_fields:
                    continue
                var = solution.variables[name]
                d = f.create_dataset(dataset, data=var.values)
                d.attrs["units"], d.attrs["description"] = var.units, var.description
            phase = f.create_dataset("phase", data=solution.phase)
            phase.attrs["units"] = "1"
            phase.attrs["names"] = np.array(solution.phase_names, dtype=STRINGS)
            phase.attrs["rates"] = np.array(solution.phase_rates, dtype=float)
            _write_phases(f, solution)
            for key, value in attrs.items():
                f.attrs[key] = value
            f.attrs["completed"] = solution.completed
            for key, value in solution.stats.items():
                f.attrs[f"stats_{key}"] = value
            for name, (values, units) in (steady or {}).items():
                d = f.create_dataset(f"steady/{name}", data=values)
                d.attrs["units"] = units
        os.replace(tmp, path)
    except OSError as exc:
        raise ResultFileError(f"{path}: cannot write the result ({exc})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _write_phases(f: h5py.File, solution: Solution) -> None:
    """The /phases group: one entry per phase that ran."""
    group = f.create_group("phases")
    records = solution.phases
    group.create_dataset("name", data=np.array([p.name for p in records], dtype=STRINGS))
    group.create_dataset("reason", data=np.array([p.reason for p in records], dtype=STRINGS))
    time_units = solution.units("time") if "time" in solution else "1"
    for key in ("start", "end"):
        d = group.create_dataset(key, data=np.array([getattr(p, key) for p in records], float))
        d.attrs["units"] = time_units


def _read_phases(f: h5py.File) -> list[PhaseRecord]:
    if "phases" not in f:
        return []
    g = f["phases"]
    names, reasons = (g[k].asstr()[()] for k in ("name", "reason"))
    return [PhaseRecord(str(n), float(s), float(e), str(r))
            for n, s, e, r in zip(names, g["start"][()], g["end"][()], reasons)]


def read(path: Path) -> tuple[Solution, dict]:
    """A result file back as (Solution, root attributes); ResultFileError if
    it cannot be read."""
    path = Path(path)
    if not path.is_file():
        raise ResultFileError(f"{path}: no such result file")
    try:
        with h5py.File(path, "r") as f:
            if "time" not in f or "phase" not in f:
                raise ResultFileError(f"{path}: not a porolines result (no /time or /phase)")
            variables = {}
            for name, dataset in {**SCALARS, **FIELDS}.items():
                if dataset in f:
                    d = f[dataset]
                    variables[name] = Variable(d[()], d.attrs["units"],
                                               d.attrs.get("description", ""), VARIABLES[name][0])
            phase = f["phase"][()]
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["phase"].attrs["names"]]
            rates = [float(q) for q in f["phase"].attrs.get("rates", [])]
            phases = _read_phases(f)
            attrs = dict(f.attrs)
            stats = {k[6:]: v for k, v in attrs.items() if k.startswith("stats_")}
            steady = {k: f["steady"][k][()] for k in f["steady"]} if "steady" in f else {}
    except ResultFileError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise ResultFileError(f"{path}: unreadable result file ({exc})") from None
    attrs["steady"] = steady
    if "cavity area" not in variables or len(phase) == 0:
        raise ResultFileError(f"{path}: holds no outputs (a run that failed at its start)")
    solution = Solution(variables, phase, names, rates, phases, stats,
                        bool(attrs.get("completed", False)))
    return solution, attrs
