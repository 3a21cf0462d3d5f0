"""The PID loop and the cascade: step responses, windup, the derivative's filter and kick, the
deadband, variable dt, and the tilt signs against the twin's ball physics."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from test_twin_objects import held_plate

from stewart_cli.control.cascade import Cascade, SetpointMotion, friction_slopes, tilt_for_slopes
from stewart_cli.control.gains import ObjectControl, PidGains
from stewart_cli.control.pid import Pid, apply_deadband
from stewart_cli.experiments.balance import Reference
from stewart_cli.sim.ball import PlateObject
from stewart_cli.sim.params import ObjectParams
from stewart_cli.sim.plant import GRAVITY


def simulate_first_order(pid: Pid, setpoint: float, seconds: float, dt: float = 0.01,
                         gain: float = 1.0) -> list[float]:
    """An integrator plant dy/dt = gain * u under the loop."""
    y, out = 0.0, []
    for k in range(round(seconds / dt)):
        u = pid.update(setpoint, y, k * dt).output
        y += gain * u * dt
        out.append(y)
    return out


def test_proportional_loop_on_an_integrator_reaches_the_setpoint_exponentially():
    response = simulate_first_order(Pid(PidGains(kp=2.0)), 1.0, 3.0)
    assert response[49] == pytest.approx(1 - math.exp(-1.0), abs=0.02)  # one time constant
    assert response[-1] == pytest.approx(1.0, abs=0.01)


def test_integral_removes_a_constant_disturbance():
    pid = Pid(PidGains(kp=2.0, ki=2.0))
    y, dt = 0.0, 0.01
    for k in range(1000):
        y += (pid.update(1.0, y, k * dt).output - 0.5) * dt  # a constant drain of 0.5
    assert y == pytest.approx(1.0, abs=1e-3)
    assert pid.integral == pytest.approx(0.5, abs=1e-2)


def test_output_is_clamped_and_the_integral_does_not_wind_up_while_saturated():
    gains = PidGains(kp=1.0, ki=5.0, output_limit=0.2)
    pid = Pid(gains)
    for k in range(500):  # the plant never responds: a long saturation
        terms = pid.update(10.0, 0.0, k * 0.01)
        assert abs(terms.output) <= 0.2
    assert pid.integral == pytest.approx(0.0)  # saturated from the first step: no growth
    unlimited = Pid(PidGains(kp=1.0, ki=5.0))
    for k in range(500):
        unlimited.update(10.0, 0.0, k * 0.01)
    assert unlimited.integral > 200.0


def test_integral_still_unwinds_while_saturated():
    pid = Pid(PidGains(kp=0.0, ki=1.0, output_limit=1.0))
    pid.integral = 1.0
    pid.update(0.0, 0.0, 0.0)
    pid.update(-5.0, 0.0, 1.0)  # error pulls the output back from the upper limit
    assert pid.integral < 1.0


def test_derivative_acts_on_the_measurement_so_a_setpoint_step_gives_no_kick():
    pid = Pid(PidGains(kp=0.0, kd=1.0, derivative_filter_s=0.0))
    pid.update(0.0, 0.0, 0.0)
    assert pid.update(100.0, 0.0, 0.01).d == 0.0
    assert pid.update(100.0, 0.1, 0.02).d == pytest.approx(-10.0)  # -kd d(measurement)/dt


def test_derivative_filter_smooths_noise():
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1e-3, 400)
    raw, filtered = Pid(PidGains(kp=0.0, kd=1.0, derivative_filter_s=0.0)), \
        Pid(PidGains(kp=0.0, kd=1.0, derivative_filter_s=0.1))
    d_raw = [raw.update(0.0, n, k * 0.01).d for k, n in enumerate(noise)]
    d_filtered = [filtered.update(0.0, n, k * 0.01).d for k, n in enumerate(noise)]
    assert np.std(d_filtered[50:]) < 0.2 * np.std(d_raw[50:])


def test_deadband_zeroes_small_errors_and_is_continuous_outside():
    assert apply_deadband(0.0009, 0.001) == 0.0
    assert apply_deadband(-0.001, 0.001) == 0.0
    assert apply_deadband(0.003, 0.001) == pytest.approx(0.002)
    assert apply_deadband(-0.003, 0.001) == pytest.approx(-0.002)
    pid = Pid(PidGains(kp=1.0, ki=1.0, deadband=0.001))
    for k in range(100):
        terms = pid.update(0.0005, 0.0, k * 0.01)
    assert terms.output == 0.0 and pid.integral == 0.0


def test_variable_dt_and_repeated_stamps():
    pid = Pid(PidGains(kp=0.0, ki=1.0))
    pid.update(1.0, 0.0, 0.0)
    pid.update(1.0, 0.0, 0.02)
    pid.update(1.0, 0.0, 0.07)  # a late frame: a longer step
    assert pid.integral == pytest.approx(0.07)
    again = pid.update(1.0, 0.0, 0.07)  # the same measurement again: nothing changes
    assert pid.integral == pytest.approx(0.07) and again is pid.terms


BALL = ObjectControl(outer=PidGains(kp=1.0), inner=PidGains(kp=0.5, ki=0.5),
                     max_tilt=math.radians(8), hold_lost_s=0.3, lost_s=2.0,
                     reached_tolerance=0.003, reached_hold_s=1.0, settle_tolerance=0.003,
                     settle_hold_s=1.0)


def gravity_in_plate(roll: float, pitch: float) -> tuple[float, float]:
    """The twin's own plate-frame gravity (sim.ball) for a plate held at this tilt: what a
    frictionless puck released on it gains in one step."""
    motion = held_plate(roll, pitch, 1)
    motion[:, 5] = 0.4  # yaw does not matter
    puck = PlateObject("puck", np.zeros(2), ObjectParams(puck_static_friction=0.0,
                                                         puck_kinetic_friction=0.0))
    puck.advance(motion, 0, 1, 1e-3)
    return puck.vx / 1e-3, puck.vy / 1e-3


@pytest.mark.parametrize(("slope_x", "slope_y"), [(0.05, 0.0), (0.0, 0.05), (-0.04, 0.07),
                                                  (0.1, -0.1)])
def test_slopes_give_exactly_that_gravity_along_each_plate_axis(slope_x, slope_y):
    roll, pitch = tilt_for_slopes(slope_x, slope_y, max_tilt=1.0)
    gx, gy = gravity_in_plate(roll, pitch)
    assert gx == pytest.approx(GRAVITY * math.sin(slope_x), rel=1e-9)
    assert gy == pytest.approx(GRAVITY * math.sin(slope_y), rel=1e-9)


def test_tilt_is_limited_to_max_tilt():
    roll, pitch = tilt_for_slopes(0.5, -0.5, max_tilt=0.1)
    assert pitch == 0.1 and roll == pytest.approx(0.1)


@pytest.mark.parametrize("target", [(0.03, 0.0), (0.0, -0.03), (-0.02, 0.025)])
def test_cascade_tilts_the_plate_so_the_twin_ball_rolls_toward_the_setpoint(target):
    """Closed loop on the twin's ball physics alone (a plate that takes the tilt at once)."""
    ball = PlateObject("ball", np.zeros(2), ObjectParams())
    cascade = Cascade(BALL)
    setpoint = np.array(target)
    dt = 0.02
    first = None
    for k in range(500):
        out = cascade.update(setpoint, ball.state.position, ball.state.velocity, k * dt)
        ball.advance(held_plate(out.roll, out.pitch, 20), 0, 1, dt / 20)
        if first is None:
            first = ball.state.velocity.copy()
    assert float(np.dot(first, setpoint)) > 0.0  # the first push is toward the set point
    assert np.linalg.norm(ball.state.position - setpoint) < 1e-3  # rolling resistance: ki


