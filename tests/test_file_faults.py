"""Faults of the file system (issue 24): an output that is the input, a
folder that cannot be written or is a file, an input that cannot be read,
a full disk. Each is one line naming the file, exit 2 for the input (1 for
the machine), and nothing a user had is lost or half-overwritten.

The tests run as root, whom a read-only folder or a file of mode 000 does
not stop: the faults are made by paths under a regular file (which fail
with NotADirectoryError for anyone), by monkeypatching the calls that meet
them to raise PermissionError or ENOSPC, and, where ``setpriv`` can drop
root's capabilities, by real read-only folders and mode-000 files."""

import errno
import hashlib
import os
import shutil
import subprocess
import sys

import pytest

from porolines import export, files

from helpers import CASES, run


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("porolines: "), err
    assert "unexpected" not in err and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """One short q16 cycle, no plots."""
    from porolines import cli

    folder = tmp_path_factory.mktemp("faults")
    status = cli.main(["run", str(CASES / "q16.yaml"), "-o", str(folder / "r.h5"), "--no-plots",
                       "--set", "schedule.cycles=1", "--set", "numerics.cells=60"])
    assert status == 0
    return folder / "r.h5"


@pytest.fixture
def copy(result, tmp_path):
    """A copy of the result in a folder of the test's own."""
    path = tmp_path / "r.h5"
    shutil.copy(result, path)
    return path


# --- export: the output is the input -------------------------------------------------------

@pytest.mark.parametrize("how", ["csv name", "same path", "dot slash", "dot dot", "symlink",
                                 "profiles"])
def test_export_refuses_to_write_over_its_input(copy, capsys, how, monkeypatch):
    folder = copy.parent
    monkeypatch.chdir(folder)
    if how == "csv name":  # the HDF5 result itself named r.csv: the default output is itself
        copy = copy.rename(folder / "r.csv")
        args, named = ["r.csv"], "r.csv"
    elif how == "same path":
        args, named = ["r.h5", "-o", "r.h5"], "r.h5"
    elif how == "dot slash":
        args, named = ["r.h5", "-o", "./r.h5"], "r.h5"
    elif how == "dot dot":
        (folder / "sub").mkdir()
        args, named = ["r.h5", "-o", "sub/../r.h5"], "sub/../r.h5"
    elif how == "symlink":
        (folder / "link.csv").symlink_to("r.h5")
        args, named = ["r.h5", "-o", "link.csv"], "link.csv"
    else:  # the profiles' file, OUT_profiles.csv, is the result
        copy = copy.rename(folder / "t_profiles.csv")
        args, named = ["t_profiles.csv", "-o", "t.csv", "--profiles", "0"], "t_profiles.csv"
    before = digest(copy)
    status, out, err = run(capsys, "export", *args, "--force")
    line = one_line(err)
    assert status == 2 and out == ""
    assert line.startswith(f"porolines: {named} is the result being exported")
    assert "give -o another file" in line
    assert digest(copy) == before and not (folder / "t.csv").exists()
    assert sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) == []


def test_export_to_another_name_of_the_same_folder_still_works(copy, capsys):
    status, out, err = run(capsys, "export", copy, "-o", copy.with_name("r.CSV.csv"))
    assert status == 0, err


# --- folders that cannot be written, or are files ------------------------------------------

def _deny_probe(monkeypatch):
    """Every folder refuses new files (as a read-only folder does to a user)."""
    def refuse(*args, dir=None, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(dir))

    monkeypatch.setattr(files.tempfile, "TemporaryFile", refuse)


def test_plot_into_a_read_only_folder_is_refused_before_any_plot(copy, capsys, monkeypatch):
    _deny_probe(monkeypatch)
    status, out, err = run(capsys, "plot", copy)
    line = one_line(err)
    assert status == 2 and out == ""
    assert line == (f"porolines: {copy.parent}: cannot write in it (Permission denied); the plots "
                    f"go beside {copy}: copy it to a folder you can write in")
    assert sorted(p.name for p in copy.parent.iterdir()) == ["r.h5"]


