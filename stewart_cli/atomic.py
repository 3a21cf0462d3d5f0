"""Writing a file so that it is never seen half-written: a calibration file, a pose dataset or
a model is trusted by every later command that reads it."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """The temporary beside ``path`` to write its new content to, renamed over ``path`` when
    the block ends: an interruption or a full disk leaves the old file or the new one, never
    half of one. On an OSError the temporary is removed and the error raised as it is."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        tmp.replace(path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


def write_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`replacing`, flushed to disk first so a power
    cut cannot leave the rename without its content. A symlink is followed (a lab's shared
    file stays shared and linked)."""
    with replacing(path.resolve()) as tmp, tmp.open("wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