def test_cascade_terms_are_labelled_in_mm_and_degrees():
    out = Cascade(BALL).update(np.array([0.01, 0.0]), np.zeros(2), np.zeros(2), 0.0)
    terms = out.terms()
    assert terms["x_error_mm"] == pytest.approx(10.0)
    assert terms["x_velocity_setpoint_mm_s"] == pytest.approx(10.0)  # kp 1 /s
    assert terms["pitch_deg"] == pytest.approx(math.degrees(0.005), rel=1e-3)
    assert terms["roll_deg"] == 0.0


def test_a_moving_setpoints_velocity_and_acceleration_are_fed_forward():
    """The set point's velocity joins the outer loop's output (within its limit), and its
    acceleration becomes the slope that gives a rolling ball that acceleration (5/7 g per
    rad), so the loops' errors need not make them."""
    motion = SetpointMotion(velocity=(0.02, -0.01), acceleration=(0.3, 0.0))
    out = Cascade(BALL).update(np.zeros(2), np.zeros(2), np.zeros(2), 0.0, motion)
    terms = out.terms()
    slope = 0.3 / (5.0 / 7.0 * GRAVITY)
    assert terms["x_velocity_setpoint_mm_s"] == pytest.approx(20.0)
    assert terms["y_velocity_ff_mm_s"] == pytest.approx(-10.0)
    assert terms["x_acceleration_ff_deg"] == pytest.approx(math.degrees(slope))
    assert out.pitch == pytest.approx(0.5 * 0.02 + slope)  # inner kp 0.5 on 20 mm/s
    fast = SetpointMotion(velocity=(0.1, 0.0), acceleration=(0.0, 0.0))
    limited = Cascade(PUCK_P).update(np.zeros(2), np.zeros(2), np.zeros(2), 0.0, fast)
    assert limited.axes[0].velocity_setpoint == pytest.approx(0.06)  # the outer loop's limit


