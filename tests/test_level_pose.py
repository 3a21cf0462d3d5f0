"""The level pose the ball controllers tilt about: where the IK model itself rests the plate
at the home joints (kinematics/level.py), so `--ik learned` traces as `--ik rigid` does."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from test_learned_ik import constant_model

from stewart_cli.errors import UnreachablePoseError
from stewart_cli.kinematics.learned import LearnedKinematics
from stewart_cli.kinematics.level import level_pose
from stewart_cli.kinematics.registry import load
from stewart_cli.kinematics.rigid import RigidKinematics

from clirun import assert_contract, stewart
from conftest import CALIBRATION


def test_the_rigid_models_level_pose_is_its_home(config):
    rigid = RigidKinematics(config)
    assert level_pose(rigid) == rigid.home


@pytest.mark.parametrize("name", ["learned", "residual"])
def test_a_learned_model_levels_the_plate_where_it_maps_the_home_joints(config, name):
    """The shipped models' data knows the twin's plate rests about 18 mm below the rigid home
    at the home joints (the shipped length map is not calibrated): they answer the rigid home
    with joints near the top of their range, and the level pose with the home joints."""
    model = load(name, config, CALIBRATION)
    level = level_pose(model)
    home_joints = config.home_joints()
    np.testing.assert_allclose(model.ik(level).joints, home_joints, atol=1e-5)
    assert 10.0 < (model.home.z - level.z) * 1e3 < 25.0
    assert np.degrees(model.ik(model.home).joints - home_joints).min() > 30.0


def test_a_model_that_maps_no_pose_to_the_home_joints_is_refused_saying_what_to_do(config):
    model = LearnedKinematics(constant_model(120.0), config)  # every pose: 120 deg; home 134.6
    with pytest.raises(UnreachablePoseError, match=r"maps no pose near home to the home "
                                                   r"joints .*stewart ik train.*--ik rigid"):
        level_pose(model)


def test_trace_with_the_learned_model_names_the_tilt_it_reaches_and_traces_with_it(tmp_path):
    """The shipped puck limit (15 deg of command) is beyond the learned model's data at home:
    refused before anything moves, naming the tilt it does reach; with that limit the same
    letter is traced and the puck kept."""
    trajectory = tmp_path / "h.toml"
    trajectory.write_text(
        'schema_version = 1\nname = "H"\nobject = "puck"\nunits = "mm"\nframe = "plate"\n'
        'dwell_s = 4.0\n\n[[segments]]\nname = "H"\n'
        "waypoints = [[-60.0, -40.0], [-60.0, -20.0], [-60.0, 0.0], [-40.0, 0.0], "
        "[-20.0, 0.0], [0.0, 0.0]]\n")
    base = ["--no-record", "--ik", "learned"]
    args = [*base, "trace", str(trajectory), "--json"]
    refused = stewart(args)
    assert_contract(refused, args)
    assert refused.code == 3 and "nothing moved" in refused.stderr
    reach = float(re.search(r"the learned IK model reaches (\d+\.\d) deg", refused.stderr)[1])
    assert 3.0 < reach < 15.0
    script = f"gains set puck.max_tilt_deg {reach}\ntrace {trajectory} --json\n"
    result = stewart([*base, "shell"], stdin=script)
    assert result.code == 0, result.stderr
    traced = json.loads(result.stdout.splitlines()[-1])
    assert traced["status"] == "ok" and traced["mse_cm2"] < 0.1
