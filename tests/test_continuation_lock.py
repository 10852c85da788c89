"""A continuation through the Python API locks the result it continues as
``porolines run --restart`` does (issue 24): Simulation.continuation takes
the shared lock of its output until the solve that continues it ends; a
writer of another process or of this one is refused while it holds it,
and it is refused while one writes."""

import gc
import subprocess
import sys
from pathlib import Path

import pytest

import porolines
from porolines import files, results
from porolines.casefile import load_case

from helpers import CASES, Holder

EXE = Path(sys.executable).parent / "porolines"


def case(cycles: int):
    return load_case(CASES / "q16.yaml", [f"schedule.cycles={cycles}", "numerics.cells=60"])


@pytest.fixture
def source(tmp_path) -> Path:
    """A result of one cycle (continued to two below)."""
    out = tmp_path / "one.h5"
    assert porolines.Simulation(case(1)).solve(output=out).completed
    return out


def lock_free(out: Path) -> bool:
    try:
        Holder(out).close()
    except files.Busy:
        return False
    return True


def test_a_continuation_holds_its_source_against_writers_until_its_solve_ends(source, tmp_path):
    sim = porolines.Simulation(case(2))
    plan = sim.continuation(source)
    with pytest.raises(files.Busy, match=r"one\.h5: another run is reading it"):
        Holder(source)
    done = subprocess.run([EXE, "run", CASES / "q16.yaml", "-o", source, "--force",
                           "--no-plots"], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.startswith(
        f"porolines: {source}: another run is reading it"), done.stderr
    assert done.stderr.count("\n") == 1 and results.read(source)[1]["completed"]
    with Holder(source, shared=True):  # readers together
        pass
    assert sim.solve(restart=plan, output=tmp_path / "two.h5").completed
    assert lock_free(source) and not (tmp_path / ".one.h5.lock").exists()
    sim.solve(restart=source)  # a path: locked for the solve, free after it
    assert lock_free(source)


def test_a_continuation_is_refused_while_another_process_writes_its_source(source, tmp_path):
    partial = tmp_path / "k.partial.h5"  # the output k.h5's partial file: k.h5's lock
    partial.write_bytes(source.read_bytes())
    with Holder(source) as writer, Holder(tmp_path / "k.h5") as other:
        for where, pid in ((source, writer.proc.pid), (partial, other.proc.pid)):
            name = results.output_of(where)
            with pytest.raises(files.Busy) as refused:
                porolines.Simulation(case(2)).continuation(where)
            assert str(refused.value) == (f"{name}: another run (pid {pid}) is writing it; "
                                          f"continue from {where} once it has ended")
            with pytest.raises(files.Busy, match="is writing it"):
                porolines.solve(case(2), restart=where)
        lazily = results.read(source, lazy=True)[0]  # a solution read lazily: its file
        with pytest.raises(files.Busy, match=rf"one\.h5: another run \(pid {writer.proc.pid}\)"):
            porolines.Simulation(case(2)).continuation(lazily)
    assert porolines.Simulation(case(2)).continuation(lazily).resume.index == 2


def test_a_continuation_is_refused_while_a_writer_of_this_process_writes_it(source):
    sim = porolines.Simulation(case(2))
    writer = results.ResultWriter(source, porolines.Simulation(case(1)))
    try:
        with pytest.raises(files.Busy) as refused:
            sim.continuation(source)
        assert str(refused.value) == (f"{source}: a writer of this process is writing it; "
                                      "continue from it once it has ended")
    finally:
        writer.abandon()
    sim.continuation(source)


def test_two_continuations_of_one_source_in_one_process(source, tmp_path):
    """Each may read it; neither may write it while the other reads it; one
    may while it alone does, and meanwhile no other continuation of it is
    taken."""
    partial = tmp_path / "one.partial.h5"
    partial.write_bytes(source.read_bytes())
    source.unlink()
    sim = porolines.Simulation(case(2))
    first, second = sim.continuation(partial), sim.continuation(partial)
    with pytest.raises(files.Busy) as refused:
        sim.solve(restart=first, output=source)
    assert str(refused.value) == (f"{source}: a continuation of this process reads it (to "
                                  "continue it); write to another file, or once that run has "
                                  "ended")
    assert partial.exists() and not source.exists()
    del second
    gc.collect()
    meanwhile = []

    def progress(*args):
        if not meanwhile:
            with pytest.raises(files.Busy) as third:
                sim.continuation(partial)
            meanwhile.append(str(third.value))

    assert sim.solve(progress, restart=first, output=source).completed
    assert meanwhile == [f"{partial}: a writer of this process is writing it; continue from it "
                         "once it has ended"]
    assert not partial.exists() and lock_free(source)


def test_a_writer_of_this_process_is_refused_while_a_continuation_reads_its_output(source):
    """The check is the writer's own (results._claim), not only a solve's: a
    ResultWriter made in user code for the result a continuation of this
    process reads is refused, one line, and may write once that
    continuation is dropped."""
    plan = porolines.Simulation(case(2)).continuation(source)
    with pytest.raises(files.Busy) as refused:
        results.ResultWriter(source, porolines.Simulation(case(1)))
    assert str(refused.value) == (f"{source}: a continuation of this process reads it (to "
                                  "continue it); write to another file, or once that run has "
                                  "ended")
    del plan
    gc.collect()
    results.ResultWriter(source, porolines.Simulation(case(1))).abandon()
