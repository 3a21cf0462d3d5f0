"""Collect pose datasets on the platform: the paper's raster scan and random samples.

A collection is a plan (the joint commands in their order, each with its sample index) run as
one :class:`~stewart_cli.experiments.visits.VisitRunner` of the ``collection`` protocol. Every
sample is added to the dataset as it is measured, and the file is rewritten every
:data:`SAVE_EVERY` samples and however the run ends (done, Ctrl-C, e-stop, fault), so an
interrupted scan loses at most the samples since the last save if the process is killed
outright, and nothing otherwise. Resuming reads the partial file, checks it is the same plan
(kind, seed, calibration, platform) and visits only the samples it lacks. A strut that buckles
during a visit (the twin reports it as a fault) does not end the collection: the plate still
stands somewhere, and that pose is the sample (the paper's raster covers such combinations too).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.runner import run
from stewart_cli.datasets.dataset import DatasetMeta, PoseDataset, write_dataset
from stewart_cli.datasets.sampling import neutral_joints, random_joints, raster_joints
from stewart_cli.errors import ConfigError
from stewart_cli.experiments.protocols import Measurement, Visit, collection
from stewart_cli.experiments.raster import BUCKLED
from stewart_cli.experiments.visits import VisitRunner, VisitsResult, VisitTiming

if TYPE_CHECKING:
    from stewart_cli.config import PlatformConfig
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder

SAVE_EVERY = 50  # samples between rewrites of the dataset file


@dataclass(frozen=True)
class CollectionPlan:
    """What a collection visits, in order, and what its dataset's metadata says."""

    kind: str  # "raster" or "random": the samples' source
    seed: int  # the raster's shuffle, or the random draw
    commands: np.ndarray  # (N, 6) rad
    samples: np.ndarray  # (N,) sample index of each command (a raster combination's rank)

    @property
    def details(self) -> dict[str, Any]:
        return {"kind": self.kind, "seed": self.seed, "planned": len(self.commands)}


def raster_plan(config: PlatformConfig, seed: int = 0, limit: int | None = None
                ) -> CollectionPlan:
    """The paper's raster, shuffled by ``seed``; ``limit``: only its first combinations."""
    commands = raster_joints(config, seed)
    if limit is not None:
        if limit < 1:
            raise ConfigError(f"--limit must be at least 1 (got {limit})")
        commands = commands[:limit]
    return CollectionPlan("raster", seed, commands, np.arange(len(commands)))


def random_plan(config: PlatformConfig, count: int, seed: int = 0) -> CollectionPlan:
    return CollectionPlan("random", seed, random_joints(config, count, seed), np.arange(count))


@dataclass(frozen=True)
class CollectionResult:
    dataset: PoseDataset  # every sample in the file, the resumed ones included
    path: Path
    new_samples: int  # measured by this run
    visits: VisitsResult


class _DatasetFile:
    """The dataset as it grows, saved to its file every SAVE_EVERY samples."""

    def __init__(self, path: Path, meta: DatasetMeta, earlier: PoseDataset | None,
                 payload_kg: float, wear_hours: float):
        self.path, self.meta = path, meta
        self.earlier = earlier
        self.payload_kg, self.wear_hours = payload_kg, wear_hours
        self.rows: list[tuple[int, str, Measurement]] = []

    def add(self, sample: int, source: str, measurement: Measurement) -> None:
        self.rows.append((sample, source, measurement))
        if len(self.rows) % SAVE_EVERY == 0:
            self.save()

    def dataset(self) -> PoseDataset:
        count = len(self.rows)
        measurements = [m for _, _, m in self.rows]
        nan = np.full(6, np.nan)
        new = PoseDataset(
            meta=self.meta,
            commanded=np.array([m.commanded for m in measurements]).reshape(count, 6),
            measured=np.array([m.measured_joints for m in measurements]).reshape(count, 6),
            pose=np.array([nan if m.pose is None else m.pose
                           for m in measurements]).reshape(count, 6),
            pose_std=np.array([m.pose_std for m in measurements]).reshape(count, 6),
            pose_count=np.array([m.pose_count for m in measurements], dtype=np.int64),
            payload_kg=np.full(count, self.payload_kg),
            wear_hours=np.full(count, self.wear_hours),
            time_s=np.array([m.time_s for m in measurements]),
            unix_time_s=np.array([m.unix_time_s for m in measurements]),
            sample=np.array([s for s, _, _ in self.rows], dtype=np.int64),
            source=np.array([source for _, source, _ in self.rows], dtype=str),
        )
        if self.earlier is None:
            return new
        return PoseDataset.concatenate([self.earlier, new], self.meta)

    def save(self) -> None:
        write_dataset(self.path, self.dataset())


def resume_check(plan: CollectionPlan, earlier: PoseDataset, path: Path) -> None:
    """The earlier partial dataset must be this plan's (kind and seed) to be resumed."""
    details = earlier.meta.details
    if (details.get("kind"), details.get("seed")) != (plan.kind, plan.seed):
        raise ConfigError(f"{path}: a {details.get('kind')} collection with seed "
                          f"{details.get('seed')}, not this {plan.kind} one with seed "
                          f"{plan.seed}; resume it with the options it was started with")


def collect(platform: Platform, plan: CollectionPlan, path: Path, meta: DatasetMeta,
            timing: VisitTiming | None = None, earlier: PoseDataset | None = None,
            payload_kg: float = 0.0, wear_hours: float = 0.0,
            recorder: Recorder | None = None,
            progress: Callable[[int, int], None] | None = None) -> CollectionResult:
    """Visit the plan's commands not in ``earlier`` (a partial dataset being resumed) and
    write the dataset to ``path``; ``progress(done, total)`` after each sample."""
    done = set() if earlier is None else set(earlier.sample.tolist())
    todo = np.array([i for i, s in enumerate(plan.samples) if int(s) not in done], dtype=int)
    file = _DatasetFile(path, meta, earlier, payload_kg, wear_hours)
    total = len(plan.samples)
    counter = iter(range(len(done) + 1, total + 1))

    def on_measurement(visit: Visit, measurement: Measurement) -> None:
        file.add(int(plan.samples[todo[len(file.rows)]]), visit.source, measurement)
        if progress is not None:
            progress(next(counter), total)

    controller = VisitRunner(collection(plan.commands[todo], plan.kind),
                             neutral_joints(platform.config), timing or VisitTiming(),
                             on_measurement, tolerate=(BUCKLED,))
    try:
        run(platform, controller, recorder=recorder, tolerate=controller.note_fault)
    finally:
        if file.rows:
            file.save()
    return CollectionResult(file.dataset(), path, len(file.rows), controller.result)
