"""The twin's shortcuts against the plain ways they stand for: the zero-order hold in scaled
coordinates, servo samples a run never reads, and the linear plate's
trust region."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from test_twin_integration import plate_continuous
from test_twin_support import platform_config

from stewart_cli.datasets.sampling import raster_joints
from stewart_cli.sim import plant
from stewart_cli.sim import platform as platform_module
from stewart_cli.sim.linear import MAX_CHUNK, REST_CHUNK, rate_scale, zero_order_hold
from stewart_cli.sim.params import SimConfig
from stewart_cli.sim.plant import Plant
from stewart_cli.sim.platform import SimPlatform


def test_the_plate_hold_in_rate_scaled_coordinates_matches_the_exponential():
    config = platform_config()
    a, b = plate_continuous(Plant(config, SimConfig()), config.home_joints())
    ns = len(a)
    augmented = np.zeros((ns + b.shape[1], ns + b.shape[1]))
    augmented[:ns, :ns], augmented[:ns, ns:] = a, b
    exact = expm(augmented * 1e-3)
    scale = rate_scale(a[6:, :6])
    assert set(np.log2(scale)) <= set(range(-64, 64))  # powers of two: the scaling is exact
    phi, gamma = zero_order_hold(a, b, 1e-3, scale)
    assert np.abs(phi - exact[:ns, :ns]).max() <= 1e-14 * np.abs(exact[:ns, :ns]).max()
    assert np.abs(gamma - exact[:ns, ns:]).max() <= 1e-14 * np.abs(exact[:ns, ns:]).max()


def test_unread_servo_samples_do_not_pile_up_and_the_next_read_is_the_latest_due():
    """A raster hold never reads the joints: the twin keeps only what a later read could
    return, and that read sees the same state as a twin read at every sample."""
    config = platform_config()
    goal = np.full(6, math.radians(150))
    with (SimPlatform(config, seed=2) as quiet, SimPlatform(config, seed=2) as polled):
        for platform in (quiet, polled):
            platform.enable_torque()
            platform.command_joints(goal)
        for k in range(1, 301):
            quiet.clock.sleep_until(k / 100)
            polled.clock.sleep_until(k / 100)
            polled.read_joints()
            assert len(quiet._samples) <= 2
        late, seen = quiet.read_joints(), polled.read_joints()
    assert late.stamp == seen.stamp
    for field in ("angles", "velocities", "currents", "temperatures"):
        np.testing.assert_array_equal(getattr(late, field), getattr(seen, field))


@pytest.mark.parametrize("combination", [16, 1000])
def test_a_raster_hold_rests_where_a_twin_with_a_twenty_times_tighter_trust_region_does(
        monkeypatch, combination):
    """The linear plate's bounds are wide enough to be cheap and tight enough for statics: the
    servos' load torque follows the linearisation chunk by chunk, so the pose a raster
    combination rests at after its 3 s hold does not depend on where the last re-linearisation
    fell (with the torque held between re-linearisations, combination 16 rests 0.8 mm and 0.15
    deg off)."""
    config = platform_config()
    joints = raster_joints(config)[combination]

    def rest_pose() -> np.ndarray:
        with SimPlatform(config, seed=0) as sim:
            sim.enable_torque()
            sim.command_joints(joints)
            sim.clock.sleep_until(3.0)
            return sim.true_pose.as_array()

    shipped = rest_pose()
    monkeypatch.setattr(plant, "TRUST_TESTS", plant.TRUST_TESTS * 20.0)
    monkeypatch.setattr(plant, "LOOK_AHEAD", plant.LOOK_AHEAD / 20.0)
    tight = rest_pose()
    assert np.abs(shipped[:3] - tight[:3]).max() < 0.3e-3
    assert np.degrees(np.abs(shipped[3:] - tight[3:])).max() < 0.06


def test_slewing_servos_re_linearise_the_plate_ahead_of_them(monkeypatch):
    """A new linearisation point lies toward the servos' goals (PlateDynamics.settle), so a
    slew crosses the joints' whole trust region: ten raster holds re-linearise about 100 times
    (122 with the hysteresis offset's bound at 1e-2, 161 with the point at the present joints as
    well, 254 before the load torque followed the linearisation)."""
    config = platform_config()
    count = 0
    linearise = plant.PlateDynamics.linearise

    def counted(self, *args):  # noqa: ANN001, ANN002, ANN202 - the wrapped method
        nonlocal count
        count += 1
        linearise(self, *args)

    monkeypatch.setattr(plant.PlateDynamics, "linearise", counted)
    with SimPlatform(config, seed=0) as sim:
        sim.enable_torque()
        for joints in raster_joints(config)[:10]:
            sim.command_joints(joints)
            sim.clock.sleep_until(sim.clock.now() + 3.0)
    assert count < 120


def test_a_platform_at_rest_runs_long_chunks_and_a_goal_on_its_way_ends_them(monkeypatch):
    """Once the servos stand at their goals and the plate has stopped ringing, chunks are
    REST_CHUNK steps (a raster hold's last second costs a fifth of the chunks); a goal sent
    ends that at once, so a slew is never integrated in a long chunk. (Servos stalled against
    conflicting struts, as in combination 16, creep and keep short chunks.)"""
    config = platform_config()
    lengths: list[int] = []
    chunk = SimPlatform._chunk

    def counted(self, n, switch):  # noqa: ANN001, ANN202 - the wrapped method
        lengths.append(n)
        chunk(self, n, switch)

    monkeypatch.setattr(SimPlatform, "_chunk", counted)
    with SimPlatform(config, seed=0) as sim:
        sim.enable_torque()
        sim.command_joints(raster_joints(config)[2000])
        sim.clock.sleep_until(3.0)
        # the last chunk ends at 3 s
        assert lengths[0] == MAX_CHUNK and lengths[-5:-1] == [REST_CHUNK] * 4
        del lengths[:]
        sim.command_joints(raster_joints(config)[1000])
        sim.clock.sleep_until(3.5)
    assert lengths[:20] == [MAX_CHUNK] * 20


@pytest.mark.parametrize("combination", [2000, 3000])
def test_long_chunks_at_rest_leave_a_raster_hold_where_short_ones_do(monkeypatch, combination):
    """The hysteresis, load torque and trust region are updated once per chunk; at rest they
    do not move, so 100 ms chunks there rest the plate where 20 ms chunks do."""
    config = platform_config()
    joints = raster_joints(config)[combination]

    def rest_pose() -> np.ndarray:
        with SimPlatform(config, seed=0) as sim:
            sim.enable_torque()
            sim.command_joints(raster_joints(config)[0])
            sim.clock.sleep_until(3.0)
            sim.command_joints(joints)
            sim.clock.sleep_until(6.0)
            return sim.true_pose.as_array()

    long = rest_pose()
    monkeypatch.setattr(platform_module, "REST_CHUNK", MAX_CHUNK)
    short = rest_pose()
    assert not np.array_equal(long, short)  # the long chunks did run
    assert np.abs(long[:3] - short[:3]).max() < 0.03e-3  # 7 um when written
    assert np.degrees(np.abs(long[3:] - short[3:])).max() < 0.006
