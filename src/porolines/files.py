"""Files written whole or not at all: a temporary file beside the target,
renamed onto it when complete, so that an interrupt or a failure leaves the
file that was there (plots, CSV tables, fitted cases).

And the faults of the file system said in one line that names the file:
:class:`FileFault`, raised by the checks made before any work (an input
that cannot be read, a folder that cannot be written, an output that is
the input) and by :func:`replacing` when a write fails.

And one writer per output: :func:`acquire` (or :func:`locked`), an OS lock
on a file beside the output that a run holds for as long as it runs.

And room on the disk before a write that must not fail half way:
:func:`reserve`.
"""

import errno
import os
import tempfile
from contextlib import contextmanager, suppress
from pathlib import Path

from .errors import PorolinesError

try:
    import fcntl
except ImportError:  # Windows: no flock, no lock (see locked)
    fcntl = None

FULL = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})  # the disk, a quota or ulimit -f


class FileFault(PorolinesError):
    """A file or folder cannot be read or written as asked; the message
    names it. ``full``: the disk or a quota is full; ``machine``: the
    machine's fault, not the input's (a full disk, an I/O error)."""

    def __init__(self, message: str, full: bool = False, machine: bool | None = None):
        super().__init__(message)
        self.full = full
        self.machine = full if machine is None else machine


def fault(exc: OSError, path=None) -> FileFault | None:
    """``exc``, an error of the file system about ``path`` (or the file it
    names), as one line; None for an error that names no file and is no
    full disk (not one of the file system's faults this can describe)."""
    name = path if path is not None else exc.filename
    reason = exc.strerror or str(exc)
    if exc.errno in FULL:
        where = f"writing {name}" if name is not None else "writing"
        return FileFault(f"no space left {where}: the disk or a quota is full ({reason})",
                         full=True)
    if name is None:
        return None
    if isinstance(exc, PermissionError):
        return FileFault(f"{name}: permission denied")
    if isinstance(exc, FileExistsError):
        return FileFault(f"{name} exists and is not a folder; give a folder, or a new name")
    if isinstance(exc, IsADirectoryError):
        return FileFault(f"{name} is a folder; give a file name")
    if isinstance(exc, NotADirectoryError):
        return FileFault(f"{name}: a part of the path is a file, not a folder")
    if isinstance(exc, FileNotFoundError):
        return FileFault(f"{name}: no such file or folder")
    return FileFault(f"{name}: {reason}")


def readable(path) -> None:
    """FileFault if the file ``path`` is there but cannot be read (no
    permission, a folder); a missing file is left to its reader to say."""
    path = Path(path)
    try:
        open(path, "rb").close()
    except FileNotFoundError:
        return
    except IsADirectoryError:
        raise FileFault(f"{path} is a folder; give a file") from None
    except PermissionError:
        raise FileFault(f"{path}: cannot read it (permission denied)") from None
    except OSError as exc:
        raise (fault(exc, path) or exc) from None


def writable_folder(folder, hint: str = "give a folder you can write in") -> None:
    """FileFault unless files can be made in ``folder``, or ``folder`` can
    be made (its nearest existing parent is a folder one can write in):
    checked before any work, so that nothing computed is lost at the end.
    Nothing is left behind. ``hint``: what to do instead, in the message."""
    folder = Path(folder)
    probe = folder
    while not os.path.lexists(probe) and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        if probe == folder:
            raise FileFault(f"{folder} exists and is not a folder; give a folder, or a new name")
        raise FileFault(f"{folder}: {probe} is a file, not a folder")
    try:
        tempfile.TemporaryFile(dir=probe).close()
    except OSError as exc:
        where = f"{folder}: cannot write in it" if probe == folder else \
            f"{folder}: cannot make it in {probe}"
        raise FileFault(f"{where} ({exc.strerror or exc}); {hint}") from None


def same_file(a, b) -> bool:
    """Whether the paths ``a`` and ``b`` are one file (through symbolic or
    hard links, ``./`` or ``..``)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them is not there (or cannot be looked at)
        return Path(a).resolve() == Path(b).resolve()


def identity(path) -> tuple | None:
    """What tells the file ``path`` from one written over it or in its place
    (its inode and time of modification); None where there is none."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_ino, st.st_mtime_ns


