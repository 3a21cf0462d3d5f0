"""TEMPORARY until the trajfile branch lands on main (then: session.control, load_trajectory,
check_reachable from stewart_cli.control.trajectory_file; this module is deleted)."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

from stewart_cli.control.gains import ControlConfig, ObjectControl, PidGains
from stewart_cli.control.trajectory import Segment, Trajectory
from stewart_cli.errors import ConfigError, UnreachablePoseError


def default_control() -> ControlConfig:
    ball = ObjectControl(
        outer=PidGains(kp=1.5, ki=0.0, kd=0.0, output_limit=0.15),
        inner=PidGains(kp=0.5, ki=0.3, kd=0.0, output_limit=math.radians(8)),
        max_tilt=math.radians(8), hold_lost_s=0.3, lost_s=2.0, reached_tolerance=0.003,
        reached_hold_s=1.0, settle_tolerance=0.003, settle_hold_s=1.0)
    puck = ObjectControl(
        outer=PidGains(kp=6.0, ki=0.0, kd=0.0, output_limit=0.03, deadband=0.001),
        inner=PidGains(kp=0.5, ki=8.0, kd=0.03, output_limit=math.radians(18)),
        max_tilt=math.radians(18), hold_lost_s=0.3, lost_s=2.0, reached_tolerance=0.002,
        reached_hold_s=0.5, settle_tolerance=0.003, settle_hold_s=1.0)
    return ControlConfig(ball=ball, puck=puck, rate_hz=100.0, usable_radius=0.14)


def load_control_config(calibration_dir: Path) -> ControlConfig:
    return default_control()


def load_trajectory(path: Path) -> Trajectory:
    """A minimal reader of the schema (the trajfile branch's loader replaces it)."""
    try:
        data = tomllib.loads(path.read_text())
        scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[data["units"]]
        segments = tuple(Segment(s["name"], np.asarray(s["waypoints"], dtype=float) * scale,
                                 float(s.get("dwell_s", data["dwell_s"])))
                         for s in data["segments"])
        return Trajectory(data["name"], data["object"], segments, path)
    except (OSError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: not a trajectory file ({exc})") from None


def select_segments(trajectory: Trajectory, names: list[str]) -> Trajectory:
    if not names:
        return trajectory
    known = [s.name for s in trajectory.segments]
    for name in names:
        if name not in known:
            raise ConfigError(f"{trajectory.source}: no segment {name!r}")
    return replace(trajectory, segments=tuple(s for s in trajectory.segments
                                              if s.name in names))


def check_reachable(trajectory: Trajectory, usable_radius_m: float) -> None:
    for segment in trajectory.segments:
        for i, (x, y) in enumerate(segment.waypoints):
            if math.hypot(x, y) > usable_radius_m:
                raise UnreachablePoseError(
                    f"{trajectory.source}: segment {segment.name!r} waypoint {i + 1} "
                    f"({x * 1e3:.1f}, {y * 1e3:.1f}) mm is outside the usable "
                    f"{usable_radius_m * 1e3:.0f} mm radius; nothing moved")
