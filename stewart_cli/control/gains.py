"""The closed-loop ball and puck controller's gains and limits, as values in SI units.

``calibration/control.toml`` holds them (mm, deg, s, one table per object, each value
commented); :mod:`stewart_cli.control.control_file` reads and writes that file. The controllers
take these values only, so a script can build them by hand, and the REPL's ``gains set`` makes a
changed copy (``dataclasses.replace``) for the next run of the session.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from stewart_cli.geometry import GRAVITY

ObjectKind = Literal["ball", "puck"]
OBJECTS: tuple[ObjectKind, ...] = ("ball", "puck")
# m/s^2 per rad of small slope: a rolling ball takes 5/7 of gravity's pull along the plate (its
# spin takes the rest); a sliding puck all of it (its friction is fed forward on its own)
ACCELERATION_PER_SLOPE: dict[ObjectKind, float] = {"ball": 5.0 / 7.0 * GRAVITY,
                                                   "puck": GRAVITY}


@dataclass(frozen=True, slots=True)
class PidGains:
    """One PID loop: ``u = kp e + ki integral(e) - kd d(measurement)/dt`` (derivative on the
    measurement, low-passed with time constant ``derivative_filter_s``), clamped to
    ``+-output_limit``; the integral stops growing while the output saturates (anti-windup) and
    errors within ``deadband`` count as zero. Units are the loop's: outer m -> m/s, inner
    m/s -> rad."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    derivative_filter_s: float = 0.02  # s, first-order filter on the derivative term
    output_limit: float = float("inf")  # in the output's unit
    deadband: float = 0.0  # in the error's unit


@dataclass(frozen=True, slots=True)
class ObjectControl:
    """The cascade for one object (the same gains on x and y) and its limits."""

    outer: PidGains  # position error (m) -> desired velocity (m/s)
    inner: PidGains  # velocity error (m/s) -> desired tilt (rad)
    max_tilt: float  # rad, limit on the commanded roll and pitch
    hold_lost_s: float  # s: a stale or missing measurement holds the last tilt this long ...
    lost_s: float  # s: ... then the plate levels; lost this long and the run stops (exit 5)
    reached_tolerance: float  # m: `--advance reached`: RMS distance over the stay's scored window
    reached_hold_s: float  # s: ... the shortest window judged
    settle_tolerance: float  # m: a trial starts once the object rests this close to its start
    settle_hold_s: float  # s: ... for this long
    # s: time constant of a first-order low-pass on the commanded slopes (0: none), so the
    # loop does not drive the plate's resonances with the measurement's noise (paper: "we were
    # able to manage the systems' resonant behavior by filtering our perception pipeline").
    tilt_filter_s: float = 0.0
    # rad: Coulomb friction fed forward, a slope along the desired velocity that the inner loop
    # need not integrate up itself (a puck's breakaway and sliding friction; 0 for a ball).
    # Without it only the integral breaks a stuck puck free, and an integral fast enough for
    # that leaves the loop so little phase margin that it works at one camera latency only.
    friction_static: float = 0.0  # rad: while the object rests (speed within friction_speed)
    friction_kinetic: float = 0.0  # rad: while it slides
    friction_speed: float = 0.005  # m/s: a measured speed up to this counts as at rest
    friction_fade: float = 0.005  # m/s: the feed-forward grows from 0 over this desired speed
    # m/s: a trace trial's set point moves to the segment's start at this speed while the
    # object settles (0: it jumps there)
    approach_speed: float = 0.0
    # The plate's tilt per commanded tilt to start from (0: the commands are the cascade's own
    # tilts). Set, the cascade's tilts are the plate's as the camera measures it, and the
    # command is fitted to give them (:mod:`stewart_cli.control.tilt_response`), over the last
    # tilt_fit_window_s of the run, each frame paired with the command tilt_fit_lag_s before it.
    plate_tilt_gain: float = 0.0
    tilt_fit_window_s: float = 3.0  # s
    # s: each frame is paired with the command this long before its capture (the plate's lag)
    tilt_fit_lag_s: float = 0.065
    # m/s^2 per rad: the object's acceleration per slope, which turns a moving set point's
    # acceleration into the slope fed forward (the object's, not a gain: not in control.toml)
    acceleration_per_slope: float = ACCELERATION_PER_SLOPE["ball"]


@dataclass(frozen=True, slots=True)
class ControlConfig:
    """Everything in ``control.toml``."""

    ball: ObjectControl
    puck: ObjectControl
    rate_hz: float  # Hz, control rate (the XM430 bus takes commands at up to 100 Hz)
    usable_radius: float  # m: waypoints and set points must lie within this of the plate centre

    def for_object(self, kind: ObjectKind) -> ObjectControl:
        return self.ball if kind == "ball" else self.puck
