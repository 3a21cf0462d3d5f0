"""`stewart report`: one report.md from recordings, a section per kind of run (its tables, its
figures beside it), so a reader sees the evidence regenerated from data.

Each recording is read twice: its documents first (the kind says what else to read), then
what its kind's section needs. Kinds no module reports are listed as such, not guessed at.
"""

from __future__ import annotations

import datetime as dt
import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stewart_cli.errors import ConfigError
from stewart_cli.recording import Recording, read_recording
from stewart_cli.recording.metadata import package_version, ran_with
from stewart_cli.reports import markdown
from stewart_cli.reports.registry import KindReport, headline_of, report_for

REPORT_FILE = "report.md"
DEFAULT_REPORTS_DIR = Path("reports")


@dataclass(frozen=True)
class Report:
    path: Path  # report.md
    runs: tuple[str, ...]
    sections: tuple[str, ...]  # titles, in order
    figures: tuple[Path, ...]
    unreported: dict[str, list[str]] = field(default_factory=dict)  # kind -> run ids

    def summary(self) -> dict[str, Any]:
        return {"report": str(self.path), "runs": list(self.runs),
                "sections": list(self.sections), "figures": [str(f) for f in self.figures],
                "unreported": self.unreported}


def default_folder(now: dt.datetime | None = None) -> Path:
    stamp = (now or dt.datetime.now(dt.UTC)).strftime("%Y%m%dT%H%M%S")
    return DEFAULT_REPORTS_DIR / stamp


def claim_default_folder(now: dt.datetime | None = None) -> Path:
    """A new ``reports/<UTC time>/``, created here: ``-2``, ``-3``... after the time when a
    report of the same second has it (two reports in one second wrote into one folder, the
    second's report.md over the first's)."""
    base = default_folder(now)
    for n in itertools.count(1):
        folder = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            folder.mkdir(parents=True)
        except FileExistsError:
            continue
        return folder
    raise AssertionError("unreachable")


def build_report(paths: Sequence[Path], out: Path | None = None) -> Report:
    """Write ``out``/report.md and its figures from the recordings at ``paths`` (``out``
    None: a new folder, :func:`claim_default_folder`)."""
    unique = list(dict.fromkeys(Path(p) for p in paths))
    recordings = [_read(path) for path in unique]
    groups: dict[int, tuple[KindReport, list[Recording]]] = {}
    unreported: dict[str, list[str]] = {}
    for recording in recordings:
        kind = recording.meta.get("kind")
        report = report_for(kind)
        if report is None:
            unreported.setdefault(str(kind), []).append(recording.path.name)
        else:
            groups.setdefault(id(report), (report, []))[1].append(recording)
    if out is not None and out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file; give a folder for the report")
    try:
        if out is None:
            out = claim_default_folder()
        out.mkdir(parents=True, exist_ok=True)
        sections = [report.section(members, out) for report, members in groups.values()]
        text = _document(recordings, sections, unreported)
        (out / REPORT_FILE).write_text(text, encoding="utf-8")
    except OSError as exc:
        where = out or DEFAULT_REPORTS_DIR
        raise ConfigError(f"--out {where}: cannot write the report there "
                          f"({(exc.strerror or str(exc)).lower()})") from None
    return Report(out / REPORT_FILE, tuple(r.path.name for r in recordings),
                  tuple(s.title for s in sections),
                  tuple(f for s in sections for f in s.figures), unreported)


def _read(path: Path) -> Recording:
    header = read_recording(path, entities=())
    report = report_for(header.meta.get("kind"))
    if report is None or not report.entities:
        return header
    return read_recording(path, entities=report.entities)


def _document(recordings: Sequence[Recording], sections: Sequence[Any],
              unreported: dict[str, list[str]]) -> str:
    now = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    rows = []
    for recording in recordings:
        meta, result = recording.meta, recording.result
        _, headline = headline_of(meta, result)
        status = "truncated (what it holds)" if recording.truncated else (
            result or {}).get("stopped_by")
        line = meta.get("command_line")
        shell = " (a line of stewart shell)" if line and meta.get("in_shell") else ""
        rows.append([recording.path.name, meta.get("kind"), meta.get("started_utc"),
                     f"`{line}`{shell}" if line else None, ran_with(meta), status, headline])
    parts = [f"# Report: {len(recordings)} run{'s' if len(recordings) != 1 else ''}",
             f"Generated {now} by stewart-cli {package_version()} from these recordings "
             "(`stewart replay RUN` shows each one; `stewart replay RUN --view` opens it):",
             markdown.table(["run", "kind", "started (UTC)", "command", "ran on",
                             "stopped by", "headline"], rows)]
    for section in sections:
        parts += [f"## {section.title}", section.markdown]
    if unreported:
        lines = [f"- kind `{kind}`: no report section for it yet ({', '.join(runs)})"
                 for kind, runs in unreported.items()]
        parts += ["## Not reported", "\n".join(lines)]
    return "\n\n".join(parts) + "\n"
