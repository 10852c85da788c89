"""Result files (HDF5): streamed while a run goes on, read back into a Solution.

A run writes its outputs as they come to ``CASE.partial.h5`` (chunked,
resizable, compressed datasets in HDF5's single-writer mode, flushed at
every phase end and every few seconds), so that a kill at any moment
leaves a file holding every output up to the last flush; when the run
ends it is marked completed and renamed to ``CASE.h5``. The file holds the
solver's state at each output, from which porolines derives every field;
the radial fields named in the case's ``output.fields`` (by default all,
``porosity`` where the porosity is known) are stored as well, for other
readers, as float32: each value is the float64 field rounded to float32,
a relative error of at most 2^-24 = 6e-8 (zeros exact), which no plot
shows, at less than half the size of float64 once compressed (q16: 11.5
MB, of which 6.9 MB of fields, against 21.4 MB with the fields as float64
and 4.6 MB with ``output.fields: []``).

Layout (every dataset of numbers has ``units``, SI or "1", never a unit
of the model such as "K", which unit parsers read as kelvin, and every
dataset a ``long_name``; a value stored as "1" that is not a pure number
says in its long_name what it is divided by: "injection pressure / bulk
modulus K", "r / b", ...; text, ``/phases/name`` and ``reason``, has no
units, as in CF, where units are for numbers only):

    /time                      (time)      s, or "1" (t / T_pe) in a dimensionless case
    /cavity_radius, _velocity  (time)      m, m/s (files before issue 26: /cavity/radius, ...)
    /cavity_area or _volume    (time)      m^2 (cylindrical) or m^3 (spherical, planar)
    /injection_pressure        (time)      Pa, or "1" (p / K) where the case has no K
    /injection_rate            (time)      m^3/s (or "1": alpha): as held, or as found under
                                           a held pressure
    /phase                     (time)      index into the attributes ``names``, ``rates``
                                           (the rate or pressure held, as given, in
                                           ``rates_units``: m^3/s, Pa or "1") and
                                           ``controls`` ("rate" or "pressure")
    /state/y                   (time, unknown)  the solver's unknowns, 2N+1 (porolines.residual)
    /state/area_rate           (time)      dA/dt, A = (a/a0)^d
    /state/alpha               (time)      the injection rate, dimensionless
    /state/kappa               (time, cell)  k/k0 at the interior faces and the last cell
                                           (a permeability law that is not constant)
    /state/branch              (time, kink, cell)  branches of a law with kinks
    /grid/xi_faces, xi_centres (face), (cell)  the Landau grid, "1"; attributes ``a0``, ``geometry``
    /r, porosity_change, porosity, stress, pressure, displacement, solid_velocity
                               (time, cell)  float32: the fields of ``output.fields``
    /r_faces                   (time, face)  float32, as the fields
    /phases/name, start, end, reason (record)  each phase that ran and why it ended
    /steady/rate               (rate)      the steady states' injection rates (coordinate)
    /steady/alpha, cavity_radius, cavity_area or cavity_volume      (rate)
    /steady/r, porosity_change, stress, pressure, displacement    (rate, point)

The dimensions are HDF5 dimension scales, as netCDF-4 writes them:
``/time`` is the time coordinate; ``/cell``, ``/face``, ``/unknown``,
``/kink``, ``/phases/record`` and ``/steady/point`` are dimensions that
hold no data. So ``xarray.open_dataset(path, engine="h5netcdf")`` reads
the root: the time coordinate, the cavity's series and the radial fields;
``xarray.open_datatree(path, engine="h5netcdf")`` the whole file.

Root attributes: ``porolines_version``, ``case`` (the case as YAML),
``alpha`` and ``rate`` (per phase), ``beta``, ``T_pe`` (s, NaN if
dimensionless), the scales ``scale_length``, ``scale_time``,
``scale_stress``, ``scale_porosity``, ``scale_rate``, ``scale_volume`` (NaN
where unknown), ``geometry``,
``completed`` (bool), and the solver statistics under ``stats_*``. Each
attribute that is a number has its units beside it, in ``NAME_units``
(``rate_units``: one per phase).
A partial file left by a killed run opens with ``h5py.File(path, "r",
swmr=True)`` (or :func:`read`).
"""

import errno
import math
import os
import re
import tempfile
import time
from contextlib import suppress
from pathlib import Path

import h5py
import numpy as np

from . import files
from .version import __version__
from .errors import ResultFileError, SteadyStateError
from .geometry import GEOMETRIES
from .grid import Grid
from .residual import Kinematics
from .scales import HELD, SI, Scales
from . import outputs
from .outputs import FIELDS, SCALARS, field_names, scalar_names, stored_name
from .solution import History, PhaseRecord, Solution, replay

STRINGS = h5py.string_dtype()
SCALE_KEYS = ("length", "time", "stress", "porosity", "rate", "volume")  # of Scales
# where files written before issue 26 kept the cavity's series (read still)
OLD_DATASETS = {"cavity radius": "cavity/radius", "cavity area": "cavity/area",
                "cavity volume": "cavity/volume", "cavity velocity": "cavity/velocity"}
