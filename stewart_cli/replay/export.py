"""Every timeline of a recording as tables (CSV or Parquet), with units in the column names.

Entities written at the same stamps become one table: ``joint_states`` (the servos' samples),
``observations`` (the camera's), ``ticks`` (each tick run: its lateness and the controller's
terms, joined on the tick), ``commands`` (joint goals as sent), ``commanded_poses`` and
``plate_frames`` (the plate pose of every camera frame, 90 Hz); ``events`` holds the event
log. Any other scalar entity (a later experiment's) gets a table of its own named after its
path. ``run.json`` holds ``meta/run``, ``meta/result`` and ``truncated`` (the file stops
early: a killed run, whose tables stop there too), and
``calibration/`` the calibration files the run recorded, as they were. Times are ``t_s`` (the
platform clock, s) and ``tick`` (the loop grid's index).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.errors import ConfigError
from stewart_cli.jsonable import dumps
from stewart_cli.recording import Recording, schema

if TYPE_CHECKING:
    import pyarrow as pa

FORMATS = ("csv", "parquet")
CALIBRATION_FOLDER = "calibration"  # the recorded calibration files, under the export folder
JOINTS = schema.JOINT_NAMES
POSE = schema.POSE_COLUMNS
STATE_ENTITIES = {  # entity -> column prefix and unit suffix
    schema.JOINTS_ANGLE_DEG: ("angle", "deg"),
    schema.JOINTS_VELOCITY_DEG_S: ("velocity", "deg_s"),
    schema.JOINTS_CURRENT_A: ("current", "a"),
    schema.JOINTS_TEMPERATURE_C: ("temperature", "c"),
    schema.JOINTS_HARDWARE_ERROR: ("hardware_error", "bits"),
}
OBSERVATION_ENTITIES = {
    schema.PLATE_MEASURED_MM_DEG: tuple(f"plate_{c}" for c in POSE),
    schema.BASE_MEASURED_MM_DEG: tuple(f"base_{c}" for c in POSE),
    schema.BALL_POSITION_MM: ("ball_x_mm", "ball_y_mm"),
    schema.BALL_VELOCITY_MM_S: ("ball_vx_mm_s", "ball_vy_mm_s"),
}
_HANDLED = {schema.META_RUN, schema.META_RESULT, schema.EVENTS, schema.LATENESS_MS,
            schema.JOINTS_COMMANDED_DEG, schema.PLATE_COMMANDED, schema.PLATE_COMMANDED_MM_DEG,
            schema.PLATE_MEASURED, schema.CAMERA_TAGS, schema.CAMERA_PLATE_FRAMES_MM_DEG,
            *STATE_ENTITIES, *OBSERVATION_ENTITIES}


def tables(recording: Recording) -> dict[str, pa.Table]:
    """The recording's tables by name (a table the run has no rows for is left out)."""
    import pyarrow as pa

    out: dict[str, pa.Table] = {}
    commands = recording.series(schema.JOINTS_COMMANDED_DEG)
    if len(commands):
        out["commands"] = _table(commands.t, commands.tick,
                                 {f"{j}_deg": commands.values[:, k] for k, j in enumerate(JOINTS)})
    for name, entity in (("commanded_poses", schema.PLATE_COMMANDED_MM_DEG),
                         ("plate_frames", schema.CAMERA_PLATE_FRAMES_MM_DEG)):
        poses = recording.series(entity)
        if len(poses):
            out[name] = _table(poses.t, poses.tick, dict(zip(POSE, poses.values.T, strict=True)))
    ticks = _ticks(recording)
    if ticks is not None:
        out["ticks"] = ticks
    states = _same_stamps(recording, {
        entity: [f"{prefix}_{j}_{unit}" for j in JOINTS]
        for entity, (prefix, unit) in STATE_ENTITIES.items()})
    if states is not None:
        out["joint_states"] = states
    observations = _same_stamps(recording, OBSERVATION_ENTITIES)
    if observations is not None:
        _, tags = recording.ragged(schema.CAMERA_TAGS)
        if len(tags) == observations.num_rows:
            observations = observations.append_column(
                "tag_ids", pa.array([[int(i) for i in ids] for ids in tags],
                                    type=pa.list_(pa.int32())))
        out["observations"] = observations
    events = recording.events()
    if events:
        out["events"] = pa.table({
            "t_s": pa.array([e.t for e in events], pa.float64()),
            "tick": pa.array([e.tick for e in events], pa.int64()),
            "event": pa.array([str(e.data.get("event", "")) for e in events]),
            "data_json": pa.array([dumps(e.data) for e in events])})
    for entity in sorted(recording.entities - _HANDLED):
        if entity.startswith(schema.CONTROLLER + "/"):
            continue  # in the ticks table
        series = recording.series(entity)
        if len(series):
            base = entity.replace("/", "_")
            names = ([base] if series.values.shape[1] == 1
                     else [f"{base}_{k}" for k in range(series.values.shape[1])])
            out[base] = _table(series.t, series.tick, dict(zip(names, series.values.T,
                                                                  strict=True)))
    return out


