"""Pose datasets: joint commands and the plate poses they reached, as Parquet with metadata.

One row per sample: the commanded and the measured joints, the camera's pose (mean over the
settle window, its spread and the number of observations it averages; 0 when the plate was not
seen), payload, wear hours, the calibration hash, the platform clock and wall time, and how the
sample was obtained (``source``). Columns are in the file's units, labelled in their names (mm,
deg), so a notebook reads them as they are; :class:`PoseDataset` holds them in SI.

The file carries its metadata (:class:`DatasetMeta`: schema version, calibration hash, platform,
seed, what wrote it) as JSON under the ``stewart`` key of the Parquet schema. Reading validates
everything: a missing, corrupt or truncated file, a missing column, non-finite values, another
calibration's hash, too few samples are each one-line :class:`ConfigError` naming the file.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from stewart_cli.atomic import replacing
from stewart_cli.config import validate_json_meta
from stewart_cli.errors import ConfigError, refuse_directory, refuse_other_kind, write_failed
from stewart_cli.geometry import POSE_FIELDS_MM_DEG
from stewart_cli.identity import PlatformIdentity, calibration_change, file_hash
from stewart_cli.wording import pass_global

FORMAT = "stewart-pose-dataset"
SCHEMA_VERSION = 1
METADATA_KEY = b"stewart"
SOURCES = ("raster", "random", "twin_static")  # how a sample was obtained
COMMANDED = tuple(f"commanded_j{i}_deg" for i in range(1, 7))
MEASURED = tuple(f"measured_j{i}_deg" for i in range(1, 7))
POSE = POSE_FIELDS_MM_DEG
POSE_STD = tuple(f"{name}_std" for name in POSE_FIELDS_MM_DEG)
TO_FILE_UNITS = np.array([1000.0] * 3 + [180.0 / math.pi] * 3)  # m, rad -> mm, deg


class DatasetMeta(BaseModel):
    """The file-level metadata of a dataset."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: Literal["stewart-pose-dataset"] = FORMAT
    schema_version: Literal[1] = SCHEMA_VERSION
    calibration_hash: str
    backend: str
    seed: int | None = None  # the twin's seed (it draws the struts' scatter); None on hardware
    twin_hash: str | None = None  # the twin's parameters (sim.toml); None on hardware
    created: str  # ISO 8601 time the file was written
    produced_by: str
    hold_s: float | None = None  # how long each command was held before the settle window ended
    settle_window_s: float | None = None  # the window the pose mean and spread are taken over
    details: dict[str, Any] = {}

    @property
    def platform(self) -> PlatformIdentity:
        return PlatformIdentity(self.backend, self.seed, self.twin_hash)


@dataclass(frozen=True)
class PoseDataset:
    """Samples in SI (rad, m); row ``i`` of every array is sample ``i``."""

    meta: DatasetMeta
    commanded: np.ndarray  # (N, 6) rad, the joint goals sent
    measured: np.ndarray  # (N, 6) rad, the joints the servos reported at the end of the hold
    pose: np.ndarray  # (N, 6) m and rad: mean camera pose over the settle window (NaN: not seen)
    pose_std: np.ndarray  # (N, 6) m and rad: its standard deviation over the window
    pose_count: np.ndarray  # (N,) observations averaged (0: the plate was not seen)
    payload_kg: np.ndarray  # (N,)
    wear_hours: np.ndarray  # (N,)
    time_s: np.ndarray  # (N,) platform clock at the end of the settle window
    unix_time_s: np.ndarray  # (N,) wall time then (seconds since 1970, UTC)
    sample: np.ndarray  # (N,) index of the sample in its collection (a raster's combination)
    source: np.ndarray  # (N,) str, one of SOURCES

    def __len__(self) -> int:
        return len(self.commanded)

    @property
    def seen(self) -> np.ndarray:
        """(N,) bool: the camera saw the plate, so the sample has a pose."""
        return self.pose_count > 0

    def select(self, rows: np.ndarray) -> PoseDataset:
        """The samples picked by a boolean mask or index array."""
        arrays = {f.name: getattr(self, f.name)[rows] for f in fields(self) if f.name != "meta"}
        return replace(self, **arrays)

    @classmethod
    def concatenate(cls, parts: Sequence[PoseDataset], meta: DatasetMeta) -> PoseDataset:
        arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])
                  for f in fields(cls) if f.name != "meta"}
        return cls(meta=meta, **arrays)


