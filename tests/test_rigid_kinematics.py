"""The rigid model against hand computation, its own inverse, and its reachability rules."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stewart_cli.geometry import Pose
from stewart_cli.kinematics.base import Reach
from stewart_cli.kinematics.rigid import RigidKinematics


def hand_strut_length(pose: Pose, strut: int) -> float:
    """Strut length from the paper's stated geometry, computed without the module's code."""
    k, sign = strut // 2, (-1 if strut % 2 == 0 else 1)
    base_angle = math.radians(120 * k + sign * 15.5)
    plate_angle = math.radians(120 * k + sign * (60 - 15.5))
    b = np.array([0.0875 * math.cos(base_angle), 0.0875 * math.sin(base_angle), 0.0])
    p = np.array([0.076 * math.cos(plate_angle), 0.076 * math.sin(plate_angle), 0.0])
    return float(np.linalg.norm(pose.translation + pose.rotation_matrix() @ p - b))


@pytest.mark.parametrize(
    "pose",
    [
        Pose(z=0.2765),
        Pose(z=0.25),
        Pose(x=0.01, y=-0.02, z=0.28),
        Pose.from_mm_deg(5, 5, 280, 3, -4, 5),
        Pose.from_mm_deg(0, 0, 270, 0, 0, 10),
    ],
)
def test_strut_lengths_match_hand_computation(kinematics, pose):
    solution = kinematics.ik(pose)
    assert solution.ok, solution.reason
    expected = [hand_strut_length(pose, i) for i in range(6)]
    assert np.allclose(solution.lengths, expected, atol=1e-12)


def test_home_is_symmetric_with_about_ten_degree_slant(kinematics):
    solution = kinematics.ik(kinematics.home)
    assert np.allclose(solution.lengths, solution.lengths[0])
    # anchor-to-anchor at home: 279.74 mm; joints from the linear map l0 + k q
    assert solution.lengths[0] == pytest.approx(0.279736, abs=1e-6)
    assert math.degrees(solution.joints[0]) == pytest.approx((279.736 - 240.8) / 0.2892, abs=0.01)
    vertical = kinematics.home.z
    slant = math.degrees(math.acos(vertical / solution.lengths[0]))
    assert 8.0 < slant < 11.0  # the paper's "10 degree inward slant"


def reachable_poses(kinematics: RigidKinematics, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = count * 4
    poses = np.c_[
        rng.uniform(-0.06, 0.06, n), rng.uniform(-0.06, 0.06, n), rng.uniform(0.24, 0.315, n),
        rng.uniform(-0.3, 0.3, (n, 3)),
    ]
    ok = kinematics.ik_batch(poses).ok
    assert ok.sum() >= count
    return poses[ok][:count]


def test_ik_then_fk_returns_the_pose_over_10k_poses(kinematics):
    poses = reachable_poses(kinematics, 10_000)
    batch = kinematics.ik_batch(poses)
    worst = 0.0
    for pose, joints in zip(poses, batch.joints, strict=True):
        fk = kinematics.fk(joints)
        assert fk.converged
        worst = max(worst, float(np.max(np.abs(fk.pose.as_array() - pose))))
    assert worst < 1e-9  # metres and radians alike


def test_batch_equals_single_pose_path(kinematics):
    poses = reachable_poses(kinematics, 300, seed=1)
    poses = np.vstack([poses, [[0.2, 0, 0.27, 0, 0, 0], [0, 0, 0.1, 0, 0, 0]]])
    batch = kinematics.ik_batch(poses)
    for i, row in enumerate(poses):
        single = kinematics.ik(Pose.from_array(row))
        assert single.reach == batch.reach[i]
        assert np.allclose(single.joints, batch.joints[i], atol=1e-12)
        assert np.allclose(single.lengths, batch.lengths[i], atol=1e-12)
        reason = kinematics.batch_reason(batch, i)
        assert (reason is None) == (single.reason is None)
        if single.reach in (Reach.JOINT_BELOW_MIN, Reach.JOINT_ABOVE_MAX):
            # equal joints tie; the named joint must be (one of) the furthest out
            named = int(reason.split()[1]) - 1
            assert abs(batch.joints[i][named] - single.joints[int(single.reason.split()[1]) - 1]
                       ) < 1e-9


def test_unreachable_pose_names_the_joint_and_limit(kinematics):
    solution = kinematics.ik(Pose.from_mm_deg(x_mm=200, z_mm=276.5))
    assert solution.status == "unreachable" and solution.reach is Reach.JOINT_ABOVE_MAX
    assert "joint 3" in solution.reason and "270.0 deg" in solution.reason
    low = kinematics.ik(Pose.from_mm_deg(z_mm=200))
    assert low.reach is Reach.JOINT_BELOW_MIN and "below its minimum" in low.reason


def test_near_singularity_is_refused_with_its_reason(config):
    wide = config.model_copy(update={"limits": config.limits.model_copy(
        update={"joint_min_deg": -2000.0, "joint_max_deg": 2000.0})})
    kinematics = RigidKinematics(wide)
    pose = Pose(z=0.2765, yaw=math.pi / 2)  # the classic torsion singularity of a 6-6 platform
    assert np.linalg.svd(kinematics.jacobian(pose), compute_uv=False)[-1] < 1e-9
    solution = kinematics.ik(pose)
    assert solution.reach is Reach.NEAR_SINGULARITY and "singularity" in solution.reason
    assert kinematics.ik(Pose(z=0.2765, yaw=0.3)).ok


def test_jacobian_matches_finite_differences(kinematics):
    pose = Pose.from_mm_deg(10, -5, 280, 4, -3, 6)
    jac = kinematics.jacobian(pose)
    eps = 1e-7
    base = kinematics.ik(pose).lengths
    for axis in range(3):
        twist = np.zeros(3)
        twist[axis] = eps
        moved = Pose.from_array(np.r_[pose.translation + twist, pose.as_array()[3:]])
        assert np.allclose((kinematics.ik(moved).lengths - base) / eps, jac[:, axis], atol=1e-5)


def test_fk_reports_non_convergence_instead_of_nan(kinematics):
    bad = kinematics.fk(np.array([math.nan] * 6))
    assert not bad.converged and bad.status == "did_not_converge" and bad.pose.is_finite()
    impossible = kinematics.fk(np.full(6, -40.0))  # struts of about -0.42 m
    assert impossible.pose.is_finite()
    # lengths no rigid platform meets: the closest iterate, not a far-flung one
    unmet = kinematics.fk(np.radians([0, 0, 0, 270, 270, 270]))
    assert not unmet.converged and np.all(np.abs(unmet.pose.translation) < 1.0)


finite_or_not = st.one_of(
    st.floats(min_value=-10, max_value=10, allow_nan=False), st.just(math.nan), st.just(math.inf)
)


@settings(max_examples=300, deadline=None)
@given(st.lists(finite_or_not, min_size=6, max_size=6))
def test_no_nan_ever_leaves_the_ik(kinematics, values):
    solution = kinematics.ik(Pose.from_array(values))
    batch = kinematics.ik_batch(np.array([values]))
    assert solution.reach == batch.reach[0]
    for array in (solution.joints, solution.lengths):
        assert array is None or np.isfinite(array).all()
    assert np.isfinite(batch.joints).all() and np.isfinite(batch.singularity_ratio).all()
    if solution.reach is not Reach.OK:
        assert solution.reason


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(0.15, 0.40),
    st.floats(-0.8, 0.8), st.floats(-0.8, 0.8), st.floats(-0.8, 0.8),
)
def test_every_pose_beyond_a_limit_is_refused(kinematics, config, x, y, z, roll, pitch, yaw):
    pose = Pose(x, y, z, roll, pitch, yaw)
    lengths = [hand_strut_length(pose, i) for i in range(6)]
    joints = (np.array(lengths) - config.length_at_zero) / config.length_per_rad
    beyond = (joints < config.joint_min).any() or (joints > config.joint_max).any()
    solution = kinematics.ik(pose)
    if beyond:
        assert not solution.ok
    if solution.ok:
        assert (joints >= config.joint_min).all() and (joints <= config.joint_max).all()
