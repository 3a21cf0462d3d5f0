"""collect (`stewart collect`): random samples of the control space into a pose dataset; and
what every collection kind shares with the scan (:mod:`.workspace`): its headline and where the
run's samples sit in its dataset.

A collection's recording names its dataset and, since runs record it, the samples planned
(``planned``), those the file held when the run began (``samples_before``: 0 for a new file,
more for a ``--resume``) and the run a resume continued (``resumes``, when that run was recorded
in the same runs folder); the run's own samples follow in the file. So an interrupted run and
the run that resumed it read as two parts of one dataset (1-99 and 100-400 of 400), not as the
same 400 samples twice. Recordings made before say none of it: they are described by their own
visits alone. A run killed outright (no result) is counted from the ``sample`` events its
recording holds (:func:`recorded_samples`), which the scan's report also falls back on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.errors import ConfigError
from stewart_cli.recording import Recording, schema
from stewart_cli.reports.parts import headline_blocks
from stewart_cli.reports.registry import Headline, KindReport, Section

if TYPE_CHECKING:
    from stewart_cli.datasets.dataset import PoseDataset

JOINTS_ATOL_DEG = 1e-3  # a sample event's joints are rounded to 0.1 mdeg
FROM_DISPLAY = np.array([1e-3] * 3 + [math.pi / 180.0] * 3)  # a sample event's mm, deg -> SI


@dataclass(frozen=True)
class RecordedSamples:
    """A collection run's own samples as its recording's ``sample`` events hold them (one per
    visit, in order, rounded to 0.1 um and 0.1 mdeg): all that is left of them when the run was
    killed before its result, and before its dataset file was saved."""

    joints_deg: np.ndarray  # (N, 6) the commanded joints
    poses: np.ndarray  # (N, 6) SI; NaN rows where the camera did not see the plate
    goal_misses: int  # samples that held a joint off its goal

    @property
    def seen(self) -> np.ndarray:
        """(N,) bool: the samples the camera saw."""
        return ~np.isnan(self.poses).any(axis=1)


def recorded_samples(recording: Recording) -> RecordedSamples:
    """The run's ``sample`` events as :class:`RecordedSamples`."""
    events = [event.data for event in recording.events()
              if event.data.get("event") == "sample" and event.data.get("joints_deg")]
    nan = [math.nan] * 6
    poses = np.array([event.get("pose_mm_deg") or nan for event in events],
                     dtype=float).reshape(-1, 6) * FROM_DISPLAY
    return RecordedSamples(
        joints_deg=np.array([event["joints_deg"] for event in events],
                            dtype=float).reshape(-1, 6),
        poses=poses, goal_misses=sum(bool(event.get("goal_miss")) for event in events))


def _figures(meta: Mapping[str, Any], visits: Any, seen: Any, goal_misses: Any) -> Headline:
    return {"visits": visits, "planned": meta.get("planned"),
            "samples_before": meta.get("samples_before"), "resumes": meta.get("resumes"),
            "seen": seen, "goal_misses": goal_misses, "dataset": meta.get("dataset")}


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    """A collection's figures (scan and collect alike): this run's visits, seen and off their
    goals, and its place in the dataset; None for a run cut short before its result."""
    visits = (result or {}).get("result")
    if not isinstance(visits, dict) or "visits" not in visits:
        return None
    return _figures(meta, visits["visits"], visits.get("seen"), visits.get("goal_misses"))


def recorded_headline(recording: Recording) -> Headline:
    """The same figures for a run cut short before its result (killed outright), counted from
    the samples its recording holds (:func:`recorded_samples`)."""
    samples = recorded_samples(recording)
    return _figures(recording.meta, len(samples.joints_deg), int(samples.seen.sum()),
                    samples.goal_misses)


def span(figures: Mapping[str, Any]) -> str:
    """Which samples of the dataset the run measured, of how many planned, and the run it
    resumed: ``59-200 of 200 planned, resuming <run>``; '' when the recording does not say."""
    before = figures.get("samples_before")
    if before is None:
        return ""
    visits = figures["visits"]
    text = f"{before + 1}-{before + visits}" if visits else "none"
    if figures.get("planned") is not None:
        text += f" of {figures['planned']} planned"
    if before:
        text += f", resuming {figures.get('resumes') or f'a dataset of {before} samples'}"
    return text


def describe_collection(figures: Headline, noun: str) -> str:
    """The headline in words: ``142 raster poses (59-200 of 200 planned, resuming <run>), 142
    seen, 56 off their goals, into <dataset>``."""
    text = f"{figures['visits']} {noun}"
    if where := span(figures):
        text += f" ({where})"
    if figures["seen"] is not None:
        text += f", {figures['seen']} seen"
    if figures["goal_misses"]:
        text += f", {figures['goal_misses']} off their goals"
    if figures["dataset"]:
        text += f", into {figures['dataset']}"
    return text


def describe(figures: Headline) -> str:
    return describe_collection(figures, "random samples")


def samples_when_ended(recording: Recording) -> PoseDataset | None:
    """The run's dataset as the run left it: the samples it held when the run began and the
    run's own, which follow them in the file (a later resume appends after). Checked against
    the run's ``sample`` events (the same commanded joints, in order); None when the recording
    does not say where its samples sit (made before runs recorded it), or the file is gone,
    unreadable or no longer holds them (replaced with --force)."""
    from stewart_cli.datasets.dataset import read_dataset

    before, dataset = recording.meta.get("samples_before"), recording.meta.get("dataset")
    if not isinstance(before, int) or not dataset or not Path(dataset).is_file():
        return None
    try:
        data = read_dataset(Path(dataset))
    except ConfigError:
        return None
    own = recorded_samples(recording).joints_deg
    # The result's count: a Ctrl-C can land after a sample went into the file and before
    # its event was recorded, so the events may lack the last one.
    figures = headline(recording.meta, recording.result)
    end = before + (figures["visits"] if figures is not None else len(own))
    own = own[:end - before]
    if len(data) < end or not np.allclose(np.degrees(data.commanded[before:before + len(own)]),
                                          own, rtol=0.0, atol=JOINTS_ATOL_DEG):
        return None
    return data.select(np.arange(end))


def metrics(recording: Recording) -> dict[str, Any]:
    return {"headline": headline(recording.meta, recording.result)}


def section(recordings: Sequence[Recording], out: Path) -> Section:
    blocks = headline_blocks(
        recordings, headline,
        lambda recording, figures: [recording.path.name, figures["visits"],
                                    span(figures) or None, figures["seen"],
                                    figures["goal_misses"], figures["dataset"]],
        "Random samples of the control space (each random joint combination held, then "
        "sampled by the camera), per run: the samples it measured, which of its dataset's they "
        "are (of those planned; a resume continues a dataset), how many the camera saw, and how "
        "many held a joint off its goal.",
        ["run", "samples", "of the dataset", "seen", "off their goals", "dataset"],
        recorded=recorded_headline)
    return Section(REPORT.title, "\n\n".join(blocks))


REPORT = KindReport(
    kinds=("collect",),
    title="Collected samples",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    entities=(schema.EVENTS,),
)
