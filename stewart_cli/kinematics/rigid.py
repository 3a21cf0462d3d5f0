"""Rigid Stewart kinematics: closed-form IK, Newton FK, the Jacobian, and reachability.

The rigid model (paper, Stewart Kinematics) treats each HSA as a straight strut between a base
anchor ``b_i`` and a plate anchor ``p_i`` (the calibration's :class:`~stewart_cli.config.Anchors`):
``l_i = |t + R p_i - b_i|``; joint angles come from the calibrated linear length map
``l_i = l0_i + k_i q_i``.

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

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.base import IKSolution, Reach, joint_limit_reach, joint_limit_reason

FK_MAX_STEP_M = 0.05  # Newton steps larger than this (or FK_MAX_STEP_RAD) are scaled down
FK_MAX_STEP_RAD = 0.5
BATCH_CHUNK = 8192  # poses per chunk: keeps the working set in cache
PAIR_A = (0, 2, 4)  # one strut of each pair: their (u_z, m_x, m_y) block is invertible
PAIR_C = (1, 3, 5)


@dataclass(frozen=True, slots=True)
class IKBatch:
    """N poses through the IK. Rows with a non-OK code must not be commanded."""

    joints: np.ndarray  # rad, (N, 6); zeros where non-finite
    reach: np.ndarray  # (N,) uint8 Reach codes
    worst_joint: np.ndarray  # (N,) index of the joint furthest out of its limit, -1 if none
    singularity_ratio: np.ndarray  # (N,) Hadamard ratio / ratio at home
    length_at_zero: np.ndarray  # (6,) m, the calibrated length map
    length_per_rad: np.ndarray  # (6,) m/rad

    @property
    def ok(self) -> np.ndarray:
        return self.reach == Reach.OK

    @property
    def lengths(self) -> np.ndarray:
        """(N, 6) strut lengths in m, from the joints (computed on demand: a fresh 100k x 6
        array costs more in page faults than the whole IK)."""
        return self.length_at_zero + self.length_per_rad * self.joints


@dataclass(frozen=True, slots=True)
class FKSolution:
    """``pose`` is the solution when converged, else the closest iterate (never far-flung)."""

    pose: Pose
    converged: bool
    iterations: int
    residual_m: float  # max |l_i(pose) - l_i(target)|

    @property
    def status(self) -> str:
        return "converged" if self.converged else "did_not_converge"


class RigidKinematics:
    """The rigid model of one calibrated platform; build once, call many times. Implements
    :class:`~stewart_cli.kinematics.base.Kinematics`, and adds FK and the Jacobian."""

    name = "rigid"

    def __init__(self, config: PlatformConfig):
        self.config = config
        rb = config.geometry.base_radius_mm / 1000.0
        anchors = config.geometry.anchors()
        self.base_anchors = anchors.base
        self.plate_anchors = anchors.plate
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
        self._home_ratio = 1.0  # the ratio at home normalises every later one
        self._home_ratio = _pure_ik(_PureConstants.build(self), self.home)[2]
        self._pure = _PureConstants.build(self)
        self._home_jacobian_inverse = np.linalg.inv(self.jacobian(self.home))
        self._home_lengths = np.array(_pure_ik(self._pure, self.home)[1])
        self._home_rotation = self.home.rotation_matrix().tolist()
        # (6,) rows for the outer products of the chunked batch path
        self._px, self._py = self.plate_anchors[:, 0].copy(), self.plate_anchors[:, 1].copy()
        self._bx, self._by = self.base_anchors[:, 0].copy(), self.base_anchors[:, 1].copy()
        # per-strut constants pre-expanded to a chunk: a (6, 1) broadcast is 2x slower
        def full(values: np.ndarray) -> np.ndarray:
            return np.repeat(values[:, None], BATCH_CHUNK, axis=1)

        self._bhx_full, self._bhy_full = full(bhat[:, 0]), full(bhat[:, 1])
        self._inv_k_full = full(1.0 / self.length_per_rad)
        self._l0_over_k_full = full(self.length_at_zero / self.length_per_rad)

    def home_unreachable(self) -> str | None:
        """Why the model cannot command its calibration's own home pose, or None if it can. A
        calibration whose home it cannot command is refused: the twin would rest, and `home`
        would drive, outside the joint limits."""
        home = self.ik(self.home)
        return None if home.ok else home.reason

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

    def joints_unchecked(self, pose: Pose) -> list[float]:
        """Joint angles for one finite pose as plain floats, without reachability: the base a
        residual model adds its correction to."""
        return _pure_ik(self._pure, pose)[0]

    def _classify(self, joints: list[float], ratio: float) -> tuple[Reach, int]:
        reach, worst = joint_limit_reach(joints, self.joint_min, self.joint_max)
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
        length_mm = (self.length_at_zero[worst] + self.length_per_rad[worst] * joints[worst]) * 1e3
        return (f"{joint_limit_reason(reach, worst, float(joints[worst]), self.config.limits)} "
                f"(strut {worst + 1} length {length_mm:.1f} mm)")

    # ---------------------------------------------------------------- batches, numpy
    def ik_batch(self, poses: np.ndarray) -> IKBatch:
        """Joint angles and reachability for (N, 6) poses (x, y, z m; roll, pitch, yaw rad).

        Works in cache-sized chunks with struts along the first axis (6, n): numpy reductions
        and broadcasts across that axis are several times faster than across the last.
        """
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        count = len(poses)
        joints_t = np.empty((6, count))  # struts first; returned as a transposed view
        ratio = np.empty(count)
        for first in range(0, count, BATCH_CHUNK):
            part = slice(first, first + BATCH_CHUNK)
            self._ik_chunk(poses[part].T, joints_t[:, part], ratio[part])
        joints = joints_t.T
        finite = np.isfinite(poses).all(axis=1)
        reach = np.full(count, Reach.OK, dtype=np.uint8)
        reach[ratio < self.min_singularity_ratio] = Reach.NEAR_SINGULARITY
        worst = np.full(count, -1, dtype=np.int64)
        out = ~((joints.min(axis=1) >= self.joint_min) & (joints.max(axis=1) <= self.joint_max))
        out &= finite
        if out.any():  # the worst joint only for the rows that need a reason
            below = np.maximum(self.joint_min - joints[out], 0.0)
            above = np.maximum(joints[out] - self.joint_max, 0.0)
            index = np.argmax(np.maximum(below, above), axis=1)
            worst[out] = index
            is_below = below[np.arange(len(index)), index] > 0.0
            reach[out] = np.where(is_below, Reach.JOINT_BELOW_MIN, Reach.JOINT_ABOVE_MAX)
        if not finite.all():
            reach[~finite] = Reach.NON_FINITE
            joints[~finite] = 0.0
            ratio[~finite] = 0.0
        return IKBatch(joints, reach, worst, ratio, self.length_at_zero, self.length_per_rad)

    def _ik_chunk(self, p: np.ndarray, joints: np.ndarray, ratio: np.ndarray) -> None:
        """Fill (6, n) joints and the (n,) singularity ratio for (6, n) transposed poses."""
        n = p.shape[1]
        inv_k, l0_over_k = self._inv_k_full[:, :n], self._l0_over_k_full[:, :n]
        bhx, bhy = self._bhx_full[:, :n], self._bhy_full[:, :n]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            x, y, z = p[0], p[1], p[2]
            cr, sr = np.cos(p[3]), np.sin(p[3])
            cp, sp = np.cos(p[4]), np.sin(p[4])
            cy, sy = np.cos(p[5]), np.sin(p[5])
            spsr = sp * sr
            c = self._pure
            outer = np.multiply.outer
            vx = outer(self._px, cy * cp)
            vx += outer(self._py, cy * spsr - sy * cr)
            vx -= np.subtract.outer(self._bx, x)
            vy = outer(self._px, sy * cp)
            vy += outer(self._py, sy * spsr + cy * cr)
            vy -= np.subtract.outer(self._by, y)
            vz = outer(self._px, -sp)
            vz += outer(self._py, cp * sr)
            vz += z
            vz_sq = vz * vz
            length_sq = vx * vx
            length_sq += vy * vy
            length_sq += vz_sq
            np.multiply(np.sqrt(length_sq), inv_k, out=joints)
            joints -= l0_over_k
            mz = vy * bhx
            mz -= vx * bhy
            norm_sq = length_sq + vz_sq
            norm_sq += mz * mz
            # Schur complement (module docstring): rows of B~ are struts 0, 2, 4 over their v_z.
            inv_z = 1.0 / vz[0::2]
            k = self._k_matrix
            z_c = vz[1::2]
            s_x = vx[1::2] - z_c * (k @ (vx[0::2] * inv_z))  # Schur columns, rows = struts 1, 3, 5
            s_y = vy[1::2] - z_c * (k @ (vy[0::2] * inv_z))
            s_m = mz[1::2] - z_c * (k @ (mz[0::2] * inv_z))
            det = (s_x[0] * (s_y[1] * s_m[2] - s_y[2] * s_m[1])
                   - s_y[0] * (s_x[1] * s_m[2] - s_x[2] * s_m[1])
                   + s_m[0] * (s_x[1] * s_y[2] - s_x[2] * s_y[1]))
            det *= vz[0] * vz[2] * vz[4]
            np.divide(np.abs(det * c.det_scale), np.sqrt(norm_sq.prod(axis=0)), out=ratio)
            ratio[~((vz[0] > 0) & (vz[2] > 0) & (vz[4] > 0))] = 0.0  # strut below the base

    def batch_reason(self, batch: IKBatch, index: int) -> str | None:
        reach = Reach(int(batch.reach[index]))
        if reach is Reach.OK:
            return None
        return self.describe(
            reach, batch.joints[index], int(batch.worst_joint[index]),
            float(batch.singularity_ratio[index]),
        )

    # ---------------------------------------------------------------- FK and Jacobian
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
        """Plate pose for joint angles (rad): Newton on the strut lengths, updates on SO(3).

        Everything but the 6x6 solve runs on plain floats (numpy's per-call overhead on 6x3
        arrays costs more than the arithmetic); the rotation is kept as a matrix and updated by
        the exponential of the angular step, so no Euler-angle singularity slows it down.
        """
        joints = np.asarray(joints, dtype=float)
        start = initial or self.home
        if joints.shape != (6,) or not np.isfinite(joints).all() or not start.is_finite():
            return FKSolution(start if start.is_finite() else self.home, False, 0, math.inf)
        c = self._pure
        target_arr = self.length_at_zero + self.length_per_rad * joints
        target = target_arr.tolist()
        if initial is None:  # one linear step from home with its precomputed inverse Jacobian
            step = (self._home_jacobian_inverse @ (target_arr - self._home_lengths)).tolist()
            x, y, z = self.home.x + step[0], self.home.y + step[1], self.home.z + step[2]
            rot = _rotate(step[3], step[4], step[5], self._home_rotation)
        else:
            rot = start.rotation_matrix().tolist()
            x, y, z = start.x, start.y, start.z
        residual = math.inf
        best = (math.inf, rot, (x, y, z))  # the closest iterate, returned if Newton fails
        for iteration in range(max_iterations + 1):
            (r00, r01, _), (r10, r11, _), (r20, r21, _) = rot
            rows, error = [], []
            residual = 0.0
            for (px, py, bx, by, *_), goal in zip(c.struts, target, strict=True):
                ax = r00 * px + r01 * py  # arm R p_i (p_i has z = 0)
                ay = r10 * px + r11 * py
                az = r20 * px + r21 * py
                vx, vy, vz = ax + x - bx, ay + y - by, az + z
                length = math.sqrt(vx * vx + vy * vy + vz * vz)
                e = goal - length
                residual = max(residual, abs(e))
                error.append(e)
                ux, uy, uz = vx / length, vy / length, vz / length
                rows.append((ux, uy, uz, ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux))
            if residual < tolerance_m:
                return FKSolution(_pose_from(rot, (x, y, z)), True, iteration, residual)
            if residual < best[0]:
                best = (residual, rot, (x, y, z))
            if iteration == max_iterations:
                break
            try:
                step = np.linalg.solve(np.array(rows), np.array(error)).tolist()
            except np.linalg.LinAlgError:
                break
            if not all(math.isfinite(v) for v in step):
                break
            dx, dy, dz, wx, wy, wz = step
            move_sq, turn_sq = dx * dx + dy * dy + dz * dz, wx * wx + wy * wy + wz * wz
            if move_sq > FK_MAX_STEP_M**2 or turn_sq > FK_MAX_STEP_RAD**2:
                # trust region: lengths no platform can meet must not fling the iterate away
                scale = min(FK_MAX_STEP_M / math.sqrt(move_sq) if move_sq else 1.0,
                            FK_MAX_STEP_RAD / math.sqrt(turn_sq) if turn_sq else 1.0)
                dx, dy, dz, wx, wy, wz = (scale * v for v in step)
            x, y, z = x + dx, y + dy, z + dz
            rot = _rotate(wx, wy, wz, rot)
        residual, rot, translation = best
        return FKSolution(_pose_from(rot, translation), False, max_iterations, residual)


@dataclass(frozen=True, slots=True)
class _PureConstants:
    """Plain-float copies of the geometry for the pure-Python single-pose path."""

    struts: tuple[tuple[float, ...], ...]  # (px, py, bx, by, bhx, bhy, l0, 1/k) per strut
    k_matrix: tuple[tuple[float, ...], ...]
    det_scale: float  # det(A_const) / home ratio

    @classmethod
    def build(cls, kin: RigidKinematics) -> _PureConstants:
        def t(a: np.ndarray) -> tuple[float, ...]:
            return tuple(float(v) for v in a)

        return cls(
            tuple(zip(t(kin.plate_anchors[:, 0]), t(kin.plate_anchors[:, 1]),
                      t(kin.base_anchors[:, 0]), t(kin.base_anchors[:, 1]),
                      t(kin._bhat[:, 0]), t(kin._bhat[:, 1]),
                      t(kin.length_at_zero), t(1.0 / kin.length_per_rad), strict=True)),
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
    for px, py, bx, by, hx, hy, l0, inv_k in c.struts:
        vx = r00 * px + r01 * py + x - bx
        vy = r10 * px + r11 * py + y - by
        vz = r20 * px + r21 * py + z
        length_sq = vx * vx + vy * vy + vz * vz
        length = sqrt(length_sq)
        mz = hx * vy - hy * vx
        norm_product *= length_sq + vz * vz + mz * mz
        lengths.append(length)
        joints.append((length - l0) * inv_k)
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


def _rotate(wx: float, wy: float, wz: float, rot: list[list[float]]) -> list[list[float]]:
    """exp([w]x) @ rot by Rodrigues' formula, on plain floats."""
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle < 1e-15:
        return rot
    kx, ky, kz = wx / angle, wy / angle, wz / angle
    s, c = math.sin(angle), 1.0 - math.cos(angle)
    e = (
        (1.0 - c * (ky * ky + kz * kz), -s * kz + c * kx * ky, s * ky + c * kx * kz),
        (s * kz + c * kx * ky, 1.0 - c * (kx * kx + kz * kz), -s * kx + c * ky * kz),
        (-s * ky + c * kx * kz, s * kx + c * ky * kz, 1.0 - c * (kx * kx + ky * ky)),
    )
    return [[e[i][0] * rot[0][j] + e[i][1] * rot[1][j] + e[i][2] * rot[2][j] for j in range(3)]
            for i in range(3)]


def _pose_from(rot: list[list[float]], trans: tuple[float, float, float]) -> Pose:
    """Pose from a rotation matrix in the project's convention (closed-form Euler angles)."""
    pitch = -math.asin(max(-1.0, min(1.0, rot[2][0])))
    roll = math.atan2(rot[2][1], rot[2][2])
    yaw = math.atan2(rot[1][0], rot[0][0])
    return Pose(trans[0], trans[1], trans[2], roll, pitch, yaw)
