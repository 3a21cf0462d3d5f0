import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from stewart_cli.geometry import EULER_SEQUENCE, Pose, rotation_matrix

angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)


@given(angles, angles, angles)
def test_hand_written_rotation_equals_scipy_extrinsic_xyz(roll, pitch, yaw):
    expected = Rotation.from_euler(EULER_SEQUENCE, [roll, pitch, yaw]).as_matrix()
    assert np.allclose(rotation_matrix(roll, pitch, yaw), expected, atol=1e-12)


def test_convention_is_rz_ry_rx():
    roll, pitch, yaw = 0.1, -0.2, 0.3
    rx = Rotation.from_rotvec([roll, 0, 0]).as_matrix()
    ry = Rotation.from_rotvec([0, pitch, 0]).as_matrix()
    rz = Rotation.from_rotvec([0, 0, yaw]).as_matrix()
    assert np.allclose(rotation_matrix(roll, pitch, yaw), rz @ ry @ rx)


def test_mm_deg_round_trip_and_matrix_round_trip():
    pose = Pose.from_mm_deg(12.0, -3.5, 276.5, 4.0, -2.0, 7.5)
    assert math.isclose(pose.x, 0.012) and math.isclose(pose.roll, math.radians(4.0))
    back = pose.to_mm_deg()
    assert math.isclose(back["yaw_deg"], 7.5) and math.isclose(back["z_mm"], 276.5)
    again = Pose.from_matrix(pose.matrix())
    assert np.allclose(again.as_array(), pose.as_array(), atol=1e-12)


def test_non_finite_pose_is_detected():
    assert Pose(z=0.27).is_finite()
    assert not Pose(z=float("nan")).is_finite()
    assert not Pose(yaw=float("inf")).is_finite()
