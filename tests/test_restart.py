"""Results that survive a kill, and runs that continue from a result."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import porolines
from porolines import results
from porolines.casefile import load_case

from helpers import run

EXE = Path(sys.executable).parent / "porolines"


def fast(cycles, *more):
    return [f"schedule.cycles={cycles}", "numerics.cells=100", *more]


def same(a, b):
    """Two solutions with the same outputs and phase records, bit for bit."""
    assert a.names == b.names and len(a) == len(b)
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert a.phase_names == b.phase_names
    assert [(p.name, p.reason, p.start, p.end) for p in a.phases] == \
           [(p.name, p.reason, p.start, p.end) for p in b.phases]


def test_a_result_continued_after_a_phase_equals_the_uninterrupted_run(workdir):
    """One cycle, written to a file, continued to two cycles: the same
    outputs as two cycles in one go, bit for bit (the state at the end of a
    phase is stored exactly, and each phase restarts IDA anyway)."""
    one = load_case(workdir / "q16.yaml", fast(1))
    two = load_case(workdir / "q16.yaml", fast(2))
    first = porolines.Simulation(one).solve(output=workdir / "one.h5")
    assert first.completed
    for source in (workdir / "one.h5", first):
        same(porolines.solve(two, restart=source), porolines.solve(two))


@pytest.mark.parametrize("integrator", ["ida", "explicit", "compiled"])
def test_a_run_stopped_inside_a_phase_continues_within_the_tolerance(workdir, integrator):
    """Interrupted 20 outputs (20 s) into the first injection, then
    continued: the integrator restarts there, so the outputs agree with the
    uninterrupted run to the integration tolerance (measured 7e-7 in a at
    rtol 1e-6), not bit for bit."""
    case = load_case(workdir / "q16.yaml", fast(2, f"numerics.integrator={integrator}"))
    outputs = []
    with pytest.raises(porolines.SolverError) as info:
        porolines.Simulation(case).solve(progress=lambda *args: outputs.append(args),
                                         stop=lambda: len(outputs) >= 20)
    partial = info.value.solution
    assert partial.phases[-1].reason == "interrupted" and 0 < partial["time"][-1] < 135
    continued, whole = porolines.solve(case, restart=partial), porolines.solve(case)
    assert len(continued) == len(whole)
    np.testing.assert_array_equal(continued["time"], whole["time"])
    assert [p.reason for p in continued.phases] == ["duration"] * 4
    a, a_whole = continued["cavity radius"], whole["cavity radius"]
    assert np.max(np.abs(a / a_whole - 1)) < 1e-5
    assert np.max(np.abs(a / a_whole - 1)) > 0  # a real restart, not a copy


def wait_for_outputs(path: Path, at_least: int, timeout: float = 60) -> int:
    """Wait until the partial result at ``path`` holds ``at_least`` outputs
    (another process is writing it); their number."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            try:
                n = len(results.read(path)[0])
            except results.ResultFileError:
                n = 0
            if n >= at_least:
                return n
        time.sleep(0.2)
    raise AssertionError(f"{path} never held {at_least} outputs")


