"""Poses and rigid transforms: the one Euler convention of the project.

Convention (used everywhere: files, CLI, kinematics, recordings): a pose is the plate frame U
expressed in the base frame L as (x, y, z, roll, pitch, yaw) with the rotation
``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``, i.e. scipy's *extrinsic* ``"xyz"`` sequence: roll about
the base x axis, then pitch about the base y axis, then yaw about the base z axis. Inside the code
translations are metres and angles radians; millimetres and degrees appear only at the edges,
through :meth:`Pose.from_mm_deg` and :meth:`Pose.to_mm_deg`.

The single-pose rotation is written out by hand because scipy's per-call overhead (~20 us) is
larger than the whole IK budget; ``tests/test_geometry.py`` checks it against scipy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81  # m/s^2, along the base frame's -z: the twin's physics and the controllers' one
EULER_SEQUENCE = "xyz"  # scipy lowercase = extrinsic: R = Rz(yaw) Ry(pitch) Rx(roll)
POSE_FIELDS_MM_DEG = ("x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg")


def pose_text(pose_mm_deg: Mapping[str, float]) -> str:
    """A pose (``Pose.to_mm_deg()``'s fields) in one line, units named once per group:
    ``(20, 0, 276.5) mm, (0, 5, 0) deg``, to 0.01 (no "-0"). The one way titles and headlines
    say a pose."""
    def group(fields: tuple[str, ...]) -> str:
        return "(" + ", ".join(f"{round(float(pose_mm_deg[k]), 2) + 0.0:g}"
                               for k in fields) + ")"

    return f"{group(POSE_FIELDS_MM_DEG[:3])} mm, {group(POSE_FIELDS_MM_DEG[3:])} deg"


@dataclass(frozen=True, slots=True)
class Pose:
    """Plate pose in the base frame; metres and radians."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    @classmethod
    def from_array(cls, values: np.ndarray | list[float]) -> Pose:
        x, y, z, roll, pitch, yaw = (float(v) for v in values)
        return cls(x, y, z, roll, pitch, yaw)

    @classmethod
    def from_mm_deg(
        cls,
        x_mm: float = 0.0,
        y_mm: float = 0.0,
        z_mm: float = 0.0,
        roll_deg: float = 0.0,
        pitch_deg: float = 0.0,
        yaw_deg: float = 0.0,
    ) -> Pose:
        return cls(
            x_mm / 1000.0,
            y_mm / 1000.0,
            z_mm / 1000.0,
            math.radians(roll_deg),
            math.radians(pitch_deg),
            math.radians(yaw_deg),
        )

    @classmethod
    def from_matrix(cls, transform: np.ndarray) -> Pose:
        # Imported here: scipy.spatial costs 0.25 s to import, a twentieth of tracing a letter
        # on the twin, and nothing else on that path needs it.
        from scipy.spatial.transform import Rotation

        roll, pitch, yaw = Rotation.from_matrix(transform[:3, :3]).as_euler(EULER_SEQUENCE)
        x, y, z = transform[:3, 3]
        return cls(float(x), float(y), float(z), float(roll), float(pitch), float(yaw))

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z, self.roll, self.pitch, self.yaw])

    def to_mm_deg(self) -> dict[str, float]:
        """The pose as the labelled edge units used in tables, files and JSON."""
        values = (
            self.x * 1000.0,
            self.y * 1000.0,
            self.z * 1000.0,
            math.degrees(self.roll),
            math.degrees(self.pitch),
            math.degrees(self.yaw),
        )
        return dict(zip(POSE_FIELDS_MM_DEG, values, strict=True))

    @property
    def translation(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z])

    def rotation_matrix(self) -> np.ndarray:
        return rotation_matrix(self.roll, self.pitch, self.yaw)

    def matrix(self) -> np.ndarray:
        """Homogeneous transform T_L_U (plate frame to base frame)."""
        transform = np.eye(4)
        transform[:3, :3] = self.rotation_matrix()
        transform[:3, 3] = self.translation
        return transform

    def is_finite(self) -> bool:
        return all(map(math.isfinite, (self.x, self.y, self.z, self.roll, self.pitch, self.yaw)))


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), written out for speed (equals scipy's extrinsic xyz)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == cross(a, b)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
