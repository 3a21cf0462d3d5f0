"""The plate's modal damping: each mode damped by the kind of motion it is (sim/plant.py)."""

from __future__ import annotations

import numpy as np
import pytest
from test_twin_support import platform_config

from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.sim.params import SimConfig
from stewart_cli.sim.plant import Plant, PlateDynamics, _modal_damping

RATIOS = np.array([0.2, 0.2, 0.3, 0.25, 0.25, 0.45])  # x, y, z, roll, pitch, yaw


def mode_ratios(mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """Damping ratios of the second-order system's modes, ascending in frequency."""
    n = len(mass)
    state = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(mass, stiffness), -np.linalg.solve(mass, damping)]])
    poles = np.linalg.eigvals(state)
    poles = poles[poles.imag > 0]
    poles = poles[np.argsort(np.abs(poles))]
    return -poles.real / np.abs(poles)


def test_uncoupled_modes_get_their_own_coordinates_ratio():
    mass = np.diag([1.0, 1.0, 1.0, 0.011, 0.024, 0.02])
    omega = 2 * np.pi * np.array([5.0, 5.5, 26.0, 19.0, 12.0, 8.0])
    stiffness = mass * omega**2
    ratios = mode_ratios(mass, _modal_damping(mass, stiffness, RATIOS), stiffness)
    expected = RATIOS[np.argsort(omega)]
    assert ratios == pytest.approx(expected, rel=1e-9)


def test_a_coupled_mode_is_damped_by_its_kinetic_energy_share():
    """Two coordinates with equal mass and a mode moving both equally: the mean ratio."""
    mass = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    stiffness = np.diag([350.0, 200.0, 700.0, 800.0, 900.0, 350.0])
    stiffness[0, 5] = stiffness[5, 0] = -50.0  # x and yaw: modes (1, 1) at 300, (1, -1) at 400
    ratios = mode_ratios(mass, _modal_damping(mass, stiffness, RATIOS), stiffness)
    mean = 0.5 * (RATIOS[0] + RATIOS[5])
    assert sorted(ratios) == pytest.approx(sorted([mean, mean, 0.2, 0.3, 0.25, 0.25]),
                                           rel=1e-9)


def home_mode_ratios(sim: SimConfig) -> np.ndarray:
    """Damping ratios of the plate's modes at home on the twin, ascending in frequency."""
    config = platform_config()
    joints = RigidKinematics(config).ik(RigidKinematics(config).home).joints
    dynamics = PlateDynamics(Plant(config, sim, seed=0), joints, 1e-3)
    acceleration = dynamics.acceleration_map[0]  # (6, 12): d accel / d (pose, rate)
    state = np.vstack([np.hstack([np.zeros((6, 6)), np.eye(6)]), acceleration])
    poles = np.linalg.eigvals(state)
    poles = poles[poles.imag > 0]
    poles = poles[np.argsort(np.abs(poles))]
    return -poles.real / np.abs(poles)


def test_the_shipped_twins_modes_ring_sway_least_and_yaw_most():
    """The shipped per-kind ratios (sim.toml, fit to the paper's kind of Bode figure): the two
    lowest modes (sway, ~5 Hz) ring with about the sway ratio and the yaw mode is damped near
    the yaw ratio, so a sweep shows peaks that one ratio would flatten."""
    ratios = home_mode_ratios(SimConfig())
    assert ratios[:2] == pytest.approx([0.22] * 2, abs=0.04)
    assert ratios[2] == pytest.approx(0.44, abs=0.04)  # yaw, ~8 Hz
    assert ratios.max() - ratios.min() > 0.15


def test_a_twin_with_no_kind_set_damps_every_mode_alike():
    """A kind left unset takes damping_ratio: with none set, every mode rings alike."""
    shipped = SimConfig()
    strut = shipped.strut.model_copy(update={
        "sway_damping_ratio": None, "heave_damping_ratio": None, "tilt_damping_ratio": None,
        "yaw_damping_ratio": None})
    ratios = home_mode_ratios(shipped.model_copy(update={"strut": strut}))
    assert ratios == pytest.approx([shipped.strut.damping_ratio] * 6, abs=1e-6)
