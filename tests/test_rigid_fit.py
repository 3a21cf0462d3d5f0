"""The rigid strut-map fit (stewart_cli.kinematics.fit) on synthetic data with a known map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.config import PlatformConfig, StrutConfig, load_platform_config
from stewart_cli.kinematics.fit import fit_strut_map, measured_lengths
from stewart_cli.kinematics.rigid import RigidKinematics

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
