"""The runs folder: one row per recording, and the ids other commands accept.

A run's id is its file name (``20261215T203326_demo.rrd``); a command also accepts the name
without ``.rrd``, any prefix of it that only one run has, ``last`` (the most recent run) or a
path to a recording anywhere. Listing reads only ``meta/run`` and ``meta/result`` of each
file (through the manifest: a few milliseconds, however long the run). Files the viewer layout
writes beside a recording (``*.view.rrd``) are not runs.
"""

from __future__ import annotations

import datetime as dt
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stewart_cli.errors import ConfigError
from stewart_cli.recording import TruncatedRecordingWarning, read_recording
from stewart_cli.wording import pass_global

RECORDING_SUFFIX = ".rrd"
VIEW_SUFFIX = ".view.rrd"  # written by `replay --view`, beside the recording
LAST = "last"
_DURATION = re.compile(r"^(\d+(?:\.\d+)?)\s*([smhdw])$")
_SECONDS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 604800}


@dataclass(frozen=True)
class RunEntry:
    """One row of the listing; ``error`` says why a file could not be read as a run."""

    id: str
    path: Path
    kind: str | None = None
    started_utc: dt.datetime | None = None
    command_line: str | None = None
    argv: list[str] | None = None  # the arguments after ``stewart`` (a shell's: the line)
    in_shell: bool = False
    backend: str | None = None
    duration_s: float | None = None
    status: str = "unreadable"  # stopped_by; "truncated" (no result); "unreadable"
    headline: dict[str, Any] | None = None
    headline_text: str = ""
    error: str | None = None

    def summary(self) -> dict[str, Any]:
        return {"id": self.id, "path": str(self.path), "kind": self.kind,
                "started_utc": self.started_utc.isoformat() if self.started_utc else None,
                "command_line": self.command_line, "backend": self.backend,
                "duration_s": self.duration_s, "status": self.status,
                "headline": self.headline, "headline_text": self.headline_text or None,
                "error": self.error}


def run_files(runs_dir: Path) -> list[Path]:
    """The recordings in ``runs_dir`` by name (an absent folder has none)."""
    if runs_dir.exists() and not runs_dir.is_dir():
        raise ConfigError(f"--runs {runs_dir}: is a file, not a folder of recordings")
    if not runs_dir.is_dir():
        return []
    return sorted(path for path in runs_dir.glob(f"*{RECORDING_SUFFIX}")
                  if path.is_file() and not path.name.endswith(VIEW_SUFFIX))


def entry(path: Path) -> RunEntry:
    """The listing's row for one file (an unreadable file is a row saying why, not an error)."""
    from stewart_cli.reports.registry import headline_of

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TruncatedRecordingWarning)
            recording = read_recording(path, entities=())
    except ConfigError as exc:
        detail = str(exc).removeprefix(f"{path}: ")
        return RunEntry(path.name, path, error=detail)
    meta, result = recording.meta, recording.result
    duration = None
    if result and result.get("ended_s") is not None and result.get("started_s") is not None:
        duration = float(result["ended_s"]) - float(result["started_s"])
    figures, text = headline_of(meta, result)
    status = "truncated" if result is None else str(result.get("stopped_by"))
    argv = meta.get("argv")
    return RunEntry(path.name, path, meta.get("kind"), _started(meta, path),
                    meta.get("command_line"),
                    [str(a) for a in argv] if isinstance(argv, list) else None,
                    bool(meta.get("in_shell")), meta.get("backend"), duration, status,
                    figures, text)


def last_run_writing(runs_dir: Path, dataset: Path) -> str | None:
    """The id of the latest run in ``runs_dir`` that wrote ``dataset`` (its ``meta/run`` names
    the file): the run a resume of that dataset continues, so its recording can say which.
    None when no run there did (it was collected into another runs folder, or unrecorded).
    Reads only each file's documents, like the listing."""
    wanted = str(dataset.absolute())
    found = None
    for path in run_files(runs_dir):  # by name: the start time, so the last match is latest
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TruncatedRecordingWarning)
                meta = read_recording(path, entities=()).meta
        except ConfigError:
            continue
        if meta.get("dataset") == wanted:
            found = path.name
    return found