def circle_rms(motion: bool, reference: Reference, seconds: float = 20.0) -> float:
    """The twin's ball (on a plate that takes the tilt at once) led round ``reference`` by the
    cascade, with or without the reference's motion: RMS distance (m) over the second half."""
    ball = PlateObject("ball", reference.at(0.0), ObjectParams())
    cascade, dt, errors = Cascade(BALL), 0.02, []
    for k in range(round(seconds / dt)):
        t = k * dt
        out = cascade.update(reference.at(t), ball.state.position, ball.state.velocity, t,
                             reference.motion(t) if motion else None)
        ball.advance(held_plate(out.roll, out.pitch, 20), 0, 1, dt / 20)
        if t >= seconds / 2:
            errors.append(float(np.linalg.norm(ball.state.position - reference.at(t + dt))))
    return float(np.sqrt(np.mean(np.square(errors))))


def test_a_circle_is_followed_closer_with_its_motion_fed_forward():
    """Feedback alone follows a 30 mm circle in 10 s about its speed over the outer kp behind
    (19 mm/s at 1 /s); with its velocity and acceleration fed forward it is a fraction of that."""
    circle = Reference(np.zeros(2), 0.03, 10.0)
    behind, fed = circle_rms(False, circle), circle_rms(True, circle)
    assert behind > 0.01 and fed < 0.2 * behind
    assert Reference(np.zeros(2)).motion(1.0) is None  # a point does not move


def test_a_references_motion_is_the_derivative_of_its_path():
    circle = Reference(np.array([0.01, -0.02]), 0.03, 7.0)
    t, h = 1.3, 1e-5
    motion = circle.motion(t)
    velocity = (circle.at(t + h) - circle.at(t - h)) / (2 * h)
    acceleration = (circle.at(t + h) - 2 * circle.at(t) + circle.at(t - h)) / h**2
    assert motion.velocity == pytest.approx(tuple(velocity), rel=1e-6)
    assert motion.acceleration == pytest.approx(tuple(acceleration), rel=1e-3)


def test_tilt_filter_is_a_first_order_low_pass_over_the_measurement_stamps():
    """A step in the loop's output reaches the plate through exp(-t/tau)-like steps of
    dt/(tau+dt) per measurement, so a 45 Hz measurement's noise is not passed on whole."""
    filtered = replace(BALL, tilt_filter_s=0.1)
    plain, smooth = Cascade(BALL), Cascade(filtered)
    setpoint, zeros = np.array([0.01, 0.0]), np.zeros(2)
    first = smooth.update(setpoint, zeros, zeros, 0.0)
    assert first.pitch == plain.update(setpoint, zeros, zeros, 0.0).pitch  # no history yet
    smooth.reset()
    smooth.update(np.zeros(2), zeros, zeros, 0.0)  # level
    step = smooth.update(setpoint, zeros, zeros, 0.02)
    raw = plain.update(setpoint, zeros, zeros, 0.02).pitch
    assert step.pitch == pytest.approx(raw * 0.02 / (0.1 + 0.02), rel=1e-6)
    again = smooth.update(setpoint, zeros, zeros, 0.02)  # a repeated stamp holds
    assert again.pitch == step.pitch


