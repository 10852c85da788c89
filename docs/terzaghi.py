"""Make docs/terzaghi.png and print the Terzaghi table (README, "Mechanical
driving: a piston").

    python docs/terzaghi.py

A planar column of a linear elastic packing (f = phi, constant k), an
impermeable piston at x = a0 = 0.1 b under a held load P, the fluid
draining through the rigid plug at x = b. Linearised, this is Terzaghi's
consolidation with one drained end and the drainage length L = b - a0:
the degree of consolidation U = (a - a0)/(a_inf - a0) follows U(T_v) = 1 -
sum_m 2/M^2 exp(-M^2 T_v), M = (2m + 1) pi/2, T_v = c_v t / L^2, with c_v =
K k / mu (1 in units of b^2 / T_pe). The table gives max |U - U_Terzaghi|
over the outputs (every 0.01 T_pe for 2 T_pe) at three loads and two grids;
the figure shows U beside the series and the difference, which grows in
proportion to P/K: it is the large-deformation correction.
"""

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import porolines
from porolines.case import Case

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
from piston_reference import terzaghi_degree  # noqa: E402  (the series, to round-off)

A0, LOADS, CELLS = 0.1, (1e-4, 1e-3, 1e-2), (400, 800)


def degree(load: float, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """T_v and U of porolines' run under ``load`` (P/K) on ``cells`` cells."""
    case = Case(dimensionless=dict(a0=A0, geometry="planar", piston="impermeable"),
                law=dict(name="linear"), schedule=dict(phases=[dict(load=load, duration=2.0)]),
                numerics=dict(cells=cells, rtol=1e-9, output_interval=0.01))
    sol = porolines.solve(case)
    a_inf = (A0 + load) / (1 + load)  # a_inf - a0 = -phi (1 - a_inf), phi = -P
    return sol["time"] / (1 - A0) ** 2, (sol["cavity radius"] - A0) / (a_inf - A0)


def main(path: Path = HERE / "terzaghi.png") -> Path:
    fig = Figure(figsize=(7, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    print("| P/K | " + " | ".join(f"max abs(U - U_T), N = {n}" for n in CELLS) + " |")
    print("|---|" + "---|" * len(CELLS))
    series = None
    for load in LOADS:
        found = [degree(load, n) for n in CELLS]
        errors = [np.max(np.abs(U - terzaghi_degree(Tv))) for Tv, U in found]
        print(f"| {load:g} | " + " | ".join(f"{e:.3g}" for e in errors) + " |")
        Tv, U = found[-1]
        late = Tv > 0
        series = Tv, terzaghi_degree(Tv)
        top.semilogx(Tv[late], U[late], lw=2.5, alpha=0.5, label=f"porolines, P/K = {load:g}")
        bottom.semilogx(Tv[late], (U - series[1])[late], label=f"P/K = {load:g}")
    top.semilogx(series[0][series[0] > 0], series[1][series[0] > 0], "k--", lw=1,
                 label="Terzaghi's series")
    top.set_ylabel("degree of consolidation $U$")
    top.legend(fontsize=8)
    top.set_title("Consolidation under an impermeable piston (planar, linear law)")
    bottom.set_ylabel(r"$U - U_{\mathrm{Terzaghi}}$")
    bottom.set_xlabel(r"$T_v = c_v t / L^2$")
    bottom.axhline(0, color="k", lw=0.6)
    bottom.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return path


if __name__ == "__main__":
    print(main())
