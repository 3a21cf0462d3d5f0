"""move, home and demo: moves to poses, each judged by the camera's reached pose against the
target (the rigid IK's error, the paper's accuracy table).

A move's result (``MoveResult.summary()``) holds the target, the reached pose and the error per
axis in mm and degrees; a demo's holds one per part. A closed-loop move (``move --closed-loop``,
kind move too) holds its ``ClosedLoopResult.summary()`` one level deeper, under the runner's
visit counts: its last measured iteration is its move (target, reached, error), and its
headline is its own (the final error, the corrections, converged or not). A run cut short
before its result was written still has the finished parts' results in its events, so the
metrics and the report use those; the headline (read from meta/result alone, for `stewart
runs`) has none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stewart_cli.geometry import POSE_FIELDS_MM_DEG, pose_text
from stewart_cli.recording import Recording, schema
from stewart_cli.reports import markdown
from stewart_cli.reports.plots import joint_tracking, new_figure
from stewart_cli.reports.registry import Headline, KindReport, Section
from stewart_cli.wording import plural

POSITION = POSE_FIELDS_MM_DEG[:3]
ROTATION = POSE_FIELDS_MM_DEG[3:]
ERROR_FIGURE = "moves_error.png"


def closed_loop_of(result: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """A closed-loop move's summary (target, iterations, final error, converged), or None for
    any other run: the runner wraps it in its visit counts, one level below a move's."""
    summary = result.get("result") if result else None
    loop = summary.get("result") if isinstance(summary, dict) else None
    return loop if isinstance(loop, dict) and "iterations" in loop and "target" in loop else None


def _loop_move(loop: Mapping[str, Any]) -> dict[str, Any]:
    """The closed loop as one move: its target and its last measured iteration (the pose it
    ended at and the error it reports), so the moves table and section list it like a move."""
    seen = [i for i in loop.get("iterations") or [] if isinstance(i, dict) and i.get("error")]
    last = seen[-1] if seen else {}
    return {"target": loop["target"], "reached": last.get("reached"),
            "error": last.get("error"), "duration_s": None, "failure": None}


