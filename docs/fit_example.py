"""Make docs/fit_example.csv: SYNTHETIC cavity areas to fit (README, "Fitting").

    python docs/fit_example.py

One cycle of cases/q16.yaml (135 s at 16 mL/min, 135 s of relaxation) with
the exact-switch hysteretic law, K k = 1.2e-4 Pa m^2, eta k = 4e-4 Pa s m^2
and unloading = 0.4 (the dilating packing 2.5 times less viscous than the
compacting one), solved at the case's own N = 400; its area every 2 s
(at the solver's outputs, t = 1, 3, ..., 269 s) plus Gaussian noise of 1 %
of the largest area (seed 14). The file says in its header that it is
synthetic and how it was made. A fit at N = 200 (README) thus fits data
that a finer model made, as real data would be.

A file already there that agrees with the run to ``KEPT`` of the largest
area (a solver tuned since differs by about 3e-8) is kept as it is, so that
running this leaves a clone as it was.
"""

from pathlib import Path

import numpy as np

import porolines
from porolines.casefile import load_case
from porolines.experiments import read_data, write_data

HERE = Path(__file__).resolve().parent
CASE = HERE.parent / "cases" / "q16.yaml"
TRUTH = ["schedule.cycles=1", "law.name=hysteretic", "packing.Kk=1.2e-4 Pa*m^2",
         "packing.etak=4e-4 Pa*s*m^2", "law.parameters.unloading=0.4"]
NOISE, SEED = 0.01, 14  # of the largest area; the random generator's seed
KEPT = 1e-6  # a file that agrees to this fraction of the largest area is kept


def main(path: Path = HERE / "fit_example.csv") -> tuple[Path, str]:
    """Write the data to ``path`` (docs/fit_example.csv), unless a file
    there agrees with them to ``KEPT``; the path and what was done."""
    solution = porolines.solve(load_case(CASE, TRUTH))
    keep = solution.distinct
    times, areas = solution["time"][keep][1::2], solution["cavity area"][keep][1::2]
    noisy = areas + np.random.default_rng(SEED).normal(0, NOISE * areas.max(), areas.size)
    deviation = _deviation(path, times, noisy)
    if deviation is not None and deviation <= KEPT:
        return path, f"kept {path}: it agrees with this run to {deviation:.1g} of the largest area"
    return write_data(path, times, noisy, [
        "SYNTHETIC data, not a measurement: made by python docs/fit_example.py",
        f"porolines {porolines.__version__} run of cases/q16.yaml with --set " + " --set ".join(TRUTH),
        f"at N = 400; area every 2 s plus Gaussian noise of {NOISE:g} of the largest area "
        f"(seed {SEED})"]), f"wrote {path}"


def _deviation(path: Path, times: np.ndarray, areas: np.ndarray) -> float | None:
    """The largest difference of the areas in ``path`` from ``areas`` (m^2)
    over the largest area; None if there is no such file or its times differ."""
    if not path.exists():
        return None
    shipped_times, shipped_areas, _ = read_data(path)
    if shipped_times.shape != times.shape or not np.array_equal(shipped_times, times):
        return None
    return float(np.abs(shipped_areas - areas).max() / np.abs(areas).max())


if __name__ == "__main__":
    print(main()[1])