def test_a_run_killed_with_sigkill_leaves_its_outputs_and_continues(workdir):
    """kill -9 leaves no chance to clean up: the partial file must open and
    hold every output up to its last flush, and --restart finishes the run."""
    args = ["--set", "schedule.cycles=3", "--set", "numerics.cells=800"]
    proc = subprocess.Popen([EXE, "run", workdir / "q16.yaml", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partial = workdir / "q16.partial.h5"
    try:
        wait_for_outputs(partial, 20)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    sol, attrs = results.read(partial)
    t = sol["time"]
    assert not attrs["completed"] and len(sol) >= 20 and np.all(np.diff(t) >= 0)
    assert t[-1] < 810 and np.all(np.isfinite(sol["stress"]))
    status = subprocess.run([EXE, "run", workdir / "q16.yaml", *args, "--restart", partial],
                            capture_output=True, text=True, timeout=600)
    assert status.returncode == 0, status.stderr
    assert not partial.exists() and not list(workdir.glob(".*.new"))
    done, attrs = results.read(workdir / "q16.h5")
    assert attrs["completed"] and done["time"][-1] == pytest.approx(810)
    whole = porolines.solve(load_case(workdir / "q16.yaml", [a for a in args if a != "--set"]))
    np.testing.assert_array_equal(done["time"], whole["time"])
    assert np.max(np.abs(done["cavity radius"] / whole["cavity radius"] - 1)) < 1e-5


def test_kill_9_at_any_moment_of_a_restart_never_loses_an_output(workdir):
    """A --restart killed with SIGKILL at moments from its start to well into
    its own outputs (and again, continuing each killed continuation): the
    partial file is always there and readable, holds at least the outputs
    it held before, the same ones, and the last continuation completes the
    run. (Before issue 24 the source was moved aside and a kill 0.05 s in
    left a partial file with no outputs.)"""
    args = ["--set", "schedule.cycles=3", "--set", "numerics.cells=800"]
    partial = workdir / "q16.partial.h5"
    proc = subprocess.Popen([EXE, "run", workdir / "q16.yaml", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for_outputs(partial, 20)
    finally:
        proc.kill()
        proc.wait()
    before = results.read(partial)[0]
    counts = [len(before)]
    new = workdir / ".q16.partial.h5.new"
    moments = {  # when to kill: after a delay, or as soon as the continuation has got so far
        "at once": lambda inode, n: True,
        "0.4 s in": lambda inode, n: time.monotonic() - begun > 0.4,
        "its file made": lambda inode, n: new.exists(),
        "just after it took the source's place": lambda inode, n: partial.stat().st_ino != inode,
        "once it holds more": lambda inode, n: outputs(partial) > n}
    for moment, reached in moments.items():
        inode = partial.stat().st_ino
        begun = time.monotonic()
        proc = subprocess.Popen([EXE, "run", workdir / "q16.yaml", *args, "--restart", partial],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            while not reached(inode, len(before)):
                assert proc.poll() is None, f"the continuation ended before {moment}"
                assert time.monotonic() - begun < 120, moment
                time.sleep(0.001)
        finally:
            proc.kill()
            proc.wait()
        now = results.read(partial)[0]
        assert len(now) >= len(before), moment
        for name in ("time", "cavity radius", "injection pressure"):
            np.testing.assert_array_equal(now[name][:len(before)], before[name],
                                          err_msg=f"{moment}: {name}")
        before = now
        counts.append(len(now))
    assert counts[-1] > counts[0]  # the kills let some continuations write
    done = subprocess.run([EXE, "run", workdir / "q16.yaml", *args, "--restart", partial],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert not partial.exists() and not list(workdir.glob(".*.new"))
    assert results.read(workdir / "q16.h5")[1]["completed"]


def outputs(path: Path) -> int:
    try:
        return len(results.read(path)[0])
    except (results.ResultFileError, FileNotFoundError):
        return 0


def test_a_restart_interrupted_before_it_writes_keeps_the_source(workdir):
    """Continuing a partial file in place writes beside it: a continuation
    that ends (here: abandoned, as by an error) before it holds as many
    outputs leaves the source as it was, byte for byte."""
    case = load_case(workdir / "q16.yaml", fast(2))
    partial = workdir / "r.partial.h5"
    first = porolines.Simulation(case)
    try:
        first.solve(output=workdir / "r.h5", stop=lambda: True)
    except porolines.SolverError:
        pass
    source = partial.read_bytes()
    sim = porolines.Simulation(case)
    writer = results.ResultWriter(workdir / "r.h5", sim)
    assert (workdir / ".r.partial.h5.new").exists() and partial.read_bytes() == source
    writer.abandon()
    assert partial.read_bytes() == source and not (workdir / ".r.partial.h5.new").exists()


def files(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


@pytest.mark.parametrize("change, message", [
    (["packing.Kk=1e-4 Pa*m^2"], "not the same physics as this case: packing.Kk"),
    (["numerics.cells=120"], "numerics.cells (here 120, there 100)"),
    (["law.name=hysteretic", "law.parameters.unloading=0.5"], "law.name"),
    (["schedule.phases.0.duration=100 s"], "schedule does not begin with the 2 phase(s) that "),
    (["schedule.phases.0.duration=100 s"], "phase 'injection 1' (schedule.phases.0) differs"),
    (["schedule.phases.1.duration=100 s"], "phase 'relaxation 1' (schedule.phases.1) differs"),
    (["schedule.cycles=1"], "ran all 2 phases of this case already"),
])
def test_restart_from_another_run_is_refused_with_one_line(workdir, capsys, change, message):
    source = workdir / "from.h5"
    porolines.Simulation(load_case(workdir / "q16.yaml", fast(1))).solve(output=source)
    before = files(workdir)
    overrides = [item for setting in [*fast(2), *change] for item in ("--set", setting)]
    status, out, err = run(capsys, "run", workdir / "q16.yaml", *overrides, "--restart", source)
    assert status == 2 and err.count("\n") == 1 and message in err, err
    assert files(workdir) == before  # nothing written or changed


def test_a_continued_run_says_where_it_took_up_and_where_it_goes(workdir, capsys):
    """Continuing q16.h5 into q16.h5 (the case's own output) is refused
    with the way out (-o), nothing written; with -o the summary says the
    time and the phase (its name, and its index as --set counts) where the
    run took up the file: a phase that started there after a complete
    result, one that went on there after an interrupted one. A source with
    more phases than the case is told so, not that a phase differs."""
    source = workdir / "q16.h5"
    porolines.Simulation(load_case(workdir / "q16.yaml", fast(1))).solve(output=source)
    more = [item for setting in fast(2) for item in ("--set", setting)]
    before = files(workdir)
    status, out, err = run(capsys, "run", workdir / "q16.yaml", *more, "--restart", source)
    assert status == 2 and out == "" and err == (
        f"porolines: {source} exists (the result this run continues); give -o OTHER.h5 for "
        f"the continued run, or --force to overwrite {source}\n")
    assert files(workdir) == before
    two = workdir / "two.h5"
    status, out, err = run(capsys, "run", workdir / "q16.yaml", *more, "--restart", source,
                           "-o", two, "--no-plots")
    assert status == 0, err
    assert f"\n  continued from {source} at t = 270 s: phase 'injection 2' " \
           "(schedule.phases.0) started there\n" in out, out
    status, _, err = run(capsys, "run", workdir / "q16.yaml", *more, "--restart", source,
                         "-o", two, "--no-plots")
    assert status == 2 and f"{two} exists; give -o OTHER.h5" in err, err
    fewer = [item for setting in fast(1) for item in ("--set", setting)]
    status, _, err = run(capsys, "run", workdir / "q16.yaml", *fewer, "--restart", two,
                         "-o", workdir / "three.h5")
    assert status == 2 and "ran 4 phases, more than the 2 of this case's schedule" in err, err

    outputs = []
    with pytest.raises(porolines.SolverError):
        porolines.Simulation(load_case(workdir / "q16.yaml", fast(2))).solve(
            progress=lambda *args: outputs.append(args), stop=lambda: len(outputs) >= 20,
            output=workdir / "cut.h5")
    partial = workdir / "cut.partial.h5"
    stopped = results.read(partial)[0]["time"][-1]
    assert 0 < stopped < 135
    status, out, err = run(capsys, "run", workdir / "q16.yaml", *more, "--restart", partial,
                           "-o", workdir / "cut.h5", "--no-plots")
    assert status == 0, err
    assert f"  continued from {partial} at t = {stopped:.6g} s: phase 'injection 1' " \
           "(schedule.phases.0) went on there\n" in out, out


@pytest.mark.parametrize("kind", ["missing", "text", "other hdf5"])
def test_restart_from_what_is_not_a_result_is_refused(workdir, capsys, kind):
    import h5py

    source = workdir / "from.h5"
    if kind == "text":
        source.write_text("not hdf5\n")
    elif kind == "other hdf5":
        with h5py.File(source, "w") as f:
            f["x"] = [1.0]
    before = files(workdir)
    status, _, err = run(capsys, "run", workdir / "q16.yaml", "--restart", source)
    assert status == 2 and err.count("\n") == 1 and "from.h5" in err, err
    assert files(workdir) == before


def test_a_partial_result_is_not_overwritten_by_a_new_run(workdir, capsys):
    (workdir / "q16.partial.h5").write_bytes(b"an earlier run's outputs")
    status, _, err = run(capsys, "run", workdir / "q16.yaml")
    assert status == 2 and "--restart" in err and "--force" in err
    assert (workdir / "q16.partial.h5").read_bytes() == b"an earlier run's outputs"


def test_a_streamed_run_reads_its_states_from_the_file(workdir):
    """A run streamed to a file keeps at most a few hundred outputs in
    memory while it runs (benchmarks/memory.py measures the peak), and its
    solution reads the states from the file as fields are asked for."""
    import h5py

    sol = porolines.Simulation(load_case(workdir / "q16.yaml", fast(2))).solve(
        output=workdir / "s.h5")
    assert isinstance(sol.history.y, h5py.Dataset) and sol.history.y.shape[0] == len(sol)
    rows = [0, len(sol) // 2, len(sol) - 1]
    np.testing.assert_array_equal(sol.field("stress", rows), sol["stress"][rows])
