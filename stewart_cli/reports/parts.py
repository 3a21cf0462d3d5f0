"""The parts of a sequence's result, for the kinds whose run is a sequence of trials: from
``meta/result``, or from the ``part_done`` events of a run cut short before it wrote one."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from stewart_cli.recording import Recording
from stewart_cli.reports import markdown

Rows = tuple[str, list[str], list[list[Any]]] | None  # a KindReport's table: title, columns, rows


def parts_of(result: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The part summaries in a meta/result (dicts only)."""
    if not result or not isinstance(result.get("result"), dict):
        return []
    return [p for p in result["result"].get("parts") or [] if isinstance(p, dict)]


def parts_in(recording: Recording) -> list[dict[str, Any]]:
    """The recording's parts: from its result, else from the parts its events say finished."""
    if recording.result is not None:
        return parts_of(recording.result)
    return [event.data["result"] for event in recording.events()
            if event.data.get("event") == "part_done" and isinstance(event.data.get("result"),
                                                                       dict)]


def run_blocks(recordings: Sequence[Recording], out: Path, rows: Callable[[Recording], Rows],
               intro: Callable[[Recording], str], suffix: str,
               draw: Callable[[Recording, Path], bool], caption: str, decimals: int = 2
               ) -> tuple[list[str], list[Path]]:
    """Per recording: its table (``intro`` before it) and its figure ``<run><suffix>``
    (``draw`` returns False when the run has nothing to draw). Markdown blocks and figures."""
    blocks: list[str] = []
    figures: list[Path] = []
    for recording in recordings:
        table = rows(recording)
        if table is not None:
            _, columns, cells = table
            blocks.append(intro(recording) + "\n\n" + markdown.table(columns, cells, decimals))
        name = f"{recording.path.stem}{suffix}"
        if draw(recording, out / name):
            figures.append(out / name)
            blocks.append(markdown.figure(name, f"{recording.path.name}: {caption}"))
    return blocks, figures


def cut_short(names: Sequence[str], note: str = "") -> list[str]:
    """The block naming the runs of a section that ended without a result (none if all did),
    ``note`` after the names."""
    return [f"No result (cut short): {', '.join(names)}{note}."] if names else []


def headline_blocks(recordings: Sequence[Recording],
                    headline: Callable[[Mapping[str, Any], Mapping[str, Any] | None], Any],
                    row: Callable[[Recording, Any], list[Any]], intro: str,
                    columns: Sequence[str], decimals: int = 2,
                    recorded: Callable[[Recording], Any] | None = None) -> list[str]:
    """A section of one table row per run, each from the run's headline (``row``), after
    ``intro``; the runs without a headline (cut short) are named below the table. With
    ``recorded``, such a run still has its row, from the figures ``recorded`` counts in what
    its recording holds, and is named below as counted so."""
    rows, cut = [], []
    for recording in recordings:
        figures = headline(recording.meta, recording.result)
        if figures is None:
            cut.append(recording.path.name)
            if recorded is None:
                continue
            figures = recorded(recording)
        rows.append(row(recording, figures))
    note = "" if recorded is None else "; counted from what each recording holds"
    return [intro, markdown.table(columns, rows, decimals), *cut_short(cut, note)]