def now_iso() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


# ---------------------------------------------------------------------------- writing
def write_dataset(path: Path, dataset: PoseDataset) -> None:
    """Write the dataset as Parquet; atomically (a temporary sibling, then a rename), so an
    interrupted write never leaves a half-written file under the final name. Every page
    carries its CRC, so reading catches flipped bytes instead of returning altered values."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns: dict[str, Any] = {
        "sample": pa.array(dataset.sample, pa.int64()),
        "source": pa.array(dataset.source.tolist(), pa.string()).dictionary_encode(),
    }
    columns |= _block(COMMANDED, np.degrees(dataset.commanded))
    columns |= _block(MEASURED, np.degrees(dataset.measured))
    columns |= _block(POSE, dataset.pose * TO_FILE_UNITS)
    columns |= _block(POSE_STD, dataset.pose_std * TO_FILE_UNITS)
    columns["pose_count"] = pa.array(dataset.pose_count, pa.int32())
    columns["payload_kg"] = pa.array(dataset.payload_kg, pa.float64())
    columns["wear_hours"] = pa.array(dataset.wear_hours, pa.float64())
    columns["time_s"] = pa.array(dataset.time_s, pa.float64())
    columns["unix_time_s"] = pa.array(dataset.unix_time_s, pa.float64())
    columns["calibration_hash"] = pa.array(
        [dataset.meta.calibration_hash] * len(dataset), pa.string()).dictionary_encode()
    table = pa.table(columns)
    table = table.replace_schema_metadata({METADATA_KEY: dataset.meta.model_dump_json()})
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path) as tmp:
            pq.write_table(table, tmp, write_page_checksum=True)
    except OSError as exc:
        raise write_failed(path, "the pose dataset", exc) from None


def _block(names: Sequence[str], values: np.ndarray) -> dict[str, Any]:
    import pyarrow as pa

    return {name: pa.array(values[:, i], pa.float64()) for i, name in enumerate(names)}


# ---------------------------------------------------------------------------- reading
def read_dataset(path: Path, calibration_hash: str | None = None) -> PoseDataset:
    """Read and validate one dataset; ``calibration_hash``: the calibration it must belong to."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    refuse_directory(path, "a pose dataset (a .parquet file)")
    if not path.is_file():
        raise ConfigError(f"{path}: dataset not found")
    refuse_other_kind(path, "dataset")
    try:
        # a page without a CRC (a file written before they were) is read unchecked
        table = pq.read_table(path, page_checksum_verification=True)
    except (pa.ArrowException, OSError, ValueError) as exc:
        reason = " ".join(str(exc).split())
        raise ConfigError(f"{path}: not a readable Parquet dataset (corrupt or truncated: "
                          f"{reason})") from None
    meta = _meta(path, table.schema.metadata or {})
    if calibration_hash is not None and meta.calibration_hash != calibration_hash:
        raise ConfigError(
            f"{path}: collected with calibration {meta.calibration_hash}, but the current "
            f"calibration is {calibration_hash} ({calibration_change(calibration_hash)}); "
            "collect it again, or for the folder it was collected with, "
            f"{pass_global('--calibration', 'DIR')}")
    missing = [n for n in (*COMMANDED, *MEASURED, *POSE, *POSE_STD, "sample", "source",
                           "pose_count", "payload_kg", "wear_hours", "time_s", "unix_time_s",
                           "calibration_hash") if n not in table.column_names]
    if missing:
        raise ConfigError(f"{path}: column {missing[0]!r} is missing (not a "
                          f"{FORMAT} of schema {SCHEMA_VERSION})")

    def numbers(names: Sequence[str]) -> np.ndarray:
        try:
            return np.column_stack([table.column(n).to_numpy().astype(float) for n in names])
        except (pa.ArrowException, TypeError, ValueError):
            raise ConfigError(f"{path}: a column of {', '.join(names)} is not numeric") from None

    def column(name: str) -> np.ndarray:
        return numbers([name])[:, 0]

    to_si = 1.0 / TO_FILE_UNITS
    dataset = PoseDataset(
        meta=meta,
        commanded=np.radians(numbers(COMMANDED)),
        measured=np.radians(numbers(MEASURED)),
        pose=numbers(POSE) * to_si,
        pose_std=numbers(POSE_STD) * to_si,
        pose_count=column("pose_count").astype(np.int64),
        payload_kg=column("payload_kg"),
        wear_hours=column("wear_hours"),
        time_s=column("time_s"),
        unix_time_s=column("unix_time_s"),
        sample=column("sample").astype(np.int64),
        source=np.array(table.column("source").to_pylist(), dtype=str),
    )
    _check_rows(path, dataset, table.column("calibration_hash").to_pylist())
    return dataset


