"""balance: the ball (or puck) held at a set point or led round a circle, judged by the RMS
distance from the set point and whether it had settled before the hold began.

A balance's result is its sequence's: the balance part (``BalanceResult.summary()``: ``at_mm``,
``radius_mm``, ``period_s``, ``duration_s``, ``settled``, ``rms_mm``, ``true_rms_mm`` on the
twin) and the levelling move last; the object is in meta/run. A run cut short has the part in
its ``part_done`` events when the hold had begun.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stewart_cli.recording import Recording, schema
from stewart_cli.reports.parts import parts_in, parts_of, run_blocks
from stewart_cli.reports.registry import Headline, KindReport, Section

KEYS = ("at_mm", "radius_mm", "period_s", "duration_s", "settled", "rms_mm", "true_rms_mm")


def reference_text(at_mm: Sequence[float], radius_mm: float, period_s: float | None) -> str:
    """What was held: the point, or the circle about it and its period (``Reference.summary()``
    's fields). `stewart balance` prints it too, so the run and its listing say it alike."""
    x, y = (float(c) for c in at_mm)
    if radius_mm:
        return f"circle of {radius_mm:g} mm about ({x:g}, {y:g}) mm, {period_s:g} s a turn"
    return f"hold at ({x:g}, {y:g}) mm"


def _is_balance(part: Mapping[str, Any]) -> bool:
    return "rms_mm" in part and "at_mm" in part


def _figures(meta: Mapping[str, Any], part: Mapping[str, Any]) -> Headline:
    return {"object": meta.get("object"), **{k: part.get(k) for k in KEYS}}


def _balance_of(parts: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    return next((p for p in parts if _is_balance(p)), None)


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    part = _balance_of(parts_of(result))
    return _figures(meta, part) if part is not None else None


def describe(figures: Headline) -> str:
    rms = figures["rms_mm"]
    error = "RMS error not measured" if rms is None else f"RMS error {rms:.2f} mm"
    return (f"{figures['object'] or 'object'}: "
            f"{reference_text(figures['at_mm'], figures['radius_mm'], figures['period_s'])}, "
            f"{figures['duration_s']:.1f} s, {error}, "
            f"{'settled' if figures['settled'] else 'not settled at the start'}")


def metrics(recording: Recording) -> dict[str, Any]:
    part = _balance_of(parts_in(recording))
    return {"headline": _figures(recording.meta, part) if part is not None else None}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    head = figures.get("headline")
    if head is None:
        return None
    return ("balance", ["object", "set point", "held (s)", "RMS error (mm)",
                        "true RMS error (mm)", "settled"],
            [[head["object"], reference_text(head["at_mm"], head["radius_mm"],
                                             head["period_s"]),
              head["duration_s"], head["rms_mm"], head["true_rms_mm"],
              "yes" if head["settled"] else "no"]])


def _intro(recording: Recording) -> str:
    return (f"{recording.path.name}: the RMS distance from the set point while holding (or "
            "following), after the object had settled at its start; a run that did not settle "
            "scores the approach too.")


def section(recordings: Sequence[Recording], out: Path) -> Section:
    # no figure: `stewart balance` draws none (its path is in the recording, `replay --view`)
    blocks, figures = run_blocks(recordings, out, lambda r: table(metrics(r)), _intro, "",
                                 lambda recording, path: False, "")
    return Section(REPORT.title, "\n\n".join(blocks), tuple(figures))


REPORT = KindReport(
    kinds=("balance",),
    title="Balance: RMS error from the set point",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    entities=(schema.EVENTS,),
    table=table,
)
