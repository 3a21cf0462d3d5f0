"""Ball and puck on the plate: the 5/7 law, friction, stick-slip, the fence, impulses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_twin_support import platform_config, symmetric_sim_config

from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.sim.ball import PlateObject
from stewart_cli.sim.params import ObjectParams
from stewart_cli.sim.plant import GRAVITY
from stewart_cli.sim.platform import SimPlatform

DT = 1e-3


def tilted_plate(pitch: float, steps: int) -> np.ndarray:
    """The motion (pose, rate, acceleration per step) of a plate held still at a pitch."""
    return held_plate(0.0, pitch, steps)


def held_plate(roll: float, pitch: float, steps: int) -> np.ndarray:
    motion = np.zeros((steps, 18))
    motion[:, 2:5] = 0.27, roll, pitch
    return motion


def roll_for(obj: PlateObject, pitch: float, seconds: float) -> float:
    """Acceleration along the plate x axis from the velocity gained in ``seconds``."""
    steps = round(seconds / DT)
    obj.advance(tilted_plate(pitch, steps), 0, 1, DT)
    return obj.vx / seconds


@pytest.mark.parametrize("degrees", [1.0, 3.0, 8.0])
def test_ball_accelerates_at_five_sevenths_g_sin_theta(degrees: float):
    theta = math.radians(degrees)
    params = ObjectParams()
    ball = PlateObject("ball", np.zeros(2), params)
    accel = roll_for(ball, theta, 0.3)
    expected = 5.0 / 7.0 * GRAVITY * (math.sin(theta)
                                     - params.rolling_resistance * math.cos(theta))
    assert accel == pytest.approx(expected, rel=0.01)
    assert accel == pytest.approx(5.0 / 7.0 * GRAVITY * math.sin(theta),
                                  rel=0.01 + params.rolling_resistance / math.tan(theta))
    assert ball.vy == 0.0


def test_ball_on_the_twin_rolls_down_the_commanded_tilt():
    """End to end: the rigid IK tilts the soft plate; the ball follows the *true* tilt."""
    config = platform_config()
    kinematics = RigidKinematics(config)
    with SimPlatform(config, symmetric_sim_config()) as sim:
        sim.enable_torque()
        sim.command_joints(kinematics.ik(Pose(z=kinematics.home.z, pitch=math.radians(4))).joints)
        sim.clock.sleep_until(1.5)
        sim.place_object("ball", (0.0, 0.0))
        pitch = sim.true_pose.pitch
        sim.clock.sleep_until(1.8)
        accel = sim.object_state.velocity[0] / 0.3
    c_rr = ObjectParams().rolling_resistance
    expected = 5.0 / 7.0 * GRAVITY * (math.sin(pitch) - c_rr * math.cos(pitch))
    assert accel == pytest.approx(expected, rel=0.01)
    assert math.radians(2) < pitch < math.radians(5)


def test_puck_sticks_below_its_breakaway_tilt_and_slides_above():
    params = ObjectParams()
    breakaway = math.atan(params.puck_static_friction)
    below = PlateObject("puck", np.zeros(2), params)
    roll_for(below, breakaway - math.radians(0.5), 0.5)
    above = PlateObject("puck", np.zeros(2), params)
    accel = roll_for(above, breakaway + math.radians(0.5), 0.5)
    assert below.vx == 0.0 and below.x == 0.0
    theta = breakaway + math.radians(0.5)
    kinetic = GRAVITY * (math.sin(theta) - params.puck_kinetic_friction * math.cos(theta))
    assert accel == pytest.approx(kinetic, rel=1e-6)


def test_sliding_puck_sticks_again_when_friction_stops_it():
    """Stick-slip: a puck pushed on a plate tilted below breakaway slides, stops, stays."""
    params = ObjectParams()
    puck = PlateObject("puck", np.zeros(2), params)
    puck.apply_impulse(np.array([0.01, 0.0]))  # 0.2 m/s for the 50 g puck
    assert puck.vx == pytest.approx(0.2)
    positions = puck.advance(tilted_plate(math.radians(2.0), 1000), 0, 1, DT)
    stopped = positions[-1][0]
    decel = GRAVITY * (params.puck_kinetic_friction * math.cos(math.radians(2))
                       - math.sin(math.radians(2)))
    assert stopped == pytest.approx(0.2**2 / (2 * decel), rel=0.02)
    assert puck.vx == 0.0 and positions[-1] == positions[-200]


def test_impulse_sets_a_rolling_ball_at_five_sevenths_of_its_free_speed():
    params = ObjectParams()
    ball = PlateObject("ball", np.zeros(2), params)
    ball.apply_impulse(np.array([0.0, 0.01]))
    assert ball.vy == pytest.approx(5.0 / 7.0 * 0.01 / params.ball_mass_kg)


def test_fence_keeps_the_ball_on_the_plate_and_bounces_it():
    params = ObjectParams()
    ball = PlateObject("ball", np.zeros(2), params)
    ball.apply_impulse(np.array([0.0, 0.03]))  # ~0.5 m/s toward the +y edge (corners at 0 deg)
    positions = np.array(ball.advance(tilted_plate(0.0, 1500), 0, 1, DT))
    apothem = params.fence_circumradius_m * math.cos(math.pi / 6)
    assert positions[:, 1].max() == pytest.approx(apothem - params.ball_radius_m, abs=1e-3)
    assert positions[:, 1].max() <= apothem - params.ball_radius_m + 1e-12
    assert ball.vy < 0.0  # it came back
    assert abs(ball.vy) < 0.6 * 0.03 * 5 / 7 / params.ball_mass_kg  # restitution lost speed


def test_ball_on_a_level_plate_stays_put():
    config = platform_config()
    with SimPlatform(config, symmetric_sim_config()) as sim:
        sim.enable_torque()
        sim.place_object("ball", (0.05, -0.03))
        sim.clock.sleep_until(3.0)
        state = sim.object_state
    assert np.allclose(state.position, [0.05, -0.03], atol=1e-6)
    assert np.allclose(state.velocity, 0.0, atol=1e-6)
