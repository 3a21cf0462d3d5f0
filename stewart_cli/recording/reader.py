"""The one reader of recordings: replay, reports and tests read runs back through it.

:func:`read_recording` returns a :class:`Recording`: the run's metadata (``meta/run``), its
result (``meta/result``), and every timeline as numpy arrays with their times (seconds on the
platform clock), sorted by time. Values come back as stored (units in the entity path, see
docs/RECORDING.md); :meth:`Recording.joint_commands`, :meth:`Recording.joint_states` and
:meth:`Recording.observations` convert the boundary streams back to SI units.

A file that is not a recording is a one-line :class:`ConfigError` (exit 2). A truncated file
(the process was killed while writing) is read up to its last complete message, with a
:class:`TruncatedRecordingWarning`; so is one that has no result.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
import tempfile
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from stewart_cli.errors import ConfigError, refuse_other_kind
from stewart_cli.recording import schema

# The rrd framing (rerun 0.41, checked against files it writes): a 12-byte stream header
# ("RRF2", version, options), then messages of a 16-byte header (kind u64, length u64, little
# endian) and their payload; kind 0 ends the stream (a footer follows).
_STREAM_HEADER = 12
_MESSAGE_HEADER = struct.Struct("<QQ")
_END = 0


class TruncatedRecordingWarning(UserWarning):
    """The recording stops early (killed while writing, or without a result)."""


@dataclass(frozen=True)
class Series:
    """One entity's rows: ``values[i]`` was logged at ``t[i]`` (and tick ``tick[i]``)."""

    t: np.ndarray  # (N,) s, platform clock
    values: np.ndarray  # (N, k) as stored: units in the entity path
    tick: np.ndarray | None = None  # (N,) tick index, for the entities written per tick

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class JointStates:
    """Every joint-state sample the run read, at its own stamp (SI units)."""

    t: np.ndarray  # (N,) s, when each sample was taken
    angles: np.ndarray  # (N, 6) rad
    velocities: np.ndarray  # (N, 6) rad/s
    currents: np.ndarray  # (N, 6) A
    temperatures: np.ndarray  # (N, 6) degrees Celsius
    hardware_errors: np.ndarray  # (N, 6) int, Hardware Error Status bits


@dataclass(frozen=True)
class Observations:
    """Every observation that saw anything, at its capture stamp (SI; NaN where not seen)."""

    t: np.ndarray  # (N,) s
    plate_pose: np.ndarray  # (N, 6) m, rad: plate frame U in base frame L
    base_pose: np.ndarray  # (N, 6) m, rad: base frame L in the camera frame
    ball: np.ndarray  # (N, 2) m, plate frame
    ball_velocity: np.ndarray  # (N, 2) m/s, plate frame
    tags: tuple[tuple[int, ...], ...]  # the AprilTag ids each observation was solved from


@dataclass(frozen=True)
class Event:
    t: float  # s, platform clock
    tick: int
    data: dict[str, Any]