def _table(t: np.ndarray, tick: np.ndarray | None, columns: dict[str, np.ndarray]) -> pa.Table:
    import pyarrow as pa

    data: dict[str, Any] = {"t_s": pa.array(t, pa.float64())}
    if tick is not None:
        data["tick"] = pa.array(tick, pa.int64())
    data.update({name: pa.array(np.asarray(values, dtype=float), pa.float64())
                 for name, values in columns.items()})
    return pa.table(data)


def _ticks(recording: Recording) -> pa.Table | None:
    """Each tick run: its lateness, and the controller's terms on the ticks it reported them."""
    lateness = recording.series(schema.LATENESS_MS)
    if not len(lateness) or lateness.tick is None:
        return None
    columns: dict[str, np.ndarray] = {"lateness_ms": lateness.values[:, 0]}
    index = {int(tick): row for row, tick in enumerate(lateness.tick)}
    for name, series in recording.terms().items():
        column = np.full(len(lateness), np.nan)
        if len(series) and series.tick is not None:
            rows = np.array([index.get(int(tick), -1) for tick in series.tick])
            known = rows >= 0
            column[rows[known]] = series.values[known, 0]
        columns[name if name not in ("t_s", "tick", "lateness_ms") else f"term_{name}"] = column
    return _table(lateness.t, lateness.tick, columns)


def _same_stamps(recording: Recording, entities: dict[str, Sequence[str]]) -> pa.Table | None:
    """Entities logged at the same stamps, side by side (the writer lines them up)."""
    first = None
    columns: dict[str, np.ndarray] = {}
    for entity, names in entities.items():
        series = recording.series(entity)
        if not len(series):
            continue
        if first is None:
            first = series
        elif len(series) != len(first) or not np.array_equal(series.t, first.t):
            raise ConfigError(f"{recording.path}: {entity} does not line up with the other "
                              "entities of its stream; the file is damaged")
        columns.update(zip(names, series.values.T, strict=True))
    return None if first is None else _table(first.t, None, columns)


def export(recording: Recording, fmt: str, folder: Path, replace: bool = False) -> list[Path]:
    """Write every table and run.json into ``folder`` (created); the files written.

    ``folder`` must be new or empty, or, with ``replace``, hold an earlier export, whose files
    go first: an export mixed with another's tables would read as one run."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: choose one of {', '.join(FORMATS)}")
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--export {folder}: is a file; give a folder for the tables")
    try:
        _make_room(folder, replace)
        folder.mkdir(parents=True, exist_ok=True)
        written = [_write(table, fmt, folder / f"{name}.{fmt}")
                   for name, table in tables(recording).items()]
        run = folder / "run.json"
        # truncated: a killed run's tables stop where its file does, and it has no result
        run.write_text(json.dumps({"meta": recording.meta, "result": recording.result,
                                   "truncated": recording.truncated}, indent=1) + "\n",
                       encoding="utf-8")
        calibration = write_calibration(recording, folder / CALIBRATION_FOLDER)
    except OSError as exc:
        raise ConfigError(f"--export {folder}: cannot write there "
                          f"({(exc.strerror or str(exc)).lower()})") from None
    return [*written, run, *calibration]


def _make_room(folder: Path, replace: bool) -> None:
    """Refuse a folder in use; with ``replace``, remove an earlier export's files (tables,
    run.json, calibration/*.toml) and leave anything else an operator put there."""
    held = sorted(folder.iterdir()) if folder.is_dir() else []
    if not held:
        return
    if not (folder / "run.json").is_file():
        raise ConfigError(f"--export {folder}: is not empty and holds no run.json (not an "
                          "export); give a new or empty folder")
    if not replace:
        raise ConfigError(f"--export {folder}: holds an earlier export; give a new folder, or "
                          "pass --force to replace it")
    earlier = [path for path in held if path.suffix[1:] in FORMATS or path.name == "run.json"]
    for path in [*earlier, *(folder / CALIBRATION_FOLDER).glob("*.toml")]:
        if path.is_file():
            path.unlink()


def write_calibration(recording: Recording, folder: Path) -> list[Path]:
    """The calibration files the run recorded, as they were (a folder ``--calibration`` can
    name, to replay a run with its own calibration)."""
    files = (recording.meta.get("calibration") or {}).get("files") or {}
    written = []
    for name, entry in sorted(files.items()):
        if Path(name).name != name or not isinstance(entry, dict) or "text" not in entry:
            continue  # only plain file names: a recording never writes outside the folder
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / name
        path.write_text(entry["text"], encoding="utf-8")
        written.append(path)
    return written


def _write(table: pa.Table, fmt: str, path: Path) -> Path:
    if fmt == "parquet":
        import pyarrow.parquet as pq

        pq.write_table(table, path)
    else:
        import pyarrow as pa
        import pyarrow.csv as csv

        if "tag_ids" in table.column_names:  # CSV has no lists: ids separated by spaces
            text = pa.array([" ".join(str(i) for i in ids) for ids in
                             table.column("tag_ids").to_pylist()])
            table = table.set_column(table.column_names.index("tag_ids"), "tag_ids", text)
        csv.write_csv(table, path)
    return path
