"""Collect pose datasets on the platform: the paper's raster scan and random samples.

A collection is a plan (the joint commands in their order, each with its sample index) run as
one :class:`~stewart_cli.experiments.visits.VisitRunner` of the ``collection`` protocol. Every
sample is added to the dataset as it is measured, and the file is rewritten every
:data:`SAVE_EVERY` samples and however the run ends (done, Ctrl-C, e-stop, fault), so an
interrupted scan loses at most the samples since the last save if the process is killed
outright, and nothing otherwise. Resuming reads the partial file and takes its settings (plan
seed and size, hold, payload, wear: :func:`resumed_options`), refusing a given option that
differs, so every sample of one file means the same; it then visits only the samples it lacks.
A larger size extends the plan (the raster's order and the random draw are the same whatever the
size, so the file's samples stay a prefix of it). A strut that buckles during a visit (the twin
reports it as a fault) does not end the collection: the plate still stands somewhere, and that
pose is the sample (the paper's raster covers such combinations too).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.runner import run
from stewart_cli.datasets.dataset import (
    DatasetMeta,
    PoseDataset,
    now_iso,
    read_dataset,
    write_dataset,
)
from stewart_cli.datasets.sampling import neutral_joints, random_joints, raster_joints
from stewart_cli.errors import ConfigError, refuse_directory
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
    visits: VisitsResult  # this run's visits only
    goal_misses: int = 0  # samples of the whole file whose servos held off their goal
    worst_miss_deg: float = 0.0  # the largest |measured - commanded| joint in the whole file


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


COMMANDS = {"raster": "stewart scan", "random": "stewart collect"}  # which command makes a kind
SIZE_OPTIONS = {"raster": "--limit", "random": "--random"}  # the option sizing each kind's plan


@dataclass(frozen=True)
class CollectionOptions:
    """What a collection was asked for beside its kind; None: not given, so a new dataset takes
    the default and a resumed one its file's (:func:`resumed_options`). Each of these changes
    what a sample means, so the samples of one file share them all."""

    seed: int | None = None  # the raster's shuffle or the random draw
    size: int | None = None  # samples planned: the raster's --limit, collect's --random
    hold_s: float | None = None
    payload_kg: float | None = None
    wear_hours: float | None = None  # the twin's HSA hours (the global --wear-hours)


def _option_names(kind: str) -> dict[str, tuple[str, str]]:
    """Each :class:`CollectionOptions` field's command-line option and the file's name for it."""
    return {"seed": ("--seed", "seed"), "size": (SIZE_OPTIONS[kind], "planned"),
            "hold_s": ("--hold", "hold_s"), "payload_kg": ("--payload-kg", "payload_kg"),
            "wear_hours": ("the global --wear-hours", "wear_hours")}


def file_options(earlier: PoseDataset, path: Path) -> CollectionOptions:
    """The settings a dataset was collected with, from its metadata and its samples (a file
    whose samples already disagree on payload or wear is refused: it cannot be continued as
    one dataset)."""
    details = earlier.meta.details
    return CollectionOptions(details.get("seed"), details.get("planned"), earlier.meta.hold_s,
                             _one_value(earlier.payload_kg, path, "payload_kg"),
                             _one_value(earlier.wear_hours, path, "wear_hours"))


def _one_value(values: np.ndarray, path: Path, column: str) -> float | None:
    distinct = np.unique(values)
    if len(distinct) > 1:
        raise ConfigError(f"{path}: its samples mix {column} "
                          f"{', '.join(f'{v:g}' for v in distinct)}; it cannot be resumed as one "
                          "dataset: collect a new one (--out)")
    return float(distinct[0]) if len(distinct) else None


def resumed_options(kind: str, given: CollectionOptions, earlier: PoseDataset, path: Path
                    ) -> CollectionOptions:
    """The options a resume of ``earlier`` runs with: the file's, where ``given`` has None.
    A given option that differs from the file's is refused (its samples would mean something
    else than the file's); the size may differ, as long as it keeps every sample the file holds
    (a larger one extends the plan)."""
    file_kind = earlier.meta.details.get("kind")
    if file_kind != kind:
        command = COMMANDS.get(str(file_kind), "the command that wrote it")
        raise ConfigError(f"{path} is a {file_kind} dataset, not a {kind} one; resume it with "
                          f"{command} --resume {path}")
    file = file_options(earlier, path)
    names = _option_names(kind)
    for name in ("seed", "hold_s", "payload_kg", "wear_hours"):
        value, theirs = getattr(given, name), getattr(file, name)
        if value is not None and theirs is not None and not math.isclose(value, theirs,
                                                                          abs_tol=1e-9):
            option, column = names[name]
            raise ConfigError(f"{option} {_text(value)} differs from {path.name}'s {column} "
                              f"{_text(theirs)}; resume with {option.split()[-1]} "
                              f"{_text(theirs)}, or without it (a resume takes the file's)")
    held = int(earlier.sample.max()) + 1 if len(earlier) else 0
    if given.size is not None and given.size < held:
        option = names["size"][0]
        raise ConfigError(f"{option} {given.size} is fewer than the {held} samples {path.name} "
                          f"holds; give at least {option} {held}, or leave it out (its planned "
                          f"{file.size})")
    return CollectionOptions(**{name: getattr(file, name) if getattr(given, name) is None
                                else getattr(given, name) for name in names})


def _text(value: float) -> str:
    """A setting as the command line writes it: a seed whole, 1.0 s as 1."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def check_plan(plan: CollectionPlan, earlier: PoseDataset, path: Path) -> None:
    """The samples of ``earlier`` are the plan's: each sample's command is the one the plan has
    under its index (so a resume only adds samples of the same raster or random draw)."""
    if len(earlier) and (int(earlier.sample.max()) >= len(plan.samples) or not np.allclose(
            earlier.commanded, plan.commands[earlier.sample], rtol=0.0, atol=1e-9)):
        raise ConfigError(f"{path}: its samples' commands are not those of this {plan.kind} "
                          f"plan (seed {plan.seed}, {len(plan.samples)} samples); collect a new "
                          "dataset (--out)")