# steady block name -> (quantity, long name), as porolines.outputs.SCALARS
STEADY = {"rate": ("rate", "injection rate Q (given, or found for a held pressure)"),
          "alpha": ("1", "dimensionless injection rate alpha"),
          "cavity_radius": ("length", "steady cavity radius a"),
          "cavity_area": ("area", "steady cavity area pi a^2"),
          "cavity_volume": ("volume", "steady cavity volume"),
          "r": ("length", "radius r"),
          "porosity_change": ("1", "porosity change phi = (phi_f - phi_f0)/(1 - phi_f0)"),
          "porosity": ("1", "porosity phi_f"),
          "stress": ("stress", "effective stress sigma'"),
          "pressure": ("stress", "fluid pressure, 0 at the rim"),
          "displacement": ("length", "radial solid displacement u_r")}
# the units of the root attributes that are numbers (per phase: "rate")
SCALE_UNITS = {"length": "m", "time": "s", "stress": "Pa", "porosity": "1", "rate": "m^3/s",
               "volume": "m^3"}
COMPRESSION = dict(compression="gzip", compression_opts=4, shuffle=True)
FIELD_DTYPE = np.dtype(np.float32)  # the radial fields, for other readers (the module's doc)
CHUNK_BYTES = 256 * 1024
# the fields' chunks: a part-full chunk, written at a flush (at each phase
# end, every FLUSH_SECONDS), is compressed and stored again as it fills,
# and its old space is mostly lost; chunks of fewer rows compress a little
# less well (q16, and 4 cycles at N = 3200: 10.9 and 97.6 MB with 64 KiB,
# 11.5 and 95.2 with 128 KiB, 13.0 and 94.9 with 256 KiB)
FIELD_CHUNK_BYTES = 128 * 1024
FLUSH_SECONDS = 2.0
BUFFER_BYTES = 8 * 1024 * 1024  # of buffered states, before they are written
# Room reserved on the disk before each write to a result file (see
# ResultWriter.flush), beyond the chunks it writes: for HDF5's metadata (the
# chunk indexes, object headers, the aggregators' blocks), the phase records
# and, when the file is created or finished, its attributes. Upper bounds:
# tests/test_file_faults.py measures what each flush of a run adds.
METADATA_ROOM = 1024 * 1024
RECORD_ROOM = 64 * 1024


def partial_path(path: Path) -> Path:
    """Where an unfinished run's results go: ``q16.partial.h5`` for ``q16.h5``."""
    return path.with_name(path.stem + ".partial" + path.suffix)


def output_of(result: Path) -> Path:
    """The output a result file belongs to, the inverse of :func:`partial_path`:
    ``q16.h5`` for ``q16.partial.h5`` and for ``q16.h5``."""
    stem = result.stem
    return result.with_name(stem.removesuffix(".partial") + result.suffix) \
        if stem.endswith(".partial") else result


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


def unwritable_run(out: Path, force: bool, folder: bool, restart: Path | None) -> str | None:
    """Why a run cannot write its result to ``out`` (see :func:`unwritable`;
    a run that continues ``restart`` is told to give another -o), or leave
    its partial file there: a partial file of an earlier run is never
    overwritten, unless ``force``, or this run continues it."""
    problem = unwritable(out, (".h5", ".hdf5"), force or restart is not None, folder)
    if problem:
        return problem
    if restart is not None and out.exists() and not force:
        continued = " (the result this run continues)" if out.resolve() == restart.resolve() else ""
        return (f"{out} exists{continued}; give -o OTHER.h5 for the continued run, or --force "
                f"to overwrite {out}")
    partial = partial_path(out)
    if partial.exists() and not force and (restart is None or
                                           partial.resolve() != restart.resolve()):
        return (f"{partial} exists (a run that did not finish); continue it with --restart "
                f"{partial}, or use --force to start again")
    return None


def run_attributes(sim) -> dict:
    """The root attributes of a run's result file, from its
    :class:`porolines.simulation.Simulation`; each number's units are in
    ``NAME_units`` (see :func:`attribute_units`)."""
    phases, scales = sim.parameters.phases, sim.scales
    attrs = {"porolines_version": __version__, "case": sim.case.as_yaml(),
             "alpha": [p.alpha for p in phases], "beta": sim.parameters.beta,
             "T_pe": scales.time or float("nan"), "rate": [p.rate for p in phases]}
    for key in SCALE_KEYS:
        value = getattr(scales, key)
        attrs[f"scale_{key}"] = float("nan") if value is None else value
    attrs["geometry"] = scales.geometry
    units = {"alpha": "1", "beta": "1", "T_pe": "s", "rate": held_units(sim),
             **{f"scale_{key}": SCALE_UNITS[key] for key in SCALE_KEYS}}
    attrs.update({f"{key}_units": value for key, value in units.items()})
    return attrs


def held_units(sim) -> list[str]:
    """The units of what each phase holds, as given (the root ``rate`` and
    ``/phase``'s ``rates``): m^3/s or Pa, or "1" (alpha, or P/K)."""
    return [sim.scales.unit(HELD[p.control])[1]
            for p in sim.parameters.phases]