def test_a_write_refused_while_plotting_names_the_plot(copy, capsys, monkeypatch):
    """A folder that turns read-only after the check: the plot is named, not
    its temporary file."""
    from porolines import plots

    def refuse(self, path, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(plots.Figure, "savefig", refuse)
    status, out, err = run(capsys, "plot", copy)
    assert status == 2
    assert one_line(err) == f"porolines: {copy.with_name('r_area.png')}: permission denied"
    assert sorted(p.name for p in copy.parent.iterdir()) == ["r.h5"]


@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_a_study_into_a_read_only_folder_is_refused_before_any_run(tmp_path, capsys,
                                                                  monkeypatch, command):
    _deny_probe(monkeypatch)
    study = tmp_path / "ro" / "study"
    study.parent.mkdir()
    status, out, err = run(capsys, command, CASES / "q16.yaml", "--vary",
                           "schedule.phases.0.rate=8 mL/min,16 mL/min", "-o", study,
                           "--workers", "1")
    assert status == 2 and out == ""
    assert one_line(err) == (f"porolines: {study}: cannot make it in {study.parent} "
                             "(Permission denied); give a folder you can write in")
    assert list(study.parent.iterdir()) == []


@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_a_study_to_an_existing_file_or_under_one_is_refused(copy, capsys, command):
    before = digest(copy)
    vary = ["--vary", "schedule.phases.0.rate=8 mL/min,16 mL/min", "--workers", "1"]
    status, out, err = run(capsys, command, CASES / "q16.yaml", *vary, "-o", copy, "--force")
    assert status == 2 and out == ""
    assert one_line(err) == f"porolines: {copy} exists and is not a folder; give a folder, " \
                            "or a new name"
    under = copy / "study"  # NotADirectoryError for anyone, root too
    status, out, err = run(capsys, command, CASES / "q16.yaml", *vary, "-o", under)
    assert status == 2 and out == ""
    assert one_line(err) == f"porolines: {under}: {copy} is a file, not a folder"
    assert digest(copy) == before and sorted(p.name for p in copy.parent.iterdir()) == ["r.h5"]


def test_writable_folder_leaves_nothing_behind(tmp_path):
    files.writable_folder(tmp_path)
    files.writable_folder(tmp_path / "new" / "deeper")  # can be made: not made
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "f").write_text("x")
    with pytest.raises(files.FileFault, match="is a file, not a folder"):
        files.writable_folder(tmp_path / "f" / "g" / "h")


# --- inputs that cannot be read ------------------------------------------------------------

def _deny_reading(monkeypatch, path):
    """``path`` cannot be opened (as a file of mode 000 to a user)."""
    real = open

    def guarded(name, *args, **kwargs):
        if os.path.abspath(name) == os.path.abspath(path):
            raise PermissionError(errno.EACCES, "Permission denied", str(name))
        return real(name, *args, **kwargs)

    monkeypatch.setattr(files, "open", guarded, raising=False)


@pytest.mark.parametrize("command", ["export", "plot", "run --restart"])
def test_a_result_that_cannot_be_read_is_named(copy, capsys, monkeypatch, command):
    _deny_reading(monkeypatch, copy)
    if command == "run --restart":
        args = ["run", CASES / "q16.yaml", "-o", copy.with_name("next.h5"), "--no-plots",
                "--restart", copy]
    else:
        args = [command, copy]
    status, out, err = run(capsys, *args)
    assert status == 2
    assert one_line(err) == f"porolines: {copy}: cannot read it (permission denied)"
    assert sorted(p.name for p in copy.parent.iterdir()) == ["r.h5"]


def test_a_folder_given_as_a_result_is_called_a_folder(tmp_path, capsys):
    status, out, err = run(capsys, "export", tmp_path)
    assert status == 2 and one_line(err) == f"porolines: {tmp_path} is a folder; give a file"


# --- a full disk or quota -------------------------------------------------------------------

@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG])
def test_export_on_a_full_disk_leaves_what_was_there(copy, capsys, monkeypatch, code):
    out = copy.with_name("r.csv")
    out.write_text("an earlier export\n")
    real = export._write_csv

    def fill(path, table):
        real(path, table)  # the whole file, and then the disk is full
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(export, "_write_csv", fill)
    status, printed, err = run(capsys, "export", copy, "--force")
    assert status == 1 and printed == ""
    assert one_line(err) == (f"porolines: no space left writing {out}: the disk or a quota is "
                             f"full ({os.strerror(code)}); {out} left as it was")
    assert out.read_text() == "an earlier export\n"
    assert sorted(p.name for p in copy.parent.iterdir()) == ["r.csv", "r.h5"]  # no temporary


