"""One run at a time per output (issue 24): a run holds its output's lock
for as long as it runs; a second run on the same output is refused at
once (exit 2, one line naming the output and the other run's pid) and
touches nothing of the first's; a kill -9 leaves the lock free.

The first run is stopped with SIGSTOP once its partial file is there, so
that it is still running however fast or loaded the machine is, and
continued with SIGCONT once the second has been refused."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import porolines
from porolines import files, results

from helpers import CASES, Holder, run

EXE = Path(sys.executable).parent / "porolines"
LONG = ["--set", "numerics.cells=200", "--set", "schedule.cycles=4"]  # a few seconds
SHORT = ["--set", "numerics.cells=100", "--set", "schedule.cycles=1"]
BUSY = "another run (pid {pid}) is writing it"


def start(folder: Path, out: str, *more) -> subprocess.Popen:
    return subprocess.Popen([EXE, "run", folder / "q16.yaml", "-o", folder / out, "--no-plots",
                             *more], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    """Wait until ``path`` is there, ``proc`` still running."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, f"the run ended before {path} was there: {proc.stderr.read()}"
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.01)


def paused(proc: subprocess.Popen, partial: Path) -> None:
    """Stop ``proc`` once it writes ``partial``; it must still be running."""
    wait_for(partial, proc)
    proc.send_signal(signal.SIGSTOP)
    assert proc.poll() is None and partial.exists(), "the first run ended too soon"