@dataclass
class _Rows:
    """One entity's chunks as read: times (int64 ns), ticks, and values (numbers as a flat
    array with each row's length, or text)."""

    times: list[np.ndarray] = field(default_factory=list)
    ticks: list[np.ndarray | None] = field(default_factory=list)
    flat: list[np.ndarray] = field(default_factory=list)
    lengths: list[np.ndarray] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)

    def numbers(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.flat:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        return np.concatenate(self.flat), np.concatenate(self.lengths)


class StoreId(NamedTuple):
    """Who wrote the file, as rerun knows it: a viewer shows files with the same ids as one
    recording (and applies a blueprint saved for that application id)."""

    application_id: str
    recording_id: str


@dataclass(frozen=True)
class Recording:
    path: Path
    meta: dict[str, Any]  # meta/run: command line, calibration, backend, seed, ...
    result: dict[str, Any] | None  # meta/result; None if the run never wrote one
    truncated: bool  # the file stopped early or has no result (a warning was issued)
    _rows: dict[str, _Rows] = field(repr=False)
    store: StoreId | None = None  # rerun's ids of the file (None if it names none)
    selected: frozenset[str] | None = None  # the entities read (None: all of them)

    @property
    def entities(self) -> frozenset[str]:
        """Entity paths present (without the leading slash), static ones included."""
        return frozenset(self._rows)

    def series(self, entity: str) -> Series:
        """The rows of a scalar entity (empty if the run logged none); KeyError if the name
        is neither in the recording nor in the schema."""
        rows = self._entity(entity)
        if rows is None:
            return Series(np.zeros(0), np.zeros((0, 0)), None)
        t, tick, order = _times(rows)
        flat, lengths = rows.numbers()
        widths = set(lengths.tolist())
        if len(widths) > 1:
            raise ValueError(f"{entity}: rows differ in length; read it with ragged()")
        width = widths.pop() if widths else 0
        return Series(t, flat.reshape(len(lengths), width)[order], tick)

    def ragged(self, entity: str) -> tuple[np.ndarray, list[np.ndarray]]:
        """Times and per-row arrays of an entity whose rows differ in length (camera/tags)."""
        rows = self._entity(entity)
        if rows is None:
            return np.zeros(0), []
        t, _, order = _times(rows)
        flat, lengths = rows.numbers()
        values = np.split(flat, np.cumsum(lengths)[:-1]) if len(lengths) else []
        return t, [values[i] for i in order]

    def events(self) -> list[Event]:
        """The runner's and the controller's events, in time order."""
        self._entity(schema.EVENTS)
        rows = self._rows.get(schema.EVENTS)
        if rows is None:
            return []
        t, tick, order = _times(rows)
        ticks = tick if tick is not None else np.full(len(t), -1)
        return [Event(float(t[k]), int(ticks[k]), json.loads(rows.texts[i]))
                for k, i in enumerate(order)]

    def _entity(self, entity: str) -> _Rows | None:
        entity = entity.strip("/")
        rows = self._rows.get(entity)
        if rows is None and not schema.is_known(entity):
            raise KeyError(f"{entity!r} is not an entity of this recording")
        if not _selected(entity, self.selected):
            raise KeyError(f"{entity!r} was not read: pass it to read_recording(entities=...)")
        return rows

    def terms(self) -> dict[str, Series]:
        """The controller's terms, by name (controller/<name>)."""
        if not _selected(schema.CONTROLLER + "/", self.selected):
            raise KeyError("the controller's terms were not read: pass 'controller' to "
                           "read_recording(entities=...)")
        prefix = schema.CONTROLLER + "/"
        return {entity.removeprefix(prefix): self.series(entity)
                for entity in sorted(self._rows) if entity.startswith(prefix)}

    # ------------------------------------------------------------------ SI views
    def joint_commands(self) -> Series:
        """Every joint command sent, at command time: values (N, 6) in rad."""
        s = self._scalars(schema.JOINTS_COMMANDED_DEG, 6)
        return Series(s.t, np.radians(s.values), s.tick)

    def joint_states(self) -> JointStates:
        angles = self._scalars(schema.JOINTS_ANGLE_DEG, 6)
        return JointStates(
            t=angles.t,
            angles=np.radians(angles.values),
            velocities=np.radians(self._scalars(schema.JOINTS_VELOCITY_DEG_S, 6).values),
            currents=self._scalars(schema.JOINTS_CURRENT_A, 6).values,
            temperatures=self._scalars(schema.JOINTS_TEMPERATURE_C, 6).values,
            hardware_errors=self._scalars(schema.JOINTS_HARDWARE_ERROR, 6).values.astype(int),
        )

    def observations(self) -> Observations:
        plate = self._scalars(schema.PLATE_MEASURED_MM_DEG, 6)
        _, tags = self.ragged(schema.CAMERA_TAGS)
        return Observations(
            t=plate.t,
            plate_pose=_si_poses(plate.values),
            base_pose=_si_poses(self._scalars(schema.BASE_MEASURED_MM_DEG, 6).values),
            ball=self._scalars(schema.BALL_POSITION_MM, 2).values / 1000.0,
            ball_velocity=self._scalars(schema.BALL_VELOCITY_MM_S, 2).values / 1000.0,
            tags=tuple(tuple(int(i) for i in ids) for ids in tags),
        )

    def _scalars(self, entity: str, width: int) -> Series:
        s = self.series(entity)
        return s if len(s) else Series(s.t, np.zeros((0, width)), s.tick)


def read_recording(path: Path | str, entities: Iterable[str] | None = None) -> Recording:
    """Read a recording back; ConfigError (one line) if ``path`` is not one.

    ``entities`` (paths, or ``controller`` for every term) reads only those besides the two
    documents: ``()`` reads just ``meta/run`` and ``meta/result``, which is what a listing of
    runs needs. A complete file is read through its manifest, so what is left out is never
    decoded; a truncated one (no manifest) is read whole and the rest dropped.
    """
    path = Path(path)
    wanted = None if entities is None else _wanted(entities)
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a recording (.rrd file)")
    if not path.exists():
        raise ConfigError(f"{path}: no such recording")
    refuse_other_kind(path, "recording")
    complete, length = _complete_length(path)
    truncated = length < path.stat().st_size or not complete
    if length < path.stat().st_size:
        with tempfile.TemporaryDirectory() as folder:
            prefix = Path(folder) / path.name
            with path.open("rb") as src, prefix.open("wb") as dst:
                shutil.copyfileobj(src, dst, length)
                dst.truncate(length)
            rows, store = _read_rows(prefix, path, wanted, indexed=False)
    else:
        rows, store = _read_rows(path, path, wanted, indexed=True)
    meta = _document(rows, schema.META_RUN)
    if meta is None:
        raise ConfigError(f"{path}: a rerun file, but not a stewart recording (no "
                          f"{schema.META_RUN})")
    version = meta.get("schema_version", 1)
    if not isinstance(version, int) or version > schema.SCHEMA_VERSION:
        raise ConfigError(f"{path}: recording schema {version!r} is newer than this "
                          f"stewart-cli reads ({schema.SCHEMA_VERSION}); upgrade stewart-cli")
    result = _document(rows, schema.META_RESULT)
    if truncated or result is None:
        truncated = True
        why = ("stops mid-write (the process was killed)" if length < path.stat().st_size
               else "has no result (the run did not finish writing it)")
        warnings.warn(f"{path}: recording {why}; reading what it holds",
                      TruncatedRecordingWarning, stacklevel=2)
    return Recording(path, meta, result, truncated, rows, store, wanted)


def _complete_length(path: Path) -> tuple[bool, int]:
    """(ends with the end marker, length of the complete messages); ConfigError if not rrd."""
    size = path.stat().st_size
    with path.open("rb") as f:
        if f.read(4) != b"RRF2" or size < _STREAM_HEADER:
            raise ConfigError(f"{path}: not a recording (not a rerun .rrd file)")
        offset = _STREAM_HEADER
        while offset + _MESSAGE_HEADER.size <= size:
            f.seek(offset)
            kind, length = _MESSAGE_HEADER.unpack(f.read(_MESSAGE_HEADER.size))
            end = offset + _MESSAGE_HEADER.size + length
            if end > size:
                return False, offset
            if kind == _END:
                return True, size
            offset = end
        return False, offset


def _wanted(entities: Iterable[str]) -> frozenset[str]:
    wanted = {entity.strip("/") for entity in entities} | {schema.META_RUN, schema.META_RESULT}
    unknown = sorted(e for e in wanted if not (schema.is_known(e) or e == schema.CONTROLLER))
    if unknown:
        raise KeyError(f"{unknown[0]!r} is not an entity of the recording schema")
    return frozenset(wanted)


def _selected(entity: str, wanted: frozenset[str] | None) -> bool:
    if wanted is None:
        return True
    return entity in wanted or (schema.CONTROLLER in wanted
                                and entity.startswith(schema.CONTROLLER + "/"))


def _read_rows(path: Path, shown: Path, wanted: frozenset[str] | None, indexed: bool
               ) -> tuple[dict[str, _Rows], StoreId | None]:
    """Rows of the selected entities, and the file's (application id, recording id).
    ``indexed``: the file is complete, so its manifest lets rerun load only what is wanted."""
    from rerun.chunk import RrdReader

    rows: dict[str, _Rows] = {}
    try:
        with warnings.catch_warnings():  # a file without footer: ours says so instead
            warnings.simplefilter("ignore")
            reader = RrdReader(str(path))
            entries = reader.recordings()
            store = (StoreId(entries[0].application_id, entries[0].recording_id) if entries
                     else None)
            chunks = _chunks(reader, wanted, indexed)
    except (RuntimeError, ValueError) as exc:
        detail = " ".join(str(exc).split()).removeprefix(f"Failed to read RRD file at {path}: ")
        raise ConfigError(f"{shown}: not a readable recording ({detail})") from None
    chunks = [chunk for chunk in chunks if _selected(str(chunk.entity_path).strip("/"), wanted)]
    for chunk in chunks:
        entity = str(chunk.entity_path).strip("/")
        if entity.startswith("__"):
            continue  # rerun's own properties
        target = rows.setdefault(entity, _Rows())
        batch = chunk.to_record_batch()
        names = batch.schema.names
        component = next((n for n in names if n.endswith((":scalars", ":text"))), None)
        if component is None:
            continue  # transforms: the 3D view's copy of the *_mm_deg scalars
        column = batch.column(component)
        if component.endswith(":text"):
            target.texts.extend(row[0] for row in column.to_pylist())
        else:
            target.flat.append(column.flatten().to_numpy(zero_copy_only=False))
            target.lengths.append(column.value_lengths().to_numpy(zero_copy_only=False))
        n = batch.num_rows
        target.times.append(
            batch.column(schema.TIME).to_numpy().astype("timedelta64[ns]").astype(np.int64)
            if schema.TIME in names else np.full(n, -1, dtype=np.int64))
        target.ticks.append(batch.column(schema.TICK).to_numpy() if schema.TICK in names
                            else None)
    return rows, store


def _chunks(reader: Any, wanted: frozenset[str] | None, indexed: bool) -> list[Any]:
    """Every chunk, or through the manifest only the wanted entities' (when there is one)."""
    if wanted is None or not indexed:
        return list(reader.stream())
    try:
        store = reader.store()
    except (RuntimeError, ValueError):  # no manifest after all: read it whole
        return list(reader.stream())
    content = [f"/{entity}/**" if entity == schema.CONTROLLER else f"/{entity}"
               for entity in sorted(wanted)]
    return store.stream().filter(content=content).to_chunks()


def _times(rows: _Rows) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Times (s), ticks and the stable order that sorts the rows by time."""
    ns = np.concatenate(rows.times) if rows.times else np.zeros(0, dtype=np.int64)
    order = np.argsort(ns, kind="stable")
    tick = None
    if rows.ticks and all(t is not None for t in rows.ticks):
        tick = np.concatenate(rows.ticks)[order]
    return ns[order] / 1e9, tick, order


def _document(rows: dict[str, _Rows], entity: str) -> dict[str, Any] | None:
    """The last JSON document written to a static text entity."""
    found = rows.get(entity)
    if found is None or not found.texts:
        return None
    try:
        return json.loads(found.texts[-1])
    except json.JSONDecodeError:
        return None


def _si_poses(mm_deg: np.ndarray) -> np.ndarray:
    out = np.array(mm_deg, dtype=float).reshape(-1, 6)
    out[:, :3] /= 1000.0
    out[:, 3:] *= math.pi / 180.0
    return out
