"""A corpus of bad inputs and plugin faults (issue 24), each tried as a
user would, through the ``porolines`` command in a process of its own:
each gives one line on stderr that names the file, option or plugin and
what was expected, exit 2 for input (1 for the machine), no traceback, and
writes nothing it should not."""

import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from porolines import results
from porolines.executor import Executor
from porolines.files import fate, identity, replacing

from helpers import CASES

PHYSICAL = """\
cell: {outer_radius: 105.25 mm, gap: 1.44 mm, port_radius: 1.25 mm}
fluid: {viscosity: 0.012 Pa*s}
packing: {porosity: 0.51, Kk: 8.862e-5 Pa*m^2, etak: 6.646e-4 Pa*s*m^2}
law:
  name: hysteretic
  parameters: {elastic: hertz, unloading: 0.5}
schedule:
  phases:
    - {name: injection, rate: 16 mL/min, duration: 4 s}
    - {name: relaxation, rate: 0 mL/min, duration: 4 s}
numerics: {output_interval: 1 s}
"""

# porolines with dask and dask.distributed not importable, as where they are not installed
WITHOUT_DASK = ("import sys; sys.modules['dask'] = sys.modules['dask.distributed'] = None; "
                "from porolines.cli import main; sys.exit(main(sys.argv[1:]))")

NAN_PERMEABILITY = """\
import numpy as np
from porolines import PermeabilityLaw, hookimpl

class NanK(PermeabilityLaw):
    name = "nan-k"

    def relative(self, phi):
        return np.where(phi == 0, 1.0, np.nan)

@hookimpl
def porolines_register_permeabilities(register):
    register(NanK)
"""

RAISING_HOOK = """\
from porolines import hookimpl

@hookimpl
def porolines_register_laws(register):
    raise ValueError("no table")
"""


def with_plugin(name: str, case: str = PHYSICAL) -> str:
    return f"plugins: [{name}]\n{case}"


