"""Writing a file so that it is never seen half-written: what a calibration file needs, since
every later command trusts what it reads there."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


def write_atomically(path: Path, data: bytes) -> None:
    """Write ``path`` through a temporary beside it, flushed to disk and renamed over it: an
    interruption, a full disk or a power cut leaves the old file or the new one, never half of
    one. A symlink is followed (a lab's shared file stays shared and linked). An OSError is
    raised as it is, the temporary removed."""
    target = path.resolve()
    tmp = target.with_name(target.name + ".tmp")
    try:
        with tmp.open("wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        tmp.replace(target)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise
