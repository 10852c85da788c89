"""porolines compare and sweep."""

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from porolines import cli, results

CASES = Path(__file__).resolve().parent.parent / "cases"


@pytest.fixture
def workdir(tmp_path):
    for case in CASES.glob("*.yaml"):
        shutil.copy(case, tmp_path)
    return tmp_path


def run(capsys, *args):
    status = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_compare_unloading_viscosities(workdir, capsys):
    """Lower unloading viscosity: same largest area, faster relaxation."""
    files = [workdir / f"relaxation_unloading_{u}.yaml" for u in ("1.0", "0.5", "0.2")]
    status, out, err = run(capsys, "compare", *files, "-o", workdir / "cmp", "--workers", "2")
    assert status == 0, err
    rows = read_csv(workdir / "cmp" / "compare.csv")
    assert [r["run"] for r in rows] == [f.stem for f in files]
    largest = [float(r["largest_area"]) for r in rows]
    half = [float(r["half_time"]) for r in rows]
    assert np.ptp(largest) < 1e-3 * largest[0]
    assert half[0] > half[1] > half[2] and half[2] < 0.5 * half[0]
    # each run's result equals a serial run of the same case, bit for bit
    sol, _ = results.read(workdir / "cmp" / "relaxation_unloading_0.2.h5")
    import porolines
    from porolines.casefile import load_case

    serial = porolines.solve(load_case(files[2]))
    np.testing.assert_array_equal(sol["cavity area"], serial["cavity area"])
    assert (workdir / "cmp" / "compare.png").stat().st_size > 10_000


def test_sweep_rate_gives_steady_area_against_q(workdir, capsys):
    status, out, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                           "schedule.phases.0.rate=4 mL/min,8 mL/min,16 mL/min",
                           "--set", "schedule.cycles=1", "--set", "numerics.cells=100",
                           "-o", workdir / "sw")
    assert status == 0, err
    rows = read_csv(workdir / "sw" / "sweep.csv")
    steady = [float(r["steady_area"]) for r in rows]
    largest = [float(r["largest_area"]) for r in rows]
    assert np.all(np.diff(steady) > 0)
    assert np.all(np.array(largest) <= np.array(steady) * 1.001)
    assert (workdir / "sw" / "sweep.png").exists()
    # an existing study is not overwritten without --force
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                         "schedule.phases.0.rate=4 mL/min", "-o", workdir / "sw")
    assert status == 2 and "--force" in err


def test_bad_variants_are_reported_before_any_run(workdir, capsys):
    out = workdir / "bad"
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                         "schedule.phases.0.rate=4 mL/min,4 m", "-o", out)
    assert status == 2 and "has dimension" in err and not out.exists()
    status, _, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary", "nope.field=1,2", "-o", out)
    assert status == 2 and "nope" in err and not out.exists()


def test_a_failing_run_is_reported_and_the_others_finish(workdir, capsys):
    status, out, err = run(capsys, "sweep", workdir / "q16.yaml", "--vary",
                           "numerics.max_steps_per_output=3,5000", "--set", "schedule.cycles=1",
                           "--set", "numerics.cells=50", "-o", workdir / "sw")
    assert status == 1
    assert "run numerics.max_steps_per_output=3 failed" in err
    rows = read_csv(workdir / "sw" / "sweep.csv")
    assert rows[0]["completed"] == "False" and rows[1]["completed"] == "True"
    assert (workdir / "sw" / "numerics.max_steps_per_output=5000.h5").exists()
