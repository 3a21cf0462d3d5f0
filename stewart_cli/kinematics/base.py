"""The Kinematics interface: what move, home, trace and every controller ask of an IK model.

A model turns plate poses into joint angles and says, for each pose, whether it may be
commanded and, if not, why. The rigid closed-form model implements it; the learned models do
too. Models are chosen by name (``--ik``) through :func:`stewart_cli.kinematics.registry.load`,
so nothing above this package depends on which one is in use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

import numpy as np

from stewart_cli.config import LimitsConfig, PlatformConfig
from stewart_cli.geometry import Pose


class Reach(IntEnum):
    OK = 0
    JOINT_BELOW_MIN = 1
    JOINT_ABOVE_MAX = 2
    NEAR_SINGULARITY = 3
    NON_FINITE = 4
    OUTSIDE_MODEL = 5  # a learned model's target outside the region its data covered


@dataclass(frozen=True, slots=True)
class IKSolution:
    """One pose through an IK model. ``joints`` is None for non-finite input and for a target
    outside a learned model's data (no extrapolated joints leave a model); ``lengths`` (strut
    lengths, m) only where the model has struts of rigid length."""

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


class BatchSolution(Protocol):
    """N poses through an IK model; rows that are not ``ok`` must not be commanded."""

    @property
    def joints(self) -> np.ndarray:  # rad, (N, 6)
        ...

    @property
    def ok(self) -> np.ndarray:  # (N,) bool
        ...


class Kinematics(Protocol):
    """An inverse-kinematics model of one calibrated platform."""

    name: str  # the ``--ik`` name it is chosen by
    home: Pose  # the calibrated neutral pose
    config: PlatformConfig  # the calibration it models

    def ik(self, pose: Pose) -> IKSolution:
        """Joint angles for one pose, with its reachability (the control path's call)."""
        ...

    def ik_batch(self, poses: np.ndarray) -> BatchSolution:
        """Joint angles and reachability for (N, 6) poses (x, y, z m; roll, pitch, yaw rad)."""
        ...


def joint_limit_reach(joints: Sequence[float], low: float, high: float) -> tuple[Reach, int]:
    """The joint furthest outside ``[low, high]`` (rad) and which side, or (OK, -1); on plain
    floats (the single-pose paths are pure Python)."""
    worst, excess, reach = -1, 0.0, Reach.OK
    for i, q in enumerate(joints):
        if q < low and low - q > excess:
            worst, excess, reach = i, low - q, Reach.JOINT_BELOW_MIN
        elif q > high and q - high > excess:
            worst, excess, reach = i, q - high, Reach.JOINT_ABOVE_MAX
    return reach, worst


def joint_limit_reason(reach: Reach, joint: int, angle: float, limits: LimitsConfig) -> str:
    """The operator's reason for a joint outside its limit (``angle`` in rad)."""
    if reach is Reach.JOINT_BELOW_MIN:
        bound, side = limits.joint_min_deg, "below its minimum"
    else:
        bound, side = limits.joint_max_deg, "above its maximum"
    return f"joint {joint + 1} would be {math.degrees(angle):.1f} deg, {side} {bound:.1f} deg"
