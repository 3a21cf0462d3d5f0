"""TEMPORARY until the trajfile branch lands on main (then: session.control, load_trajectory,
check_reachable from stewart_cli.control.trajectory_file; this module is deleted)."""

from __future__ import annotations

import math
from pathlib import Path

from stewart_cli.control.gains import ControlConfig, ObjectControl, PidGains


def default_control() -> ControlConfig:
    ball = ObjectControl(
        outer=PidGains(kp=1.5, ki=0.0, kd=0.0, output_limit=0.15),
        inner=PidGains(kp=0.5, ki=0.3, kd=0.0, output_limit=math.radians(8)),
        max_tilt=math.radians(8), hold_lost_s=0.3, lost_s=2.0, reached_tolerance=0.003,
        reached_hold_s=1.0, settle_tolerance=0.003, settle_hold_s=1.0)
    puck = ObjectControl(
        outer=PidGains(kp=1.5, ki=0.0, kd=0.0, output_limit=0.1, deadband=0.001),
        inner=PidGains(kp=3.0, ki=3.0, kd=0.0, output_limit=math.radians(12)),
        max_tilt=math.radians(12), hold_lost_s=0.3, lost_s=2.0, reached_tolerance=0.003,
        reached_hold_s=1.0, settle_tolerance=0.003, settle_hold_s=1.0)
    return ControlConfig(ball=ball, puck=puck, rate_hz=100.0, usable_radius=0.14)


def load_control_config(calibration_dir: Path) -> ControlConfig:
    return default_control()
