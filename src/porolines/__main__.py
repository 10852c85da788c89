"""The ``porolines`` command's entry point (and ``python -m porolines``).

It installs, before the command's imports, the answer to Ctrl-C or kill
(SIGINT, SIGTERM) while porolines starts: one line, exit 130, as
:func:`porolines.cli.main` says it once it has begun. Without it, a signal
in the first tenth of a second of a command (importing porolines.cli,
argparse, pint) gave a KeyboardInterrupt traceback. Nothing has been
done then, so nothing is kept: the handler says so and exits at once
(``os._exit``: no import can swallow it). :func:`porolines.cli.main`
installs its own handlers when it begins; this one is put back in their
place when it returns, where it is still there, by the handlers that were
before it.

What it cannot cover is the interpreter's own start, before any of
porolines runs (some 20 ms): a signal then kills Python (status -2, as
a shell reports SIGINT: 130), or while Python imports its ``site``, stops
it with Python's "Fatal Python error: init_import_site".
"""

import os
import signal
import sys

SIGNALS = (signal.SIGINT, signal.SIGTERM)
LINE = b"porolines: interrupted: nothing done (porolines was starting)\n"


def _starting(signum, frame):
    os.write(2, LINE)  # not print: the signal may have come inside a write to stderr
    os._exit(130)  # ExitCode.INTERRUPTED of porolines.cli, not imported yet


def main() -> int:
    before = {signum: signal.signal(signum, _starting) for signum in SIGNALS}
    try:
        from porolines import cli

        return cli.main()
    finally:  # where main has not left its own (after an interrupt: ignored to the exit)
        for signum, handler in before.items():
            if signal.getsignal(signum) is _starting:
                signal.signal(signum, handler)


if __name__ == "__main__":
    sys.exit(main())
