"""Open a recording in the rerun viewer with a saved layout.

Beside ``<run>.rrd`` this writes ``<run>.rbl``, a rerun blueprint (the plates, ball and
waypoints in 3D; the joints commanded against the joints measured; the tracking error; the
controller's terms; the plate pose commanded against measured), and ``<run>.view.rrd``, what
the layout draws that the recording does not hold as such: the plates' outlines (from the
calibration the run recorded), the ball on the plate, the waypoints (every commanded pose),
the ball controller's set point (its current waypoint), the tracking errors (measured minus the
latest command) and the series' names. It carries the
recording's own application and recording ids, so the viewer shows both files as one
recording. Nothing is written into the recording itself.

On a machine without a display (no ``DISPLAY`` or ``WAYLAND_DISPLAY`` on Linux, or ``CI``
set), :func:`open_command` is what to run elsewhere instead.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stewart_cli.errors import ConfigError
from stewart_cli.recording import Recording, schema

APPLICATION_ID = "stewart_cli"  # the Recorder's
BLUEPRINT_SUFFIX = ".rbl"
VIEW_SUFFIX = ".view.rrd"
JOINT_ERROR = "derived/joint_error_deg"  # measured - latest commanded, per joint
POSE_ERROR = "derived/pose_error_mm_deg"  # measured - latest commanded pose, per axis
BASE_OUTLINE = "base/outline"
WAYPOINTS = "waypoints"
BALL = "plate/measured/ball"
SETPOINT = "plate/measured/setpoint"  # the ball controller's set point (its current waypoint)
POSE_LABELS = ("x (mm)", "y (mm)", "z (mm)", "roll (deg)", "pitch (deg)", "yaw (deg)")


@dataclass(frozen=True)
class ViewFiles:
    recording: Path
    blueprint: Path
    scene: Path

    def command(self) -> str:
        return shlex.join(["rerun", str(self.recording), str(self.scene), str(self.blueprint)])


def has_display(environ: dict[str, str] | None = None) -> bool:
    env = os.environ if environ is None else environ
    if env.get("CI"):
        return False
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def write_view(recording: Recording) -> ViewFiles:
    """Write the blueprint and the scene beside the recording; ConfigError if that folder is
    not writable."""
    import rerun as rr

    path = recording.path
    stem = path.name.removesuffix(".rrd")
    files = ViewFiles(path, path.with_name(stem + BLUEPRINT_SUFFIX),
                      path.with_name(stem + VIEW_SUFFIX))
    application, recording_id = recording.store or (APPLICATION_ID, stem)
    try:
        blueprint(recording).save(application, str(files.blueprint))
        stream = rr.RecordingStream(application, recording_id=recording_id)
        stream.save(str(files.scene))
        _log_scene(stream, recording)
        stream.flush(timeout_sec=10.0)
        stream.disconnect()
    except OSError as exc:
        raise ConfigError(f"{path.parent}: cannot write the viewer's layout beside the recording "
                          f"({(exc.strerror or str(exc)).lower()})") from None
    return files


VIEWER_START_S = 2.0  # a viewer that cannot open its window (no X server) fails within this


def open_viewer(files: ViewFiles, wait_s: float = VIEWER_START_S) -> str | None:
    """Start the viewer on the files, detached: None once it is running, else why not (no
    rerun executable, or it ended with an error within ``wait_s``: a DISPLAY with no server
    behind it, say; it was said to be open while nothing showed)."""
    executable = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(executable).exists():
        return "no rerun executable found"
    process = subprocess.Popen(
        [executable, str(files.recording), str(files.scene), str(files.blueprint)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    try:
        code = process.wait(timeout=wait_s)
    except subprocess.TimeoutExpired:
        return None
    return None if code == 0 else f"the viewer ended at once (exit {code})"


def blueprint(recording: Recording) -> Any:
    """The layout: 3D on the left; joints, tracking error, terms and pose on the right (only
    the panels the run has data for)."""
    import rerun.blueprint as rrb

    present = recording.entities
    terms = sorted(e for e in present if e.startswith(schema.CONTROLLER + "/"))
    errors = [e for e in terms if "error" in e.rsplit("/", 1)[-1]]
    plots = [rrb.TimeSeriesView(name="joints: commanded (cmd) and measured (deg)",
                                contents=[f"+ /{schema.JOINTS_COMMANDED_DEG}",
                                          f"+ /{schema.JOINTS_ANGLE_DEG}"]),
             rrb.TimeSeriesView(name="tracking error: measured - commanded",
                                contents=[f"+ /{JOINT_ERROR}", f"+ /{POSE_ERROR}",
                                          *(f"+ /{e}" for e in errors)])]
    if terms:
        plots.append(rrb.TimeSeriesView(name="controller terms",
                                        contents=[f"+ /{schema.CONTROLLER}/**"]))
    plots.append(rrb.TimeSeriesView(name="plate pose: commanded and measured (mm, deg)",
                                    contents=[f"+ /{schema.PLATE_COMMANDED_MM_DEG}",
                                              f"+ /{schema.PLATE_MEASURED_MM_DEG}"]))
    scene = rrb.Spatial3DView(name="platform (base frame, m)", origin="/",
                              contents=[f"+ /{BASE_OUTLINE}/**", "+ /plate/**",
                                        f"+ /{WAYPOINTS}/**"])
    return rrb.Blueprint(rrb.Horizontal(scene, rrb.Vertical(*plots), column_shares=[2, 3]),
                         rrb.TimePanel(expanded=True), collapse_panels=False)


def _log_scene(stream: Any, recording: Recording) -> None:
    import rerun as rr

    anchors, ball_radius = _geometry(recording)
    if anchors is not None:
        stream.log(BASE_OUTLINE, rr.LineStrips3D([_loop(anchors.base)], colors=[[90, 90, 90]]),
                   static=True)
        for entity, colour in (("plate/measured/outline", [40, 160, 60]),
                               ("plate/commanded/outline", [200, 200, 200])):
            stream.log(entity, rr.LineStrips3D([_loop(anchors.plate)], colors=[colour]),
                       static=True)
    stream.log(schema.PLATE_MEASURED, rr.TransformAxes3D(0.03), static=True)
    commanded = recording.series(schema.PLATE_COMMANDED_MM_DEG)
    if len(commanded):
        points = _si(commanded.values)[:, :3]
        stream.log(WAYPOINTS, rr.Points3D(points, radii=0.002, colors=[[220, 120, 20]]),
                   static=True)
        stream.log(f"{WAYPOINTS}/path", rr.LineStrips3D([points], colors=[[220, 120, 20]]),
                   static=True)
    ball = recording.series(schema.BALL_POSITION_MM)
    seen = np.all(np.isfinite(ball.values), axis=1)
    if seen.any():
        positions = np.column_stack([ball.values[seen] / 1000.0,
                                     np.full(int(seen.sum()), ball_radius)])
        stream.send_columns(BALL, indexes=[_time(ball.t)], columns=rr.Points3D.columns(
            positions=positions).partition(seen.astype(int).tolist()))
        stream.log(BALL, rr.Points3D.from_fields(radii=[ball_radius],
                                                 colors=[[230, 40, 40]]), static=True)
    _log_setpoint(stream, recording, ball_radius)
    _log_errors(stream, recording)
    joints = schema.JOINT_NAMES
    names = {schema.JOINTS_COMMANDED_DEG: [f"{j} cmd" for j in joints],
             schema.JOINTS_ANGLE_DEG: list(joints),
             JOINT_ERROR: [f"{j} error (deg)" for j in joints],
             schema.PLATE_COMMANDED_MM_DEG: [f"{label} cmd" for label in POSE_LABELS],
             schema.PLATE_MEASURED_MM_DEG: list(POSE_LABELS),
             POSE_ERROR: [f"{label} error" for label in POSE_LABELS]}
    for entity, labels in names.items():
        stream.log(entity, rr.SeriesLines(names=labels), static=True)


def _log_setpoint(stream: Any, recording: Recording, ball_radius: float) -> None:
    """The ball controller's set point (terms x_setpoint_mm, y_setpoint_mm) in the plate frame,
    where the run has one."""
    import rerun as rr

    x = recording.series(schema.controller_entity("x_setpoint_mm"))
    y = recording.series(schema.controller_entity("y_setpoint_mm"))
    if not len(x) or len(x) != len(y):
        return
    positions = np.column_stack([x.values[:, 0] / 1000.0, y.values[:, 0] / 1000.0,
                                 np.full(len(x), ball_radius)])
    stream.send_columns(SETPOINT, indexes=[_time(x.t)],
                        columns=rr.Points3D.columns(positions=positions))
    stream.log(SETPOINT, rr.Points3D.from_fields(radii=[0.004], colors=[[40, 90, 230]]),
               static=True)


def _log_errors(stream: Any, recording: Recording) -> None:
    """Measured minus the latest command before it (the command holds until the next)."""
    import rerun as rr

    commands = recording.joint_commands()
    states = recording.joint_states()
    if len(commands) and len(states.t):
        latest = np.searchsorted(commands.t, states.t, side="right") - 1
        ok = latest >= 0
        error = np.degrees(states.angles[ok] - commands.values[latest[ok]])
        stream.send_columns(JOINT_ERROR, indexes=[_time(states.t[ok])],
                            columns=rr.Scalars.columns(scalars=error))
    commanded = recording.series(schema.PLATE_COMMANDED_MM_DEG)
    measured = recording.series(schema.PLATE_MEASURED_MM_DEG)
    if len(commanded) and len(measured):
        latest = np.searchsorted(commanded.t, measured.t, side="right") - 1
        ok = (latest >= 0) & np.all(np.isfinite(measured.values), axis=1)
        error = measured.values[ok] - commanded.values[latest[ok]]
        stream.send_columns(POSE_ERROR, indexes=[_time(measured.t[ok])],
                            columns=rr.Scalars.columns(scalars=error))


def _geometry(recording: Recording) -> tuple[Any, float]:
    """The plates' anchors and the ball's radius (m) from the calibration the run recorded;
    (None, 0) for what it does not hold or cannot be read."""
    from stewart_cli.config import PlatformConfig, validate_model
    from stewart_cli.perception.camera_config import CameraConfig

    files = (recording.meta.get("calibration") or {}).get("files") or {}
    platform = _model(files, "platform.toml", PlatformConfig, validate_model)
    camera = _model(files, "camera.toml", CameraConfig, validate_model)
    return (platform.geometry.anchors() if platform else None,
            camera.plates.ball_radius_mm / 1000.0 if camera else 0.0)


def _model(files: dict[str, Any], name: str, model: type, validate: Any) -> Any:
    text = (files.get(name) or {}).get("text")
    if not text:
        return None
    try:
        return validate(tomllib.loads(text), model, Path(name), text)
    except (tomllib.TOMLDecodeError, ConfigError):
        return None


def _loop(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def _si(mm_deg: np.ndarray) -> np.ndarray:
    out = np.array(mm_deg, dtype=float)
    out[:, :3] /= 1000.0
    out[:, 3:] = np.radians(out[:, 3:])
    return out


def _time(t: np.ndarray) -> Any:
    import rerun as rr

    nanoseconds = np.rint(np.asarray(t) * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return rr.TimeColumn(schema.TIME, duration=nanoseconds)

