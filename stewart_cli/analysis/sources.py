"""From a path to the sweeps it holds, chosen by file type.

The analysis takes :class:`~stewart_cli.analysis.sweep.Sweep` values, never paths; this is the one
place that knows file formats. A reader returns a list because one recording can hold several
axes (roll, pitch, yaw); a CSV file holds one, and so does a recording of ``stewart sweep``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from stewart_cli.analysis.sweep import Sweep
from stewart_cli.analysis.sweep_csv import load_sweep_csv
from stewart_cli.analysis.sweep_recording import load_sweep_recording
from stewart_cli.errors import ConfigError, refuse_directory

READERS: dict[str, Callable[[Path], list[Sweep]]] = {
    ".csv": lambda path: [load_sweep_csv(path)],
    ".rrd": load_sweep_recording,
}


def read_sweeps(path: Path) -> list[Sweep]:
    """The sweeps in one file; an unknown file type is a one-line :class:`ConfigError`."""
    refuse_directory(path, "a sweep recording (.rrd) or a sweep CSV file (.csv)")
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        kinds = ", ".join(READERS)
        raise ConfigError(f"{path}: cannot read a sweep from a {path.suffix or 'suffix-less'} "
                          f"file (readable: {kinds})")
    return reader(path)
