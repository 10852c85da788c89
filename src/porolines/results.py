"""Result files (HDF5): writing atomically, reading back into a Solution.

Layout (every dataset has a ``units`` attribute, "1" when dimensionless):

    /time                      (T,)      s, or T_pe in a dimensionless case
    /cavity/radius             (T,)      m
    /cavity/area               (T,)      m^2
    /cavity/velocity           (T,)      m/s
    /injection_pressure        (T,)      Pa (or units of K)
    /phase                     (T,)      index into the attribute ``names``
    /fields/r                  (T, N)    cell centres
    /fields/r_faces            (T, N+1)  cell faces
    /fields/porosity_change    (T, N)
    /fields/porosity, stress, pressure, displacement, solid_velocity   (T, N)
    /steady/rate, alpha, cavity_radius, cavity_area                      (R,)
    /steady/r, porosity_change, stress, pressure, displacement           (R, M)

Root attributes: ``porolines_version``, ``case`` (the case as YAML),
``alpha`` (per phase), ``beta``, ``T_pe`` (s, NaN if dimensionless),
``completed`` (bool), and the solver statistics under ``stats_*``.
"""

import os
from pathlib import Path

import h5py
import numpy as np

from .errors import PorolinesError
from .solution import Solution, Variable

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
            phase.attrs["names"] = np.array(solution.phase_names, dtype=h5py.string_dtype())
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
                    variables[name] = Variable(d[()], d.attrs["units"], d.attrs.get("description", ""))
            phase = f["phase"][()]
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["phase"].attrs["names"]]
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
    solution = Solution(variables, phase, names, stats, bool(attrs.get("completed", False)))
    return solution, attrs
