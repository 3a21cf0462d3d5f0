"""replay: a recording's joint commands sent again (`stewart replay RUN --execute`), judged by
how far the new measured joints and plate pose are from the recorded ones. A hardware run
replayed on the twin shows, per joint and per axis, where the twin is wrong.

The replay's result is the controller's summary (``ReplayResult.summary()``); after a move to
the recorded start it is the second part of a sequence.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stewart_cli.geometry import POSE_FIELDS_MM_DEG
from stewart_cli.recording import Recording, schema
from stewart_cli.reports import markdown
from stewart_cli.reports.registry import Headline, KindReport, Section

JOINTS = schema.JOINT_NAMES


def replay_of(result: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The replay's summary in a meta/result (alone, or the part after the approach move)."""
    summary = result.get("result") if result else None
    if not isinstance(summary, dict):
        return None
    parts = summary.get("parts", [summary])
    return next((p for p in parts if isinstance(p, dict) and "of" in p), None)


def _largest(values: Mapping[str, float | None] | None, keys: Sequence[str]) -> float | None:
    found = [abs(values[k]) for k in keys if values and values.get(k) is not None]
    return max(found) if found else None


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    replay = replay_of(result)
    if replay is None:
        return None
    joints = replay.get("joints") or {}
    pose = replay.get("pose") or {}
    return {"of": replay["of"], "speed": replay.get("speed"),
            "max_joint_diff_deg": _largest(joints.get("max_deg"), JOINTS),
            "max_pos_diff_mm": _largest(pose.get("max"), POSE_FIELDS_MM_DEG[:3]),
            "max_rot_diff_deg": _largest(pose.get("max"), POSE_FIELDS_MM_DEG[3:])}


def describe(figures: Headline) -> str:
    text = f"of {figures['of']}"
    if figures["max_joint_diff_deg"] is not None:
        text += f": joints within {figures['max_joint_diff_deg']:.3f} deg"
    if figures["max_pos_diff_mm"] is not None:
        text += (f", pose within {figures['max_pos_diff_mm']:.2f} mm, "
                 f"{figures['max_rot_diff_deg']:.2f} deg")
    return text


def metrics(recording: Recording) -> dict[str, Any]:
    return {"headline": headline(recording.meta, recording.result),
            "replay": replay_of(recording.result)}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    """The new measured joints and plate pose minus the recorded ones, as the replay printed
    them (the joints in deg, then the pose's axes in the unit each name says)."""
    replay = figures.get("replay") or {}
    joints, pose = replay.get("joints"), replay.get("pose")
    rows = [[f"{j}_deg", joints["rms_deg"][j], joints["max_deg"][j]] for j in JOINTS
            ] if joints else []
    rows += [[a, pose["rms"][a], pose["max"][a]] for a in POSE_FIELDS_MM_DEG] if pose else []
    if not rows:
        return None
    measured = "joints and plate pose" if joints and pose else "joints" if joints else "plate pose"
    return (f"measured {measured}, replayed - recorded",
            ["joint or axis", "RMS diff (deg|mm)", "max diff (deg|mm)"], rows)


def section(recordings: Sequence[Recording], out: Path) -> Section:
    blocks = ["Each replay sent a recording's joint commands again at their recorded ticks; "
              "the tables give the new measured values minus the recorded ones (RMS and "
              "largest magnitude over the recorded samples)."]
    for recording in recordings:
        replay = replay_of(recording.result)
        backend = recording.meta.get("backend")
        if replay is None:
            blocks.append(f"**{recording.path.name}**: no result (the replay was cut short).")
            continue
        note = recording.meta.get("note")
        blocks.append(f"**{recording.path.name}**: replay of {replay['of']} on the {backend} "
                      f"backend at speed {replay['speed']:g} ({replay['sent']} of "
                      f"{replay['commands']} commands sent)."
                      + (f" Note: {note}." if isinstance(note, str) and note else ""))
        joints = replay.get("joints")
        if joints:
            blocks.append(markdown.table(
                ["joint", "RMS diff (deg)", "max diff (deg)"],
                [[j, joints["rms_deg"][j], joints["max_deg"][j]] for j in JOINTS], 4))
        pose = replay.get("pose")
        if pose:
            blocks.append(markdown.table(
                ["axis", "RMS diff (mm or deg)", "max diff (mm or deg)"],
                [[a, pose["rms"][a], pose["max"][a]] for a in POSE_FIELDS_MM_DEG], 3))
        else:
            blocks.append(f"Plate pose: {markdown.NOT_MEASURED} in one of the two runs.")
    return Section(REPORT.title, "\n\n".join(blocks))


REPORT = KindReport(
    kinds=("replay",),
    title="Replays: recorded against replayed",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    table=table,
)