def porolines(args, cwd: Path, hide_dask: bool = False) -> subprocess.CompletedProcess:
    command = [sys.executable, "-c", WITHOUT_DASK] if hide_dask else \
        [Path(sys.executable).parent / "porolines"]
    return subprocess.run([*command, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


RUN = "(a result, made by porolines run c.yaml)"  # in place of a file's text


# An argument that names a file, folder or address given empty: refused
# before any work, not taken for the option left out (run's and export's
# -o, --profiles, --scheduler) or for the current folder (Path(''): a
# study's -o, CASE, RESULT, --data); files, command, line, files not written
STUDY = ["c.h5", "compare.csv", "compare.png", "sweep.csv", "sweep.png", "study"]
VARY = ["--vary", "schedule.phases.0.rate=8 mL/min,16 mL/min"]
EMPTY = [
    ({"c.yaml": PHYSICAL}, ["run", "c.yaml", "-o", ""],
     "-o '': give the result file (OUT.h5), or leave -o out", ["c.h5", "c.partial.h5"]),
    ({"c.yaml": PHYSICAL, "c.h5": RUN}, ["export", "c.h5", "-o", ""],
     "-o '': give the CSV file (OUT.csv), or leave -o out", ["c.csv"]),
    ({"c.yaml": PHYSICAL, "c.h5": RUN}, ["export", "c.h5", "--profiles", ""],
     "--profiles '': give the output times (T1,T2,...), or leave --profiles out", ["c.csv"]),
    ({"c.yaml": PHYSICAL}, ["compare", "c.yaml", "-o", ""],
     "-o '': give a folder for the results, or leave -o out", STUDY),
    ({"c.yaml": PHYSICAL}, ["sweep", "c.yaml", *VARY, "-o", ""],
     "-o '': give a folder for the results, or leave -o out", STUDY),
    ({"c.yaml": PHYSICAL}, ["sweep", "c.yaml", *VARY, "--scheduler", ""],
     "--scheduler '': give the address of a Dask scheduler, or leave --scheduler out", STUDY),
    ({"c.yaml": PHYSICAL, "d.csv": "time [s], area [mm^2]\n1, 10\n"},
     ["fit", "c.yaml", "--data", "d.csv", "-o", ""],
     "-o '': give the fitted case (a folder with several cases, the table with "
     "--compare-laws), or leave -o out", ["c_fitted.yaml"]),
    ({"c.yaml": PHYSICAL}, ["fit", "c.yaml", "--data", ""], "--data '': give a data file (CSV)",
     ["c_fitted.yaml"]),
    ({}, ["validate", ""], "CASE '': give a case file (YAML)", []),
    ({"c.yaml": PHYSICAL}, ["compare", "c.yaml", "", "-o", "st"],
     "CASE '': give a case file (YAML)", ["st"]),
    ({}, ["plot", ""], "RESULT '': give a result file (HDF5)", []),
    ({}, ["export", ""], "RESULT '': give a result file (HDF5)", []),
]

# files to write, the command, its exit status, a pattern its one line on
# stderr matches, and files that must not be there afterwards
CORPUS = [
    pytest.param({"c.yaml": PHYSICAL.replace("cell: {", "cell: {gap: 2 mm, ")},
                 ["validate", "c.yaml"], 2, r"c\.yaml: line 1, column \d+: .*'gap' is given twice in one mapping "
                    r"\(first on line 1\)", [], id="duplicate key in one line"),
    pytest.param({"c.yaml": PHYSICAL.replace("cell: {",
                                             "cell: {geometry: spherical,\n  geometry: planar, ")},
                 ["validate", "c.yaml"], 2,
                 r"c\.yaml: line 2, column 3: .*'geometry' is given twice", [],
                 id="duplicate geometry"),
    pytest.param({"c.yaml": PHYSICAL.replace("unloading: 0.5", "unloading: true")},
                 ["validate", "c.yaml"], 2,
                 r"c\.yaml: law: law 'hysteretic' \(built-in\): unloading: expected a number, "
                 r"not a yes/no \(true\)", [], id="yes as a law parameter"),
    pytest.param({"c.yaml": PHYSICAL}, ["run", "c.yaml", "--set", "schedule.cycles=yes"], 2,
                 r"c\.yaml: --set schedule\.cycles: expected a number, not a yes/no \(true\)",
                 ["c.h5", "c.partial.h5"], id="yes as the number of cycles"),
    pytest.param({"c.yaml": with_plugin("quits.py"), "quits.py": "import sys\nsys.exit(3)\n"},
                 ["validate", "c.yaml"], 2, r"c\.yaml: plugins: plugin file \S+quits\.py failed "
                 r"to import: it called sys\.exit\(3\)", [], id="plugin calls sys.exit"),
    pytest.param({"c.yaml": with_plugin("quits.py"), "quits.py": "import sys\nsys.exit(3)\n"},
                 ["plugins", "c.yaml"], 2, r"c\.yaml: plugins: plugin file \S+quits\.py failed",
                 [], id="plugin calls sys.exit, listed"),
    pytest.param({"c.yaml": with_plugin("raises.py"), "raises.py": RAISING_HOOK},
                 ["run", "c.yaml"], 2, r"c\.yaml: law: plugin 'file:\S+raises\.py' \(file \S+"
                 r"raises\.py\): porolines_register_laws raised ValueError: no table",
                 ["c.h5", "c.partial.h5"], id="law hook raises"),
    pytest.param({"c.yaml": with_plugin("raises.py"), "raises.py": RAISING_HOOK},
                 ["plugins", "c.yaml"], 2, r"plugin 'file:\S+raises\.py' \(file \S+raises\.py\):"
                 r" porolines_register_laws raised ValueError", [], id="law hook raises, listed"),
    pytest.param({"c.yaml": with_plugin("law.txt"), "law.txt": RAISING_HOOK},
                 ["validate", "c.yaml"], 2, r"c\.yaml: plugins: plugin file \S+law\.txt is not a "
                 r"Python file: give a \.py file", [], id="plugin not a .py file"),
    pytest.param({"c.yaml": with_plugin("laws"), "laws/x.py": RAISING_HOOK},
                 ["validate", "c.yaml"], 2, r"c\.yaml: plugins: plugin file \S+laws is a folder",
                 [], id="plugin a folder"),
    pytest.param({"c.yaml": PHYSICAL}, ["run", "c.yaml", "--restart", ""], 2,
                 r"--restart '': give the result file to continue \(FROM\.h5\), or leave "
                 r"--restart out\n", ["c.h5", "c.partial.h5"],
                 id="restart from an empty name"),
    *(pytest.param(files, command, 2, re.escape(line), absent, id=f"empty {' '.join(command)}")
      for files, command, line, absent in EMPTY),
    *(pytest.param({"c.yaml": PHYSICAL, "c.h5": RUN}, ["export", "c.h5", f"--profiles={t}"], 2,
                   f"--profiles: '{re.escape(t)}' is not a time", ["c.csv", "c_profiles.csv"],
                   id=f"profiles at {t}") for t in ("nan", "inf", "-inf", "inf s")),
]


@pytest.mark.parametrize("files, command, status, line, absent", CORPUS)
def test_a_bad_input_is_one_line_naming_it(tmp_path, files, command, status, line, absent):
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(exist_ok=True)
        if text is RUN:
            assert porolines(["run", "c.yaml", "--no-plots", "-o", name], tmp_path).returncode == 0
        else:
            (tmp_path / name).write_text(text)
    done = porolines(command, tmp_path)
    assert done.returncode == status, done.stderr
    assert done.stderr.count("\n") == 1 and re.match(f"porolines: {line}", done.stderr), \
        done.stderr
    assert not [name for name in absent if (tmp_path / name).exists()]


def test_a_permeability_returning_nan_is_named_with_its_file(tmp_path):
    """A solve failure (exit 1, what was computed kept), the law and its file
    named: porolines' own message, not an AttributeError from the way there."""
    (tmp_path / "nan_k.py").write_text(NAN_PERMEABILITY)
    (tmp_path / "c.yaml").write_text(with_plugin("nan_k.py") + "permeability: {name: nan-k}\n")
    done = porolines(["run", "c.yaml", "--no-plots"], tmp_path)
    assert done.returncode == 1
    failed = [line for line in done.stderr.splitlines() if "solve failed" in line]
    assert len(failed) == 1 and re.search(rf"law 'nan-k' \(file {re.escape(str(tmp_path))}\S*"
                                          r"nan_k\.py\) returned relative = nan", failed[0])
    assert "AttributeError" not in done.stderr
    assert "what was computed is in c.partial.h5" in done.stderr


def test_a_scheduler_without_dask_is_one_line_before_any_run(tmp_path):
    """The machine lacks dask: exit 1, what to install or do instead."""
    (tmp_path / "c.yaml").write_text(PHYSICAL)
    done = porolines(["sweep", "c.yaml", "--vary", "schedule.phases.0.rate=8 mL/min,16 mL/min",
                      "--scheduler", "tcp://127.0.0.1:8786", "-o", "sw"], tmp_path, hide_dask=True)
    assert done.returncode == 1
    assert done.stderr == ("porolines: --scheduler tcp://127.0.0.1:8786: dask.distributed is not "
                           "installed (pip install 'dask[distributed]'), or give --workers N for "
                           "local processes\n")
    assert not list((tmp_path / "sw").iterdir())


@pytest.mark.slow
def test_a_scheduler_that_does_not_answer_is_one_line(tmp_path):
    """dask waits 30 s for it, then porolines says so: exit 1."""
    (tmp_path / "c.yaml").write_text(PHYSICAL)
    done = porolines(["sweep", "c.yaml", "--vary", "schedule.phases.0.rate=8 mL/min,16 mL/min",
                      "--scheduler", "tcp://127.0.0.1:1", "-o", "sw"], tmp_path)
    assert done.returncode == 1
    assert re.fullmatch(r"porolines: --scheduler tcp://127\.0\.0\.1:1: Timed out trying to "
                        r"connect to tcp://127\.0\.0\.1:1 after \d+ s\n", done.stderr), done.stderr


# Interrupts (issue 24, goal 4): SIGINT or SIGTERM, alone or several 20 ms
# apart, sent from here as a terminal or a kill would, part-way through the
# work: exit 130, one line saying what was kept, and nothing kept half-made.

def interrupted(args, cwd: Path, after: float, signals, once: str | None = None
                ) -> subprocess.CompletedProcess:
    """``porolines args`` sent ``signals`` (names, 20 ms apart) ``after`` s,
    or ``after`` s after a file matching ``once`` (a glob) has appeared:
    the work has begun (the machine may be slow to start it)."""
    proc = subprocess.Popen([Path(sys.executable).parent / "porolines", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while once is not None and not list(cwd.glob(once)) and proc.poll() is None:
        time.sleep(0.01)
    time.sleep(after)
    assert proc.poll() is None, "finished before the interrupt: make its work longer"
    for name in signals:
        proc.send_signal(getattr(signal, name))
        time.sleep(0.02)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(args, proc.returncode, out, err)


SIGNALS = [["SIGINT"], ["SIGTERM"], ["SIGINT", "SIGINT"], ["SIGTERM", "SIGINT", "SIGTERM"]]


@pytest.fixture(scope="module")
def long_result(tmp_path_factory) -> Path:
    """A result whose export with profiles at every second takes some 5 s
    (8100 outputs of 400 cells)."""
    folder = tmp_path_factory.mktemp("long")
    (folder / "q16.yaml").write_text((CASES / "q16.yaml").read_text())
    done = porolines(["run", "q16.yaml", "--no-plots", "--set", "numerics.output_interval=0.1 s",
                      "--set", "numerics.cells=400"], folder)
    assert done.returncode == 0, done.stderr
    return folder / "q16.h5"


@pytest.mark.slow
@pytest.mark.parametrize("signals", SIGNALS, ids="+".join)
@pytest.mark.parametrize("there", [True, False], ids=["replacing files", "new files"])
def test_an_interrupted_export_keeps_the_files_there(long_result, tmp_path, signals, there):
    times = ",".join(str(t) for t in range(800))
    out, profiles = tmp_path / "q.csv", tmp_path / "q_profiles.csv"
    if there:
        out.write_text("earlier\n")
        profiles.write_text("earlier profiles\n")
    done = interrupted(["export", long_result, "-o", "q.csv", "--force", f"--profiles={times}"],
                       tmp_path, 2.0, signals)
    assert done.returncode == 130
    said = "left as they were" if there else "not written"
    assert done.stderr == f"porolines: interrupted: q.csv and q_profiles.csv {said}\n"
    left = sorted(p.name for p in tmp_path.iterdir())  # and no temporary file
    assert left == (["q.csv", "q_profiles.csv"] if there else [])
    if there:
        assert (out.read_text(), profiles.read_text()) == ("earlier\n", "earlier profiles\n")


def study_line(name: str) -> str:
    return (rf"porolines: interrupted: (\d) of 4 runs finished, (wrote (\S+\.h5(, )?)+|nothing "
            rf"written) \(no {name}\.csv or {name}\.png\)\n")


@pytest.mark.slow
@pytest.mark.parametrize("signals", SIGNALS, ids="+".join)
@pytest.mark.parametrize("command, workers", [("compare", "1"), ("sweep", "2")])
def test_an_interrupted_study_keeps_the_runs_finished(tmp_path, signals, command, workers):
    """Each run some 2 s, interrupted once a result is being written: the
    results of the runs finished are complete (one being written when the
    signal came is left partial, and named); the table and plot need them all."""
    (tmp_path / "q16.yaml").write_text((CASES / "q16.yaml").read_text())
    done = interrupted([command, "q16.yaml", "--vary", "schedule.phases.0.rate=8 mL/min,12 mL/min,"
                        "16 mL/min,20 mL/min", "--set", "schedule.cycles=8", "--workers", workers,
                        "-o", "st"], tmp_path, 0.5, signals, once="st/*.h5")
    assert done.returncode == 130
    line = re.fullmatch(study_line(command), done.stderr)
    assert line, done.stderr
    kept = [tmp_path / p for p in re.findall(r"st/\S+?\.h5", done.stderr)]
    assert sorted(kept) == sorted((tmp_path / "st").iterdir())
    complete = [path for path in kept if not path.name.endswith(".partial.h5")]
    assert len(complete) == int(line[1])  # the runs that finished
    for path in complete:
        assert results.read(path)[1]["completed"]
    for path in set(kept) - set(complete):  # one that was being written: what was, readable
        assert not results.read(path)[1]["completed"]
    assert len(kept) - len(complete) <= 1


@pytest.mark.slow
@pytest.mark.parametrize("signals", SIGNALS[::3], ids="+".join)
def test_an_interrupted_plot_says_which_plots_it_made(long_result, tmp_path, signals):
    result = tmp_path / "q16.h5"
    shutil.copy(long_result, result)
    done = interrupted(["plot", result], tmp_path, 0, signals, once="*.png")
    assert done.returncode == 130
    line = re.fullmatch(r"porolines: interrupted: wrote (.+); the other plots not remade\n",
                        done.stderr)
    assert line, done.stderr
    assert sorted(map(Path, line[1].split(", "))) == sorted(tmp_path.glob("*.png"))
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_an_interrupt_python_only_printed_stops_the_jobs_all_the_same():
    """Executor's ``stopped``: a KeyboardInterrupt lost in a weakref callback
    still stops the jobs, after the one that finished, which was kept."""
    kept = []
    with pytest.raises(KeyboardInterrupt):
        with Executor(1, stopped=lambda: True) as executor:
            executor.map(abs, [-1, -2, -3], each=lambda k, result: kept.append((k, result)))
    assert kept == [(0, 1)]


def test_what_became_of_the_files_an_interrupt_stopped(tmp_path):
    kept, replaced, absent, made = (tmp_path / name for name in ("k", "r", "a", "m"))
    for path in (kept, replaced):
        path.write_text("before")
    before = {path: identity(path) for path in (kept, replaced, absent, made)}
    with replacing(replaced) as tmp:
        tmp.write_text("after")
    made.write_text("new")
    assert fate(before) == (f"{replaced} and {made} written; {kept} left as it was; "
                            f"{absent} not written")


@pytest.mark.slow
@pytest.mark.parametrize("signals", SIGNALS[::3], ids="+".join)
@pytest.mark.parametrize("workers", ["1", "2"])
def test_an_interrupted_fit_stops_and_writes_nothing(tmp_path, signals, workers):
    """The fit of docs/fit_example.csv on IDA (its model runs some 0.3 s
    each, the fit well over 10 s; on the compiled integrator it can end in
    2 s): interrupted at 2 s, its model run stopped is no failed
    evaluation, and the fit stops."""
    (tmp_path / "q16.yaml").write_text((CASES / "q16.yaml").read_text())
    shutil.copy(CASES.parent / "docs" / "fit_example.csv", tmp_path)
    done = interrupted(["fit", "q16.yaml", "--data", "fit_example.csv", "--set",
                        "schedule.cycles=1", "--set", "numerics.integrator=ida",
                        "--workers", workers, "-o", "f.yaml"], tmp_path, 2.0, signals)
    assert done.returncode == 130
    assert done.stderr == ("porolines: interrupted: nothing written (the fit writes f.yaml once "
                           "it has finished)\n")
    assert not list(tmp_path.glob("f.*"))