def dataset_meta(plan: CollectionPlan, timing: VisitTiming, payload_kg: float,
                 wear_hours: float, earlier: DatasetMeta | None = None, **new: Any
                 ) -> DatasetMeta:
    """The metadata of a dataset of ``plan``: its details name the plan (kind, seed, planned)
    and the settings its samples share, so the file says what it holds. A resumed file's
    (``earlier``) keeps its identity and creation and takes the plan as it now is (a larger
    size extends it); a new one is made of ``new`` (calibration hash, platform, producer)."""
    details = {**plan.details, "payload_kg": payload_kg, "wear_hours": wear_hours}
    if earlier is not None:
        return earlier.model_copy(update={"hold_s": timing.hold_s,
                                          "details": {**earlier.details, **details}})
    return DatasetMeta(created=now_iso(), hold_s=timing.hold_s,
                       settle_window_s=timing.window_s, details=details, **new)


def refuse_existing(path: Path) -> None:
    """A new dataset never replaces a file silently: ConfigError when ``path`` exists, saying
    what it holds and how to continue or replace it."""
    refuse_directory(path, "a pose dataset (a .parquet file)")
    if not path.exists():
        return
    try:
        held = f"{len(read_dataset(path))} samples"
    except ConfigError:
        raise ConfigError(f"{path} exists and is not a readable pose dataset; pass --force to "
                          "replace it, or another --out") from None
    raise ConfigError(f"{path} exists ({held}); pass --resume {path} to continue it, or --force "
                      "to replace it")


@contextmanager
def carrying(platform: Platform, payload_kg: float | None, wear_hours: float | None
             ) -> Iterator[tuple[float, float]]:
    """The payload and wear the samples are taken with, for the collection: on the twin its
    own, set to ``payload_kg`` and ``wear_hours`` when given and restored afterwards (the twin
    of `stewart shell` outlives the command); on hardware ``payload_kg`` as the operator states
    it (0 when None) and no wear (real struts' hours are not tracked)."""
    if not (hasattr(platform, "payload_kg") and hasattr(platform, "wear_hours")):
        yield payload_kg or 0.0, 0.0
        return
    twin: Any = platform
    before = twin.payload_kg, twin.wear_hours
    try:
        if payload_kg is not None:
            twin.payload_kg = payload_kg
        if wear_hours is not None:
            twin.wear_hours = wear_hours
        yield twin.payload_kg, twin.wear_hours
    finally:
        twin.payload_kg, twin.wear_hours = before


def goal_misses(dataset: PoseDataset, tolerance: float) -> tuple[int, float]:
    """Samples whose servos held a joint farther than ``tolerance`` (rad) from its command, and
    the largest such distance (deg): over the whole file, resumed samples included."""
    if not len(dataset):
        return 0, 0.0
    misses = np.abs(dataset.measured - dataset.commanded).max(axis=1)
    return int((misses > tolerance).sum()), math.degrees(float(misses.max()))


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
    dataset = file.dataset()
    return CollectionResult(dataset, path, len(file.rows), controller.result,
                            *goal_misses(dataset, platform.config.goal_tolerance))


def saved_so_far(path: Path, planned: int) -> str:
    """What a collection that ended early left in its file, in words (``x.parquet holds 70 of
    2000 planned samples``): read back, so it is what a resume will find."""
    try:
        held = len(read_dataset(path))
    except ConfigError as exc:
        return f"{path} cannot be read back: {exc}"
    return f"{path} holds {held} of {planned} planned samples"