def _meta(path: Path, metadata: dict[bytes, bytes]) -> DatasetMeta:
    if METADATA_KEY not in metadata:
        raise ConfigError(f"{path}: not a stewart pose dataset (its Parquet schema has no "
                          f"{METADATA_KEY.decode()!r} metadata)")
    return validate_json_meta(metadata[METADATA_KEY], DatasetMeta, path, "dataset",
                              SCHEMA_VERSION, f"its {METADATA_KEY.decode()!r} metadata is not "
                              "JSON")


def _check_rows(path: Path, dataset: PoseDataset, hashes: list[str | None]) -> None:
    """Every value a model would learn from is finite; every row belongs to the calibration."""
    for name, values in (("commanded joints", dataset.commanded),
                         ("measured joints", dataset.measured),
                         ("payload_kg", dataset.payload_kg), ("wear_hours", dataset.wear_hours)):
        bad = ~np.isfinite(values.reshape(len(dataset), -1)).all(axis=1)
        if bad.any():
            raise ConfigError(f"{path}: sample row {int(np.argmax(bad))}: {name} not finite")
    if (dataset.pose_count < 0).any():
        row = int(np.argmax(dataset.pose_count < 0))
        raise ConfigError(f"{path}: sample row {row}: pose_count is negative")
    posed = np.c_[dataset.pose, dataset.pose_std][dataset.seen]
    bad = ~np.isfinite(posed).all(axis=1)
    if bad.any():
        row = int(np.flatnonzero(dataset.seen)[np.argmax(bad)])
        raise ConfigError(f"{path}: sample row {row}: pose not finite although pose_count > 0")
    unknown = sorted(set(dataset.source.tolist()) - set(SOURCES))
    if unknown:
        raise ConfigError(f"{path}: unknown source {unknown[0]!r} (one of {', '.join(SOURCES)})")
    mismatch = [i for i, h in enumerate(hashes) if h != dataset.meta.calibration_hash]
    if mismatch:
        raise ConfigError(f"{path}: sample row {mismatch[0]}: calibration hash "
                          f"{hashes[mismatch[0]]} differs from the file's "
                          f"{dataset.meta.calibration_hash}")


@dataclass(frozen=True)
class DatasetFile:
    """One dataset a model or a fit was made from, as its metadata names it."""

    file: str
    sha256: str
    samples: int  # samples with a measured pose

    def as_dict(self) -> dict[str, Any]:
        return {"file": self.file, "sha256": self.sha256, "samples": self.samples}


@dataclass(frozen=True)
class DatasetCollection:
    """Several datasets of one platform and calibration, merged; only samples with a pose."""

    data: PoseDataset
    files: tuple[DatasetFile, ...]

    @property
    def platform(self) -> PlatformIdentity:
        return self.data.meta.platform