def test_export_of_series_and_profiles_is_all_or_none(copy, capsys, monkeypatch):
    real = export._write_csv

    def fill_on_profiles(path, table):
        if "profiles" in path.name:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(path, table)

    monkeypatch.setattr(export, "_write_csv", fill_on_profiles)
    out = copy.with_name("s.csv")
    status, printed, err = run(capsys, "export", copy, "-o", out, "--profiles", "0")
    assert status == 1 and printed == ""
    line = one_line(err)
    assert line.startswith(f"porolines: no space left writing {copy.with_name('s_profiles.csv')}")
    assert line.endswith(f"{out} and {copy.with_name('s_profiles.csv')} left as they were")
    assert sorted(p.name for p in copy.parent.iterdir()) == ["r.h5"]


def test_replacing_removes_its_temporary_file_on_any_failure(tmp_path):
    target = tmp_path / "t.txt"
    with pytest.raises(files.FileFault, match="no space left writing"):
        with files.replacing(target) as tmp:
            tmp.write_text("half")
            raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))
    with pytest.raises(ValueError):
        with files.replacing(target) as tmp:
            tmp.write_text("half")
            raise ValueError("not the file system's")
    assert list(tmp_path.iterdir()) == []


def test_an_os_error_naming_a_file_is_one_line_anywhere(copy, capsys, monkeypatch):
    """The fallback: a fault of the file system no check foresaw."""
    from porolines import plots

    def refuse(*args, **kwargs):
        raise IsADirectoryError(errno.EISDIR, "Is a directory", "somewhere/r_area.png")

    monkeypatch.setattr(plots, "all_plots", refuse)
    status, out, err = run(capsys, "plot", copy)
    assert status == 2
    assert one_line(err) == "porolines: somewhere/r_area.png is a folder; give a file name"


# --- the real thing: root without its capabilities ------------------------------------------

def _no_capabilities():
    return os.name == "posix" and os.geteuid() == 0 and shutil.which("setpriv") is not None


