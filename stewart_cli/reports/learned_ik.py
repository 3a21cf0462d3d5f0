"""ik_eval: the paper's IK model comparison (`stewart ik eval`), reported as its Table "Inverse
Kinematics Model Comparison": per axis, the mean absolute error of the learned (or residual)
model and of the rigid approximation on the same held-out targets, and the improvement, beside
the paper's values; and a bar figure of the two models' errors per axis.

Everything is in the run's result (``EvaluationResult.summary()``, inside the visit loop's
summary), so the headline, the metrics and the section read the documents alone.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stewart_cli.geometry import POSE_FIELDS_MM_DEG
from stewart_cli.recording import Recording
from stewart_cli.reports import markdown
from stewart_cli.reports.plots import new_figure
from stewart_cli.reports.registry import Headline, KindReport, Section
from stewart_cli.wording import plural

AXES = tuple(field.rsplit("_", 1)[0] for field in POSE_FIELDS_MM_DEG)
# The paper's Table "Inverse Kinematics Model Comparison" (100 targets), mm and degrees:
# axis -> (learned, rigid, improvement %).
PAPER = {"x_mm": (4.0, 13.0, 72.0), "y_mm": (3.0, 15.0, 78.0), "z_mm": (5.0, 17.0, 69.0),
         "roll_deg": (0.69, 3.58, 80.0), "pitch_deg": (1.37, 2.86, 52.0),
         "yaw_deg": (1.37, 2.55, 46.0)}


def evaluation_of(result: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The evaluation's summary in a meta/result (the visit loop's ``result``), or None (the
    run was cut short before its last target)."""
    visits = (result or {}).get("result")
    evaluation = visits.get("result") if isinstance(visits, dict) else None
    if not isinstance(evaluation, dict) or "learned" not in evaluation:
        return None
    return evaluation


def _mean(errors: Mapping[str, float], fields: Sequence[str]) -> float:
    return float(np.mean([errors[f] for f in fields]))


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    evaluation = evaluation_of(result)
    if evaluation is None:
        return None
    learned, rigid = evaluation["learned"], evaluation["rigid"]
    position, rotation = POSE_FIELDS_MM_DEG[:3], POSE_FIELDS_MM_DEG[3:]
    return {"model": evaluation.get("model"), "poses": evaluation["poses"],
            "model_mm": _mean(learned, position), "model_deg": _mean(learned, rotation),
            "rigid_mm": _mean(rigid, position), "rigid_deg": _mean(rigid, rotation)}


def describe(figures: Headline) -> str:
    return (f"{figures['model']} {figures['model_mm']:.2f} mm / {figures['model_deg']:.2f} deg "
            f"vs rigid {figures['rigid_mm']:.2f} mm / {figures['rigid_deg']:.2f} deg mean "
            f"|error| on {figures['poses']} poses")


def metrics(recording: Recording) -> dict[str, Any]:
    return {"headline": headline(recording.meta, recording.result),
            "evaluation": evaluation_of(recording.result)}


def _rows(evaluation: Mapping[str, Any]) -> tuple[list[str], list[list[Any]]]:
    model = evaluation.get("model") or "learned"
    columns = ["axis", f"{model} model", "rigid approximation", "improvement (%)",
               "paper learned", "paper rigid", "paper improvement (%)", "units"]
    improvement = evaluation.get("improvement_pct") or {}
    rows = []
    for field, axis in zip(POSE_FIELDS_MM_DEG, AXES, strict=True):
        paper = PAPER[field]
        rows.append([axis, evaluation["learned"][field], evaluation["rigid"][field],
                     improvement.get(axis), *paper, field.rsplit("_", 1)[1]])
    return columns, rows


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    evaluation = figures.get("evaluation")
    if evaluation is None:
        return None
    return (f"IK model comparison: mean |error| on {evaluation['poses']} targets",
            *_rows(evaluation))


def section(recordings: Sequence[Recording], out: Path) -> Section:
    blocks = ["Targets the platform reached from random joint commands (held out from the "
              "training data), each commanded through the model under test and through the "
              "rigid approximation; the mean absolute error per axis of the reached poses "
              "(mm and degrees) and the improvement 100 (rigid - model) / rigid, beside the "
              "paper's Table \"Inverse Kinematics Model Comparison\" (100 targets)."]
    figures = []
    for recording in recordings:
        name = recording.path.name
        evaluation = evaluation_of(recording.result)
        if evaluation is None:
            blocks.append(f"**{name}**: no result (the evaluation was cut short).")
            continue
        blocks.append(f"**{name}**: {evaluation['poses']} targets on the "
                      f"{recording.meta.get('backend')} backend{_model_named(recording.meta)}"
                      + f" ({plural(evaluation.get('refused', 0), 'target')} refused by the "
                      f"model and drawn again, {evaluation.get('unseen', 0)} not seen).")
        columns, rows = _rows(evaluation)
        blocks.append(markdown.table(columns, rows, 2))
        figure = f"{recording.path.stem}_ik_error.png"
        _error_figure(evaluation, out / figure, recording.path.stem)
        figures.append(out / figure)
        blocks.append(markdown.figure(figure, f"{name}: mean |error| per axis, "
                                      f"{evaluation.get('model')} model against rigid"))
    return Section(REPORT.title, "\n\n".join(blocks), tuple(figures))


def _model_named(meta: Mapping[str, Any]) -> str:
    """", model FILE (sha256 ...)": the model evaluated, by its bytes' hash as well as its
    path, which ik train may since have filled with another model; a recording made before
    the hash was kept names the file alone (its ``model``)."""
    model = meta.get("ik_model")
    if isinstance(model, dict) and model.get("file"):
        return f", model {model['file']} with SHA-256 {str(model.get('sha256'))[:16]}"
    return f", model {meta['model']}" if meta.get("model") else ""


def _error_figure(evaluation: Mapping[str, Any], path: Path, title: str) -> None:
    figure = new_figure(9.0, 3.8)
    panels = figure.subplots(1, 2)
    width = 0.38
    for panel, fields, unit in ((panels[0], POSE_FIELDS_MM_DEG[:3], "mm"),
                                (panels[1], POSE_FIELDS_MM_DEG[3:], "deg")):
        x = np.arange(len(fields))
        panel.bar(x - width / 2, [evaluation["learned"][f] for f in fields], width,
                  label=str(evaluation.get("model")), color="C4")
        panel.bar(x + width / 2, [evaluation["rigid"][f] for f in fields], width,
                  label="rigid", color="C2")
        panel.set_xticks(x, [f.rsplit("_", 1)[0] for f in fields])
        panel.set_ylabel(f"mean |error| ({unit})")
        panel.grid(True, axis="y", alpha=0.3)
        panel.legend(fontsize="small")
    figure.suptitle(f"{title}: {evaluation['poses']} targets")
    figure.savefig(path, format="png", dpi=110)


REPORT = KindReport(
    kinds=("ik_eval",),
    title="Learned IK against rigid",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    table=table,
)
