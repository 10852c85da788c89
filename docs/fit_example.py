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
"""

from pathlib import Path

import numpy as np

import porolines
from porolines.casefile import load_case
from porolines.experiments import write_data

HERE = Path(__file__).resolve().parent
CASE = HERE.parent / "cases" / "q16.yaml"
TRUTH = ["schedule.cycles=1", "law.name=hysteretic", "packing.Kk=1.2e-4 Pa*m^2",
         "packing.etak=4e-4 Pa*s*m^2", "law.parameters.unloading=0.4"]
NOISE, SEED = 0.01, 14  # of the largest area; the random generator's seed


def main(path: Path = HERE / "fit_example.csv") -> Path:
    """Write the data to ``path`` (docs/fit_example.csv); the path."""
    solution = porolines.solve(load_case(CASE, TRUTH))
    keep = solution.distinct
    times, areas = solution["time"][keep][1::2], solution["cavity area"][keep][1::2]
    noisy = areas + np.random.default_rng(SEED).normal(0, NOISE * areas.max(), areas.size)
    return write_data(path, times, noisy, [
        "SYNTHETIC data, not a measurement: made by python docs/fit_example.py",
        f"porolines {porolines.__version__} run of cases/q16.yaml with --set " + " --set ".join(TRUTH),
        f"at N = 400; area every 2 s plus Gaussian noise of {NOISE:g} of the largest area "
        f"(seed {SEED})"])


if __name__ == "__main__":
    print(f"wrote {main()}")
