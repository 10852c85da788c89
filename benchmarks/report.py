"""benchmarks/RESULTS.md, written section by section: each benchmark script
replaces the "## " sections it owns and leaves every other one (memory,
latency, fit coverage, ...) where it is."""

import os
import platform
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
TITLE = "# Benchmark results"
PREAMBLE = ("Each section is written by the script it names (`--write`). The machine is "
            "shared (2 cores, other jobs running), so the wall time of one run varies between "
            "runs of a script, by up to 2x under load; every ratio compares runs made side by "
            "side in one run of its script.")


def machine() -> str:
    """One line naming the machine and the versions that set the timings."""
    import numpy
    import scipy

    import porolines

    return (f"Machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}; "
            f"Python {platform.python_version()}, numpy {numpy.__version__}, "
            f"scipy {scipy.__version__}, porolines {porolines.__version__}.")


def write_option(parser) -> None:
    """The ``--write [PATH]`` option every script has: its sections into
    RESULTS.md, or into PATH."""
    parser.add_argument("--write", nargs="?", const=str(RESULTS), metavar="PATH",
                        help="write this script's sections into RESULTS.md (or PATH)")


def publish(new: dict[str, str], write: str | None, replaces: tuple = ()) -> None:
    """Print each section of ``new`` (title -> body) under its heading, and,
    where ``write`` (the ``--write`` option's path) is given, put them into
    that file (:func:`write_sections`)."""
    for title, body in new.items():
        print(f"## {title}\n\n{body}\n")
    if write:
        write_sections(new, Path(write), replaces)


def sections(text: str) -> tuple[str, list[tuple[str, str]]]:
    """The text before the first "## " heading, and (title, body) of each section."""
    head, *parts = ("\n" + text).split("\n## ")
    found = []
    for part in parts:
        title, _, body = part.partition("\n")
        found.append((title.strip(), body.strip("\n")))
    return head.strip("\n"), found


def write_sections(new: dict[str, str], path: Path = RESULTS, replaces: tuple = ()) -> None:
    """Put the sections ``new`` (title -> body) into ``path``: a section of the
    same title, or one whose title starts with an entry of ``replaces`` (an
    older name of it), is replaced: all of ``new`` goes where the first
    replaced one was (or at the end); the others are kept. Written through a
    temporary file, so a failed write leaves the old file whole."""
    old = path.read_text() if path.exists() else TITLE + "\n"
    _, kept = sections(old)
    out, placed = [], False
    for title, body in kept:
        if title in new or title.startswith(tuple(replaces)):
            if not placed:
                out.extend(new.items())
                placed = True
            continue
        out.append((title, body))
    if not placed:
        out.extend(new.items())
    text = "\n\n".join([TITLE, PREAMBLE] + [f"## {t}\n\n{b}" for t, b in out]) + "\n"
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)