def fate(before: dict) -> str:
    """What became of the files ``before`` (path: its :func:`identity` then)
    when the work writing them stopped: 'a.csv written; b.csv left as it
    was; c.csv not written'."""
    now = {path: identity(path) for path in before}
    groups = (("written", [p for p, was in before.items() if now[p] not in (None, was)]),
              ("left as it was", [p for p, was in before.items()
                                  if was is not None and now[p] == was]),
              ("not written", [p for p, was in before.items() if was is None and now[p] is None]))
    return "; ".join(f"{' and '.join(map(str, paths))} "
                     f"{said.replace('it was', 'they were') if len(paths) > 1 else said}"
                     for said, paths in groups if paths)


@contextmanager
def replacing(path: Path):
    """A temporary path beside ``path`` to write to; renamed onto ``path``
    when the block completes, removed if it fails. A failed write of the
    file system (no permission, a full disk) raises :class:`FileFault`
    naming ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        named = None if exc.filename is None or str(exc.filename) == str(tmp) else exc.filename
        problem = fault(exc, path if named is None else named)
        if problem is None:
            raise
        if problem.full:
            problem = FileFault(f"{problem}; {path} left as it was", full=True)
        raise problem from exc
    finally:
        with suppress(OSError):  # not there, or its folder not there: nothing to remove
            tmp.unlink()


class Busy(FileFault):
    """Another process holds the lock of an output (see :func:`locked`)."""


@contextmanager
def locked(path, shared: bool = False, busy: str = "wait for it to end"):
    """Hold the lock of the output ``path`` for the block (:func:`acquire`,
    then :func:`release`)."""
    key = acquire(path, shared, busy)
    try:
        yield
    finally:
        release(key)


class _Hold:
    """This process's hold of one lock file: its descriptor and how many
    holders want it exclusive or shared (the lock is exclusive while any
    does)."""

    def __init__(self, fd: int, shared: bool):
        self.fd, self.pid = fd, os.getpid()
        self.exclusive, self.shared = int(not shared), int(shared)


_HELD: dict[Path, _Hold] = {}  # lock file -> this process's hold of it


def acquire(path, shared: bool = False, busy: str = "wait for it to end") -> tuple | None:
    """Take the lock of the output ``path``: exclusive for the run that
    writes it (and its partial file), ``shared`` for the runs that only
    read it (to continue it elsewhere). Never waits: :class:`Busy` (a
    FileFault: one line, exit 2) at once if another process holds it,
    naming ``path``, the other run's pid if it writes, and ``busy``, what to
    do. Returns the key to :func:`release` it with.

    The lock is ``flock`` on ``.NAME.lock`` beside ``path`` (the folder
    resolved, so that ``./a.h5`` and ``sub/../a.h5`` are one output). The
    OS releases it when the process ends, however it ends (kill -9): the
    file's existence means nothing, only its lock does. The writer records
    its pid in it. The last holder removes it; a run killed leaves it, and
    the next run to lock it removes it.

    Within one process the lock is held once and counted: the command
    line takes it before its checks and the result writer takes it again
    (:class:`porolines.results.ResultWriter`, which also refuses a second
    writer of the same output in one process). A shared hold asked to be
    exclusive too is upgraded, if no other process reads the file. Where
    the file cannot be made (no such folder, no permission) nothing is
    locked: nothing can be written there either, and the checks before the
    work say why. Not on Windows (no flock): nothing is locked there."""
    if fcntl is None:
        return None
    path = Path(path)
    lock = lock_path(path)
    hold = _HELD.get(lock)
    if hold is not None and hold.pid == os.getpid():
        if not shared and not hold.exclusive:
            _upgrade(hold, lock, path, busy)
        hold.exclusive += not shared
        hold.shared += shared
        return lock, shared
    fd = _lock(lock, shared, path, busy)
    if fd is None:
        return None
    _HELD[lock] = _Hold(fd, shared)
    return lock, shared


def release(key: tuple | None) -> None:
    """Give back a hold that :func:`acquire` returned (None: nothing held)."""
    if key is None:
        return
    lock, shared = key
    hold = _HELD.get(lock)
    if hold is None or hold.pid != os.getpid():
        return
    hold.exclusive -= not shared
    hold.shared -= shared
    if hold.exclusive or hold.shared:
        if not hold.exclusive:  # readers only now
            with suppress(OSError):
                fcntl.flock(hold.fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return
    del _HELD[lock]
    _unlock(hold.fd, lock)


def _upgrade(hold: _Hold, lock: Path, path: Path, busy: str) -> None:
    """Make this process's shared hold of ``lock`` exclusive (Busy if
    another process holds it too)."""
    try:
        fcntl.flock(hold.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise Busy(f"{path}: another run is reading it (to continue it in another file); "
                   f"{busy}") from None
    _write_pid(hold.fd)


# the results that continuations of this process read (their lock files):
# how many continuations hold each (porolines.simulation.Simulation.continuation)
_CONTINUING: dict[Path, int] = {}


def continuing(path, change: int) -> None:
    """Count one more (``change`` 1) or one fewer (-1) continuation of this
    process reading the result ``path``."""
    lock = lock_path(path)
    _CONTINUING[lock] = _CONTINUING.get(lock, 0) + change
    if not _CONTINUING[lock]:
        del _CONTINUING[lock]


def continuations_reading(path) -> int:
    """How many continuations of this process read the result ``path``."""
    return _CONTINUING.get(lock_path(path), 0)


def lock_path(path) -> Path:
    """The lock file of the output ``path`` (:func:`locked`): one for every
    path to it (the folder resolved)."""
    path = Path(path)
    return Path(os.path.realpath(path.parent)) / f".{path.name}.lock"


def _lock(lock: Path, shared: bool, path: Path, busy: str) -> int | None:
    """The descriptor of ``lock``, locked; None if it cannot be opened."""
    while True:
        try:
            fd = _open_lock(lock)
        except OSError:
            return None
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
            held = True
        except BlockingIOError:
            held = False
        if not _names(lock, fd):  # released and removed (or replaced) meanwhile: again
            os.close(fd)
            continue
        if not held:
            message = f"{path}: {_holder(fd)}; {busy}"
            os.close(fd)
            raise Busy(message)
        if not shared:
            _write_pid(fd)
        return fd


def _write_pid(fd: int) -> None:
    with suppress(OSError):  # a lock file one cannot write: no pid recorded
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)


def _open_lock(lock: Path) -> int:
    try:
        return os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except PermissionError:  # there, but another user's: flock needs no write access
        return os.open(lock, os.O_RDONLY)


def _names(lock: Path, fd: int) -> bool:
    """Whether the path ``lock`` is still the file open as ``fd``."""
    try:
        there, held = os.stat(lock), os.fstat(fd)
    except OSError:
        return False
    return (there.st_dev, there.st_ino) == (held.st_dev, held.st_ino)


def _holder(fd: int) -> str:
    """Who holds the lock of ``fd``, which this process could not take."""
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return "another run is reading it (to continue it in another file)"
    except BlockingIOError:  # a writer holds it: its pid is in the file
        pass
    with suppress(OSError, ValueError, IndexError):  # empty while the writer has yet to write it
        pid = int(os.pread(fd, 32, 0).split()[0])
        return f"another run (pid {pid}) is writing it"
    return "another run is writing it"


def _unlock(fd: int, lock: Path) -> None:
    """Release ``fd``; the last holder removes ``lock`` (only once it holds
    it alone, so that no later run locks a file no longer there)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if _names(lock, fd):
            lock.unlink()
    except OSError:  # others hold it still (or it is gone): they remove it
        pass
    finally:
        os.close(fd)


def reserve(fd: int, size: int) -> None:
    """Make the file open as ``fd`` at least ``size`` bytes long, its blocks
    allocated (``posix_fallocate``), so that writes below ``size`` need no
    more room: OSError (EFBIG past a file-size limit, ENOSPC, EDQUOT) if
    there is none, and nothing written. Used before each flush of a result
    file, so that a full disk or quota stops the run between two flushes,
    never inside one (:class:`porolines.results.ResultWriter`). Where the
    system has no ``posix_fallocate``, nothing is reserved."""
    if hasattr(os, "posix_fallocate"):
        there = os.fstat(fd).st_size
        if size > there:
            os.posix_fallocate(fd, there, size - there)


def trim(fd: int, size: int) -> None:
    """Give back what :func:`reserve` added beyond ``size`` bytes."""
    if os.fstat(fd).st_size > size:
        os.ftruncate(fd, size)
