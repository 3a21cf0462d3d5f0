"""From paths to the sweeps they hold, chosen by file type.

The analysis takes :class:`~stewart_cli.analysis.sweep.Sweep` values, never paths; this is the one
place that knows file formats. A reader returns a list because one recording can hold several
axes (roll, pitch, yaw); a CSV file holds one, and so does a recording of ``stewart sweep``.

:func:`read_sources` reads several sources for one comparison (``stewart bode runs/*_sweep.rrd``):
a folder of runs holds interrupted sweeps and repeated ones, so a source with nothing to analyse
is skipped with its reason rather than failing the rest, and two sweeps of one axis are named by
their run (``roll (20261225T055454)``) so both are shown, e.g. roll at two wear levels.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from stewart_cli.analysis.sweep import Sweep, UnanalysableSweep
from stewart_cli.analysis.sweep_csv import load_sweep_csv
from stewart_cli.analysis.sweep_recording import load_sweep_recording
from stewart_cli.errors import ConfigError, refuse_directory

READERS: dict[str, Callable[[Path], list[Sweep]]] = {
    ".csv": lambda path: [load_sweep_csv(path)],
    ".rrd": load_sweep_recording,
}
RUN_STAMP = re.compile(r"\d{8}T\d{6}")  # a run's id starts with its UTC start (recording.writer)


def read_sweeps(path: Path) -> list[Sweep]:
    """The sweeps in one file; an unknown file type is a one-line :class:`ConfigError`."""
    refuse_directory(path, "a sweep recording (.rrd) or a sweep CSV file (.csv)")
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        kinds = ", ".join(READERS)
        raise ConfigError(f"{path}: cannot read a sweep from a {path.suffix or 'suffix-less'} "
                          f"file (readable: {kinds})")
    return reader(path)


@dataclass(frozen=True)
class Skipped:
    """A source left out of a comparison, and why (its reader's one-line message, which names
    the file and, for a CSV, the line)."""

    source: Path
    reason: str

    def summary(self) -> dict[str, str]:
        return {"source": str(self.source), "reason": self.reason}


@dataclass(frozen=True)
class Sources:
    """The sweeps of several sources, each with a name no other has, and the sources skipped."""

    sweeps: tuple[Sweep, ...]
    skipped: tuple[Skipped, ...]


def read_sources(paths: Sequence[Path]) -> Sources:
    """The sweeps of ``paths``, in order. With one path its error is the error; with several a
    source with fewer than two analysable blocks is skipped (:class:`Skipped`), and only when
    none is left is it an error. Any other problem of a source (a file that is not a sweep, a
    damaged block) is still an error: a folder glob should not hide a wrong file."""
    seen: set[Path] = set()
    for path in paths:
        if (key := path.resolve()) in seen:
            raise ConfigError(f"{path}: given twice; give each source once")
        seen.add(key)
    read: list[tuple[Path, Sweep]] = []
    skipped: list[Skipped] = []
    for path in paths:
        try:
            read += [(path, sweep) for sweep in read_sweeps(path)]
        except UnanalysableSweep as exc:
            if len(paths) == 1:
                raise
            skipped.append(Skipped(path, str(exc)))
    if not read:
        raise ConfigError(f"none of the {len(paths)} sources can be analysed: "
                          + "; ".join(s.reason for s in skipped))
    return Sources(tuple(named_apart(read)), tuple(skipped))


def named_apart(read: list[tuple[Path, Sweep]]) -> list[Sweep]:
    """Sweeps of one name (one axis in two runs, or two CSVs of one stem) get their source in
    the name: the run's start time, else the file's stem, else its path."""
    out = []
    for path, sweep in read:
        clashing = [p for (p, s) in read if s.name == sweep.name]
        if len(clashing) > 1:
            label = _labels(clashing)[clashing.index(path)]
            sweep = dataclasses.replace(sweep, name=f"{sweep.name} ({label})")
        out.append(sweep)
    return out


def _labels(paths: list[Path]) -> list[str]:
    """The shortest of run stamp, stem and path that tells ``paths`` apart."""
    def stamp(path: Path) -> str:
        match = RUN_STAMP.match(path.name)
        return match.group() if match else path.stem

    for label in (stamp, lambda p: p.stem, str):
        labels = [label(p) for p in paths]
        if len(set(labels)) == len(labels):
            return labels
    return [str(p.resolve()) for p in paths]  # a path and a symlink to another file

