"""A result as CSV tables for other tools: the time series (time, cavity
radius and area, injection pressure, phase), and the fields against r at
chosen times; units in the headers (``time [s]``, ``cavity_area [mm^2]``),
the units people read (:mod:`porolines.scales`).

Where a phase ends and the next starts there are two outputs at the same
time (stresses jump there): the series has both rows, each with its phase;
a profile at that time is the end of the phase before.
"""

import csv
import math
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from .errors import ExportError
from .files import FileFault, replacing
from .scales import display
from .outputs import FIELDS, SCALARS, scalar_names, stored_name
from .solution import Solution
from .units import parse




def header(sol: Solution, name: str) -> tuple[str, float]:
    """The column header of variable ``name`` ('cavity_area [mm^2]') and the
    factor from its values in the solution to the values in that column."""
    factor, unit = sol.scales.shown(sol.units(name), sol.quantity(name))
    label = stored_name(name)
    return (label if unit == "1" else f"{label} [{unit}]"), factor


def series(sol: Solution) -> dict[str, list]:
    """The time series, one column per header, one row per output (T,):
    the cavity's volume in place of its area in a spherical or planar cell;
    the injection rate where the result records it; a piston's load and
    drainage in place of the injection's."""
    table = {}
    for name in scalar_names(sol.kinematics.geometry, sol.kinematics.piston):
        # not a column (the cavity's velocity), or not in a result written
        # before porolines recorded the rate
        if not SCALARS[name].exported or name not in sol:
            continue
        label, factor = header(sol, name)
        table[label] = list(sol[name] * factor)
    table["phase"] = [sol.phase_names[k] for k in sol.phase]
    return table


def parse_times(text: str, sol: Solution) -> list[float]:
    """``t1,t2,...`` as times in the solution's own units: plain numbers in
    the units the series shows (s, or T_pe), or quantities ('2 min')."""
    factor, unit = display(sol.units("time"), "time")
    return [_time(item.strip(), unit) / factor for item in text.split(",")]


def _time(item: str, unit: str) -> float:
    """One time of ``--profiles`` in ``unit`` (s, or T_pe: numbers only),
    finite (float() reads 'nan' and 'inf')."""
    value = None
    try:
        value = float(item)
    except ValueError:
        if unit != "T_pe":
            try:
                value = parse(item, unit, "[time]", "2 min")
            except ValueError:  # not one plain number and units, or not a time
                pass
    if value is not None and math.isfinite(value):
        return value
    quantities = ", or quantities such as 2 min" if unit != "T_pe" else ""
    raise ExportError(f"--profiles: '{item}' is not a time (give numbers in {unit}{quantities})")


def profile_rows(sol: Solution, times: list[float]) -> np.ndarray:
    """The output index of each time (the first output at it); ExportError
    for a time that is not an output."""
    t = sol["time"]
    rows = []
    for when in times:
        k = int(np.argmin(np.abs(t - when)))
        if abs(t[k] - when) > 1e-9 * max(abs(when), 1.0):
            factor, unit = display(sol.units("time"), "time")
            raise ExportError(f"--profiles: no output at t = {when * factor:.6g} {unit} (the run "
                              f"has outputs from {t[0] * factor:.6g} to {t[-1] * factor:.6g} "
                              f"{unit}; the nearest is {t[k] * factor:.6g} {unit})")
        rows.append(k)
    return np.array(rows)


def profiles(sol: Solution, times: list[float]) -> dict[str, list]:
    """The fields against r at ``times`` (the solution's time units): one
    row per time and cell, a column per field (T N,)."""
    rows, order = np.unique(profile_rows(sol, times), return_inverse=True)  # a file reads in order
    names = [name for name, output in FIELDS.items()
             if name in sol.names and output.shape == ("cell",)]
    label, factor = header(sol, "time")
    cells = sol.kinematics.grid.cells
    table = {label: list(np.repeat(sol["time"][rows][order], cells) * factor)}
    for name in names:
        label, factor = header(sol, name)
        table[label] = list(sol.field(name, rows)[order].ravel() * factor)
    return table


def profiles_path(out: Path) -> Path:
    """Where the profiles go beside the series ``out``: OUT_profiles.csv."""
    return out.with_name(out.stem + "_profiles.csv")


def write(path: Path, table: dict[str, list]) -> Path:
    """``table`` as CSV at ``path``, through a temporary file renamed when
    complete (a file there is replaced whole, or not at all)."""
    with replacing(path) as tmp:
        _write_csv(tmp, table)
    return path


def write_all(tables: list[tuple[Path, dict[str, list]]]) -> list[Path]:
    """Each (path, table) as CSV, all or none: every table is written to its
    temporary file before any is renamed, so that a failure (a full disk)
    leaves the files that were there, none of them half-written."""
    paths = [path for path, _ in tables]
    try:
        with ExitStack() as stack:
            for path, table in tables:
                _write_csv(stack.enter_context(replacing(path)), table)
    except FileFault as exc:
        if len(paths) == 1:
            raise
        message = str(exc)
        for path in paths:  # replacing says the file it was writing is left as it was: all are
            message = message.removesuffix(f"; {path} left as it was")
        kept = " and ".join(map(str, paths))
        raise FileFault(f"{message}; {kept} left as they were", exc.full) from exc.__cause__
    return paths


def cell(value):
    """A value as a CSV cell: a number to 15 significant digits, far more
    than any result's accuracy, and too few to show the round-off of its
    conversion to display units (132 s, not 132.00000000000003); anything
    else as it is."""
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.15g}"
    return value


def _write_csv(path: Path, table: dict[str, list]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(table)
        writer.writerows([cell(v) for v in row] for row in zip(*table.values()))
