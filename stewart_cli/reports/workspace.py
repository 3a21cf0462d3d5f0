"""scan: the paper's workspace analysis of a raster scan (`stewart scan`), reported as its
point clouds of the reached poses (position and orientation), the bounds per axis beside the
paper's Table "Workspace Limits", and the correlation between the axes (Table "Workspace
Correlation"), computed by :mod:`stewart_cli.analysis.workspace` as `stewart scan` prints them.

The poses are the scan's dataset (named in ``meta/run`` → ``dataset``) as the run left it, when
that file still holds it: the samples of the runs it resumed and its own, not those a later
resume added (:func:`~stewart_cli.reports.collects.samples_when_ended`); an interrupted scan and
the run that resumed it are then two stages of one dataset, each titled with its own count and
its span of the samples. Otherwise they are the recording's own ``sample`` events (this run's
samples, to 0.1 um and 0.1 mdeg). The headline, from the documents alone, is a collection's
(:mod:`.collects`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stewart_cli.recording import Recording, schema
from stewart_cli.reports import markdown
from stewart_cli.reports.collects import (
    describe_collection,
    headline,
    recorded_samples,
    samples_when_ended,
    span,
)
from stewart_cli.reports.registry import Headline, KindReport, Section

MIN_CLOUD = 5  # poses for a point cloud (its hull needs four that are not coplanar)
MIN_CORRELATION = 3


def describe(figures: Headline) -> str:
    return describe_collection(figures, "raster poses")


def scan_poses(recording: Recording) -> tuple[np.ndarray, str]:
    """(N, 6) SI poses the camera measured, and where they come from: the dataset as the run
    left it (with the run's span of it when it resumed one), or the recording's events."""
    data = samples_when_ended(recording)
    if data is not None:
        source = f"from dataset {recording.meta['dataset']} as the run left it"
        figures = headline(recording.meta, recording.result)
        if figures is not None and figures["samples_before"]:
            source += f" ({span(figures)})"
        return data.pose[data.seen], source
    samples = recorded_samples(recording)
    return samples.poses[samples.seen], "from the recording's sample events (this run's)"


def metrics(recording: Recording) -> dict[str, Any]:
    from stewart_cli.analysis.workspace import axis_correlation, workspace_bounds

    poses, source = scan_poses(recording)
    return {"headline": headline(recording.meta, recording.result), "poses": len(poses),
            "source": source,
            "workspace_bounds": workspace_bounds(poses) if len(poses) else None,
            "correlation": (axis_correlation(poses) if len(poses) >= MIN_CORRELATION
                            else None)}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    from stewart_cli.analysis.workspace import BOUNDS_COLUMNS, bounds_beside_paper

    bounds = figures.get("workspace_bounds")
    if not bounds:
        return None
    return (f"workspace limits over {figures['poses']} poses, {figures['source']}",
            BOUNDS_COLUMNS, bounds_beside_paper(bounds))


def section(recordings: Sequence[Recording], out: Path) -> Section:
    from stewart_cli.analysis.workspace import (
        BOUNDS_COLUMNS,
        axis_correlation,
        bounds_beside_paper,
        plot_point_clouds,
        workspace_bounds,
    )

    blocks = ["The poses the camera measured at the end of each raster visit: the point clouds "
              "of position and orientation, the range per axis (mm and degrees) beside the "
              "paper's Table \"Workspace Limits\" (its scan of all 4096 combinations on "
              "broken-in struts), and the correlation between the axes (the paper: x with "
              "pitch 0.78, y with roll -0.70, the rest within 0.2)."]
    figures = []
    for recording in recordings:
        poses, source = scan_poses(recording)
        name = recording.path.name
        if not len(poses):
            blocks.append(f"**{name}**: no pose was measured ({markdown.NOT_MEASURED}).")
            continue
        blocks.append(f"**{name}**: {len(poses)} poses, {source}.")
        blocks.append(markdown.table(BOUNDS_COLUMNS, bounds_beside_paper(
            workspace_bounds(poses)), 1))
        if len(poses) >= MIN_CORRELATION:
            correlation = axis_correlation(poses)
            axes = list(correlation)
            blocks.append("Correlation between the axes:\n\n" + markdown.table(
                ["", *axes], [[row, *(correlation[row][col] for col in axes)]
                              for row in axes]))
        if len(poses) >= MIN_CLOUD:
            figure = f"{recording.path.stem}_workspace.png"
            plot_point_clouds(poses, out / figure, title=recording.path.stem)
            figures.append(out / figure)
            blocks.append(markdown.figure(figure, f"{name}: the reached positions (mm) and "
                                          "orientations (deg), with their convex hulls"))
        else:
            blocks.append(f"No point clouds for {name}: {len(poses)} poses, fewer than the "
                          f"{MIN_CLOUD} a cloud's hull needs.")
    return Section(REPORT.title, "\n\n".join(blocks), tuple(figures))


REPORT = KindReport(
    kinds=("scan",),
    title="Workspace (raster scan)",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    entities=(schema.EVENTS,),
    table=table,
)
