"""trace: waypoint tracing (the paper's HELLO WORLD), judged by the MSE per segment and trial.

A trace's result (``meta/result`` → ``result``) is its sequence's: one part per trial (segment,
trial, ``mse_cm2``, ``true_mse_cm2`` on the twin, per-waypoint MSE) and the levelling move last.
A run cut short has the finished trials in its ``part_done`` events, which the metrics and the
report use; when it stopped mid-trial (Ctrl-C, an e-stop) its result holds that trial too, with
fewer ``visited`` than ``waypoints``: it is listed marked as cut short (``10/41, interrupted``),
its MSE over the waypoints it reached. The figure (letters in a row, every trial on its
waypoints) is drawn from the recording's events and ball positions, the same one `stewart
trace` wrote.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stewart_cli.analysis.tracking import TRACE_ENTITIES, letters_in, plot_trace, trace_title
from stewart_cli.recording import Recording
from stewart_cli.reports import markdown
from stewart_cli.reports.parts import parts_in, parts_of, run_blocks
from stewart_cli.reports.registry import Headline, KindReport, Section
from stewart_cli.wording import plural

PAPER = "the paper: MSE 0.085 cm2 over its 50 trials (HELLO WORLD, puck)"


def _is_trial(part: Mapping[str, Any]) -> bool:
    return "segment" in part and "mse_cm2" in part


def _complete(trial: Mapping[str, Any]) -> bool:
    """False for the trial a stop cut short (it visited fewer waypoints than its segment has):
    its MSE covers only the waypoints reached, so it is marked wherever it is listed."""
    visited, waypoints = trial.get("visited"), trial.get("waypoints")
    return not (isinstance(visited, int) and isinstance(waypoints, int) and visited < waypoints)


def _figures(trials: Sequence[Mapping[str, Any]]) -> Headline:
    scores = [t["mse_cm2"] for t in trials if t.get("mse_cm2") is not None]
    by_segment: dict[str, list[float]] = {}
    for t in trials:
        if t.get("mse_cm2") is not None:
            by_segment.setdefault(t["segment"], []).append(float(t["mse_cm2"]))
    worst = max(by_segment.items(), key=lambda item: np.mean(item[1]), default=None)
    return {"trials": len(trials), "segments": len({t["segment"] for t in trials}),
            "cut_short": sum(not _complete(t) for t in trials),
            "mse_cm2": float(np.mean(scores)) if scores else None,
            "worst_segment": worst[0] if worst else None,
            "worst_segment_mse_cm2": float(np.mean(worst[1])) if worst else None}


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    trials = [p for p in parts_of(result) if _is_trial(p)]
    return _figures(trials) if trials else None


def describe(figures: Headline) -> str:
    short = f", {figures['cut_short']} cut short" if figures.get("cut_short") else ""
    trials = plural(figures["trials"], "trial")
    if figures["mse_cm2"] is None:
        return f"{trials}{short}, not measured"
    return (f"MSE {figures['mse_cm2']:.3f} cm2 over {trials}{short} (worst "
            f"{figures['worst_segment']} {figures['worst_segment_mse_cm2']:.3f})")


def metrics(recording: Recording) -> dict[str, Any]:
    """Per trial its figures and ``complete`` (False: cut short by the run's stop, its
    ``stopped_by``, e.g. interrupted after 10 of 41 waypoints)."""
    trials = [p for p in parts_in(recording) if _is_trial(p)]
    keys = ("segment", "trial", "waypoints", "visited", "mse_cm2", "true_mse_cm2",
            "duration_s", "settle_s")
    return {"headline": _figures(trials) if trials else None,
            "stopped_by": (recording.result or {}).get("stopped_by"),
            "trials": [{**{k: t.get(k) for k in keys}, "complete": _complete(t)}
                       for t in trials]}


def _waypoints_cell(trial: Mapping[str, Any], stopped_by: str | None) -> Any:
    """The waypoints a trial visited; for one cut short, 'visited/in the segment, why'."""
    if trial.get("complete", True):
        return trial["visited"]
    return f"{trial['visited']}/{trial['waypoints']}, {stopped_by or 'cut short'}"


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    stopped_by = figures.get("stopped_by")
    rows = [[t["segment"], t["trial"], _waypoints_cell(t, stopped_by), t["mse_cm2"],
             t["true_mse_cm2"], t["duration_s"]] for t in figures["trials"]]
    if not rows:
        return None
    return ("trials", ["segment", "trial", "waypoints", "MSE (cm2)", "true MSE (cm2)",
                       "tracing (s)"], rows)


def _intro(recording: Recording) -> str:
    head = _figures([p for p in parts_in(recording) if _is_trial(p)])
    short = (" A trial marked 'visited/waypoints' was cut short when the run stopped: its MSE "
             "is over the waypoints it reached." if head["cut_short"] else "")
    return (f"{recording.path.name}: MSE over its trials {markdown.cell(head['mse_cm2'], 4)} cm2 "
            f"({PAPER}); per trial, the mean over its waypoints of the mean squared distance "
            f"over the last quarter of each dwell.{short}")


def _draw(recording: Recording, path: Path) -> bool:
    letters = letters_in(recording)
    if letters:
        meta = recording.meta
        plot_trace(letters, path, trace_title(recording.path.stem, meta.get("object", "?"),
                                              meta.get("advance")))
    return bool(letters)


def section(recordings: Sequence[Recording], out: Path) -> Section:
    blocks, figures = run_blocks(recordings, out, lambda r: table(metrics(r)), _intro,
                                 "_letters.png", _draw, "every trial on its waypoints",
                                 decimals=4)
    return Section(REPORT.title, "\n\n".join(blocks), tuple(figures))


REPORT = KindReport(
    kinds=("trace",),
    title="Waypoint tracing: MSE per segment and trial",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    entities=TRACE_ENTITIES,
    table=table,
)
