"""Soft-strut statics: equilibria exist everywhere, sag with payload, buckling, determinism."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from test_twin_support import CALIBRATION, platform_config, symmetric_sim_config

from stewart_cli.errors import ConfigError
from stewart_cli.sim.params import SimConfig, load_sim_config
from stewart_cli.sim.plant import RESIDUAL_WEIGHTS, Plant, equilibrium

HOME = np.full(6, math.radians(135.0))


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(platform_config(), SimConfig(), seed=0)


def test_shipped_sim_toml_equals_the_defaults():
    assert load_sim_config(CALIBRATION / "sim.toml") == SimConfig()


def test_bad_sim_toml_names_file_line_and_field(tmp_path: Path):
    text = (CALIBRATION / "sim.toml").read_text().replace(
        "axial_stiffness_n_per_m = 2600.0", "axial_stiffness_n_per_m = -1.0")
    path = tmp_path / "sim.toml"
    path.write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "= -1.0" in t)
    with pytest.raises(ConfigError, match=rf"sim.toml:{line}: strut.axial_stiffness_n_per_m"):
        load_sim_config(path)


def test_every_raster_combination_has_an_equilibrium(plant: Plant):
    joints = np.radians(np.array(list(itertools.product([0, 90, 180, 270], repeat=6)), float))
    result = equilibrium(joints, plant)
    assert result.converged.all()
    assert np.isfinite(result.poses).all()
    assert result.residual.max() < 1e-7
    assert not result.buckled.any()  # the paper's 2 kg working payload is not even on
    z = result.poses[:, 2]
    assert 0.22 < z.min() < 0.25 and 0.30 < z.max() < 0.33


def test_equilibrium_residual_is_below_tolerance(plant: Plant):
    joints = np.random.default_rng(3).uniform(0.0, math.radians(270), (40, 6))
    result = equilibrium(joints, plant, tolerance_n=1e-9)
    wrench, _ = plant.wrench(result.poses, joints)
    assert result.converged.all()
    assert np.max(np.abs(wrench) * RESIDUAL_WEIGHTS) < 1e-9


def test_sag_grows_with_payload():
    plant = Plant(platform_config(), SimConfig(), seed=0)
    heights = []
    for payload in (0.0, 1.0, 2.0, 3.0):
        plant.payload_kg = payload
        heights.append(equilibrium(HOME[None, :], plant).poses[0, 2])
    sag = heights[0] - np.array(heights)
    assert np.all(np.diff(sag) > 0.0)
    assert 0.3e-3 < sag[2] < 3e-3  # about 1 mm with 2 kg on ~3 kN/m struts


def test_wear_lengthens_and_softens_the_struts():
    plant = Plant(platform_config(), SimConfig(), seed=0)
    plant.payload_kg = 2.0
    plant.wear_hours = 0.0
    new = equilibrium(HOME[None, :], plant).poses[0, 2]
    plant.wear_hours = 120.0
    worn = equilibrium(HOME[None, :], plant).poses[0, 2]
    assert worn > new + 1e-3  # lengthening wins over the extra sag


def test_buckling_is_reported_past_the_critical_load_and_not_below():
    critical = 15.0  # N, low enough to reach with a payload at home
    plant = Plant(platform_config(), symmetric_sim_config(
        buckling_load_n=critical, buckling_load_drop_per_rad=0.0), seed=0)
    per_strut_weight = 9.81 / 6.0 / math.cos(math.radians(10.0))  # N per kg, roughly
    light = critical / per_strut_weight * 0.7 - 1.0
    heavy = critical / per_strut_weight * 1.3 - 1.0
    plant.payload_kg = light
    below = equilibrium(HOME[None, :], plant)
    plant.payload_kg = heavy
    above = equilibrium(HOME[None, :], plant)
    assert below.converged.all() and above.converged.all()
    assert not below.buckled.any() and -below.tension.max() < critical
    assert above.buckled.all()
    # The pose reflects it: past the plateau the plate sinks much further per kilogram.
    plant.payload_kg = heavy + 1.0
    deeper = equilibrium(HOME[None, :], plant).poses[0, 2]
    plant.payload_kg = light + 1.0
    shallow = equilibrium(HOME[None, :], plant).poses[0, 2]
    assert above.poses[0, 2] - deeper > 5 * (below.poses[0, 2] - shallow)


def test_a_payload_held_too_high_tips_the_plate_and_its_equilibrium_is_flagged_unstable():
    """An inverted pendulum: 5 kg whose centre of mass sits 3 m above the plate outweighs the
    struts' tilt stiffness; the same 5 kg carried low is held."""
    joints = HOME[None, :]
    for height, stable in ((0.03, True), (3.0, False)):
        sim = SimConfig()
        sim = sim.model_copy(update={"plate": sim.plate.model_copy(
            update={"payload_com_height_m": height})})
        plant = Plant(platform_config(), sim, seed=0)
        plant.payload_kg = 5.0
        result = equilibrium(joints, plant)
        assert result.converged.all()
        assert bool(result.stable[0]) is stable


def test_same_seed_same_struts_other_seed_other_struts():
    joints = np.radians([[30, 200, 90, 250, 10, 135]])
    a = equilibrium(joints, Plant(platform_config(), SimConfig(), seed=7)).poses
    b = equilibrium(joints, Plant(platform_config(), SimConfig(), seed=7)).poses
    c = equilibrium(joints, Plant(platform_config(), SimConfig(), seed=8)).poses
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4
