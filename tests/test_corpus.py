"""A corpus of bad inputs and plugin faults (issue 24), each tried as a
user would, through the ``porolines`` command in a process of its own:
each gives one line on stderr that names the file, option or plugin and
what was expected, exit 2 for input (1 for the machine), no traceback, and
writes nothing it should not."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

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


# files to write, the command, its exit status, a pattern its one line on
# stderr matches, and files that must not be there afterwards
CORPUS = [
    pytest.param({"c.yaml": PHYSICAL.replace("cell: {", "cell: {gap: 2 mm, ")}, ["validate", "c.yaml"],
                 2, r"c\.yaml: line 1, column \d+: .*'gap' is given twice in one mapping "
                    r"\(first on line 1\)", [], id="duplicate key in one line"),
    pytest.param({"c.yaml": PHYSICAL.replace("cell: {", "cell: {geometry: spherical,\n  geometry: planar, ")},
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
                 r"--restart '': give the result file to continue", ["c.h5", "c.partial.h5"],
                 id="restart from an empty name"),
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
