"""disturb: disturbance rejection (the paper's pushed ball), judged by t95 per push.

A disturb's result is its sequence's: one part per push (direction, trial, ``peak_mm``,
``t95_s``, ``final_offset_mm``) and the levelling move last; a run cut short has the finished
pushes in its ``part_done`` events. The figure (one row per push: the path with the push's
direction, x and y against time, the commanded roll and pitch) is drawn from the recording's
``pushed`` events, ball positions and tilt terms, the same one `stewart disturb` wrote.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stewart_cli.analysis.tracking import DISTURB_ENTITIES, plot_disturb, pushes_in
from stewart_cli.recording import Recording
from stewart_cli.reports.parts import parts_in, parts_of, run_blocks
from stewart_cli.reports.registry import Headline, KindReport, Section
from stewart_cli.wording import plural

PAPER = "the paper: 95 % of each push rejected within 20 s on average"
KEYS = ("direction_deg", "trial", "pushed", "peak_mm", "t95_s", "final_offset_mm", "complete",
        "noise_mm", "below_noise")


def _is_push(part: Mapping[str, Any]) -> bool:
    return "direction_deg" in part and "t95_s" in part


def _cut_short(push: Mapping[str, Any]) -> bool:
    """The run's stop came before the push's trial's end (recordings before ``complete``:
    never)."""
    return push.get("complete", True) is False


def _below_noise(push: Mapping[str, Any]) -> bool:
    """Too small to judge (experiments/disturb.py; recordings before ``below_noise``: never)."""
    return not _cut_short(push) and push.get("below_noise", False) is True


def _judged(push: Mapping[str, Any]) -> bool:
    return not (_cut_short(push) or _below_noise(push))


def _figures(pushes: Sequence[Mapping[str, Any]]) -> Headline:
    t95 = [p["t95_s"] for p in pushes if _judged(p)]
    done = [v for v in t95 if v is not None]
    return {"pushes": len(pushes), "rejected": len(done),
            "cut_short": sum(map(_cut_short, pushes)),
            "below_noise": sum(map(_below_noise, pushes)),
            "t95_mean_s": float(np.mean(done)) if done else None,
            "t95_max_s": float(max(done)) if done and len(done) == len(t95) else None}


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    pushes = [p for p in parts_of(result) if _is_push(p)]
    return _figures(pushes) if pushes else None


def describe(figures: Headline) -> str:
    cut = figures.get("cut_short") or 0
    small = figures.get("below_noise") or 0
    short = (f", {cut} cut short" if cut else "") + (f", {small} below noise" if small else "")
    unrejected = figures["pushes"] - figures["rejected"] - cut - small
    pushes = plural(figures["pushes"], "push", "pushes")
    if figures["t95_mean_s"] is None:
        return f"{pushes}{short}" + (", none rejected" if unrejected else "")
    worst = (f"max {figures['t95_max_s']:.1f} s" if figures["t95_max_s"] is not None
             else f"{unrejected} not rejected")
    return f"t95 mean {figures['t95_mean_s']:.1f} s, {worst} ({pushes}{short})"


def metrics(recording: Recording) -> dict[str, Any]:
    pushes = [p for p in parts_in(recording) if _is_push(p)]
    return {"headline": _figures(pushes) if pushes else None,
            "pushes": [{k: p.get(k) for k in KEYS} for p in pushes]}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    rows = [[p["direction_deg"], p["trial"], p["peak_mm"],
             "cut short" if _cut_short(p) else "below noise" if _below_noise(p) else p["t95_s"],
             p["final_offset_mm"]] for p in figures["pushes"]]
    if not rows:
        return None
    return ("pushes", ["direction (deg)", "trial", "peak (mm)", "t95 (s)", "final offset (mm)"],
            rows)


def _intro(recording: Recording) -> str:
    return (f"{recording.path.name} ({PAPER}): t95 is the time from the push until the "
            "distance from the set point stays below 5 % of its peak; a push whose 5 % is "
            "within the ball's wander at rest (its noise_mm) is below the noise, not judged.")


def _draw(recording: Recording, path: Path) -> bool:
    pushes = pushes_in(recording)
    if pushes:
        plot_disturb(pushes, path, recording.path.stem)
    return bool(pushes)


def section(recordings: Sequence[Recording], out: Path) -> Section:
    blocks, figures = run_blocks(recordings, out, lambda r: table(metrics(r)), _intro,
                                 "_pushes.png", _draw,
                                 "path with the push, x and y, commanded roll and pitch")
    return Section(REPORT.title, "\n\n".join(blocks), tuple(figures))


REPORT = KindReport(
    kinds=("disturb",),
    title="Disturbance rejection: t95 per push",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    entities=DISTURB_ENTITIES,
    table=table,
)