def attribute_units(key: str, value) -> str | None:
    """The units of a solver statistic ``stats_KEY`` (seconds where the
    key ends in ``_s``, else counts and relative errors: "1"); None for
    what is not a number (text, flags)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        return None
    return "s" if key.endswith("_s") else "1"


def describe(obj, units: str, long_name: str, description: str | None = None) -> None:
    """The one place a result file's units are written: ``units`` (SI, or
    "1"; never a unit of the model such as "K", which unit parsers read as
    kelvin) and a ``long_name`` saying what a "1" is divided by (see
    :meth:`porolines.scales.Scales.long_name`), as CF and xarray read them."""
    obj.attrs["units"], obj.attrs["long_name"] = units, long_name
    if description is not None:
        obj.attrs["description"] = description


def describe_quantity(obj, scales: Scales, quantity: str, name: str,
                      description: str | None = None) -> None:
    """:func:`describe` for a value of ``quantity`` (porolines.scales) as results hold it."""
    describe(obj, scales.unit(quantity)[1], scales.long_name(quantity, name), description)


def steady_block(sim, points: int = 200) -> dict:
    """The semi-analytic steady state of every injection rate of a
    :class:`porolines.simulation.Simulation`, for its result file: name ->
    (array, units), profiles on radii graded toward the wall (quantities
    and names in :data:`STEADY`)."""
    states, scales = sim.steady_states, sim.scales
    size_name = size_of(sim)[0]
    model = {  # name -> values in the model's units
        "alpha": np.array([s.alpha for s in states]),
        "cavity_radius": np.array([s.cavity_radius for s in states]),
        size_name: np.array([s.size for s in states]),
    }
    if states:
        eta = np.linspace(0, 1, points) ** 2
        r = np.array([s.cavity_radius + (1 - s.cavity_radius) * eta for s in states])
        model["r"] = r
        for name, field in (("porosity_change", "phi"), ("stress", "stress"),
                            ("pressure", "pressure"), ("displacement", "displacement")):
            model[name] = np.array([getattr(s, field)(ri) for s, ri in zip(states, r)])
    block = {"rate": (np.array(sim.steady_rates), scales.unit("rate")[1])}  # as given
    for name, values in model.items():
        factor, units = scales.unit(STEADY[name][0])
        block[name] = (values * factor, units)
    if states and scales.porosity is not None:
        block["porosity"] = (scales.porosity_of(model["porosity_change"]), "1")
    return block


def size_of(sim) -> tuple[str, str]:
    """The name of the cavity's measure in a steady block or report
    (``cavity_area`` or ``cavity_volume``) and its quantity (area, volume)."""
    name = sim.parameters.geometry.size_name
    return stored_name(name), SCALARS[name].quantity


def steady_report(sim) -> dict:
    """The semi-analytic steady state of each injection rate, as the JSON
    object of ``porolines steady --json`` (SI, and units of b)."""
    size_name, size_quantity = size_of(sim)
    report = {"geometry": sim.parameters.geometry.name, "units": "SI" if sim.case.physical else "dimensionless",
              "beta": sim.parameters.beta, "T_pe_s": sim.scales.time, "phases": []}
    names = {}
    for p in sim.case.schedule.phases:
        names.setdefault((p.control, p.given), p.name or p.default_name)
    for target, rate, state in zip(sim.steady_targets, sim.steady_rates, sim.steady_states):
        P = -float(state.stress(1.0))
        report["phases"].append({
            "name": names[target], "control": target[0], "alpha": state.alpha,
            "pressure": P, "cavity_radius": state.cavity_radius, size_name: state.size,
            "rate_m3_s": rate if sim.case.physical else None,
            "pressure_Pa": _in_si(sim.scales, "stress", P),
            "cavity_radius_m": _in_si(sim.scales, "length", state.cavity_radius),
            f"{size_name}_{SI[size_quantity].replace('^', '')}":
                _in_si(sim.scales, size_quantity, state.size)})
        if target[0] == "load":  # the force per unit area on the piston at rest
            report["phases"][-1].update(load=P, load_Pa=report["phases"][-1]["pressure_Pa"])
    report["alpha"] = [p["alpha"] for p in report["phases"]]
    return report


def _in_si(scales: Scales, quantity: str, value: float) -> float | None:
    """``value`` of ``quantity`` (model units) in SI; None where its scale is not known."""
    return scales.from_model(quantity, value) if scales.unit(quantity)[1] != "1" else None


class ResultWriter:
    """Streams the outputs of a run (or of a solution) to ``partial``, an
    HDF5 file in single-writer mode; :meth:`finish` marks it completed and
    renames it to ``path``. The sink of :func:`porolines.phases.integrate`.

    ``steady``: the :func:`steady_block` to store (by default the case's,
    none where it has no steady state); ``fields``: the field names to
    store explicitly too (by default the case's ``output.fields``).
    Rows are buffered and written every ``FLUSH_SECONDS`` of wall time,
    when ``BUFFER_BYTES`` of states are waiting, and at every phase end, so
    that memory does not grow with the length of the run.
    """

    def __init__(self, path: Path, sim, steady: dict | None = None, fields=None,
                 partial: Path | None = None, continuing: bool = False):
        self.path, self.sim = Path(path), sim
        self.partial = partial or partial_path(self.path)
        self._lock = _claim(self.path, continuing)  # before anything is read or written
        try:
            self._start(steady, fields)
        except BaseException:
            _unclaim(self.path, self._lock)
            raise

    def _start(self, steady: dict | None, fields) -> None:
        sim = self.sim
        if steady is None:
            try:
                steady = steady_block(sim)
            except SteadyStateError:
                steady = {}
        fields = sim.case.output.fields if fields is None else fields
        self.kinematics = sim.kinematics()
        self.scalars = {name: stored_name(name)
                        for name in scalar_names(sim.parameters.geometry, sim.parameters.piston)}
        self.fields = [name for name in field_names(sim.scales)
                       if stored_name(name) in fields or name in fields]
        self.kinks = sim.law.active_switches
        self.varying_k = sim.permeability is not None and not sim.permeability.constant
        cells = self.kinematics.grid.cells
        row = 8 * (self.kinematics.size + cells * self.varying_k) + self.kinks * cells + \
            FIELD_DTYPE.itemsize * sum(FIELDS[name].width(cells) for name in self.fields)
        self._buffer = self._empty(max(1, BUFFER_BYTES // row))
        self._count, self._last_flush = 0, time.monotonic()
        self._records: list[PhaseRecord] = []  # waiting for the next flush
        self._written = 0  # outputs in the file
        self._last_t = self._kept_t = None  # the last output given, and written (T_pe)
        self._fault: files.FileFault | None = None
        # An earlier partial file is never truncated: this run writes beside
        # it and takes its place once it holds as many outputs (see _commit)
        self._replaces = _outputs_in(self.partial, sim) if os.path.lexists(self.partial) else None
        self._writing = self.partial if self._replaces is None else \
            self.partial.with_name(f".{self.partial.name}.new")
        self.file, self._fd = None, None
        try:
            self.file = h5py.File(self._writing, "w", libver="latest")
            self._fd = os.open(self._writing, os.O_RDWR)
            text = sum(len(str(v)) for v in run_attributes(sim).values())
            files.reserve(self._fd, METADATA_ROOM + 2 * text + 16 * self.kinematics.size +
                          sum(np.asarray(v).nbytes for v, _ in steady.values()))
            self._create(steady)
            self.file.flush()
            files.trim(self._fd, self.file.id.get_filesize())
            os.fsync(self._fd)
        except (OSError, RuntimeError) as exc:  # nothing is in it yet: it goes
            self._close()
            with suppress(OSError):
                self._writing.unlink()
            problem = self._failure(exc, "before the first output")
            if problem.machine:  # a full disk, an I/O error: not the path's fault
                raise problem from None
            raise ResultFileError(f"{self.partial}: cannot write the result ({exc})") from None
        self.file.swmr_mode = True
        # a full buffer writes whole chunks of the fields (together larger
        # than the state), else of the state: see flush
        biggest = stored_name(self.fields[0]) if self.fields else "state/y"
        self._chunk_rows = self.file[biggest].chunks[0]
        series = ["phase", "state/y", "state/area_rate", "state/alpha", *self.scalars.values(),
                  *(["state/kappa"] if self.varying_k else []),
                  *(["state/branch"] if self.kinks else []),
                  *(stored_name(name) for name in self.fields)]
        self._chunks = [(self.file[name].chunks[0],
                         int(np.prod(self.file[name].chunks)) * self.file[name].dtype.itemsize)
                        for name in series]  # rows and bytes of each series' chunks
        self.dims = None  # no handles left open but the file's

    def _create(self, steady: dict) -> None:
        f, sim, n = self.file, self.sim, self.kinematics.size
        cells, scales = self.kinematics.grid.cells, sim.scales
        for key, value in {**run_attributes(sim), "completed": False}.items():
            f.attrs[key] = value
        f.attrs["stats_cells"], f.attrs["stats_cells_units"] = cells, "1"
        # HDF5 dimension scales (netCDF-4's dimensions: xarray, h5netcdf, netCDF-C)
        self.dims = {}
        time = self._series("time", (), "time", SCALARS["time"].description)
        time.make_scale("time")
        dims = {"time": time, "cell": _dimension(f, "cell", cells),
                "face": _dimension(f, "face", cells + 1), "unknown": _dimension(f, "unknown", n)}
        if self.kinks:
            dims["kink"] = _dimension(f, "kink", self.kinks)
        self.dims = dims
        grid = f.create_group("grid")
        grid.attrs["a0"], grid.attrs["a0_units"] = sim.parameters.a0, "1"
        grid.attrs["a0_long_name"] = "port radius a0 / b"
        for key, data, dim in (("xi_faces", self.kinematics.grid.faces, "face"),
                               ("xi_centres", self.kinematics.grid.centres, "cell")):
            d = grid.create_dataset(key, data=data)
            describe(d, "1", f"Landau coordinate xi of the cell {key[3:]}",
                     "xi = (r - a)/(1 - a), r and a in units of b")
            _attach(d, dims, dim)
        grid.attrs["geometry"] = sim.parameters.geometry.name
        grid.attrs["piston"] = sim.parameters.piston or "none"
        for name, dataset in self.scalars.items():
            if name != "time":
                self._series(dataset, (), SCALARS[name].quantity, SCALARS[name].description,
                             name)
        phase = self._series("phase", (), "1", "index of the phase", "phase", dtype=int)
        phase.attrs["names"] = np.array([p.name for p in sim.parameters.phases], dtype=STRINGS)
        phase.attrs["rates"] = np.array([p.rate for p in sim.parameters.phases], dtype=float)
        phase.attrs["rates_units"] = np.array(held_units(sim), dtype=STRINGS)
        phase.attrs["controls"] = np.array([p.control for p in sim.parameters.phases],
                                           dtype=STRINGS)
        self._series("state/y", ("unknown",), "1", "the solver's unknowns")
        self._series("state/area_rate", (), "1", "dA/dt, A = (a / a0)^d")
        self._series("state/alpha", (), "1", "dimensionless injection rate")
        if self.varying_k:
            self._series("state/kappa", ("cell",), "1", "k/k0 at the interior faces and last cell")
        if self.kinks:
            self._series("state/branch", ("kink", "cell"), "1", "branches", dtype=bool)
        for name in self.fields:
            output = FIELDS[name]
            self._series(stored_name(name), output.shape, output.quantity, output.description,
                         name, dtype=FIELD_DTYPE, chunk_bytes=FIELD_CHUNK_BYTES)
        phases = f.create_group("phases")
        record = _dimension(phases, "record", None)
        for key, dtype in (("name", STRINGS), ("reason", STRINGS), ("start", float), ("end", float)):
            d = phases.create_dataset(key, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(64,))
            d.dims[0].attach_scale(record)
            if key in ("start", "end"):
                describe_quantity(d, scales, "time", f"time at which each phase {key}ed")
            else:  # text: no units, as CF has none for it
                d.attrs["long_name"] = {"name": "name of each phase that ran",
                                        "reason": "why each phase ended"}[key]
        if steady:
            group = f.create_group("steady")
            points = steady["r"][0].shape[1] if "r" in steady else 0
            scale = {"point": _dimension(group, "point", points) if points else None}
        for name, (values, units) in steady.items():
            d = f.create_dataset(f"steady/{name}", data=values)
            quantity, long_name = STEADY[name]
            describe(d, units, scales.long_name(quantity, long_name))
            if name == "rate":
                d.make_scale("rate")
                scale["rate"] = d
        for name in steady:
            if name != "rate":
                for axis, dim in enumerate(("rate", "point")[:f[f"steady/{name}"].ndim]):
                    f[f"steady/{name}"].dims[axis].attach_scale(scale[dim])

    def _series(self, name: str, shape: tuple, quantity: str, description: str,
                long_name: str | None = None, dtype=float, chunk_bytes=None):
        """A resizable dataset of one row per output, chunked (``chunk_bytes``
        per chunk, CHUNK_BYTES by default) and compressed, of ``quantity``
        (porolines.scales); ``shape`` names the dimensions after time."""
        sizes = tuple(self.dims[dim].shape[0] for dim in shape)
        row = max(1, int(np.prod(sizes)) * np.dtype(dtype).itemsize)
        chunk = (max(1, min(4096, (chunk_bytes or CHUNK_BYTES) // row)), *sizes)
        d = self.file.create_dataset(name, shape=(0, *sizes), maxshape=(None, *sizes),
                                     dtype=dtype, chunks=chunk, **COMPRESSION)
        describe_quantity(d, self.sim.scales, quantity, long_name or description, description)
        if name != "time":
            _attach(d, self.dims, "time", *shape)
        return d

    def _empty(self, rows: int) -> tuple:
        """The buffer, allocated once, rows filled in place (buffers made
        and dropped at each flush let the heap grow with the run): the
        output variables (scalars and stored fields, in result units),
        phase indices, and a History."""
        cells, n = self.kinematics.grid.cells, self.kinematics.size
        history = History(np.empty((rows, n)), np.empty(rows), np.empty(rows),
                          np.empty((rows, cells)) if self.varying_k else None,
                          np.empty((rows, self.kinks, cells), bool) if self.kinks else None)
        values = {name: np.empty(rows) for name in self.scalars}
        values.update({name: np.empty((rows, FIELDS[name].width(cells)), FIELD_DTYPE)
                       for name in self.fields})
        return values, np.empty(rows, int), history

    def output(self, t, index, y, yp, alpha, kappa, branch) -> None:
        """One output: time (T_pe), phase index, state, rate, k/k0, branches."""
        if self._fault is not None:  # the file cannot take more: the run stops
            raise self._fault
        values, phases, h = self._buffer
        k = self._count
        phases[k], h.y[k], h.area_rate[k], h.alpha[k] = index, y, yp[-1], alpha
        if self.varying_k:
            h.kappa[k] = kappa
        if self.kinks:
            h.branch[k] = branch
        values["time"][k] = self.sim.scales.from_model("time", t)
        self._count += 1
        self._last_t = t
        if self._count == phases.size:
            self.flush(whole_chunks=True)
        elif time.monotonic() - self._last_flush > FLUSH_SECONDS:
            self.flush()

    def phase_ended(self, record: PhaseRecord) -> None:
        """A phase's record (times in T_pe); flushes everything so far. After
        a failed write (the run stops) it is dropped."""
        if self._fault is not None:
            return
        self._records.append(record)
        self.flush()

    def flush(self, whole_chunks: bool = False) -> None:
        """Write the buffered rows and records and flush the file (readable
        after a kill). ``whole_chunks`` (a full buffer): write the rows up to
        the end of the last chunk they complete of the largest-chunked series
        and keep the rest buffered, since a chunk written part full is
        compressed and stored again when it fills, and the space it took is
        mostly lost (20 cycles at N = 3200, chunks of 256 KiB: 477 MB,
        against 516 MB writing every row).

        Before it writes, it reserves on the disk the room the flush can take
        at most (:meth:`_room`), so that a full disk or quota (ENOSPC, EDQUOT,
        EFBIG past a file-size limit) stops the run before the flush, the
        file as the last flush left it, readable up to it, rather than inside
        HDF5, which leaves it truncated. Any failed write raises a
        :class:`porolines.files.FileFault` saying where the run stopped and
        what is kept; the writer writes nothing more."""
        if self._fault is not None:
            return
        values, phases, h = self._buffer
        count = self._count
        if whole_chunks and count:
            tail = (self._written + count) % self._chunk_rows
            count -= tail if tail < count else 0
        if count:
            self._derive(slice(0, count))
        done = 0
        while True:
            try:
                self._write(done, count, records=True)
                break
            except _NoRoom as short:  # near full: as many of the rows as fit, in halves
                part = (count - done) // 2
                while part:
                    try:
                        self._write(done, done + part, records=False)
                        done += part
                        break
                    except _NoRoom:
                        part //= 2
                if not part:
                    self._commit()  # what fitted may be more than the file it replaces held
                    raise self._failure(short.cause) from None
        rest = self._count - count
        if rest:  # to the buffer's start
            for a in (*values.values(), phases, h.y, h.area_rate, h.alpha, h.kappa, h.branch):
                if a is not None:
                    a[:rest] = a[count:self._count]
        self._count = rest
        self._last_flush = time.monotonic()
        self._commit()

    def _write(self, start: int, stop: int, records: bool) -> None:
        """Write the buffered rows ``start`` to ``stop`` (and the records
        waiting, if ``records``) and flush, once the room they can take is
        reserved: _NoRoom, nothing written, if it cannot be."""
        values, phases, h = self._buffer
        try:
            files.reserve(self._fd, self.file.id.get_filesize() +
                          self._room(stop - start, len(self._records) if records else 0))
        except OSError as exc:
            if exc.errno in files.FULL:
                raise _NoRoom(exc) from None
            raise self._failure(exc) from None
        rows = slice(start, stop)
        try:
            if stop > start:
                for name, dataset in self.scalars.items():
                    _append(self.file[dataset], values[name][rows])
                _append(self.file["phase"], phases[rows])
                _append(self.file["state/y"], h.y[rows])
                _append(self.file["state/area_rate"], h.area_rate[rows])
                _append(self.file["state/alpha"], h.alpha[rows])
                if self.varying_k:
                    _append(self.file["state/kappa"], h.kappa[rows])
                if self.kinks:
                    _append(self.file["state/branch"], h.branch[rows])
                for name in self.fields:
                    _append(self.file[stored_name(name)], values[name][rows])
            if records:
                self._write_records()
            self.file.flush()
            files.trim(self._fd, self.file.id.get_filesize())
            os.fsync(self._fd)  # on the disk before the run goes on: a power loss keeps it
        except (OSError, RuntimeError) as exc:  # h5py raises either
            raise self._failure(exc) from None
        if stop > start:
            self._kept_t = self.sim.scales.to_model("time", float(values["time"][stop - 1]))
            self._written += stop - start

    def _write_records(self) -> None:
        group, scales = self.file["phases"], self.sim.scales
        for record in self._records:
            for key, value in (("name", record.name), ("reason", record.reason),
                               ("start", scales.from_model("time", record.start)),
                               ("end", scales.from_model("time", record.end))):
                _append(group[key], np.array([value], dtype=group[key].dtype))
        self._records = []

    def _room(self, count: int, records: int) -> int:
        """At most what writing ``count`` rows and ``records`` phase records
        adds to the file: METADATA_ROOM, and every chunk the rows touch,
        stored again whole (a part-full chunk is compressed and stored anew,
        not in place), at most its size as deflate can make it: 1.001 times
        the rows it holds, and 3 % of its unwritten rest, which holds the
        fill value, zeros (a run of 258 zeros takes at most 48 bits)."""
        room = METADATA_ROOM + RECORD_ROOM * records
        if not count:
            return room
        n, end = self._written, self._written + count
        for rows, size in self._chunks:
            per_row = size / rows
            first, last = n // rows, (end - 1) // rows
            room += max(0, last - first - 1) * (1.001 * size + 64)  # whole chunks between
            for k in {first, last}:
                held = min((k + 1) * rows, end) - k * rows
                room += 1.001 * held * per_row + 0.03 * (rows - held) * per_row + 1024
        return int(room)

    def _commit(self) -> None:
        """Once the file written beside an earlier partial file holds as many
        outputs (a continuation: after the outputs it continues), flush it to
        the disk and put it in the partial file's place: at any moment, the
        partial path holds either the earlier file or this one, never fewer
        outputs (a kill -9 of a --restart loses nothing)."""
        if self._replaces is None or self._written < self._replaces[0]:
            return
        try:
            os.fsync(self._fd)
            os.replace(self._writing, self.partial)
        except OSError as exc:
            raise self._failure(exc) from None
        self._writing, self._replaces = self.partial, None

    def _failure(self, exc: Exception, when: str | None = None) -> files.FileFault:
        """The fault of a failed write, said in one line: where the run
        stopped and what is kept (the file as the last flush left it). The
        writer is closed and writes nothing more."""
        code = exc.errno if isinstance(exc, OSError) and exc.errno else _errno_of(str(exc))
        full = code in files.FULL
        reason = os.strerror(code) if code else str(exc)
        if when is None:
            when = "at t = " + (self.sim.scales.format("time", self._last_t)
                                if self._last_t is not None else "0")
        kept = self._kept_t if self._replaces is None else self._replaces[1]
        what = f"the result up to t = {self.sim.scales.format('time', kept)} is kept" \
            if kept is not None else "no output is kept"
        fault = files.FileFault(f"{'no space left writing' if full else 'cannot write'} "
                                f"{self.partial} {when}: {what} ({reason})", full=full,
                                machine=full or code == errno.EIO)
        self._fault = fault
        self._close()
        return fault

    def _close(self) -> None:
        """Close the file (quietly after a failed write: HDF5 would say the
        same failure again) and the descriptor that reserves room."""
        if self.file is not None and self.file.id.valid:
            try:
                self.file.close()
            except (OSError, RuntimeError):
                if self._fault is None:
                    raise
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def _derive(self, rows: slice) -> None:
        """The scalars (but time) and the stored fields of the buffered
        outputs ``rows``, in result units, from their states: all rows in
        one batch, as a solution derives them."""
        values, _, h = self._buffer
        scales = self.sim.scales
        for name in (n for n in self.scalars if n != "time"):
            values[name][rows] = outputs.scalar(name, h, self.kinematics, scales, rows)
        if not self.fields:
            return
        state = h.state(self.kinematics, rows)
        for name in self.fields:
            values[name][rows] = outputs.field(name, state, scales)

    def finish(self, completed: bool, stats: dict) -> Path:
        """Flush and close; mark the file completed (and rename it to
        ``path``) or leave it as the partial result. Returns its path. After
        a failed write (:meth:`flush`) the partial file is left as the last
        flush left it, ``completed`` false, and returned; the fault is raised
        instead if the run was complete, or if nothing is kept."""
        try:
            return self._finish(completed, stats)
        finally:
            _unclaim(self.path, self._lock)

    def _finish(self, completed: bool, stats: dict) -> Path:
        if self._fault is None:
            with suppress(files.FileFault):
                self.flush()
        if self._fault is None:
            self._close()
            try:  # the attributes: in place of the room reserved (closing gives back the rest)
                with open(self._writing, "rb+") as handle:
                    files.reserve(handle.fileno(), os.fstat(handle.fileno()).st_size +
                                  METADATA_ROOM)
                with h5py.File(self._writing, "r+") as f:
                    f.attrs["completed"] = completed
                    for key, value in stats.items():
                        f.attrs[f"stats_{key}"] = value
                        units = attribute_units(key, value)
                        if units is not None:
                            f.attrs[f"stats_{key}_units"] = units
            except (OSError, RuntimeError) as exc:
                self._failure(exc)
        if self._fault is not None:
            if self._replaces is not None:  # the earlier partial file holds more: it stays
                with suppress(OSError):
                    self._writing.unlink()
            if self._written == 0 and self._replaces is None:  # it holds nothing: it goes
                with suppress(OSError):
                    self._writing.unlink()
            if completed or not os.path.exists(self.partial):
                raise self._fault
            return self.partial
        if not completed:
            if self._writing != self.partial:  # it takes the earlier partial file's place
                os.replace(self._writing, self.partial)
            return self.partial
        os.replace(self._writing, self.path)
        if self._writing != self.partial:  # an earlier partial file, superseded
            with suppress(OSError):
                self.partial.unlink()
        return self.path

    def abandon(self) -> None:
        """Close without finishing (the file stays a partial result; one
        written beside an earlier partial file that holds more is removed)."""
        try:
            if self._fault is None:
                with suppress(files.FileFault):
                    self.flush()
            self._close()
            if self._replaces is not None:
                with suppress(OSError):
                    self._writing.unlink()
        finally:
            _unclaim(self.path, self._lock)


class _NoRoom(Exception):
    """The disk or a quota has no room for a write (``cause``: the OSError)."""

    def __init__(self, cause: OSError):
        super().__init__(str(cause))
        self.cause = cause


_WRITERS: set = set()  # the outputs a writer of this process writes (their lock files)


def _claim(path: Path, continuing: bool = False):
    """The lock of the output ``path`` for its writer
    (:func:`porolines.files.acquire`), and the output marked as written by
    this process: a second writer is refused, in this process or another,
    and so is a writer of a result that a continuation of this process
    reads (but the one continuing it there, ``continuing``)."""
    key = files.lock_path(path)
    if key in _WRITERS:
        raise files.Busy(f"{path}: another writer of this process is writing it; "
                         "write to another file")
    if files.continuations_reading(path) > continuing:
        raise files.Busy(f"{path}: a continuation of this process reads it (to continue it); "
                         "write to another file, or once that run has ended")
    lock = files.acquire(path, busy="wait for it to end, or write to another file")
    _WRITERS.add(key)
    return lock


def writing(path: Path) -> bool:
    """Whether a writer of this process writes the output ``path``."""
    return files.lock_path(path) in _WRITERS


def _unclaim(path: Path, lock) -> None:
    if files.lock_path(path) in _WRITERS:
        _WRITERS.discard(files.lock_path(path))
        files.release(lock)


def _outputs_in(partial: Path, sim) -> tuple[int, float | None]:
    """How many outputs the partial file ``partial`` holds and its last
    time (T_pe): (0, None) if it cannot be read."""
    try:
        with _open(partial) as f:
            n = f["time"].shape[0]
            last = float(f["time"][n - 1]) if n else None
    except (OSError, KeyError, ValueError, RuntimeError):
        return 0, None
    return n, None if last is None else sim.scales.to_model("time", last)


def _errno_of(message: str) -> int | None:
    """The errno in an HDF5 error's text (h5py gives it as text only)."""
    found = re.search(r"errno = (\d+)", message)
    if found:
        return int(found.group(1))
    return errno.ENOSPC if "No space left" in message else None


def _dimension(group: h5py.Group, name: str, size: int | None) -> h5py.Dataset:
    """A netCDF-4 dimension without a coordinate variable (an HDF5
    dimension scale of that name, which readers take for the dimension,
    not for data); ``size`` None: unlimited, as long as what it measures."""
    d = group.create_dataset(name, shape=(size or 0,), maxshape=(size,), dtype="f4",
                             **({} if size else {"chunks": (64,)}))
    d.make_scale(f"This is a netCDF dimension but not a netCDF variable.{size or 0:10}")
    describe(d, "1", f"the dimension {name} (holds no data)")
    return d


def _attach(dataset: h5py.Dataset, dims: dict, *names: str) -> None:
    for axis, name in enumerate(names):
        dataset.dims[axis].attach_scale(dims[name])


def _append(dataset: h5py.Dataset, rows: np.ndarray) -> None:
    n = dataset.shape[0]
    dataset.resize(n + len(rows), axis=0)
    dataset[n:] = rows


def write(path: Path, solution: Solution, sim, steady: dict | None = None, fields=None) -> Path:
    """Write an in-memory ``solution`` of ``sim`` to ``path`` (through its
    partial file, renamed when complete; a solution that did not complete
    stays at the partial path, which is returned)."""
    writer = ResultWriter(path, sim, steady, fields)
    try:
        replay(solution, writer, solution.phases)
    except BaseException:
        writer.abandon()
        raise
    return writer.finish(solution.completed, solution.stats)


def _open(path: Path) -> h5py.File:
    """The file for reading: a completed result, or a partial one, which
    HDF5 marks as still open for writing when a killed run left it (it
    opens in single-writer-multiple-reader mode, whose metadata a flush
    keeps consistent)."""
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        if "already open for write" not in str(exc):
            raise
        return h5py.File(path, "r", swmr=True)


def read(path: Path, lazy: bool = False) -> tuple[Solution, dict]:
    """A result file back as (Solution, root attributes); ResultFileError if
    it cannot be read. ``lazy``: keep the file open and read the states of
    the outputs only as fields are asked for (for long runs); otherwise all
    is read now."""
    path = Path(path)
    if not path.is_file():
        raise ResultFileError(f"{path}: no such result file")
    if not h5py.is_hdf5(path):
        raise ResultFileError(f"{path}: not a porolines result (not an HDF5 file)")
    try:
        f = _open(path)
    except OSError as exc:
        raise ResultFileError(f"{path}: unreadable result file ({exc})") from None
    try:
        if "time" not in f or "phase" not in f or "state" not in f:
            raise ResultFileError(f"{path}: not a porolines result (no /time, /phase or /state)")
        attrs = dict(f.attrs)
        geometry = GEOMETRIES[str(f["grid"].attrs.get("geometry", "cylindrical"))]
        scales = Scales(*(None if math.isnan(v) else float(v) for v in
                          (attrs.get(f"scale_{k}", math.nan) for k in SCALE_KEYS)),
                        geometry=geometry.name)
        grid = Grid(faces=f["grid/xi_faces"][()], centres=f["grid/xi_centres"][()])
        piston = str(f["grid"].attrs.get("piston", "none"))
        kinematics = Kinematics(grid, float(f["grid"].attrs["a0"]), geometry,
                                None if piston == "none" else piston)
        state = f["state"]
        pick = (lambda d: d) if lazy else (lambda d: d[()])
        history = History(pick(state["y"]), state["area_rate"][()], state["alpha"][()],
                          pick(state["kappa"]) if "kappa" in state else None,
                          pick(state["branch"]) if "branch" in state else None)
        scalars = {name: f[stored_name(name)][()] for name in SCALARS if stored_name(name) in f}
        scalars.update({name: f[dataset][()] for name, dataset in OLD_DATASETS.items()
                        if dataset in f and name not in scalars})
        phase = f["phase"][()]
        names = [str(n) for n in f["phase"].attrs["names"]]
        rates = [float(q) for q in f["phase"].attrs.get("rates", [])]
        controls = [str(c) for c in f["phase"].attrs.get("controls", [])] or None
        phases = _read_phases(f)
        stats = {k[6:]: v.item() if hasattr(v, "item") else v for k, v in attrs.items()
                 if k.startswith("stats_") and not k.endswith("_units")}
        attrs["steady"] = {k: f["steady"][k][()] for k in f["steady"]} if "steady" in f else {}
    except ResultFileError:
        f.close()
        raise
    except (OSError, KeyError, ValueError) as exc:
        f.close()
        raise ResultFileError(f"{path}: unreadable result file ({exc})") from None
    if not lazy:
        f.close()
    if len(phase) == 0:
        raise ResultFileError(f"{path}: holds no outputs (a run that failed at its start)")
    solution = Solution(scalars, history, kinematics, scales, phase, names, rates, phases, stats,
                        bool(attrs.get("completed", False)), str(attrs.get("case", "")), controls)
    return solution, attrs


def _read_phases(f: h5py.File) -> list[PhaseRecord]:
    if "phases" not in f:
        return []
    g = f["phases"]
    names, reasons = (g[k].asstr()[()] for k in ("name", "reason"))
    return [PhaseRecord(str(n), float(s), float(e), str(r))
            for n, s, e, r in zip(names, g["start"][()], g["end"][()], reasons)]
