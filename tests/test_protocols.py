"""The learned-IK experiments' logic, driven by the twin's statics (exact and repeatable)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from stewart_cli.analysis.ik_error import axis_errors
from stewart_cli.datasets.synthetic import StaticTwin
from stewart_cli.errors import UnreachablePoseError
from stewart_cli.experiments.protocols import (
    Visit,
    closed_loop,
    collection,
    drive,
    ik_evaluation,
)
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.base import IKSolution, Reach
from stewart_cli.sim.params import load_sim_config

from conftest import CALIBRATION


@pytest.fixture(scope="module")
def twin(config):
    return StaticTwin(config, load_sim_config(CALIBRATION / "sim.toml"))


class Oracle:
    """An IK model that knows which command reached each target (the ideal learned model);
    ``refuse_every`` > 0 refuses every n-th target it is asked about."""

    name = "oracle"

    def __init__(self, twin, commands, refuse_every=0):  # noqa: ANN001
        self.commands = commands
        self.reached = np.array([twin.measure(Visit(q, "x")).pose for q in commands])
        self.refuse_every, self.asked = refuse_every, 0

    def ik(self, pose: Pose) -> IKSolution:
        self.asked += 1
        if self.refuse_every and self.asked % self.refuse_every == 0:
            return IKSolution(pose, Reach.OUTSIDE_MODEL, None, None, "outside, on purpose")
        index = int(np.argmin(np.abs(self.reached - pose.as_array()).sum(axis=1)))
        return IKSolution(pose, Reach.OK, self.commands[index], None, None)


def random_commands(config, count, seed):  # noqa: ANN001, ANN201
    return np.random.default_rng(seed).uniform(config.joint_min, config.joint_max, (count, 6))


def test_collection_visits_each_command_once_in_order(twin, config):
    commands = random_commands(config, 5, 1)
    seen = []

    def measure(visit):  # noqa: ANN001, ANN202
        seen.append(visit)
        return twin.measure(visit)

    measured = drive(collection(commands, "random"), measure)
    assert [v.source for v in seen] == ["random"] * 5 and all(v.from_neutral for v in seen)
    np.testing.assert_array_equal([m.commanded for m in measured], commands)


def test_evaluation_of_a_perfect_model_is_exact_and_the_rigid_error_is_the_twins(
        twin, config, kinematics):
    commands = random_commands(config, 12, 2)
    result = drive(ik_evaluation(Oracle(twin, commands), kinematics, iter(commands), 12,
                                 config.joint_min, config.joint_max), twin.measure)
    table = result.comparison
    assert table.poses == 12 and max(table.errors.values()) < 1e-9
    assert set(table.improvement_pct.values()) == {100.0}
    rigid = np.clip(kinematics.ik_batch(result.targets).joints, config.joint_min,
                    config.joint_max)
    reached = np.array([twin.measure(Visit(q, "x")).pose for q in rigid])
    expected = axis_errors(reached, result.targets).mean(axis=0)
    np.testing.assert_allclose(list(table.rigid.values()), expected, atol=1e-4)
    assert table.rigid["z_mm"] > 3.0  # the rigid model misses the twin


def test_refused_targets_are_replaced_and_counted(twin, config, kinematics):
    commands = random_commands(config, 30, 3)
    oracle = Oracle(twin, commands, refuse_every=3)
    result = drive(ik_evaluation(oracle, kinematics, iter(commands), 10, config.joint_min,
                                 config.joint_max), twin.measure)
    assert result.comparison.poses == 10 and result.refused == 4
    assert result.refusals[0] == "outside, on purpose"


def test_a_model_refusing_everything_stops_the_evaluation_with_its_reason(
        twin, config, kinematics):
    commands = random_commands(config, 10, 4)
    with pytest.raises(UnreachablePoseError, match="only 0 of 3 targets in 9 random commands "
                                                   r"\(9 refused by the model.*on purpose"):
        drive(ik_evaluation(Oracle(twin, commands, refuse_every=1), kinematics, iter(commands),
                            3, config.joint_min, config.joint_max), twin.measure)


class TwinSensitivity:
    """The exact Jacobian of the twin's statics (what a perfect forward model would give)."""

    def __init__(self, twin):  # noqa: ANN001
        self.twin = twin

    def jacobian(self, point: np.ndarray) -> np.ndarray:
        step = 1e-4
        return np.column_stack([
            (self.twin.measure(Visit(point + e * step, "x")).pose
             - self.twin.measure(Visit(point - e * step, "x")).pose) / (2 * step)
            for e in np.eye(6)])


def test_closed_loop_corrects_the_rigid_model_to_the_tolerance(twin, config, kinematics):
    target = Pose.from_array(twin.measure(Visit(np.radians([60, 200, 150, 90, 230, 120]),
                                                "x")).pose)
    result = drive(closed_loop(kinematics, TwinSensitivity(twin), target, 0.2, 0.05, 8,
                               config.joint_min, config.joint_max), twin.measure)
    open_loop = result.iterations[0].error
    assert max(abs(v) for v in open_loop.values()) > 3.0  # the rigid model alone misses
    assert result.converged and result.stopped == "converged" and len(result.iterations) <= 6
    final = result.final_error
    assert all(abs(final[k]) <= 0.2 for k in ("x_mm", "y_mm", "z_mm"))
    assert all(abs(final[k]) <= 0.05 for k in ("roll_deg", "pitch_deg", "yaw_deg"))
    assert config.joint_min <= result.joints.min() and result.joints.max() <= config.joint_max


def test_closed_loop_refuses_a_target_the_model_refuses_before_moving(twin, config,
                                                                       kinematics):
    visits = []
    with pytest.raises(UnreachablePoseError, match="nothing moved"):
        drive(closed_loop(kinematics, TwinSensitivity(twin), Pose(x=0.3, z=0.27), 0.2, 0.05, 4,
                          config.joint_min, config.joint_max),
              lambda visit: visits.append(visit) or twin.measure(visit))
    assert visits == []


def test_closed_loop_stops_when_the_camera_misses_the_plate(twin, config, kinematics):
    def blind(visit):  # noqa: ANN001, ANN202
        return replace(twin.measure(visit), pose=None, pose_count=0)

    result = drive(closed_loop(kinematics, TwinSensitivity(twin), kinematics.home, 0.2, 0.05, 4,
                               config.joint_min, config.joint_max), blind)
    assert result.stopped == "not_seen" and not result.converged
    assert result.final_error is None and len(result.iterations) == 1
    assert math.isclose(result.target.z, kinematics.home.z)


def test_closed_loop_names_the_joints_it_ran_into_the_limits(twin, config, kinematics):
    """55 mm out the rigid model's joints are within their limits, the plate's reach is not:
    the corrections pin joints 3 and 6 at 270 deg and the loop runs out saying only
    "iterations", as though more of them would get there."""
    target = Pose.from_mm_deg(x_mm=55.0, z_mm=kinematics.home.z * 1e3)
    result = drive(closed_loop(kinematics, TwinSensitivity(twin), target, 0.5, 0.1, 4,
                               config.joint_min, config.joint_max), twin.measure)
    assert result.stopped == "iterations" and result.at_limits
    pinned = result.joints[np.array(result.at_limits) - 1]
    assert np.all((pinned <= config.joint_min) | (pinned >= config.joint_max))
    assert result.summary()["joints_at_limits"] == list(result.at_limits)
