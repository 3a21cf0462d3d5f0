"""The twin's shortcuts against the plain ways they stand for: the constant-input map, the
zero-order hold in scaled coordinates, and servo samples a run never reads."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from test_twin_integration import plate_continuous, random_system
from test_twin_support import platform_config

from stewart_cli.sim.linear import rate_scale, zero_order_hold
from stewart_cli.sim.params import SimConfig
from stewart_cli.sim.plant import Plant
from stewart_cli.sim.platform import SimPlatform


@pytest.mark.parametrize("trailing", [(), (3,)])
def test_the_constant_input_map_equals_the_full_map_with_the_input_repeated(trailing):
    rng = np.random.default_rng(5)
    system = random_system(rng, states=6, n_var=2, n_const=3, outputs=4, finals=3)
    for n in (1, 7, 20):
        head = rng.normal(size=(9, *trailing))
        varying = rng.normal(size=(2, *trailing))
        repeated = np.concatenate([head, np.concatenate([varying] * n)])
        out, final = system.apply(repeated, n)
        held_out, held_final = system.apply_constant(np.concatenate([head, varying]), n)
        assert np.allclose(held_out, out, rtol=1e-12, atol=1e-12), n
        assert np.allclose(held_final, final, rtol=1e-12, atol=1e-12), n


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