def _started(meta: dict[str, Any], path: Path) -> dt.datetime:
    try:
        return dt.datetime.fromisoformat(meta["started_utc"]).astimezone(dt.UTC)
    except (KeyError, TypeError, ValueError):
        return dt.datetime.fromtimestamp(path.stat().st_mtime, dt.UTC)


def list_runs(runs_dir: Path, since: dt.datetime | None = None,
              command: str | None = None) -> list[RunEntry]:
    """Every run in ``runs_dir``, oldest first; ``since``: started then or later; ``command``:
    of that kind (``ik eval`` and ``ik_eval`` alike). Unreadable files are listed (with their
    error) unless a filter is given, which they cannot pass."""
    entries = [entry(path) for path in run_files(runs_dir)]
    if since is not None:
        entries = [e for e in entries if e.started_utc is not None and e.started_utc >= since]
    if command is not None:
        entries = of_command(entries, command)
    return sorted(entries, key=_order)


def of_command(entries: list[RunEntry], command: str) -> list[RunEntry]:
    """The entries of runs of ``command`` (``ik eval`` and ``ik_eval`` alike)."""
    wanted = _kind(command)
    return [e for e in entries if e.kind is not None and _kind(e.kind) == wanted]


def _kind(name: str) -> str:
    return "_".join(name.replace("-", " ").replace("_", " ").split()).lower()


def _order(e: RunEntry) -> tuple[dt.datetime, float, str]:
    started = e.started_utc or dt.datetime.min.replace(tzinfo=dt.UTC)
    return started, e.path.stat().st_mtime if e.path.exists() else 0.0, e.id


def parse_since(text: str, now: dt.datetime | None = None) -> dt.datetime:
    """``2026-12-15``, ``2026-12-15T20:30`` (UTC unless it says otherwise) or a duration back
    from now: ``90s``, ``30m``, ``2h``, ``7d``, ``1w``. ValueError with what is accepted."""
    text = text.strip()
    if match := _DURATION.match(text.lower()):
        seconds = float(match.group(1)) * _SECONDS[match.group(2)]
        return (now or dt.datetime.now(dt.UTC)) - dt.timedelta(seconds=seconds)
    try:
        when = dt.datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(f"{text!r} is neither a date (2026-12-15, 2026-12-15T20:30, UTC) nor "
                         "a time back from now (30m, 2h, 7d)") from None
    return when.replace(tzinfo=dt.UTC) if when.tzinfo is None else when.astimezone(dt.UTC)


def resolve_run(runs_dir: Path, ref: str) -> Path:
    """The recording ``ref`` names: a path to a file, a run id, a unique prefix or ``last``.
    ConfigError (exit 2) if it names no run, or several."""
    ref = ref.strip()
    if not ref:
        raise ConfigError("the run id is empty: give a file name from 'stewart runs', a "
                          "unique prefix of one, or 'last'")
    candidate = Path(ref)
    if candidate.is_file() or (candidate.suffix == RECORDING_SUFFIX and "/" in ref):
        return candidate  # a path: read_recording says what is wrong with it, if anything
    if ref == LAST:
        entries = [e for e in list_runs(runs_dir) if e.error is None]
        if not entries:
            raise ConfigError(f"no runs in {runs_dir}/ yet: 'last' names none (run a command "
                              f"that moves the platform, or {pass_global('--runs', 'DIR')})")
        return entries[-1].path
    files = run_files(runs_dir)
    names = {path.name: path for path in files}
    for name in (ref, ref + RECORDING_SUFFIX):
        if name in names:
            return names[name]
    matches = [path for path in files if path.name.startswith(ref)]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise ConfigError(f"no run {ref!r} in {runs_dir}/ ('stewart runs' lists them; 'last' "
                          "is the most recent)")
    shown = ", ".join(path.name for path in matches[:3]) + (", ..." if len(matches) > 3 else "")
    raise ConfigError(f"run id {ref!r} matches {len(matches)} runs in {runs_dir}/ ({shown}); "
                      "give more of the name")