PUCK_P = replace(BALL, inner=PidGains(kp=0.6, output_limit=0.26), max_tilt=0.26,
                 outer=PidGains(kp=2.5, output_limit=0.06, deadband=0.0007))


def test_friction_is_fed_forward_along_the_desired_velocity():
    """Static while at rest, kinetic while sliding, faded in over friction_fade of desired
    speed, nothing at a reached set point."""
    control = replace(BALL, friction_static=0.1, friction_kinetic=0.04, friction_speed=0.005,
                      friction_fade=0.005)
    toward = np.array([0.03, -0.04])  # 50 mm/s
    assert friction_slopes(control, toward, np.zeros(2)) == pytest.approx([0.06, -0.08])
    assert friction_slopes(control, toward, np.array([0.0, -0.006])) == pytest.approx(
        [0.024, -0.032])
    assert friction_slopes(control, toward / 20, np.zeros(2)) == pytest.approx([0.03, -0.04])
    assert list(friction_slopes(control, np.zeros(2), np.zeros(2))) == [0.0, 0.0]
    out = Cascade(control).update(np.array([0.01, 0.0]), np.zeros(2), np.zeros(2), 0.0)
    assert out.terms()["x_friction_deg"] == pytest.approx(math.degrees(0.1))
    assert out.terms()["y_friction_deg"] == 0.0


def settle_puck(control: ObjectControl, target: np.ndarray, seconds: float = 6.0
                ) -> np.ndarray:
    """The twin's puck under the cascade on a plate that takes the tilt at once; where it
    ends."""
    puck = PlateObject("puck", np.zeros(2), ObjectParams())
    cascade = Cascade(control)
    dt = 0.02
    for k in range(round(seconds / dt)):
        out = cascade.update(target, puck.state.position, puck.state.velocity, k * dt)
        puck.advance(held_plate(out.roll, out.pitch, 20), 0, 1, dt / 20)
    return puck.state.position


def test_a_puck_stuck_by_friction_is_moved_only_with_the_feed_forward():
    """Without an integral, a velocity loop alone never tilts past the puck's breakaway
    (0.12); the static feed-forward breaks it free and brings it from 50 mm to within 3 mm of
    the set point (the last millimetres, where the fade weakens it, are the integral's)."""
    target = np.array([0.04, -0.03])
    assert list(settle_puck(PUCK_P, target)) == [0.0, 0.0]
    fed = replace(PUCK_P, friction_static=0.125, friction_kinetic=0.06)
    assert np.linalg.norm(settle_puck(fed, target) - target) < 3e-3


@pytest.mark.parametrize("static", [0.1, 0.0])
def test_the_inner_integrals_are_dropped_when_a_puck_breaks_away(static):
    """Stuck, the integral winds up against static friction; once the measured speed passes
    friction_speed it would only throw the puck past the set point, so it goes (an object
    without static friction, a ball, keeps it)."""
    control = replace(BALL, friction_static=static, friction_kinetic=0.04,
                      friction_speed=0.005)
    cascade = Cascade(control)
    target, stuck = np.array([0.02, -0.01]), np.zeros(2)
    for k in range(50):  # 1 s stuck 22 mm off
        cascade.update(target, stuck, np.zeros(2), 0.02 * k)
    wound = [axis.inner.integral for axis in cascade.axes]
    assert min(abs(w) for w in wound) > 0.004  # rad: 0.01 and 0.005
    cascade.update(target, stuck, np.array([0.006, 0.0]), 1.0)  # it slides
    after = [axis.inner.integral for axis in cascade.axes]
    one_step = [abs(axis.inner.gains.ki * axis.inner.terms.error * 0.02) for axis in cascade.axes]
    if static:
        assert all(abs(a) <= s + 1e-12 for a, s in zip(after, one_step, strict=True))
    else:
        assert all(abs(a) > abs(w) for a, w in zip(after, wound, strict=True))
