"""The Recorder: one rerun ``.rrd`` file per run, fed by the control runner.

The runner hands it what crossed the Platform boundary (joint commands, joint states,
observations) and the controller's terms; each goes on the ``time`` timeline at its own stamp
(docs/RECORDING.md lists every entity). Rows are buffered in Python lists and sent in columns
(``send_columns``) every two seconds of wall time (:data:`FLUSH_EVERY_S`): one ``rr.log``
costs ~30 us, a buffered row ~1 us, and each send ~0.1 ms of CPU (more in waiting on rerun's
threads) whatever its length, which keeps the recorder's share of a tick small
(benchmarks/loop.py).

The file is created by :meth:`Recorder.begin`, which the runner calls once the run has passed
its checks and is about to tick: a command refused before anything moves (unreachable pose,
e-stop latched, joint limit) leaves no file. :meth:`close` writes the rest and ``meta/result``;
the runner calls it in a ``finally`` block, so Ctrl-C, SIGTERM, an e-stop or a fault still end
the file with a result. A command that decides something after the run which the run's result
should say (`calibrate rigid`: was the fit written?) keeps the file open past the runner's close
with :meth:`Recorder.kept_open`. A process killed outright loses at most the rows of its last
two seconds of wall time (on the twin, tens of times faster than real time, that is tens of
seconds of the run); the reader reads such a file with a warning.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import errno
import math
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from stewart_cli.errors import ConfigError
from stewart_cli.geometry import EULER_SEQUENCE, Pose
from stewart_cli.jsonable import dumps
from stewart_cli.platform.types import JointState, Observation
from stewart_cli.recording import schema
from stewart_cli.wording import pass_global

DEFAULT_RUNS_DIR = Path("runs")
# wall-clock s between column sends: what a killed run may lose (the twin runs tens of times
# faster than real time, and each send costs the same whatever it holds)
FLUSH_EVERY_S = 2.0
FLUSH_TIMEOUT_S = 5.0  # longest a blocking flush to the file may take


def new_run_path(kind: str, runs_dir: Path = DEFAULT_RUNS_DIR) -> Path:
    """A fresh ``<runs_dir>/<UTC time>_<kind>.rrd`` path (never an earlier run's); checks that
    ``runs_dir`` is a folder this process can write, with a one-line ConfigError if not."""
    check_runs_dir(runs_dir)
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S")
    base = path = runs_dir / f"{stamp}_{kind}.rrd"
    counter = 1
    while path.exists():
        counter += 1
        path = numbered(base, counter)
    return path


def numbered(path: Path, counter: int) -> Path:
    """``path`` with ``_<counter>`` after its stem (the first, 1, is ``path`` itself)."""
    return path if counter == 1 else path.with_name(f"{path.stem}_{counter}{path.suffix}")


def claim(path: Path) -> Path:
    """Create ``path`` empty, or the first free ``numbered`` name beside it, and return it:
    from here the name is this run's. A name picked free by :func:`new_run_path` may be taken
    before the run creates its file: two terminals starting runs in the same second (a scan
    and a speed test) were given one name, and the later run's file replaced the other's."""
    counter = 1
    while True:
        candidate = numbered(path, counter)
        try:
            candidate.open("xb").close()
        except FileExistsError:
            counter += 1
            continue
        return candidate


def check_runs_dir(runs_dir: Path) -> None:
    """Create ``runs_dir`` if needed and prove it writable, before anything moves."""
    if runs_dir.exists() and not runs_dir.is_dir():
        raise ConfigError(f"--runs {runs_dir}: is a file, not a folder for recordings; "
                          f"{pass_global('--runs', 'DIR')}, or {pass_global('--no-record')}")
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=runs_dir):
            pass
    except OSError as exc:
        # creating in a folder that exists can only be "no such file" on a virtual file
        # system (/proc, /sys), where the bare strerror would contradict what the user sees
        why = ("the file system there takes no new files" if exc.errno == errno.ENOENT
               else (exc.strerror or str(exc)).lower())
        raise ConfigError(f"--runs {runs_dir}: cannot write recordings there ({why}); for a "
                          f"writable folder, {pass_global('--runs', 'DIR')}, or "
                          f"{pass_global('--no-record')}") from None


@dataclass
class _TickRows:
    """Rows of one per-tick entity (on ``time`` and ``tick``) waiting for the next flush."""

    times: list[float] = field(default_factory=list)
    ticks: list[int] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)

    def add(self, t: float, tick: int, value: Any) -> None:
        self.times.append(t)
        self.ticks.append(tick)
        self.values.append(value)

    def clear(self) -> None:
        self.times.clear()
        self.ticks.clear()
        self.values.clear()


class Recorder:
    """Streams one run to a rerun file; use as a context manager (or let the runner close it)."""

    def __init__(self, path: Path, kind: str, meta: Mapping[str, Any] | None = None, *,
                 flush_every_s: float | None = None):
        self.path = Path(path)
        self.kind = kind
        self._meta = dict(meta or {})
        self._result: dict[str, Any] = {}
        self._flush_every_s = FLUSH_EVERY_S if flush_every_s is None else flush_every_s
        self._rr: Any = None
        self._rec: Any = None
        self._closed = False
        self._kept_open = False
        self._began = False
        self._meta_text = ""
        self._meta_written = False
        self._next_flush = -math.inf
        self._commands = _TickRows()
        self._commanded_poses = _TickRows()
        self._lateness = _TickRows()
        self._events = _TickRows()
        # the controller's terms, one table per set of names (a controller reports the same
        # names tick after tick): one row per tick, sent column by column
        self._terms: dict[tuple[str, ...], _TickRows] = {}
        self._states: list[JointState] = []
        self._observations: list[Observation] = []
        self._last_state_stamp = math.nan
        self._last_observation_stamp = math.nan

    # ------------------------------------------------------------------ lifecycle
    @property
    def began(self) -> bool:
        return self._began

    def begin(self, **meta: Any) -> None:
        """Create the file and write ``meta/run`` (the constructor's meta plus ``meta``)."""
        if self._rec is not None:
            return
        if self._closed:
            raise RuntimeError("a Recorder records one run; this one is closed")
        import rerun as rr  # lazy: rerun costs ~0.7 s to import

        self._rr = rr
        self._meta.update(meta)
        self._meta_text = dumps(
            {"schema_version": schema.SCHEMA_VERSION, "kind": self.kind, **self._meta})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path = claim(self.path)
        try:
            rec = rr.RecordingStream("stewart_cli", recording_id=self.path.stem)
        except BaseException:  # Ctrl-C before the stream exists: no empty file left behind
            self.path.unlink(missing_ok=True)
            raise
        # Kept before the file exists: a signal handled the moment save() returns (the file is
        # on disk) must find it, so close() completes the file whatever interrupts us.
        self._rec = rec
        self._began = True
        rec.save(str(self.path))
        self._write_meta()
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)  # on disk first: a killed run is still ours

    def _write_meta(self) -> None:
        if not self._meta_written:
            self._rec.log(schema.META_RUN, self._rr.TextDocument(self._meta_text), static=True)
            self._meta_written = True

    def set_result(self, **fields: Any) -> None:
        """Fields of ``meta/result`` (written on close)."""
        self._result.update(fields)

    @contextlib.contextmanager
    def kept_open(self) -> Iterator[Recorder]:
        """Keep the file open past the run, for what the command decides after it: inside the
        block :meth:`close` (the runner's) writes ``meta/result`` and puts it on disk but leaves
        the file open, :meth:`set_result` may add to the result, and the block's end writes it
        again (a reader takes the last one) and closes the file. A process killed in between
        leaves the run's own result, without what was to be added."""
        self._kept_open = True
        try:
            yield self
        finally:
            self._kept_open = False
            self.close()

    def close(self) -> None:
        """Send what is buffered, write ``meta/result`` and close the file (once; inside
        :meth:`kept_open`, write and keep it open). A close cut short (an exception from
        rerun, a KeyboardInterrupt where signals are not deferred) is completed by the next
        call: the ``with`` block's own close after the runner's."""
        if self._closed:
            return
        if self._rec is None:
            self._closed = True
            return
        self._write_meta()  # an interrupt may have landed between creating the file and this
        self.flush()
        self._rec.log(schema.META_RESULT, self._rr.TextDocument(dumps(self._result)),
                      static=True)
        self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        if self._kept_open:
            return
        self._rec.disconnect()
        self._closed = True
        # Dropped here, while the runner keeps signals waiting: the stream's __del__ flushes
        # again, and left to the interpreter's teardown a Ctrl-C there prints a traceback.
        self._rec = None

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: object) -> None:
        if exc is not None and "stopped_by" not in self._result:
            self._result["stopped_by"] = "error"
            self._result["stop_reason"] = f"{exc_type.__name__ if exc_type else 'error'}: {exc}"
        self.close()

    # ------------------------------------------------------------------ rows (cheap: appends)
    def joint_command(self, t: float, tick: int, angles: np.ndarray) -> None:
        self._commands.add(t, tick, np.array(angles, dtype=float))

    def commanded_pose(self, t: float, tick: int, pose: Pose) -> None:
        self._commanded_poses.add(t, tick, pose.as_array())

    def joint_state(self, state: JointState) -> None:
        """Record ``state`` if it is a new sample (its stamp differs from the last one's)."""
        if state.stamp != self._last_state_stamp:
            self._last_state_stamp = state.stamp
            self._states.append(state)  # read-only arrays: a reference is a snapshot

    def observation(self, observation: Observation) -> None:
        """Record ``observation`` if it is new and saw anything at all."""
        if observation.stamp == self._last_observation_stamp:
            return
        self._last_observation_stamp = observation.stamp
        if observation.saw_anything:
            self._observations.append(observation)

    def terms(self, t: float, tick: int, terms: Mapping[str, float]) -> None:
        names = tuple(terms)
        rows = self._terms.get(names)
        if rows is None:
            rows = self._terms[names] = _TickRows()
        rows.add(t, tick, tuple(terms.values()))

    def lateness(self, t: float, tick: int, seconds: float) -> None:
        self._lateness.add(t, tick, seconds * 1000.0)

    def event(self, t: float, tick: int, data: Mapping[str, Any]) -> None:
        self._events.add(t, tick, dumps(data))

    def flush_if_due(self) -> None:
        """Send the buffered rows if a flush period of wall time has passed since the last."""
        now = time.monotonic()
        if now >= self._next_flush:
            self._next_flush = now + self._flush_every_s
            self.flush()

    # ------------------------------------------------------------------ columns
    def flush(self) -> None:
        if self._rec is None:
            return
        self._send_tick_rows(schema.JOINTS_COMMANDED_DEG, self._commands, np.degrees)
        if self._commanded_poses.times:
            poses = np.asarray(self._commanded_poses.values)
            indexes = self._tick_indexes(self._commanded_poses)
            self._send_transforms(schema.PLATE_COMMANDED, indexes, poses)
            self._send(schema.PLATE_COMMANDED_MM_DEG, indexes, _mm_deg(poses))
            self._commanded_poses.clear()
        self._send_tick_rows(schema.LATENESS_MS, self._lateness)
        for names, rows in self._terms.items():
            if not rows.times:
                continue
            table = np.asarray(rows.values, dtype=float)
            indexes = self._tick_indexes(rows)
            for column, name in enumerate(names):
                self._send(schema.controller_entity(name), indexes, table[:, column])
            rows.clear()
        if self._events.times:
            self._rec.send_columns(schema.EVENTS, indexes=self._tick_indexes(self._events),
                                   columns=self._rr.TextLog.columns(text=self._events.values))
            self._events.clear()
        self._flush_states()
        self._flush_observations()

    def _flush_states(self) -> None:
        if not self._states:
            return
        states, self._states = self._states, []
        indexes = [self._time_column([s.stamp for s in states])]
        self._send(schema.JOINTS_ANGLE_DEG, indexes, np.degrees([s.angles for s in states]))
        self._send(schema.JOINTS_VELOCITY_DEG_S, indexes,
                   np.degrees([s.velocities for s in states]))
        self._send(schema.JOINTS_CURRENT_A, indexes, np.array([s.currents for s in states]))
        self._send(schema.JOINTS_TEMPERATURE_C, indexes,
                   np.array([s.temperatures for s in states]))
        self._send(schema.JOINTS_HARDWARE_ERROR, indexes,
                   np.array([s.hardware_errors for s in states], dtype=float))

    def _flush_observations(self) -> None:
        if not self._observations:
            return
        observations, self._observations = self._observations, []
        frames = [f for o in observations for f in o.plate_frames]
        if frames:
            self._send(schema.CAMERA_PLATE_FRAMES_MM_DEG,
                       [self._time_column([f.stamp for f in frames])],
                       _mm_deg(_poses([f.pose for f in frames])))
        indexes = [self._time_column([o.stamp for o in observations])]
        plates = _poses([o.plate_pose for o in observations])
        self._send(schema.PLATE_MEASURED_MM_DEG, indexes, _mm_deg(plates))
        self._send(schema.BASE_MEASURED_MM_DEG, indexes,
                   _mm_deg(_poses([o.base_pose for o in observations])))
        self._send(schema.BALL_POSITION_MM, indexes,
                   1000.0 * _pairs([o.ball for o in observations]))
        self._send(schema.BALL_VELOCITY_MM_S, indexes,
                   1000.0 * _pairs([o.ball_velocity for o in observations]))
        tags = [o.tags for o in observations]
        flat = np.array([tag for ids in tags for tag in ids], dtype=float)
        self._rec.send_columns(schema.CAMERA_TAGS, indexes=indexes, columns=self._rr.Scalars
                               .columns(scalars=flat).partition([len(ids) for ids in tags]))
        seen = ~np.isnan(plates[:, 0])
        if seen.any():
            stamps = [o.stamp for o, s in zip(observations, seen, strict=True) if s]
            self._send_transforms(schema.PLATE_MEASURED, [self._time_column(stamps)],
                                  plates[seen])

    def _send_tick_rows(self, entity: str, rows: _TickRows, convert: Any = None) -> None:
        if not rows.times:
            return
        values = np.asarray(rows.values, dtype=float)
        self._send(entity, self._tick_indexes(rows), convert(values) if convert else values)
        rows.clear()

    def _send(self, entity: str, indexes: list[Any], values: np.ndarray) -> None:
        self._rec.send_columns(entity, indexes=indexes,
                               columns=self._rr.Scalars.columns(scalars=values))

    def _send_transforms(self, entity: str, indexes: list[Any], poses: np.ndarray) -> None:
        quaternions = Rotation.from_euler(EULER_SEQUENCE, poses[:, 3:]).as_quat()  # xyzw
        self._rec.send_columns(entity, indexes=indexes, columns=self._rr.Transform3D.columns(
            translation=poses[:, :3], quaternion=quaternions))

    def _tick_indexes(self, rows: _TickRows) -> list[Any]:
        return [self._time_column(rows.times),
                self._rr.TimeColumn(schema.TICK, sequence=rows.ticks)]

    def _time_column(self, times: list[float]) -> Any:
        """Seconds as whole nanoseconds (rerun's duration unit), rounded rather than truncated."""
        nanoseconds = np.rint(np.asarray(times, dtype=float) * 1e9).astype(np.int64)
        return self._rr.TimeColumn(schema.TIME, duration=nanoseconds.astype("timedelta64[ns]"))


def _poses(poses: list[Pose | None]) -> np.ndarray:
    """(N, 6) SI poses, NaN rows where a pose was not seen."""
    out = np.full((len(poses), 6), np.nan)
    for row, pose in enumerate(poses):
        if pose is not None:
            out[row] = (pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw)
    return out


def _pairs(values: list[np.ndarray | None]) -> np.ndarray:
    out = np.full((len(values), 2), np.nan)
    for row, value in enumerate(values):
        if value is not None:
            out[row] = value
    return out


def _mm_deg(poses: np.ndarray) -> np.ndarray:
    return np.concatenate([poses[:, :3] * 1000.0, np.degrees(poses[:, 3:])], axis=1)
