"""The layout of a recording: entity paths, their units and timelines, in one place.

The writer and the reader both use these names, so they cannot drift apart; docs/RECORDING.md
describes each one for people. Bump :data:`SCHEMA_VERSION` whenever a path, a unit or a meaning
changes; the reader refuses recordings newer than it knows.
"""

from __future__ import annotations

SCHEMA_VERSION = 2  # 1: the single-file record.py layout (joints/<which>/jN, no joint states)

# Timelines: every entity is on TIME (platform clock, seconds, stored as a duration); the
# entities written once per control tick are also on TICK (the tick's index on the loop grid).
TIME = "time"
TICK = "tick"

# Static JSON documents.
META_RUN = "meta/run"  # what ran: command line, calibration text and hashes, backend, seed...
META_RESULT = "meta/result"  # how it ended: stopped_by, stop_reason, loop figures, result

# Once per tick, at the tick's time (on TIME and TICK).
EVENTS = "events"  # TextLog, one JSON object per row (a controller's or the runner's event)
LATENESS_MS = "loop/lateness_ms"  # 1 scalar: how late the tick started after its deadline
CONTROLLER = "controller"  # controller/<name>: 1 scalar each, the controller's own terms

# Commands, at command time (on TIME and TICK).
JOINTS_COMMANDED_DEG = "joints/commanded_deg"  # 6 scalars: the goal joint angles sent
PLATE_COMMANDED = "plate/commanded"  # Transform3D (m, quaternion xyzw) of the aimed-at pose
PLATE_COMMANDED_MM_DEG = "plate/commanded_mm_deg"  # 6 scalars: x, y, z mm; roll, pitch, yaw deg

# Joint states, at each new sample's own stamp (the servos' rate, not the loop's).
JOINTS_ANGLE_DEG = "joints/angle_deg"
JOINTS_VELOCITY_DEG_S = "joints/velocity_deg_s"
JOINTS_CURRENT_A = "joints/current_a"
JOINTS_TEMPERATURE_C = "joints/temperature_c"
JOINTS_HARDWARE_ERROR = "joints/hardware_error"  # Hardware Error Status bits, as numbers

# Observations, at each new observation's capture stamp; NaN where that part was not seen.
PLATE_MEASURED = "plate/measured"  # Transform3D, only for observations that saw the plate
PLATE_MEASURED_MM_DEG = "plate/measured_mm_deg"  # 6 scalars, plate frame U in base frame L
BASE_MEASURED_MM_DEG = "base/measured_mm_deg"  # 6 scalars, base frame L in the camera frame
BALL_POSITION_MM = "ball/position_mm"  # 2 scalars, x and y in the plate frame
BALL_VELOCITY_MM_S = "ball/velocity_mm_s"  # 2 scalars, plate frame
CAMERA_TAGS = "camera/tags"  # a variable number of scalars: the AprilTag ids the poses used
# The plate pose of every camera frame (90 Hz, published or not) at its capture stamp, 6
# scalars as plate/measured_mm_deg: what a frequency sweep is analysed from.
CAMERA_PLATE_FRAMES_MM_DEG = "camera/plate_frames_mm_deg"

# What the reader's SI views read: Recording.joint_states() and Recording.observations().
JOINT_STATES = (JOINTS_ANGLE_DEG, JOINTS_VELOCITY_DEG_S, JOINTS_CURRENT_A, JOINTS_TEMPERATURE_C,
                JOINTS_HARDWARE_ERROR)
OBSERVATIONS = (PLATE_MEASURED_MM_DEG, BASE_MEASURED_MM_DEG, BALL_POSITION_MM,
                BALL_VELOCITY_MM_S, CAMERA_TAGS)

JOINT_NAMES = tuple(f"j{i}" for i in range(1, 7))  # the six joints' labels in tables and JSON
POSE_COLUMNS = ("x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg")

ENTITIES = (META_RUN, META_RESULT, EVENTS, LATENESS_MS, JOINTS_COMMANDED_DEG, PLATE_COMMANDED,
            PLATE_COMMANDED_MM_DEG, JOINTS_ANGLE_DEG, JOINTS_VELOCITY_DEG_S, JOINTS_CURRENT_A,
            JOINTS_TEMPERATURE_C, JOINTS_HARDWARE_ERROR, PLATE_MEASURED, PLATE_MEASURED_MM_DEG,
            BASE_MEASURED_MM_DEG, BALL_POSITION_MM, BALL_VELOCITY_MM_S, CAMERA_TAGS,
            CAMERA_PLATE_FRAMES_MM_DEG)


def controller_entity(name: str) -> str:
    return f"{CONTROLLER}/{name}"


def is_known(entity: str) -> bool:
    """An entity this schema defines (controller terms are any name under ``controller/``)."""
    return entity in ENTITIES or entity.startswith(CONTROLLER + "/")
