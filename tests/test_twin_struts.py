"""The compiled strut evaluation (``strut._evaluate``) against what it stands for, computed here
another way: the plates' geometry, the extension law, the swing-twist split of the plate's
rotation, and the wrench as the gradient of the struts' elastic energy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_twin_support import platform_config, sim_config

from stewart_cli.geometry import Pose
from stewart_cli.sim.strut import StrutProperties, StrutSet

WEAR_H = 30.0


def struts(**params: float) -> StrutSet:
    sim = sim_config(**params)
    return StrutSet(platform_config(), sim.strut,
                    StrutProperties.sample(sim.strut, np.random.default_rng(3)))


def random_poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    home = platform_config().home.pose().as_array()
    return home + rng.normal(0.0, 1.0, (n, 6)) * [0.01, 0.01, 0.01, 0.08, 0.08, 0.15]


def rotation(pose: np.ndarray) -> Rotation:
    """Rz(yaw) Ry(pitch) Rx(roll), the project's convention."""
    return Rotation.from_euler("ZYX", pose[3:][::-1])


def test_strut_geometry_twist_and_rest_length_follow_the_plates_and_the_extension_law():
    s = struts()
    anchors = platform_config().geometry.anchors()
    poses = random_poses(8)
    joints = np.random.default_rng(1).uniform(0.0, 4.7, (8, 6))
    state = s.evaluate(poses, joints, WEAR_H)
    for n, pose in enumerate(poses):
        chords = anchors.strut_vectors(Pose(*pose))
        np.testing.assert_allclose(state.length[n], np.linalg.norm(chords, axis=1), rtol=1e-12)
        np.testing.assert_allclose(state.units[n], chords / state.length[n][:, None],
                                   atol=1e-12)
        np.testing.assert_allclose(state.arms[n], rotation(pose).apply(anchors.plate),
                                   atol=1e-12)
        # The top clamp's twist: the part of the plate's rotation about each clamp axis.
        w, *xyz = np.roll(rotation(pose).as_quat(), 1)  # scipy gives (x, y, z, w)
        top_twist = 2.0 * np.arctan2(s.axes @ np.array(xyz), w)
        twist = joints[n] + s.handedness * s.params.yaw_twist_coupling * top_twist
        rest, _ = s.rest_length(twist, WEAR_H)
        np.testing.assert_allclose(state.rest_length[n], rest, rtol=1e-12)
        np.testing.assert_allclose(state.strain[n], (state.length[n] - rest) / rest, atol=1e-12)


def _energy(s: StrutSet, pose: np.ndarray, joints: np.ndarray, offset: np.ndarray) -> float:
    """The struts' elastic energy with the twist coupling and the top clamp's torsion off
    (so every stiffness is fixed by the joints) and the buckling plateau far away: axial, a
    spring on the rest length with the hysteresis offset's constant part, and bending, the
    clamped-clamped beam's quadratic form in the end tangents."""
    p, props = s.params, s.properties
    anchors = platform_config().geometry.anchors()
    chords = anchors.strut_vectors(Pose(*pose))
    length = np.linalg.norm(chords, axis=1)
    u = chords / length[:, None]
    rest, _ = s.rest_length(joints, WEAR_H)
    softness = (1.0 - p.wear_softening_fraction * s.wear_fraction(WEAR_H)) * (
        props.stiffness_scale)
    k = p.axial_stiffness_n_per_m * (1.0 + p.axial_stiffness_gain_per_rad * joints) * softness
    stretch = length - rest
    axial = k * (0.5 * stretch**2 + (1.0 - p.hysteresis_alpha) * offset * rest * stretch)
    bend = p.bending_stiffness_nm2 * softness * (
        p.bending_residual_fraction + (1.0 - p.bending_residual_fraction)
        * np.exp(-joints / p.bending_decay_rad))
    phi = p.shear_flexibility
    diag, off = (4.0 + phi) / (1.0 + phi), (2.0 - phi) / (1.0 + phi)
    th_b = np.cross(u, s.axes)
    th_t = np.cross(u, rotation(pose).apply(s.axes))
    quadratic = (diag * (th_b * th_b).sum(axis=1) + 2.0 * off * (th_b * th_t).sum(axis=1)
                 + diag * (th_t * th_t).sum(axis=1))
    return float((axial + 0.5 * bend / length * quadratic).sum())


def _turned(pose: np.ndarray, axis: int, angle: float) -> np.ndarray:
    """``pose`` with its plate turned by ``angle`` about base axis ``axis``, in place."""
    delta = np.zeros(3)
    delta[axis] = angle
    euler = (Rotation.from_rotvec(delta) * rotation(pose)).as_euler("ZYX")[::-1]
    return np.concatenate([pose[:3], euler])


@pytest.mark.parametrize("seed", [0, 1])
def test_the_wrench_is_minus_the_gradient_of_the_struts_elastic_energy(seed):
    s = struts(yaw_twist_coupling=0.0, torsion_stiffness_nm_per_rad=0.0, buckling_load_n=1e5)
    rng = np.random.default_rng(seed)
    pose = random_poses(1, seed)[0]
    joints = rng.uniform(0.5, 4.0, 6)
    offset = rng.normal(0.0, 0.01, 6)
    state = s.evaluate(pose[None, :], joints[None, :], WEAR_H, offset[None, :])
    h = 1e-6
    gradient = np.empty(6)
    for i in range(3):  # a translation of the plate
        step = np.zeros(6)
        step[i] = h
        gradient[i] = (_energy(s, pose + step, joints, offset)
                       - _energy(s, pose - step, joints, offset)) / (2 * h)
    for i in range(3):  # a small rotation about a base axis through the plate origin
        gradient[3 + i] = (_energy(s, _turned(pose, i, h), joints, offset)
                           - _energy(s, _turned(pose, i, -h), joints, offset)) / (2 * h)
    scale = np.abs(gradient).max()
    np.testing.assert_allclose(state.wrench[0], -gradient, atol=1e-6 * scale)
    assert not state.buckled.any()