def read_datasets(paths: Sequence[Path], calibration_hash: str, min_samples: int = 1
                  ) -> DatasetCollection:
    """Read datasets for a fit: one calibration, one platform, each file once (a file given
    twice, or a copy of one, would count its samples twice and leak them into the validation
    split), at least ``min_samples`` samples with a measured pose between them (samples the
    camera missed are dropped)."""
    if not paths:
        raise ConfigError("no dataset given (pass one or more .parquet files)")
    parts, files = [], []
    first: tuple[Path, PlatformIdentity] | None = None
    by_hash: dict[str, Path] = {}
    held: dict[bytes, Path] = {}  # each sample read so far, by its identity
    for path in paths:
        dataset = read_dataset(path, calibration_hash)
        digest = file_hash(path)
        if digest in by_hash:
            same = ("given twice" if path.resolve() == by_hash[digest].resolve()
                    else f"the same file as {by_hash[digest]}")
            raise ConfigError(f"{path}: {same} (SHA-256 {digest}): its samples would count "
                              "twice; pass each dataset once")
        by_hash[digest] = path
        platform = dataset.meta.platform
        if first is None:
            first = (path, platform)
            conditions = _conditions(dataset)
        elif platform != first[1]:
            raise ConfigError(
                f"{path}: from {platform.describe()}, but {first[0]} is from "
                f"{first[1].describe()}: one model, one platform; pass datasets of one platform")
        else:
            differ = [(name, value, conditions[name])
                      for name, value in _conditions(dataset).items() if value != conditions[name]]
            if differ:
                mine = ", ".join(f"{name} {_values(value)}" for name, value, _ in differ)
                theirs = ", ".join(f"{name} {_values(value)}" for name, _, value in differ)
                raise ConfigError(
                    f"{path}: collected with {mine}, but {first[0]} with {theirs}: their poses "
                    "mean different states of the platform (a model has no input for the hold, "
                    "payload or wear); pass datasets collected alike")
        seen = dataset.select(dataset.seen)
        _refuse_shared(path, _identities(seen), held)
        parts.append(seen)
        files.append(DatasetFile(path.name, digest, len(seen)))
    total = sum(len(p) for p in parts)
    if total < min_samples:
        names = ", ".join(str(p) for p in paths)
        raise ConfigError(f"{names}: {total} samples with a measured pose; at least "
                          f"{min_samples} are needed (collect more: stewart collect --random N)")
    merged = PoseDataset.concatenate(parts, parts[0].meta)
    return DatasetCollection(merged, tuple(files))


def _identities(dataset: PoseDataset) -> list[bytes]:
    """What makes a sample one measurement: when it was taken and what the servos and camera
    read then (two measurements never agree to the bit; a copied file's samples do)."""
    rows = np.column_stack([dataset.unix_time_s, dataset.time_s, dataset.measured, dataset.pose])
    return [row.tobytes() for row in np.ascontiguousarray(rows, dtype=np.float64)]


def _refuse_shared(path: Path, identities: list[bytes], held: dict[bytes, Path]) -> None:
    """Refuse a dataset holding samples of one read before it (a copy that was resumed, or a
    file cut from another): they would count twice and leak into the validation split. The
    files differ, so their hashes do not tell. Adds ``path``'s samples to ``held``."""
    shared = [held[i] for i in identities if i in held]
    if shared:
        other = max(set(shared), key=shared.count)
        count = shared.count(other)
        theirs = sum(1 for owner in held.values() if owner == other)
        if count == len(identities):
            what = f"pass only {other}"
        elif count == theirs:
            what = f"pass only {path}"
        else:
            what = "pass datasets that do not share samples"
        raise ConfigError(f"{path}: {count} of its {len(identities)} samples are also in "
                          f"{other} (a copy resumed or cut?): they would count twice; {what}")
    held.update(dict.fromkeys(identities, path))


def _conditions(dataset: PoseDataset) -> dict[str, tuple[float | None, ...]]:
    """What a sample's pose depends on besides its joints: the hold, the payload, the wear."""
    return {"hold_s": (dataset.meta.hold_s,),
            "payload_kg": tuple(float(v) for v in np.unique(dataset.payload_kg)),
            "wear_hours": tuple(float(v) for v in np.unique(dataset.wear_hours))}


def _values(values: tuple[float | None, ...]) -> str:
    return ", ".join("unknown" if v is None else f"{v:g}" for v in values) or "none"