def moves_of(result: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The move summaries in a meta/result: one for move/home (and a closed-loop move), every
    part's for a demo."""
    loop = closed_loop_of(result)
    if loop is not None:
        return [_loop_move(loop)]
    if not result or not isinstance(result.get("result"), dict):
        return []
    summary = result["result"]
    parts = summary.get("parts") if "parts" in summary else [summary]
    return [part for part in parts or [] if isinstance(part, dict) and "target" in part]


def moves_in(recording: Recording) -> list[dict[str, Any]]:
    """The recording's moves: from its result, else from the parts its events say finished."""
    moves = moves_of(recording.result)
    if moves or recording.result is not None:
        return moves
    if recording.meta.get("kind") != "demo":
        return []
    return [event.data["result"] for event in recording.events()
            if event.data.get("event") == "part_done" and isinstance(event.data.get("result"),
                                                                       dict)]


def _worst(moves: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> float | None:
    errors = [abs(float(move["error"][axis])) for move in moves if move.get("error")
              for axis in axes if move["error"].get(axis) is not None]
    return max(errors) if errors else None


def planned(result: Mapping[str, Any] | None) -> int | None:
    """Moves the run planned: a demo's sequence total (written even when an e-stop ended it
    early), 1 for a move or home; None when the run was cut short before its result."""
    summary = result.get("result") if result else None
    if not isinstance(summary, dict):
        return None
    if "parts" not in summary:
        return 1
    total = summary.get("total")
    return total if isinstance(total, int) else None


def figures_of(moves: Sequence[Mapping[str, Any]], result: Mapping[str, Any] | None
               ) -> Headline | None:
    """The headline of a run's moves, the one both `stewart runs` (:func:`headline`, from the
    result alone) and `stewart replay` or `report` (:func:`metrics`) show: moves done of moves
    planned, and the worst errors of those measured."""
    if not moves:
        return None
    measured = [move for move in moves if move.get("error")]
    return {"moves": len(moves), "total": planned(result),
            "measured": len(measured),
            "failed": sum(1 for move in moves if move.get("failure")),
            "max_pos_error_mm": _worst(measured, POSITION),
            "max_rot_error_deg": _worst(measured, ROTATION)}


def loop_figures(loop: Mapping[str, Any]) -> Headline:
    """A closed-loop move's headline: where it aimed, its final worst errors, the corrections
    it made and whether it ended within the tolerance (and why it stopped)."""
    move = _loop_move(loop)
    measured = [move] if move["error"] else []
    return {"closed_loop": True, "target": loop["target"],
            "max_pos_error_mm": _worst(measured, POSITION),
            "max_rot_error_deg": _worst(measured, ROTATION),
            "corrections": max(len(loop.get("iterations") or []) - 1, 0),
            "converged": bool(loop.get("converged")), "stopped": loop.get("stopped")}


def _figures(result: Mapping[str, Any] | None, moves: Sequence[Mapping[str, Any]]
             ) -> Headline | None:
    """The run's headline, whichever it is: a closed loop's, else its moves'."""
    loop = closed_loop_of(result)
    return loop_figures(loop) if loop is not None else figures_of(moves, result)


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    return _figures(result, moves_of(result))


def _describe_loop(figures: Headline) -> str:
    if figures["max_pos_error_mm"] is None:
        error = "final error not measured"
    else:
        error = f"final error {_largest_axis(figures)}"
    verdict = ("converged" if figures["converged"]
               else f"not converged (stopped: {figures['stopped']})")
    return (f"closed loop to {pose_text(figures['target'])}: {error}, "
            f"{plural(figures['corrections'], 'correction')}, {verdict}")


def _largest_axis(figures: Headline) -> str:
    """The error figures as what they are: the largest of the three position axes and of the
    three rotation axes ("pos err 4.78 mm" read as the distance, which was 6.4)."""
    return (f"{figures['max_pos_error_mm']:.2f} mm / {figures['max_rot_error_deg']:.2f} deg "
            "(largest axis)")


def describe(figures: Headline) -> str:
    if figures.get("closed_loop"):
        return _describe_loop(figures)
    if figures["max_pos_error_mm"] is None:
        text = "error not measured"
    else:
        worst = "" if figures["moves"] == 1 else "worst "
        text = f"{worst}error {_largest_axis(figures)}"
    if figures["total"] is None:
        text += f" ({figures['moves']} moves done; the run was cut short)"
    elif figures["total"] != 1:
        text += f" ({figures['moves']}/{figures['total']} moves)"
    if figures["failed"]:
        text += f", {figures['failed']} failed"
    return text


def metrics(recording: Recording) -> dict[str, Any]:
    moves = moves_in(recording)
    return {"headline": _figures(recording.result, moves),
            "moves": [_row(move) for move in moves]}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    """Every move: where it aimed, and its worst position and rotation error."""
    rows = []
    for number, move in enumerate(figures["moves"], start=1):
        target = list((move["target"] or {}).values())
        error = move["error"] or {}
        rows.append([number, ", ".join(f"{v:.1f}" for v in target[:3]),
                     ", ".join(f"{v:.1f}" for v in target[3:]),
                     _worst([move], POSITION) if error else markdown.NOT_MEASURED,
                     _worst([move], ROTATION) if error else markdown.NOT_MEASURED,
                     move["failure"] or ""])
    if not rows:
        return None
    return ("moves", ["move", "x, y, z (mm)", "roll, pitch, yaw (deg)", "max pos err (mm)",
                      "max rot err (deg)", "failure"], rows)


def _row(move: Mapping[str, Any]) -> dict[str, Any]:
    return {"target": move.get("target"), "reached": move.get("reached"),
            "error": move.get("error"), "duration_s": move.get("duration_s"),
            "failure": move.get("failure")}


def section(recordings: Sequence[Recording], out: Path) -> Section:
    rows, measured, figures, blocks = [], [], [], []
    for recording in recordings:
        run = recording.path.name
        for number, move in enumerate(moves_in(recording), start=1):
            target = move.get("target") or {}
            reached = move.get("reached") or {}
            error = move.get("error") or {}
            rows.append([run, number, *(target.get(a) for a in POSE_FIELDS_MM_DEG),
                         *(reached.get(a) for a in POSE_FIELDS_MM_DEG),
                         *(error.get(a) for a in POSE_FIELDS_MM_DEG),
                         move.get("failure") or ""])
            if error:
                measured.append((f"{recording.path.stem} #{number}", error))
    units = [f"{axis.rsplit('_', 1)[0]} ({axis.rsplit('_', 1)[1]})" for axis in POSE_FIELDS_MM_DEG]
    columns = (["run", "move"] + [f"commanded {u}" for u in units]
               + [f"reached {u}" for u in units] + [f"error {u}" for u in units] + ["failure"])
    if rows:
        blocks.append("Every move: the pose commanded through the IK model, the pose the camera "
                      "measured at the end of the settle, and their difference (reached - "
                      "commanded).\n\n" + markdown.table(columns, rows))
    if not rows:
        blocks.append(f"Moves: none finished in what {_names(recordings)} "
                      f"{'holds' if len(recordings) == 1 else 'hold'}, so no error to give.")
    elif measured:
        blocks.append(_error_table(measured))
        _error_figure([label for label, _ in measured], [e for _, e in measured],
                      out / ERROR_FIGURE)
        figures.append(out / ERROR_FIGURE)
        blocks.append(markdown.figure(ERROR_FIGURE, "Error per axis of every measured move "
                                      "(reached - commanded)"))
    else:
        blocks.append(f"Errors: {markdown.NOT_MEASURED} ({_why_unmeasured(recordings)}).")
    for recording in recordings:
        name = f"{recording.path.stem}_joints.png"
        if joint_tracking(recording, out / name, recording.path.stem):
            figures.append(out / name)
            blocks.append(markdown.figure(name, f"{recording.path.name}: joints commanded and "
                                          "measured"))
    return Section(REPORT.title, "\n\n".join(blocks), tuple(figures))


def _why_unmeasured(recordings: Sequence[Recording]) -> str:
    """Why no move has a reached pose: a hardware run without ``--camera`` had no camera to see
    the plate with, else the camera did not see it."""
    blind = [r for r in recordings
             if r.meta.get("backend") == "hardware" and not r.meta.get("camera")]
    if len(blind) == len(recordings):
        return (f"the run{'' if len(recordings) == 1 else 's'} had no camera; "
                "`stewart --camera SOURCE` gives one")
    return "the camera did not see the plate"


def _names(recordings: Sequence[Recording]) -> str:
    return ", ".join(recording.path.name for recording in recordings)


def _error_table(measured: Sequence[tuple[str, Mapping[str, float]]]) -> str:
    rows = []
    for axis in POSE_FIELDS_MM_DEG:
        values = np.array([abs(float(e[axis])) for _, e in measured if e.get(axis) is not None])
        rows.append([axis, float(values.mean()), float(np.sqrt(np.mean(values ** 2))),
                     float(values.max())])
    return (f"Error per axis over {len(measured)} measured moves (mm and degrees):\n\n"
            + markdown.table(["axis", "mean abs error", "RMS error", "max abs error"], rows))


def _error_figure(labels: Sequence[str], errors: Sequence[Mapping[str, float]],
                  path: Path) -> None:
    figure = new_figure(9.0, 5.0)
    panels = figure.subplots(2, 3, sharex=True)
    x = np.arange(len(labels))
    for panel, axis in zip(panels.flat, POSE_FIELDS_MM_DEG, strict=True):
        values = [float(e.get(axis) or 0.0) for e in errors]
        panel.bar(x, values, color="C0" if axis in POSITION else "C1")
        panel.axhline(0.0, color="0.3", lw=0.8)
        name, unit = axis.rsplit("_", 1)
        panel.set_title(f"{name} error ({unit})")
        panel.grid(True, axis="y", alpha=0.3)
    for panel in panels[1]:
        panel.set_xticks(x, labels, rotation=90, fontsize="x-small")
    figure.savefig(path, format="png", dpi=110)


REPORT = KindReport(
    kinds=("move", "home", "demo"),
    title="Moves: commanded against reached",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    entities=(schema.JOINTS_COMMANDED_DEG, *schema.JOINT_STATES, schema.EVENTS),
    table=table,
)