def finish(proc: subprocess.Popen, timeout: float = 300) -> tuple[int, str, str]:
    proc.send_signal(signal.SIGCONT)
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def stop(proc: subprocess.Popen) -> None:
    """After a failed test: no run left behind."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def outputs(partial: Path) -> int:
    """How many outputs the partial file another process writes holds now."""
    try:
        return len(results.read(partial)[0])
    except results.ResultFileError:  # just made: not yet an HDF5 file
        return 0


def contents(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def completed(path: Path) -> None:
    """``path`` is a complete result, every profile finite."""
    sol, attrs = results.read(path)
    assert attrs["completed"] and len(sol) > 10
    assert np.all(np.isfinite(sol["stress"])) and np.all(np.isfinite(sol["cavity radius"]))


@pytest.mark.parametrize("second, names", [
    ([], "s.h5"),
    (["--force"], "s.h5"),
    (["--restart", "s.partial.h5"], "s.h5"),  # the advice printed for an interrupted run
    (["-o", "t.h5", "--restart", "s.partial.h5"], "s.h5"),  # continuing it elsewhere
], ids=["plain", "force", "restart-advice", "restart-elsewhere"])
def test_a_second_run_on_a_running_output_is_refused_at_once(workdir, capsys, second, names):
    first = start(workdir, "s.h5", *LONG)
    try:
        paused(first, workdir / "s.partial.h5")
        before = contents(workdir)
        args = [a if a != "s.partial.h5" else workdir / a for a in second]
        out = [] if "-o" in second else ["-o", workdir / "s.h5"]
        begun = time.monotonic()
        status, _, err = run(capsys, "run", workdir / "q16.yaml", *out, "--no-plots", *LONG, *args)
        assert time.monotonic() - begun < 30  # it never waits for the first
        assert status == 2 and err.count("\n") == 1, err
        assert err.startswith(f"porolines: {workdir / names}: " + BUSY.format(pid=first.pid)), err
        assert contents(workdir) == before  # nothing of the first run's touched, nothing made
        status, stdout, err = finish(first)
    finally:
        stop(first)
    assert status == 0, err
    assert "wrote" in stdout and not (workdir / "s.partial.h5").exists()
    completed(workdir / "s.h5")
    assert not (workdir / ".s.h5.lock").exists()  # the last holder removes it
    assert not (workdir / "t.h5").exists() and not (workdir / "t.partial.h5").exists()


def test_after_kill_9_the_lock_is_free_and_restart_continues(workdir):
    first = start(workdir, "s.h5", *LONG)
    partial = workdir / "s.partial.h5"
    try:
        wait_for(partial, first)
        while outputs(partial) < 5:  # outputs flushed, to continue from
            assert first.poll() is None, "the first run ended too soon"
            time.sleep(0.02)
    finally:
        first.kill()
        first.wait()
    assert first.returncode == -signal.SIGKILL
    assert (workdir / ".s.h5.lock").exists()  # left behind, but no longer locked
    again = subprocess.run([EXE, "run", workdir / "q16.yaml", "-o", workdir / "s.h5", "--no-plots",
                            *LONG, "--restart", partial], capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0, again.stderr
    completed(workdir / "s.h5")
    assert not partial.exists() and not (workdir / ".s.h5.lock").exists()


def test_a_run_continuing_a_result_keeps_it_from_being_rewritten(workdir, capsys):
    """The result a run continues from is locked too (shared): a new run on
    it would rewrite the file being read."""
    status, _, err = run(capsys, "run", workdir / "q16.yaml", "-o", workdir / "a.h5", "--no-plots",
                         "--set", "numerics.cells=200", "--set", "schedule.cycles=1")
    assert status == 0, err
    reader = start(workdir, "b.h5", *LONG, "--restart", workdir / "a.h5")
    try:
        paused(reader, workdir / "b.partial.h5")
        before = contents(workdir)
        status, _, err = run(capsys, "run", workdir / "q16.yaml", "-o", workdir / "a.h5",
                             "--no-plots", "--force", *SHORT)
        assert status == 2 and err.count("\n") == 1, err
        assert f"{workdir / 'a.h5'}: another run is reading it" in err
        assert contents(workdir) == before
        status, _, err = finish(reader)
    finally:
        stop(reader)
    assert status == 0, err
    completed(workdir / "b.h5")
    assert not list(workdir.glob(".*.lock"))


@pytest.fixture(scope="module")
def alone(tmp_path_factory) -> Path:
    """The result of the short run, run alone."""
    path = tmp_path_factory.mktemp("alone") / "alone.h5"
    done = subprocess.run([EXE, "run", CASES / "q16.yaml", "-o", path, "--no-plots", *SHORT],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return path


@pytest.mark.parametrize("force, tries", [
    (False, 1), (True, 1), pytest.param(True, 12, marks=pytest.mark.slow)])
def test_two_runs_started_together_leave_one_complete_result(workdir, alone, force, tries):
    """The issue's race: two runs on one output started at once. One writes
    the result, the other is refused (or, with --force, runs after it);
    the result equals a run alone, dataset for dataset."""
    more = [*SHORT, *(["--force"] if force else [])]
    for _ in range(tries):
        (workdir / "s.h5").unlink(missing_ok=True)
        runs = [start(workdir, "s.h5", *more), start(workdir, "s.h5", *more)]
        try:
            ended = [proc.communicate(timeout=300) + (proc.returncode,) for proc in runs]
        finally:
            for proc in runs:
                stop(proc)
        statuses = sorted(status for _, _, status in ended)
        assert statuses in ([0, 2], [0, 0] if force else [0, 2]), ended
        for _, err, status in ended:
            if status:
                assert err.count("\n") == 1 and ("another run" in err or "exists" in err), err
        assert not (workdir / "s.partial.h5").exists() and not list(workdir.glob(".*.lock"))
        same_datasets(workdir / "s.h5", alone)


def same_datasets(a: Path, b: Path) -> None:
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        assert fa.attrs["completed"]
        names = []
        fb.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset)
                      else None)
        assert names and "grid/xi_faces" in names
        for name in names:
            np.testing.assert_array_equal(fa[name][()], fb[name][()], err_msg=name)


def test_the_lock_itself(tmp_path):
    """flock on .NAME.lock: exclusive against all, shared against writers;
    removed by its last holder; nothing locked where it cannot be made."""
    out = tmp_path / "r.h5"
    with Holder(out) as other:
        assert (tmp_path / ".r.h5.lock").read_text().split() == [str(other.pid)]
        for shared in (False, True):
            with pytest.raises(files.Busy, match=rf"r\.h5: another run \(pid {other.pid}\) "
                                                 "is writing it"):
                with files.locked(tmp_path / "sub" / ".." / "r.h5", shared=shared):
                    pass
    assert not (tmp_path / ".r.h5.lock").exists()
    with Holder(out, shared=True), Holder(out, shared=True):
        with files.locked(out, shared=True):  # readers together
            pass
        with pytest.raises(files.Busy, match="another run is reading it"):
            with files.locked(out):
                pass
    assert not (tmp_path / ".r.h5.lock").exists()
    with files.locked(tmp_path / "no such folder" / "r.h5"):
        pass


def test_the_lock_is_held_once_per_process(tmp_path):
    """The command line locks an output before its checks, and its result
    writer locks it again: within one process the holds are counted; the
    lock is the OS's until the last is released. A shared hold is made
    exclusive when a writer comes, and shared again when it goes."""
    out = tmp_path / "r.h5"
    lock = tmp_path / ".r.h5.lock"
    with files.locked(out):
        with files.locked(out), files.locked(out, shared=True):
            pass
        with pytest.raises(files.Busy):  # another process is refused still
            Holder(out)
    assert not lock.exists()
    with files.locked(out, shared=True):
        with files.locked(out):  # upgraded: a writer
            assert lock.read_text().split() == [str(os.getpid())]
            with pytest.raises(files.Busy):
                Holder(out, shared=True)
        with Holder(out, shared=True):  # shared again
            pass
    assert not lock.exists()


def _writer(out: Path):
    from porolines.casefile import load_case
    from porolines.simulation import Simulation

    sim = Simulation(load_case(CASES / "q16.yaml", SHORT[1::2]))
    return results.ResultWriter(out, sim)


def test_a_second_writer_of_one_output_in_one_process_is_refused(tmp_path):
    """The writer's own lock (not only the command line's): a second writer
    of the same output is refused, in the same process too, and the first
    one's file is untouched; once it is done the output is free again."""
    out = tmp_path / "r.h5"
    first = _writer(out)
    with pytest.raises(files.Busy, match=r"r\.h5: another writer of this process is writing it"):
        _writer(tmp_path / "." / "r.h5")
    assert (tmp_path / "r.partial.h5").exists() and not (tmp_path / ".r.partial.h5.new").exists()
    first.abandon()
    assert not (tmp_path / ".r.h5.lock").exists()
    _writer(out).abandon()


