"""Accuracy as the input: ``numerics.accuracy`` chooses the grid and the
tolerance, and the run reports its estimated error.

The error is that of the cavity radius, max over the outputs of
|a / a_exact - 1|. It has two parts:

- the grid's: second order and smooth in N for the paper's laws and
  geometries (the worst output's e N^2, measured once by hand, varies
  by 0.7 % from N = 50 to 800 on q16 at stretching 1.5, 0.5 % on the
  hysteretic case, 0.1 % on a sphere). So the error of a run on N cells is estimated from a run on
  N/2 cells, whose faces are every other one of N's, as
  |a_N / a_{N/2} - 1| / 3 (max over the outputs both have): measured at
  1.03 to 1.31 of the true error on q16, the hysteretic case and a
  sphere (benchmarks/accuracy.py; the largest, 1.31, on the sphere at
  1e-4, 64 cells);
- the integrator's: not seen by that difference (it is nearly the same
  on both grids), so the tolerance is set far below the target, rtol =
  accuracy / 20, and an allowance of the integrator's time error per unit
  of rtol times rtol is added (:data:`porolines.integrators.INTEGRATORS`:
  DOP853's measured 0.05 - 0.6 rtol, IDA's 0.5 - 1.8).

A pilot pair on PILOT and 2 PILOT cells gives the grid's constant; the
grid is then chosen to aim at SAFETY times the target, run with its half,
and enlarged (at most twice more) until the estimate meets the target.
The result is the finest run, unchanged (its fields belong to its grid);
``stats`` says what was asked, what was estimated and on which grids.
Where a phase ends on an event (steady, closed) its end time differs from
grid to grid: only outputs at common times are compared, and the error of
the event's time itself is not estimated.
"""

import math
import time as clock

import numpy as np

from .errors import CaseError
from .integrators import INTEGRATORS
from .solution import Solution, replay

PILOT = 32  # cells of the coarser pilot run
SAFETY = 0.6  # aim the estimated error at this fraction of the target
TIME_SHARE = 1 / 20  # rtol = accuracy * TIME_SHARE
ATTEMPTS = 3  # grids tried after the pilot
MAX_CELLS = 12800


def grid_error(coarse: Solution, fine: Solution) -> float:
    """The estimated error of ``fine``'s cavity radius from a run on half
    its cells: max |a_fine / a_coarse - 1| / 3 over the output times the
    two share (after the start)."""
    t_c, t_f = coarse["time"], fine["time"]
    common, i_c, i_f = np.intersect1d(t_c[coarse.distinct], t_f[fine.distinct],
                                      return_indices=True)
    i_c, i_f = np.flatnonzero(coarse.distinct)[i_c], np.flatnonzero(fine.distinct)[i_f]
    later = common > 0
    if not later.any():
        raise CaseError(["numerics.accuracy: the runs share no output time to compare "
                         "(give an output_interval shorter than the run)"])
    ratio = fine["cavity radius"][i_f[later]] / coarse["cavity radius"][i_c[later]]
    return float(np.max(np.abs(ratio - 1)) / 3)


def cells_for(cells: int, error: float, accuracy: float) -> int:
    """The even number of cells whose grid error, at second order, is
    SAFETY times ``accuracy``, from ``error`` on ``cells`` cells; at
    least twice ``cells`` when the error is too large there."""
    wanted = cells * math.sqrt(error / (SAFETY * accuracy))
    return int(min(MAX_CELLS, max(2 * math.ceil(wanted / 2), 2 * cells)))


def solve_to_accuracy(sim, simulation, progress=None, output=None, steady=None, fields=None,
                      stop=None) -> Solution:
    """Run the case of ``sim`` (a :class:`porolines.simulation.Simulation`
    whose ``numerics.accuracy`` is set) on grids chosen to meet it (see the
    module docstring), each run a new ``simulation(case)``; the finest run is the result, in memory or written
    to ``output`` (a result file, as :meth:`Simulation.solve` writes)
    once it is known. ``stats`` gains ``accuracy``, ``estimated_error``,
    ``accuracy_half_cells`` (the grid ``cells`` was compared with), ``accuracy_met`` and
    ``accuracy_solve_time_s`` (all runs)."""
    accuracy = sim.case.numerics.accuracy
    rtol = accuracy * TIME_SHARE
    started = clock.perf_counter()
    runs = {}

    def run(cells: int, shown: bool = True) -> Solution:
        if cells not in runs:
            numerics = sim.case.numerics.model_copy(update={
                "cells": cells, "rtol": rtol, "atol": min(sim.case.numerics.atol, rtol * 1e-3),
                "accuracy": None})
            case = sim.case.varied({"numerics": numerics})  # its text: the grid it ran on
            runs[cells] = simulation(case), None
            runs[cells] = runs[cells][0], runs[cells][0].solve(progress if shown else None,
                                                               stop=stop)
        return runs[cells][1]

    half, cells = PILOT, 2 * PILOT
    error = grid_error(run(half, False), run(cells, False))
    allowance = INTEGRATORS[sim.integrator].time_error * rtol
    for _ in range(ATTEMPTS):
        if error + allowance <= accuracy or cells >= MAX_CELLS:
            break
        cells = cells_for(cells, error, accuracy)
        half = cells // 2
        error = grid_error(run(half, False), run(cells))  # progress shown: the finer run's
    final_sim, final = runs[cells]
    stats = {**final.stats, "accuracy": accuracy, "estimated_error": error + allowance,
             "accuracy_half_cells": half, "accuracy_met": error + allowance <= accuracy,
             "accuracy_solve_time_s": clock.perf_counter() - started}
    if output is None:
        final.stats = stats
        return final
    from . import results

    writer = results.ResultWriter(output, final_sim, steady, fields)
    try:
        replay(final, writer, final.phases)
    except BaseException:
        writer.abandon()
        raise
    return final_sim.finish(writer, stats, True)
