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


def porolines(args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([Path(sys.executable).parent / "porolines", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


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
]


@pytest.mark.parametrize("files, command, status, line, absent", CORPUS)
def test_a_bad_input_is_one_line_naming_it(tmp_path, files, command, status, line, absent):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    done = porolines(command, tmp_path)
    assert done.returncode == status, done.stderr
    assert done.stderr.count("\n") == 1 and re.match(f"porolines: {line}", done.stderr), \
        done.stderr
    assert not [name for name in absent if (tmp_path / name).exists()]
