"""Ctrl-C or kill while a command starts (issue 24): before porolines.cli is
imported, during its imports and pint's, the command stops with one line,
exit 130, no traceback (porolines.__main__, the command's entry point).

Each signal is sent at a known moment: a child process pauses an import of
its start until told (an import hook), or, for the installed command
itself, the signal follows by a few milliseconds the moment the entry
point has installed its handler (SIGTERM caught, in /proc/PID/status)."""

import importlib.metadata
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import porolines.__main__ as entry
from porolines import cli

from helpers import CASES

EXE = Path(sys.executable).parent / "porolines"
STARTING = "porolines: interrupted: nothing done (porolines was starting)\n"

# the command's start with the import of TARGET paused (30 s) once it has said so
PAUSED = """\
import sys, time

class Pause:
    def find_spec(self, name, path=None, target=None):
        if name == {target!r}:
            print("importing", flush=True)
            time.sleep(30)

sys.meta_path.insert(0, Pause())
from porolines.__main__ import main
sys.argv = ["porolines", *{args!r}]
sys.exit(main())
"""


def test_the_command_is_the_entry_point_that_catches_signals_first():
    found = importlib.metadata.entry_points(group="console_scripts", name="porolines")
    assert [e.value for e in found] == ["porolines.__main__:main"]
    assert "porolines.__main__" in EXE.read_text()
    assert entry.LINE.decode() == f"porolines: interrupted: {cli.STARTING}\n"


@pytest.mark.parametrize("target", ["porolines.cli", "argparse", "porolines.files", "pint"])
@pytest.mark.parametrize("signals", [["SIGINT"], ["SIGTERM"], ["SIGINT", "SIGTERM"]],
                         ids="+".join)
def test_a_signal_during_the_imports_of_the_start_is_one_line(target, signals):
    """porolines.cli and what it imports (the entry point's handler), and
    pint, imported by main once its own handlers are there."""
    code = PAUSED.format(target=target, args=["validate", str(CASES / "q16.yaml")])
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == "importing\n", proc.stderr.read()
        for name in signals:
            proc.send_signal(getattr(signal, name))
            time.sleep(0.02)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (proc.returncode, err, out) == (130, STARTING, "")


def caught(pid: int) -> int:
    """The signals that process ``pid`` catches (a mask: bit n - 1 for signal n)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return int(line.split()[1], 16)
    raise AssertionError("no SigCgt")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize("after", [0, 0.002, 0.005, 0.01, 0.02, 0.04, 0.08])
@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_the_command_interrupted_as_it_starts_says_one_line(tmp_path, after, name):
    """``porolines validate``, sent the signal ``after`` s after its entry
    point has begun (the command's work, if it has begun, says only
    'interrupted': it keeps nothing either)."""
    proc = subprocess.Popen([EXE, "validate", CASES / "q16.yaml"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while not caught(proc.pid) & 1 << (signal.SIGTERM - 1):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.0005)
        time.sleep(after)
        assert proc.poll() is None, "validated before the signal"
        proc.send_signal(getattr(signal, name))
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert err in (STARTING, "porolines: interrupted\n") and out == "", err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("args, status", [(["--version"], 0),
                                          (["validate", str(CASES / "q16.yaml")], 0),
                                          (["validate"], 2)])
def test_the_entry_point_gives_back_the_handlers_it_found(monkeypatch, capsys, args, status):
    before = [signal.getsignal(s) for s in entry.SIGNALS]
    monkeypatch.setattr(sys, "argv", ["porolines", *args])
    try:
        assert entry.main() == status
    except SystemExit as exc:  # argparse's: --version, a usage error
        assert exc.code == status
    assert [signal.getsignal(s) for s in entry.SIGNALS] == before
