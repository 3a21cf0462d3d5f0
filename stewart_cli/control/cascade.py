"""The paper's cascade, one per plate axis x and y: position error -> desired velocity (outer
loop), velocity error -> desired slope of the plate along that axis (inner loop), and the two
slopes -> the plate's roll and pitch.

Signs. The plate pose is ``R = Rz(yaw) Ry(pitch) Rx(roll)``; gravity in the plate frame is
``g (sin(pitch), -cos(pitch) sin(roll), -cos(pitch) cos(roll))`` whatever the yaw, so a ball
rolls toward +x under a positive pitch and toward +y under a negative roll. The inner loop's
output along an axis is the slope that accelerates the object that way (a rolling ball at
``5/7 g sin(slope)``, a sliding puck at ``g (sin(slope) - mu cos(slope))``), and
:func:`tilt_for_slopes` turns the two slopes into the roll and pitch that give exactly those
gravity components in the plate frame.

The inner loop's output limit is at most ``max_tilt``, so its anti-windup sees the same clamp
the plate does. To the loops' slopes the cascade adds the object's Coulomb friction, fed
forward along the desired velocity (:func:`friction_slopes`). The sum passes a first-order
low-pass (``tilt_filter_s``) before it becomes a tilt: the plate has lightly damped modes
between 4 and 20 Hz, and a tilt that changes fast moves the object by itself (the plate turns
under it: a velocity of about the object's height times the tilt rate), a path that closes the
velocity loop above a few hertz, where the delay leaves no phase.

A set point that moves (a balance's circle) brings its motion along (:class:`SetpointMotion`):
its velocity is added to the outer loop's output, and its acceleration becomes a slope (``a``
over the object's acceleration per slope of tilt) added with the friction's. Without them the
loops make the velocity and the tilt the reference needs out of their errors: a 30 mm circle
in 20 s was followed 7 mm behind (the velocity over the outer kp), and the inner integral,
turning with the reference, put part of its error across the path. Fixed set points (a trace's
waypoints, reached in turn) have no motion: their jumps are not a velocity.

An object with static friction (a puck) breaks away with the inner integrals wound up against
the static friction the feed-forward leaves uncompensated; once it slides, the kinetic
feed-forward takes over and that integral only throws it past the set point (15-17 mm on the
twin, out of the tracker's view near the plate's edge). So the inner integrals are dropped at
breakaway: at 3 frames of camera latency the puck was lost in 10 of 30 twins settling at H's
first waypoint, and in none after (docs/NOTES.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from stewart_cli.control.gains import ObjectControl
from stewart_cli.control.pid import ZERO_TERMS, Pid, PidTerms

AXES = ("x", "y")


def tilt_for_slopes(slope_x: float, slope_y: float, max_tilt: float) -> tuple[float, float]:
    """(roll, pitch) in rad whose plate-frame gravity is ``g sin(slope)`` along x and y, each
    limited to ``+-max_tilt``."""
    pitch = min(max(slope_x, -max_tilt), max_tilt)
    s = math.sin(slope_y) / math.cos(pitch)
    roll = -math.asin(min(max(s, -1.0), 1.0))
    return min(max(roll, -max_tilt), max_tilt), pitch


def friction_slopes(control: ObjectControl, desired: tuple[float, float],
                    velocity: tuple[float, float]) -> tuple[float, float]:
    """(x, y) rad: the slope that cancels the object's friction toward the desired velocity
    (m/s): the static value while it rests (``velocity``, m/s), the kinetic one while it
    slides, faded in over ``friction_fade`` of desired speed so that a set point reached (zero
    desired velocity) levels the plate instead of hunting around it. Floats, not arrays: the
    cascade runs on every camera frame."""
    speed = math.hypot(desired[0], desired[1])
    if speed <= 0.0 or (control.friction_static == 0.0 and control.friction_kinetic == 0.0):
        return 0.0, 0.0
    moving = math.hypot(velocity[0], velocity[1]) > control.friction_speed
    slope = control.friction_kinetic if moving else control.friction_static
    scale = slope * min(1.0, speed / control.friction_fade) / speed
    return desired[0] * scale, desired[1] * scale


@dataclass(frozen=True, slots=True)
class SetpointMotion:
    """How a moving set point moves (plate frame), fed forward (see the module)."""

    velocity: tuple[float, float]  # m/s
    acceleration: tuple[float, float]  # m/s^2


@dataclass(frozen=True, slots=True)
class AxisTerms:
    setpoint: float  # m
    position: float  # m, measured
    velocity_setpoint: float  # m/s, the outer loop's output plus the set point's velocity
    outer: PidTerms  # m -> m/s
    inner: PidTerms  # m/s -> rad
    velocity_feedforward: float = 0.0  # m/s, the set point's own velocity


@dataclass(frozen=True, slots=True)
class CascadeOutput:
    roll: float  # rad
    pitch: float  # rad
    axes: tuple[AxisTerms, AxisTerms]  # x, y
    friction: tuple[float, float] = (0.0, 0.0)  # rad, the slopes fed forward along x and y
    acceleration: tuple[float, float] = (0.0, 0.0)  # rad, the set point's acceleration's slopes

    def terms(self) -> dict[str, float]:
        """What the recording holds per tick (``controller/<name>``), in mm, mm/s and deg."""
        out = {"roll_deg": math.degrees(self.roll), "pitch_deg": math.degrees(self.pitch)}
        for name, axis, friction, acceleration in zip(AXES, self.axes, self.friction,
                                                      self.acceleration, strict=True):
            out.update({
                f"{name}_friction_deg": math.degrees(friction),
                f"{name}_acceleration_ff_deg": math.degrees(acceleration),
                f"{name}_velocity_ff_mm_s": axis.velocity_feedforward * 1e3,
                f"{name}_setpoint_mm": axis.setpoint * 1e3,
                f"{name}_error_mm": (axis.setpoint - axis.position) * 1e3,
                f"{name}_velocity_setpoint_mm_s": axis.velocity_setpoint * 1e3,
                f"{name}_outer_p_mm_s": axis.outer.p * 1e3,
                f"{name}_outer_i_mm_s": axis.outer.i * 1e3,
                f"{name}_outer_d_mm_s": axis.outer.d * 1e3,
                f"{name}_inner_p_deg": math.degrees(axis.inner.p),
                f"{name}_inner_i_deg": math.degrees(axis.inner.i),
                f"{name}_inner_d_deg": math.degrees(axis.inner.d),
            })
        return out


class AxisCascade:
    def __init__(self, control: ObjectControl):
        limit = min(control.inner.output_limit, control.max_tilt)
        self.outer = Pid(control.outer)
        self.inner = Pid(replace(control.inner, output_limit=limit))

    def reset(self) -> None:
        self.outer.reset()
        self.inner.reset()

    def update(self, setpoint: float, position: float, velocity: float, t: float,
               feedforward: float = 0.0) -> AxisTerms:
        """``feedforward``: the set point's velocity (m/s), added to the outer loop's output
        within the same limit."""
        outer = self.outer.update(setpoint, position, t)
        limit = self.outer.gains.output_limit
        desired = min(max(outer.output + feedforward, -limit), limit)
        inner = self.inner.update(desired, velocity, t)
        return AxisTerms(setpoint, position, desired, outer, inner, feedforward)


class Cascade:
    """Both axes: ``update`` with a measurement (plate frame, m and m/s) taken at ``t``, and
    the set point's motion if it moves."""

    def __init__(self, control: ObjectControl):
        self.control = control
        self.axes = (AxisCascade(control), AxisCascade(control))
        self.reset()

    def reset(self) -> None:
        for axis in self.axes:
            axis.reset()
        self._slopes = (0.0, 0.0)  # rad, the low-passed inner outputs
        self._last_t: float | None = None
        self._moving = True  # the object's last measured speed was above friction_speed

    def update(self, setpoint: np.ndarray, position: np.ndarray, velocity: np.ndarray,
               t: float, motion: SetpointMotion | None = None) -> CascadeOutput:
        vx, vy = float(velocity[0]), float(velocity[1])
        moving = math.hypot(vx, vy) > self.control.friction_speed
        if moving and not self._moving and self.control.friction_static > 0.0:
            for axis in self.axes:  # breakaway: see the module's docstring
                axis.inner.integral = 0.0
        self._moving = moving
        feed_v, feed_a = ((0.0, 0.0), (0.0, 0.0)) if motion is None else (
            motion.velocity, motion.acceleration)
        x = self.axes[0].update(float(setpoint[0]), float(position[0]), vx, t, feed_v[0])
        y = self.axes[1].update(float(setpoint[1]), float(position[1]), vy, t, feed_v[1])
        friction = friction_slopes(self.control, (x.velocity_setpoint, y.velocity_setpoint),
                                   (vx, vy))
        per_slope = self.control.acceleration_per_slope
        acceleration = (feed_a[0] / per_slope, feed_a[1] / per_slope)
        slope_x, slope_y = self._filtered(x.inner.output + friction[0] + acceleration[0],
                                          y.inner.output + friction[1] + acceleration[1], t)
        roll, pitch = tilt_for_slopes(slope_x, slope_y, self.control.max_tilt)
        return CascadeOutput(roll, pitch, (x, y), friction, acceleration)

    def _filtered(self, slope_x: float, slope_y: float, t: float) -> tuple[float, float]:
        """The first-order low-pass of the slopes over the time since the last update (the
        first update and a repeated stamp pass the slopes through or hold the last)."""
        tau = self.control.tilt_filter_s
        if self._last_t is None or tau <= 0.0:
            self._slopes = (slope_x, slope_y)
        elif t > self._last_t:
            dt = t - self._last_t
            a = dt / (tau + dt)
            fx, fy = self._slopes
            self._slopes = (fx + a * (slope_x - fx), fy + a * (slope_y - fy))
        self._last_t = t
        return self._slopes


def level_output(setpoint: np.ndarray, position: np.ndarray) -> CascadeOutput:
    """The terms of a level plate (a lost ball): no loop output."""
    axes = tuple(AxisTerms(float(setpoint[i]), float(position[i]), 0.0, ZERO_TERMS, ZERO_TERMS)
                 for i in range(2))
    return CascadeOutput(0.0, 0.0, axes)  # type: ignore[arg-type]
