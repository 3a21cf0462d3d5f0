"""The rigid strut-map fit (stewart_cli.kinematics.fit) on synthetic data with a known map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_twin_support import symmetric_sim_config

from stewart_cli.config import PlatformConfig, StrutConfig, load_platform_config
from stewart_cli.datasets.sampling import raster_joints
from stewart_cli.datasets.synthetic import StaticTwin
from stewart_cli.experiments.protocols import drive
from stewart_cli.experiments.rigid_calibration import (
    ANCHOR_STEPS,
    HOME_CHECKS,
    HOME_SOURCE,
    calibration_targets,
    rigid_calibration,
    visit_count,
)
from stewart_cli.kinematics.fit import fit_strut_map, measured_lengths
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.sim.params import load_sim_config
from stewart_cli.sim.plant import Plant, equilibrium

from conftest import CALIBRATION

TRUE_L0_MM = [239.0, 241.5, 240.2, 242.8, 238.4, 240.9]
TRUE_MM_PER_DEG = [0.281, 0.295, 0.288, 0.301, 0.279, 0.292]


def known(config: PlatformConfig) -> PlatformConfig:
    return config.model_copy(update={"struts": StrutConfig(
        length_at_zero_mm=TRUE_L0_MM, mm_per_deg=TRUE_MM_PER_DEG)})


def synthetic(config: PlatformConfig, count: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Poses around home and the joints the known map gives them: a platform that is rigid."""
    rng = np.random.default_rng(4)
    home = config.home.pose().as_array()
    poses = home + rng.uniform(-1, 1, (count, 6)) * np.array([0.03, 0.03, 0.03, 0.15, 0.15,
                                                              0.15])
    return RigidKinematics(known(config)).ik_batch(poses).joints, poses


def test_a_rigid_platform_gives_back_its_map(config: PlatformConfig):
    joints, poses = synthetic(config)
    fit = fit_strut_map(config, joints, poses)
    assert fit.length_at_zero_mm == pytest.approx(TRUE_L0_MM, abs=1e-6)
    assert fit.mm_per_deg == pytest.approx(TRUE_MM_PER_DEG, abs=1e-8)
    assert max(fit.residual_rms_mm) < 1e-6 and fit.samples == len(joints)
    # The fitted model commands the poses it was fitted on.
    again = RigidKinematics(fit.apply(config)).ik_batch(poses).joints
    assert np.allclose(again, joints, atol=math.radians(0.01))


def test_struts_squeezed_by_conflicting_commands_do_not_pull_the_line(config: PlatformConfig):
    """A tenth of the rows have one strut 20 mm shorter than its map (compressed): the soft-L1
    loss keeps the fit near the true map where plain least squares would shift it."""
    joints, poses = synthetic(config, 400)
    lengths = measured_lengths(config, poses)
    rows = np.arange(0, len(joints), 10)
    struts = rows % 6
    squeezed = joints.copy()
    # The command that asked for 20 mm more than the strut reached.
    metres_per_rad = np.array(TRUE_MM_PER_DEG)[struts] / 1000.0 * 180.0 / math.pi
    squeezed[rows, struts] += 0.020 / metres_per_rad
    fit = fit_strut_map(config, squeezed, poses)
    assert fit.length_at_zero_mm == pytest.approx(TRUE_L0_MM, abs=0.3)
    assert fit.mm_per_deg == pytest.approx(TRUE_MM_PER_DEG, abs=0.003)
    assert max(fit.residual_median_mm) < 0.1  # the unsqueezed rows still lie on the line
    assert lengths.shape == (len(joints), 6)


def test_the_fit_writes_platform_toml_and_keeps_its_comments(config: PlatformConfig,
                                                            calibration_copy: Path):
    joints, poses = synthetic(config)
    path = calibration_copy / "platform.toml"
    fit_strut_map(config, joints, poses).write(path, "tests: synthetic fit")
    written = load_platform_config(calibration_copy)
    assert written.struts.length_at_zero_mm == pytest.approx(TRUE_L0_MM, abs=1e-3)
    assert written.meta.produced_by == "tests: synthetic fit"
    assert "# Strut length, anchor to anchor" in path.read_text()


def test_bad_data_is_refused_with_the_reason(config: PlatformConfig):
    joints, poses = synthetic(config)
    with pytest.raises(ValueError, match="row for row"):
        fit_strut_map(config, joints, poses[:-1])
    with pytest.raises(ValueError, match="finite"):
        fit_strut_map(config, np.where(joints == joints[0, 0], np.nan, joints), poses)
    still = joints.copy()
    still[:, 2] = 1.0
    with pytest.raises(ValueError, match="joint 3 spans 0.0 deg"):
        fit_strut_map(config, still, poses)