@pytest.mark.skipif(not _no_capabilities(), reason="needs root and setpriv")
def test_read_only_folders_and_mode_000_files_for_real(copy, tmp_path):
    """Root without CAP_DAC_OVERRIDE meets permissions as a user does."""
    ro = tmp_path / "ro"
    ro.mkdir()
    shutil.copy(copy, ro / "r.h5")
    ro.chmod(0o555)
    sealed = tmp_path / "sealed.h5"
    shutil.copy(copy, sealed)
    sealed.chmod(0o000)
    env = dict(os.environ, MPLCONFIGDIR=str(tmp_path / ".mpl"), OMP_NUM_THREADS="1")

    def porolines(*args):
        done = subprocess.run(["setpriv", "--bounding-set=-all", "--inh-caps=-all",
                               sys.executable, "-m", "porolines.cli", *map(str, args)],
                              capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
        return done.returncode, one_line(done.stderr)

    try:
        assert porolines("plot", ro / "r.h5") == (
            2, f"porolines: {ro}: cannot write in it (Permission denied); the plots go beside "
               f"{ro / 'r.h5'}: copy it to a folder you can write in")
        assert porolines("compare", CASES / "q16.yaml", "-o", ro / "study", "--workers", "1") == (
            2, f"porolines: {ro / 'study'}: cannot make it in {ro} (Permission denied); give a "
               "folder you can write in")
        assert porolines("export", ro / "r.h5") == (
            2, f"porolines: {ro}: cannot write there (Permission denied)")
        assert porolines("export", sealed, "-o", "s.csv") == (
            2, f"porolines: {sealed}: cannot read it (permission denied)")
        assert sorted(p.name for p in ro.iterdir()) == ["r.h5"]
    finally:
        ro.chmod(0o755)
        sealed.chmod(0o644)


# --- a full disk or quota during a run (the HDF5 writer) ----------------------------------

Q16_CYCLE = ["--set", "schedule.cycles=1"]  # 271 outputs, 4 MB at N = 400


def limited(limit: int, *args, timeout: float = 600) -> subprocess.CompletedProcess:
    """``porolines ARGS`` under a file-size limit of ``limit`` bytes (as
    ``ulimit -f`` or a quota: writes past it fail with EFBIG), SIGXFSZ
    ignored as Python does."""
    import resource
    import signal

    def limit_size():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run([os.path.join(os.path.dirname(sys.executable), "porolines"),
                           *map(str, args)], preexec_fn=limit_size, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The run of Q16_CYCLE without a limit."""
    from porolines import cli, results

    path = tmp_path_factory.mktemp("whole") / "w.h5"
    assert cli.main(["run", str(CASES / "q16.yaml"), "-o", str(path), "--no-plots",
                     *Q16_CYCLE]) == 0
    return results.read(path)[0]


FULL_LINE = (r"porolines: no space left writing (\S+) at t = ([\d.]+) s: the result up to "
             r"t = ([\d.]+) s is kept \(File too large\)")


def kept_prefix(path, whole):
    """The partial file ``path`` opens, is not completed, and its outputs
    are the first ones of the run without a limit, bit for bit."""
    import numpy as np

    from porolines import results

    sol, attrs = results.read(path)
    assert not attrs["completed"] and 0 < len(sol) < len(whole)
    for name in ("time", "cavity radius", "injection pressure", "stress", "porosity"):
        np.testing.assert_array_equal(sol[name], whole[name][:len(sol)], err_msg=name)
    np.testing.assert_array_equal(sol.history.y, whole.history.y[:len(sol)])
    return sol


@pytest.mark.parametrize("limit", [2_500_000, 3_500_000])
def test_a_full_disk_during_a_run_stops_it_and_keeps_what_was_flushed(workdir, whole, limit):
    """The issue's ``ulimit -f`` run (tracebacks, SIGSEGV, an unreadable
    partial file): one line, exit 1, and the partial file opens, holding
    the outputs up to the time it names, as the run without a limit has
    them."""
    import re

    done = limited(limit, "run", workdir / "q16.yaml", "-o", workdir / "k.h5", "--no-plots",
                   *Q16_CYCLE)
    assert done.returncode == 1, done.stderr
    line = one_line(done.stderr)
    found = re.fullmatch(FULL_LINE, line)
    assert found and found.group(1) == str(workdir / "k.partial.h5"), line
    sol = kept_prefix(workdir / "k.partial.h5", whole)
    assert float(found.group(3)) == pytest.approx(sol["time"][-1], abs=1e-6)
    assert float(found.group(2)) >= float(found.group(3))
    assert os.path.getsize(workdir / "k.partial.h5") <= limit
    assert not (workdir / "k.h5").exists() and not list(workdir.glob(".k*"))


def test_a_file_size_limit_below_the_first_write_keeps_nothing_and_says_so(workdir):
    done = limited(300_000, "run", workdir / "q16.yaml", "-o", workdir / "k.h5", "--no-plots",
                   *Q16_CYCLE)
    assert done.returncode == 1, done.stderr
    assert one_line(done.stderr) == (f"porolines: no space left writing {workdir / 'k.partial.h5'}"
                                     " before the first output: no output is kept "
                                     "(File too large)")
    assert not list(workdir.glob("k*")) and not list(workdir.glob(".k*"))


def test_a_restart_on_a_full_disk_leaves_its_source_as_it_was(workdir, whole):
    """A continuation under the same limit cannot hold more than its
    source: the source stays, byte for byte, and the line says what is
    kept; with more room it continues, and the partial file holds more."""
    import re

    import numpy as np

    from porolines import results

    args = ["run", workdir / "q16.yaml", "-o", workdir / "k.h5", "--no-plots", *Q16_CYCLE]
    assert limited(2_500_000, *args).returncode == 1
    partial = workdir / "k.partial.h5"
    source, first = partial.read_bytes(), kept_prefix(partial, whole)
    done = limited(2_500_000, *args, "--restart", partial)
    assert done.returncode == 1, done.stderr
    found = re.fullmatch(FULL_LINE, one_line(done.stderr))
    assert found and float(found.group(3)) == pytest.approx(first["time"][-1], abs=1e-6)
    assert partial.read_bytes() == source and not list(workdir.glob(".k*"))
    done = limited(3_500_000, *args, "--restart", partial)
    assert done.returncode == 1, done.stderr
    more = results.read(partial)[0]
    assert len(first) < len(more) < len(whole) and not list(workdir.glob(".k*"))
    for name in ("time", "cavity radius", "stress"):  # what it held, then the continuation
        np.testing.assert_array_equal(more[name][:len(first)], first[name], err_msg=name)
        np.testing.assert_allclose(more[name], whole[name][:len(more)], rtol=1e-5, atol=1e-9,
                                   err_msg=name)


@pytest.mark.parametrize("case, more", [
    ("q16.yaml", []),
    ("q16.yaml", ["--set", "numerics.cells=1600", "--set", "output.fields=[]"]),
    ("relaxation_unloading_0.5.yaml", ["--set", "schedule.cycles=2"]),  # branches
    ("q16.yaml", ["--set", "permeability.name=kozeny-carman"]),  # k/k0 stored
], ids=["q16", "state only", "hysteretic", "kozeny-carman"])
def test_each_flush_stays_within_the_room_reserved_for_it(workdir, monkeypatch, capsys,
                                                          case, more):
    """The guarantee rests on ResultWriter._room being an upper bound: what
    HDF5 allocates in each flush (the file's end of allocation after it)
    never passes the size reserved before it."""
    from porolines import results

    reserved, ends = [], []
    reserve, trim = files.reserve, files.trim

    def reserving(fd, size):
        reserved.append(size)
        reserve(fd, size)

    def trimming(fd, size):
        ends.append(size)
        assert size <= reserved[-1], (size, reserved[-1])
        trim(fd, size)

    monkeypatch.setattr(results.files, "reserve", reserving)
    monkeypatch.setattr(results.files, "trim", trimming)
    status, _, err = run(capsys, "run", workdir / case, "-o", workdir / "r.h5", "--no-plots",
                         *more)
    assert status == 0, err
    assert len(ends) > 3
    ratio = max(e / r for e, r in zip(ends, reserved))
    assert ratio < 1


def test_a_full_tmpfs_for_real(tmp_path, whole):
    """ENOSPC from a real file system: a 4 MiB tmpfs (where this may mount
    one: root in a container that allows it)."""
    import re

    folder = tmp_path / "small"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(folder)],
                             capture_output=True)
    if mounted.returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        shutil.copy(CASES / "q16.yaml", folder)
        done = subprocess.run([os.path.join(os.path.dirname(sys.executable), "porolines"), "run",
                               folder / "q16.yaml", "--no-plots", *Q16_CYCLE],
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 1, done.stderr
        line = one_line(done.stderr)
        assert re.fullmatch(FULL_LINE.replace("File too large", "No space left on device"), line)
        kept_prefix(folder / "q16.partial.h5", whole)
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def test_every_flush_is_on_the_disk_before_the_run_goes_on(workdir, monkeypatch, capsys):
    """Each flush of a result file is fsynced on the file's descriptor
    right after it (and before the next output is computed), so a power
    loss keeps every output up to the last flush; an fsync that fails (EIO)
    stops the run with one line and keeps what was on the disk."""
    from porolines import results

    synced, trims = [], []
    trim, fsync = files.trim, os.fsync

    def trimming(fd, size):
        trims.append(fd)
        trim(fd, size)

    def syncing(fd):
        synced.append((fd, len(trims)))
        fsync(fd)

    monkeypatch.setattr(results.files, "trim", trimming)
    monkeypatch.setattr(results.os, "fsync", syncing)
    status, _, err = run(capsys, "run", workdir / "q16.yaml", "-o", workdir / "r.h5",
                         "--no-plots")
    assert status == 0, err
    flushes = [(fd, k + 1) for k, fd in enumerate(trims)]
    assert len(flushes) > 3 and set(flushes) <= set(synced)  # each right after its flush

    for first_failing in (1, 3):  # before the first output, and after two flushes
        calls = []

        def failing(fd):
            calls.append(fd)
            if len(calls) >= first_failing:
                raise OSError(errno.EIO, "Input/output error")
            fsync(fd)

        monkeypatch.setattr(results.os, "fsync", failing)
        out = workdir / f"s{first_failing}.h5"
        status, _, err = run(capsys, "run", workdir / "q16.yaml", "-o", out, "--no-plots")
        line = one_line(err)
        assert status == 1 and "Input/output error" in line, line  # the machine's fault
        if first_failing > 1:  # what the earlier flushes wrote is readable
            assert "is kept" in line
            kept, _ = results.read(out.with_name("s3.partial.h5"))
            assert len(kept) > 0
