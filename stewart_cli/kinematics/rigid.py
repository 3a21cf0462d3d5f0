"""Rigid Stewart kinematics: closed-form IK, Newton FK, the Jacobian, and reachability.

The rigid model (paper, Stewart Kinematics) treats each HSA as a straight strut between a base
anchor ``b_i`` and a plate anchor ``p_i``: ``l_i = |t + R p_i - b_i|``; joint angles come from the
calibrated linear length map ``l_i = l0_i + k_i q_i``. Two errors of the paper's text are fixed
here: the strut tops use the *upper* radius R_u (the paper reuses R_l), and the sign of the
anchor offset alternates between the two struts of a pair.

Reachability is explicit: every pose gets a :class:`Reach` code, and a reason string for the
operator. Besides the joint limits it checks the distance to a singularity with the
*Hadamard ratio* of the strut Jacobian, ``|det J| / prod(|J_i|)`` in [0, 1] (1 for orthogonal
strut lines, 0 at a singularity), normalised by its value at home. The determinant is computed in
closed form: with the columns ordered (u_z, m_x, m_y | u_x, u_y, m_z) and moments taken about the
base centre, the upper-left 3x3 block of three struts is a *constant* matrix scaled row-wise by
their ``v_z``, so its inverse is precomputed and the 6x6 determinant reduces to one 3x3 Schur
complement. This keeps the single-pose call in pure Python floats (numpy's per-call overhead is
larger than the whole computation) and the batch call a few dozen array operations.

No NaN leaves this module: non-finite input gets ``Reach.NON_FINITE`` and zeros in the arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.geometry import Pose

PAIR_A = (0, 2, 4)  # one strut of each pair: their (u_z, m_x, m_y) block is invertible
PAIR_C = (1, 3, 5)


class Reach(IntEnum):
    OK = 0
    JOINT_BELOW_MIN = 1
    JOINT_ABOVE_MAX = 2
    NEAR_SINGULARITY = 3
    NON_FINITE = 4


@dataclass(frozen=True, slots=True)
class IKSolution:
    """One pose through the IK. ``joints`` and ``lengths`` are None only for non-finite input."""

    pose: Pose
    reach: Reach
    joints: np.ndarray | None  # rad, (6,)
    lengths: np.ndarray | None  # m, (6,)
    reason: str | None

    @property
    def ok(self) -> bool:
        return self.reach is Reach.OK

    @property
    def status(self) -> str:
        return "ok" if self.ok else "unreachable"


@dataclass(frozen=True, slots=True)
class IKBatch:
    """N poses through the IK. Rows with a non-OK code must not be commanded."""

    joints: np.ndarray  # rad, (N, 6); zeros where non-finite
    lengths: np.ndarray  # m, (N, 6)
    reach: np.ndarray  # (N,) uint8 Reach codes
    worst_joint: np.ndarray  # (N,) index of the joint furthest out of its limit, -1 if none
    singularity_ratio: np.ndarray  # (N,) Hadamard ratio / ratio at home

    @property
    def ok(self) -> np.ndarray:
        return self.reach == Reach.OK


@dataclass(frozen=True, slots=True)
class FKSolution:
    pose: Pose
    converged: bool
    iterations: int
    residual_m: float  # max |l_i(pose) - l_i(target)|

    @property
    def status(self) -> str:
        return "converged" if self.converged else "did_not_converge"


class RigidKinematics:
    """The rigid model of one calibrated platform; build once, call many times."""

    def __init__(self, config: PlatformConfig):
        geometry = config.geometry
        self.config = config
        rb = geometry.base_radius_mm / 1000.0
        rp = geometry.plate_radius_mm / 1000.0
        offset = math.radians(geometry.anchor_offset_deg)
        plate_rotation = math.radians(geometry.plate_rotation_deg)
        corner = math.radians(geometry.base_first_corner_deg) + 2.0 * math.pi / 3.0 * (
            np.arange(6) // 2
        )
        sign = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0])  # alternates within a pair
        base_angles = corner + sign * offset
        plate_angles = corner + sign * (plate_rotation - offset)
        self.base_anchors = np.c_[rb * np.cos(base_angles), rb * np.sin(base_angles), np.zeros(6)]
        self.plate_anchors = np.c_[rp * np.cos(plate_angles), rp * np.sin(plate_angles), np.zeros(6)]
        self.base_radius = rb
        self.length_at_zero = config.length_at_zero
        self.length_per_rad = config.length_per_rad
        self.joint_min = config.joint_min
        self.joint_max = config.joint_max
        self.home = config.home.pose()
        self.min_singularity_ratio = config.limits.min_jacobian_ratio

        # Constants of the closed-form determinant (see module docstring).
        bhat = self.base_anchors[:, :2] / rb
        a_const = np.c_[np.ones(3), bhat[list(PAIR_A), 1], -bhat[list(PAIR_A), 0]]
        c_const = np.c_[np.ones(3), bhat[list(PAIR_C), 1], -bhat[list(PAIR_C), 0]]
        self._det_a_const = float(np.linalg.det(a_const))
        self._k_matrix = c_const @ np.linalg.inv(a_const)
        self._bhat = bhat
        self._home_ratio = 1.0
        self._home_ratio = self._hadamard_ratio_batch(self.strut_vectors_batch(
            self.home.as_array()[None, :]))[0]
        self._pure = _PureConstants.build(self)

    # ---------------------------------------------------------------- single pose, pure Python
    def ik(self, pose: Pose) -> IKSolution:
        """Joint angles for one pose, with its reachability (the control path's call)."""
        if not pose.is_finite():
            return IKSolution(pose, Reach.NON_FINITE, None, None, "the pose has a non-finite value")
        joints, lengths, ratio = _pure_ik(self._pure, pose)
        reach, worst = self._classify(joints, ratio)
        joints_arr, lengths_arr = np.array(joints), np.array(lengths)
        reason = None if reach is Reach.OK else self.describe(reach, joints_arr, worst, ratio)
        return IKSolution(pose, reach, joints_arr, lengths_arr, reason)

    def _classify(self, joints: list[float], ratio: float) -> tuple[Reach, int]:
        lo, hi = self.joint_min, self.joint_max
        worst, excess, reach = -1, 0.0, Reach.OK
        for i, q in enumerate(joints):
            if q < lo and lo - q > excess:
                worst, excess, reach = i, lo - q, Reach.JOINT_BELOW_MIN
            elif q > hi and q - hi > excess:
                worst, excess, reach = i, q - hi, Reach.JOINT_ABOVE_MAX
        if reach is Reach.OK and ratio < self.min_singularity_ratio:
            reach = Reach.NEAR_SINGULARITY
        return reach, worst

    def describe(self, reach: Reach, joints: np.ndarray, worst: int, ratio: float) -> str:
        """The operator's one-line reason for a non-OK reach code."""
        if reach is Reach.NON_FINITE:
            return "the pose has a non-finite value"
        if reach is Reach.NEAR_SINGULARITY:
            return (
                f"near a singularity: strut Jacobian ratio {ratio:.3g} of home is below "
                f"{self.min_singularity_ratio:.3g} (limits.min_jacobian_ratio)"
            )
        q = math.degrees(float(joints[worst]))
        length_mm = (self.length_at_zero[worst] + self.length_per_rad[worst] * joints[worst]) * 1e3
        if reach is Reach.JOINT_BELOW_MIN:
            bound, side = self.config.limits.joint_min_deg, "below its minimum"
        else:
            bound, side = self.config.limits.joint_max_deg, "above its maximum"
        return (
            f"joint {worst + 1} would be {q:.1f} deg, {side} {bound:.1f} deg "
            f"(strut {worst + 1} length {length_mm:.1f} mm)"
        )

    # ---------------------------------------------------------------- batches, numpy
    def strut_vectors_batch(self, poses: np.ndarray) -> np.ndarray:
        """(N, 6, 3) strut vectors t + R p_i - b_i for (N, 6) poses."""
        poses = np.asarray(poses, dtype=float)
        rot = rotation_matrices_fast(poses[:, 3:])
        vectors = np.einsum("nij,kj->nki", rot[:, :, :2], self.plate_anchors[:, :2])
        vectors += poses[:, None, :3]
        vectors -= self.base_anchors
        return vectors

    def ik_batch(self, poses: np.ndarray) -> IKBatch:
        """Joint angles and reachability for (N, 6) poses (x, y, z m; roll, pitch, yaw rad)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        finite = np.isfinite(poses).all(axis=1)
        safe = np.where(finite[:, None], poses, self.home.as_array())
        vectors = self.strut_vectors_batch(safe)
        lengths = np.sqrt(np.einsum("nki,nki->nk", vectors, vectors))
        joints = (lengths - self.length_at_zero) / self.length_per_rad
        ratio = self._hadamard_ratio_batch(vectors, lengths)
        below = np.maximum(self.joint_min - joints, 0.0)
        above = np.maximum(joints - self.joint_max, 0.0)
        excess = np.maximum(below, above)
        worst = np.argmax(excess, axis=1)
        out = excess[np.arange(len(poses)), worst] > 0.0
        reach = np.full(len(poses), Reach.OK, dtype=np.uint8)
        reach[ratio < self.min_singularity_ratio] = Reach.NEAR_SINGULARITY
        worst_below = below[np.arange(len(poses)), worst] > 0.0
        reach[out & worst_below] = Reach.JOINT_BELOW_MIN
        reach[out & ~worst_below] = Reach.JOINT_ABOVE_MAX
        reach[~finite] = Reach.NON_FINITE
        joints[~finite] = 0.0
        lengths[~finite] = 0.0
        ratio[~finite] = 0.0
        return IKBatch(joints, lengths, reach, np.where(out, worst, -1), ratio)

    def batch_reason(self, batch: IKBatch, index: int) -> str | None:
        reach = Reach(int(batch.reach[index]))
        if reach is Reach.OK:
            return None
        return self.describe(
            reach, batch.joints[index], int(batch.worst_joint[index]),
            float(batch.singularity_ratio[index]),
        )

    def _hadamard_ratio_batch(
        self, vectors: np.ndarray, lengths: np.ndarray | None = None
    ) -> np.ndarray:
        """|det J| / prod |J_i| relative to home, for (N, 6, 3) strut vectors (row scale free)."""
        vx, vy, vz = vectors[..., 0], vectors[..., 1], vectors[..., 2]
        mz = self._bhat[:, 0] * vy - self._bhat[:, 1] * vx
        if lengths is None:
            lengths = np.sqrt(vx * vx + vy * vy + vz * vz)
        row_norms = np.sqrt(lengths * lengths + vz * vz + mz * mz)
        a, c = list(PAIR_A), list(PAIR_C)
        # B rows (pair A) and D rows (pair C) in the columns (u_x, u_y, m_z).
        b_block = np.stack([vx[:, a], vy[:, a], mz[:, a]], axis=2) / vz[:, a, None]
        d_block = np.stack([vx[:, c], vy[:, c], mz[:, c]], axis=2)
        schur = d_block - vz[:, c, None] * np.einsum("ik,nkj->nij", self._k_matrix, b_block)
        det = self._det_a_const * np.prod(vz[:, a], axis=1) * _det3(schur)
        return np.abs(det) / np.prod(row_norms, axis=1) / self._home_ratio

    # ---------------------------------------------------------------- FK and Jacobian
    def lengths_from_joints(self, joints: np.ndarray) -> np.ndarray:
        return self.length_at_zero + self.length_per_rad * np.asarray(joints, dtype=float)

    def jacobian(self, pose: Pose) -> np.ndarray:
        """6x6 map from the plate twist [v; w] (base frame) to strut length rates."""
        rot = pose.rotation_matrix()
        arms = self.plate_anchors @ rot.T
        vectors = arms + pose.translation - self.base_anchors
        units = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
        return np.hstack([units, np.cross(arms, units)])

    def fk(
        self,
        joints: np.ndarray,
        initial: Pose | None = None,
        tolerance_m: float = 1e-12,
        max_iterations: int = 30,
    ) -> FKSolution:
        """Plate pose for joint angles (rad): Newton on the strut lengths, updates on SO(3)."""
        joints = np.asarray(joints, dtype=float)
        start = initial or self.home
        if joints.shape != (6,) or not np.isfinite(joints).all() or not start.is_finite():
            return FKSolution(start if start.is_finite() else self.home, False, 0, math.inf)
        target = self.lengths_from_joints(joints)
        rot = start.rotation_matrix()
        trans = start.translation.copy()
        residual = math.inf
        for iteration in range(1, max_iterations + 1):
            arms = self.plate_anchors @ rot.T
            vectors = arms + trans - self.base_anchors
            lengths = np.sqrt(np.einsum("ki,ki->k", vectors, vectors))
            error = lengths - target
            residual = float(np.max(np.abs(error)))
            if residual < tolerance_m:
                return FKSolution(_pose_from(rot, trans), True, iteration - 1, residual)
            units = vectors / lengths[:, None]
            jac = np.empty((6, 6))
            jac[:, :3] = units
            jac[:, 3:] = _cross_rows(arms, units)
            try:
                step = np.linalg.solve(jac, -error)
            except np.linalg.LinAlgError:
                break
            if not np.isfinite(step).all():
                break
            trans += step[:3]
            rot = _rotvec_matrix(step[3:]) @ rot
        return FKSolution(_pose_from(rot, trans), False, max_iterations, residual)


@dataclass(frozen=True, slots=True)
class _PureConstants:
    """Plain-float copies of the geometry for the pure-Python single-pose path."""

    bx: tuple[float, ...]
    by: tuple[float, ...]
    px: tuple[float, ...]
    py: tuple[float, ...]
    bhx: tuple[float, ...]
    bhy: tuple[float, ...]
    l0: tuple[float, ...]
    inv_k: tuple[float, ...]
    k_matrix: tuple[tuple[float, ...], ...]
    det_scale: float  # det(A_const) / home ratio

    @classmethod
    def build(cls, kin: RigidKinematics) -> _PureConstants:
        def t(a: np.ndarray) -> tuple[float, ...]:
            return tuple(float(v) for v in a)

        return cls(
            t(kin.base_anchors[:, 0]), t(kin.base_anchors[:, 1]),
            t(kin.plate_anchors[:, 0]), t(kin.plate_anchors[:, 1]),
            t(kin._bhat[:, 0]), t(kin._bhat[:, 1]),
            t(kin.length_at_zero), t(1.0 / kin.length_per_rad),
            tuple(t(row) for row in kin._k_matrix),
            kin._det_a_const / kin._home_ratio,
        )


def _pure_ik(c: _PureConstants, pose: Pose) -> tuple[list[float], list[float], float]:
    """Joints, lengths and singularity ratio for one pose; pure floats (see module docstring)."""
    sqrt = math.sqrt
    cr, sr = math.cos(pose.roll), math.sin(pose.roll)
    cp, sp = math.cos(pose.pitch), math.sin(pose.pitch)
    cy, sy = math.cos(pose.yaw), math.sin(pose.yaw)
    r00, r01 = cy * cp, cy * sp * sr - sy * cr
    r10, r11 = sy * cp, sy * sp * sr + cy * cr
    r20, r21 = -sp, cp * sr
    x, y, z = pose.x, pose.y, pose.z
    joints, lengths, vxs, vys, vzs, mzs = [], [], [], [], [], []
    norm_product = 1.0
    for i in range(6):
        px, py = c.px[i], c.py[i]
        vx = r00 * px + r01 * py + x - c.bx[i]
        vy = r10 * px + r11 * py + y - c.by[i]
        vz = r20 * px + r21 * py + z
        length_sq = vx * vx + vy * vy + vz * vz
        length = sqrt(length_sq)
        mz = c.bhx[i] * vy - c.bhy[i] * vx
        norm_product *= length_sq + vz * vz + mz * mz
        lengths.append(length)
        joints.append((length - c.l0[i]) * c.inv_k[i])
        vxs.append(vx)
        vys.append(vy)
        vzs.append(vz)
        mzs.append(mz)
    # B rows (struts 0, 2, 4) divided by their v_z; D rows (struts 1, 3, 5); S = D - diag(vz_c) K B~
    za, zb, zc = vzs[0], vzs[2], vzs[4]
    if za <= 0.0 or zb <= 0.0 or zc <= 0.0:
        return joints, lengths, 0.0  # a strut at or below the base plane: treat as singular
    b0 = (vxs[0] / za, vys[0] / za, mzs[0] / za)
    b1 = (vxs[2] / zb, vys[2] / zb, mzs[2] / zb)
    b2 = (vxs[4] / zc, vys[4] / zc, mzs[4] / zc)
    rows = []
    for row, strut in enumerate((1, 3, 5)):
        k0, k1, k2 = c.k_matrix[row]
        scale = vzs[strut]
        rows.append((
            vxs[strut] - scale * (k0 * b0[0] + k1 * b1[0] + k2 * b2[0]),
            vys[strut] - scale * (k0 * b0[1] + k1 * b1[1] + k2 * b2[1]),
            mzs[strut] - scale * (k0 * b0[2] + k1 * b1[2] + k2 * b2[2]),
        ))
    (s00, s01, s02), (s10, s11, s12), (s20, s21, s22) = rows
    det_s = (s00 * (s11 * s22 - s12 * s21) - s01 * (s10 * s22 - s12 * s20)
             + s02 * (s10 * s21 - s11 * s20))
    ratio = abs(c.det_scale * za * zb * zc * det_s) / sqrt(norm_product)
    return joints, lengths, ratio


def rotation_matrices_fast(euler: np.ndarray) -> np.ndarray:
    """(N, 3, 3) Rz Ry Rx from (N, 3) angles; same convention as geometry.rotation_matrix.

    Written out because scipy's batched from_euler costs about 1 us per pose here.
    """
    cr, sr = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    cp, sp = np.cos(euler[:, 1]), np.sin(euler[:, 1])
    cy, sy = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    rot = np.empty((len(euler), 3, 3))
    rot[:, 0, 0] = cy * cp
    rot[:, 0, 1] = cy * sp * sr - sy * cr
    rot[:, 0, 2] = cy * sp * cr + sy * sr
    rot[:, 1, 0] = sy * cp
    rot[:, 1, 1] = sy * sp * sr + cy * cr
    rot[:, 1, 2] = sy * sp * cr - cy * sr
    rot[:, 2, 0] = -sp
    rot[:, 2, 1] = cp * sr
    rot[:, 2, 2] = cp * cr
    return rot


def _det3(m: np.ndarray) -> np.ndarray:
    return (
        m[:, 0, 0] * (m[:, 1, 1] * m[:, 2, 2] - m[:, 1, 2] * m[:, 2, 1])
        - m[:, 0, 1] * (m[:, 1, 0] * m[:, 2, 2] - m[:, 1, 2] * m[:, 2, 0])
        + m[:, 0, 2] * (m[:, 1, 0] * m[:, 2, 1] - m[:, 1, 1] * m[:, 2, 0])
    )


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product; np.cross costs ~15 us on a 6x3 array."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _rotvec_matrix(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for a rotation vector."""
    angle = math.sqrt(float(w @ w))
    if angle < 1e-12:
        return np.eye(3) + np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    k = w / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def _pose_from(rot: np.ndarray, trans: np.ndarray) -> Pose:
    """Pose from a rotation matrix in the project's convention (closed-form Euler angles)."""
    pitch = -math.asin(max(-1.0, min(1.0, float(rot[2, 0]))))
    roll = math.atan2(float(rot[2, 1]), float(rot[2, 2]))
    yaw = math.atan2(float(rot[1, 0]), float(rot[0, 0]))
    return Pose(float(trans[0]), float(trans[1]), float(trans[2]), roll, pitch, yaw)