def test_the_python_api_is_refused_while_a_run_writes_the_output(workdir):
    """Simulation.solve with an output, while ``porolines run`` writes it:
    refused at once, naming the other run's pid; nothing of the run's is
    touched."""
    from porolines.casefile import load_case

    first = start(workdir, "s.h5", *LONG)
    try:
        paused(first, workdir / "s.partial.h5")
        before = contents(workdir)
        sim = porolines.Simulation(load_case(workdir / "q16.yaml", SHORT[1::2]))
        begun = time.monotonic()
        with pytest.raises(files.Busy, match=BUSY.format(pid=first.pid).replace("(", r"\(")
                           .replace(")", r"\)")):
            sim.solve(output=workdir / "s.h5")
        assert time.monotonic() - begun < 30
        assert contents(workdir) == before
        status, _, err = finish(first)
    finally:
        stop(first)
    assert status == 0, err
    completed(workdir / "s.h5")


@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_a_study_on_a_folder_another_writes_is_refused_before_any_run(tmp_path, capsys, command):
    """compare and sweep lock their table and every run's result before the
    runs: a second study (or any writer) on the same files is refused at
    once, exit 2, one line naming the other's pid; nothing is written."""
    folder = tmp_path / "study"
    folder.mkdir()
    for held in (folder / f"{command}.csv", folder / "numerics.cells=40.h5"):
        with Holder(held) as other:
            begun = time.monotonic()
            status, _, err = run(capsys, command, CASES / "q16.yaml", "--vary",
                                 "numerics.cells=40,50", "--set", "schedule.cycles=1",
                                 "-o", folder, "--workers", "1")
            assert time.monotonic() - begun < 30
            assert status == 2 and err.count("\n") == 1, err
            assert f"{held}: another run (pid {other.pid}) is writing it" in err, err
            assert sorted(p.name for p in folder.iterdir()) == [f".{held.name}.lock"]


def test_a_writer_that_has_not_yet_written_its_pid_is_still_named(tmp_path):
    """The lock is taken before the pid is written: a second run that comes
    in between finds the file empty and says so without the pid (it raised
    IndexError, one race in three)."""
    import fcntl

    out = tmp_path / "r.h5"
    lock = tmp_path / ".r.h5.lock"
    lock.write_text("")
    with open(lock, "r+") as held:
        fcntl.flock(held.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(files.Busy, match=r"r\.h5: another run is writing it; "):
            with files.locked(out):
                pass
