"""The benchmark scripts keep working (run once at a tiny size) and write
their sections of RESULTS.md without losing the others; the speed goals
themselves live in the benchmarks, not in timed tests."""

import re
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCH))
import report  # noqa: E402

ROW = re.compile(r"^\| ((?:porolines|scipy|hand-written|SUNDIALS)[^|]*) \| (\d+) \| [^|]+ \| [^|]+ \| "
                 r"\d+ \| \d+ \| ([0-9.e+-]+|inf) \| [0-9.]+ \|$", re.M)


def run(script, *args, timeout=600):
    done = subprocess.run([sys.executable, BENCH / script, *args], capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return done.stdout


def kept_sections(path: Path) -> None:
    """A RESULTS.md with sections the script does not own, and one it replaces."""
    path.write_text("# Benchmark results\n\nold preamble\n\n## Memory\n\nmemory table\n\n"
                    "## Fit coverage\n\ncoverage table\n\n## Scaling: porolines on q16\n\nold\n")


def test_compare_runs_at_a_tiny_size(tmp_path):
    results = tmp_path / "r.md"
    kept_sections(results)
    out = run("compare.py", "--quick", "--write", str(results))
    rows = ROW.findall(out)
    # q16 on one grid: porolines twice, six scipy methods on two RHS, CVODE; own grids:
    # porolines twice, the Lagrangian code three times; elastic: IDA and 3 scipy
    assert len(rows) == 15 + 5 + 4, rows
    target = float(re.search(r"target <= ([0-9.e+-]+)", out).group(1))
    # every method solved the same problem to the target error
    assert all(float(error) <= target for _, _, error in rows), rows
    # the Lagrangian code picks its own grid: finer than porolines' for the same error
    own = {label: int(n) for label, n, _ in rows[15:20]}
    assert min(v for k, v in own.items() if k.startswith("hand")) > \
        min(v for k, v in own.items() if k.startswith("porolines"))
    # RK23's median step as a fraction of its stability limit (computed from the
    # spectrum): far below it with beta = 5 (accuracy-limited), at it for the
    # elastic law (stability-limited)
    fractions = [float(x) for x in re.findall(r"h rho = [0-9.e+-]+, ([0-9.e+-]+) of the limit", out)]
    assert len(fractions) == 2
    assert fractions[0] < 0.2 and 0.8 < fractions[1] <= 1.0, fractions
    # the reference: porolines extrapolated agrees with the Lagrangian code
    # extrapolated (another discretisation) far better than either grid's error
    number = r"([0-9.]+e[+-]\d+)"
    cross = float(re.search(r"differs from it by " + number, out).group(1))
    shipped = float(re.search(r"rtol 1e-6, auto\): " + number, out).group(1))
    assert cross < 1e-2 * shipped, (cross, shipped)
    # a verdict for each goal: two on one grid, one on own grids, elastic, two on fine grids
    goals = re.findall(r"^\*\*Goal .*: (?:met|NOT met)\)\.\*\*$", out, re.M)
    assert len(goals) == 6, out
    order = float(re.search(r"observed order ([0-9.]+)", out).group(1))
    assert 1.8 < order < 2.2  # second order in space
    text = results.read_text()
    assert "memory table" in text and "coverage table" in text and "old\n" not in text
    assert text.count("## q16 at equal error") == 2 and "## Fine grids" in text


def test_sections_are_replaced_in_place(tmp_path):
    path = tmp_path / "r.md"
    kept_sections(path)
    report.write_sections({"Latency": "first"}, path)
    report.write_sections({"Memory": "new memory"}, path)
    report.write_sections({"Latency": "second"}, path)
    titles = [t for t, _ in report.sections(path.read_text())[1]]
    assert titles == ["Memory", "Fit coverage", "Scaling: porolines on q16", "Latency"]
    body = dict(report.sections(path.read_text())[1])
    assert body["Memory"] == "new memory" and body["Latency"] == "second"
    assert body["Fit coverage"] == "coverage table"


def test_latency_runs_once(tmp_path):
    results = tmp_path / "r.md"
    kept_sections(results)
    out = run("latency.py", "--repeat", "1", "--write", str(results))
    assert len(re.findall(r"^\| `", out, re.M)) == 7  # two import lines, five commands
    verdicts = re.findall(r"^\*\*Issue (?:12|22): .* takes [0-9.]+x .*: (?:met|NOT met)\)\.\*\* "
                          r"CPU time: [0-9.]+x\.$", out, re.M)
    assert len(verdicts) == 5, out  # issue 12's three goals, issue 22's two
    assert "## Latency" in results.read_text() and "memory table" in results.read_text()


def test_solve_time_runs_once(tmp_path):
    """benchmarks/solve_time.py: q16's solve beside the explicit integrator
    and scipy's stepper alone, a row per grid and a verdict per goal (no
    timing is asserted: these machines are shared)."""
    results = tmp_path / "r.md"
    kept_sections(results)
    out = run("solve_time.py", "--rounds", "1", "--write", str(results))
    rows = re.findall(r"^\| (\d+) \| ([0-9.]+) \| \d+ \| \d+ \| [0-9.]+ \| ([0-9.]+) \| [0-9.]+ "
                      r"\| ([0-9.]+) \| ([0-9.]+) \|$", out, re.M)
    assert [int(r[0]) for r in rows] == [400, 50], out
    assert len(re.findall(r"^\*\*Goal 3, N = \d+: .*(?:met|NOT met)\)", out, re.M)) == 2, out
    assert "## Solve time of q16" in results.read_text() and "memory table" in results.read_text()


def test_solver_benchmark_runs_at_a_tiny_size():
    out = run("solver.py", "--repeat", "1", "--largest", "200")
    assert re.search(r"steps\s+(9\d\d|1\d\d\d)", out), out
    assert "log-log slope" in out


def test_the_peer_reaches_the_semi_analytic_steady_state_and_keeps_its_solid():
    """benchmarks/peer.py, the independent code the work-precision benchmark
    times porolines against, must itself be right: after a long injection
    its cavity radius approaches porolines.steady_cavity's semi-analytic
    a_ss at second order in its nodes (measured 6.4e-7 at 400, 1.6e-7 at
    800), for Kelvin-Voigt and the hysteretic law, in a cylinder and a
    sphere. (Its solid volume is conserved by construction, so not tested.)"""
    import numpy as np

    import peer
    import porolines

    for d, alpha, a0, unloading in ((2, 0.004, 1.25 / 105.25, None), (3, 0.0118, 0.05, None),
                                    (2, 0.004, 1.25 / 105.25, 0.2)):
        geometry = porolines.geometry.GEOMETRIES["cylindrical" if d == 2 else "spherical"]
        exact = porolines.steady_cavity(porolines.create_law("hertz"), alpha, a0,
                                        geometry=geometry).cavity_radius
        errors = []
        for nodes in (200, 400):
            model = peer.Peer(nodes, a0, 5.0, d, unloading)
            a, q = peer.solve(model, [(alpha, 3000.0)], [3000.0], "DOP853", 1e-9)
            errors.append(abs(a[0] / exact - 1))
        assert errors[1] < 2e-6
        assert 3.3 < errors[0] / errors[1] < 4.8, errors


def test_the_elastic_case_on_ida_against_the_elastic_peer():
    """The elastic case (beta = 0), which porolines runs on IDA, against
    benchmarks/peer.py's elastic form (its stresses f(phi) at the nodes, no
    solve; scipy's BDF told its tridiagonal Jacobian), which shares no code
    with porolines: through an injection and a relaxation, porolines'
    cavity radius converges at second order to the peer's, extrapolated
    from 100 and 200 nodes. Measured: 7.9e-6 at N = 100 and 2.0e-6 at 200
    (against the peer from 200 and 400 nodes: 7.9e-6, 1.96e-6, 4.7e-7 at
    N = 100, 200, 400, and the two extrapolations agree to 2.9e-8)."""
    import numpy as np

    import peer
    import porolines
    from helpers import A0, ALPHA, dimensionless_case

    phases = [(ALPHA, 30.0), (0.0, 30.0)]
    times = [1.0, 5.0, 30.0, 31.0, 40.0, 60.0]
    runs = [peer.solve(peer.Peer(n, A0, 0.0, 2, None, 1.5), phases, times, "BDF", 1e-9)[0]
            for n in (100, 200)]
    reference = runs[1] + (runs[1] - runs[0]) / 3
    errors = []
    for cells in (100, 200):
        sol = porolines.solve(dimensionless_case(
            [dict(rate=a, duration=d) for a, d in phases], beta=0.0, output_interval=1.0,
            cells=cells, rtol=1e-9, atol=1e-12))
        assert sol.stats["integrator"] == "ida"
        at = [int(np.flatnonzero(np.isclose(sol["time"], t))[0]) for t in times]
        errors.append(np.max(np.abs(sol["cavity radius"][at] / reference - 1)))
    assert errors[1] < 3e-6, errors
    assert 3.3 < errors[0] / errors[1] < 4.8, errors


def test_grading_runs_on_the_sphere(tmp_path):
    """benchmarks/grading.py: every grading's error constant e N^2 against
    the peer's reference, the same at N/2 and N (second order: the error is
    the grid's), and its section written."""
    results = tmp_path / "r.md"
    kept_sections(results)
    out = run("grading.py", "--cases", "sphere", "--cells", "100", "--write", str(results))
    rows = re.findall(r"^\| (power|geometric)[^|]* \| ([0-9.]+) \| ([0-9.]+) \|", out, re.M)
    assert len(rows) == 10, out  # 5 powers, 5 geometric gradings
    for _, coarse, fine in rows:
        assert 0.01 < float(fine) < 0.2 and abs(float(coarse) / float(fine) - 1) < 0.1, out
    assert "## Grading of the Landau grid" in results.read_text()
    assert "memory table" in results.read_text()