def test_the_ik_consistent_protocol_recovers_the_strut_map_a_raster_fit_misses(
        config: PlatformConfig):
    """A twin whose struts extend linearly and are stiff axially has a known strut map. Fitted
    to the raster's static equilibria the map comes out far too flat (struts fighting under
    conflicting commands: two thirds of the slope here, a third on the shipped twin); commanded
    through the rigid IK and refitted, round by round, it comes back within what the bending of
    the clamped struts leaves (2.5 mm, 5 %), and the model's home is where the plate sits."""
    per_rad = 0.0168  # m/rad: the paper's 79 mm of z over 270 degrees
    twin = symmetric_sim_config(extension_convexity_m_per_rad2=0.0, extension_per_rad_m=per_rad,
                                extension_saturation_m=100.0, axial_stiffness_n_per_m=26000.0,
                                yaw_twist_coupling=0.0)
    p, hours = twin.strut, twin.plate.wear_hours
    true_l0 = (p.rest_length_at_zero_m
               + p.wear_lengthening_m * (1 - math.exp(-hours / p.wear_time_constant_h))) * 1e3
    true_slope = per_rad * 1e3 * math.pi / 180.0
    commands = raster_joints(config)[::8]
    raster = fit_strut_map(config, commands, equilibrium(commands, Plant(config, twin)).poses)
    assert max(raster.mm_per_deg) < 0.75 * true_slope
    home = RigidKinematics(config).home
    result = drive(rigid_calibration(config, calibration_targets(home, 60), rounds=3),
                   StaticTwin(config, twin).measure)
    assert len(result.rounds) == 3
    assert result.fit.length_at_zero_mm == pytest.approx([true_l0] * 6, abs=2.5)
    assert result.fit.mm_per_deg == pytest.approx([true_slope] * 6, rel=0.05)
    home_mm, home_deg = result.home_error_mm_deg()
    assert home_mm < 2.0 and home_deg < 0.3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_anchoring_at_home_removes_the_home_error_a_line_leaves(config: PlatformConfig, seed: int):
    """On the shipped twin (its struts bend, its extension is convex) a line fitted over the
    working range leaves the model's home 1.4-2.1 mm and 0.4-0.6 deg from where the plate sits at
    its home joints; anchoring the map there, step by step, brings it within the paper's
    "appropriately calibrated" figures (the targets: 2 mm and 0.3 deg)."""
    twin = StaticTwin(config, load_sim_config(CALIBRATION / "sim.toml"), seed)
    targets = calibration_targets(RigidKinematics(config).home, 60)
    line = drive(rigid_calibration(config, targets, rounds=3, anchor_steps=0), twin.measure)
    anchored = drive(rigid_calibration(config, targets, rounds=3), twin.measure)
    line_mm, line_deg = line.home_error_mm_deg()
    assert line_mm > 1.0 and line_deg > 0.4
    assert anchored.rounds == line.rounds and line.fit == line.rounds[-1]
    assert 1 <= len(anchored.anchor_errors) <= ANCHOR_STEPS
    home_mm, home_deg = anchored.home_error_mm_deg()
    assert home_mm < 0.5 and home_deg < 0.2
    # The slopes are the fit's; only the offsets moved, by a few millimetres (the plate follows
    # a change of strut length only in part, so the yaw takes more length than it would rigid).
    assert anchored.fit.mm_per_deg == line.fit.mm_per_deg
    assert np.abs(np.subtract(anchored.fit.length_at_zero_mm, line.fit.length_at_zero_mm)
                  ).max() < 5.0


def test_home_is_reached_from_the_last_move_and_checked_after_several(config: PlatformConfig):
    """The calibration's home visits come straight from the pose before them, as `stewart home`
    does after a move, not from the neutral of the calibration being replaced (the old home
    joints, 50 degrees away on the shipped folder: from there the struts' memory put the plate
    1.9 mm from where operators then found it); and it reports home as reached after
    HOME_CHECKS different targets, not only after its own anchoring visit."""
    twin = StaticTwin(config, load_sim_config(CALIBRATION / "sim.toml"))
    visits: list = []

    def measure(visit):
        visits.append(visit)
        return twin.measure(visit)

    targets = calibration_targets(RigidKinematics(config).home, 20)
    result = drive(rigid_calibration(config, targets, rounds=1), measure)
    homes = [v for v in visits if v.source == HOME_SOURCE]
    assert homes and not any(v.from_neutral for v in homes)
    assert len(result.home_checks) == HOME_CHECKS
    checks = visits[-2 * HOME_CHECKS:]
    assert [v.source for v in checks] == ["home check", HOME_SOURCE] * HOME_CHECKS
    assert len(visits) <= visit_count(1, 20)
    after_mm, after_deg = result.home_after_moves_mm_deg()
    assert result.summary()["home_after_moves_mm"] == after_mm
    assert after_mm >= 0.0 and after_deg >= 0.0
