"""Files written whole or not at all: a temporary file beside the target,
renamed onto it when complete, so that an interrupt or a failure leaves the
file that was there (plots, CSV tables, fitted cases)."""

import os
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replacing(path: Path):
    """A temporary path beside ``path`` to write to; renamed onto ``path``
    when the block completes, removed if it fails."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
