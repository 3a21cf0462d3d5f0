"""Move to a pose or to joint angles: a smooth, speed-limited joint trajectory, then settle.

The target is checked (IK reachability, joint limits) before anything moves. The trajectory is a
minimum-jerk blend in joint space whose duration keeps every joint under the calibrated speed
limit, commanded every control tick; the goal register then holds while the platform settles.
Torque that was off is turned back on, and the result says so. After settling, every servo must
stand within ``limits.goal_tolerance_deg`` of its goal: a stalled, overloaded or unpowered
servo makes the move a failure (:class:`PlatformFault`), never a success. The reached pose is
what the camera reports over the end of the settle, and its error against the target is the
move's figure of merit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.runner import Command, LoopStats, Tick, run
from stewart_cli.errors import PlatformFault, UnreachablePoseError
from stewart_cli.geometry import POSE_FIELDS_MM_DEG, Pose
from stewart_cli.kinematics.base import Kinematics
from stewart_cli.platform.base import check_joint_limits
from stewart_cli.platform.types import JointState

if TYPE_CHECKING:
    from stewart_cli.config import PlatformConfig
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder

MIN_JERK_PEAK = 1.875  # peak / mean speed of the minimum-jerk profile
MIN_DURATION_S = 0.1
SETTLE_S = 0.5
AVERAGE_LAST_S = 0.2  # reached pose: mean of the observations seen in the last part of it


@dataclass(frozen=True)
class JointMove:
    start: np.ndarray  # rad, where the joints stood
    goal: np.ndarray  # rad
    final: JointState  # the last state read, after settling
    duration_s: float  # the trajectory's, without the settle
    loop: LoopStats  # the control ticks of this move
    turned_torque_on: bool = False  # torque was off on some servo and the move turned it on


@dataclass(frozen=True)
class MoveResult:
    target: Pose | None  # None for a move to joint angles
    joints: np.ndarray  # rad, the commanded goal
    reached: Pose | None  # camera-measured pose after settling; None if the plate was not seen
    move: JointMove
    error: dict[str, float] = field(default_factory=dict)  # reached - target, mm and deg
    failure: str | None = None  # why the move failed (a joint missed its goal), if it did

    @property
    def turned_torque_on(self) -> bool:
        return self.move.turned_torque_on

    def summary(self) -> dict[str, Any]:
        return {
            "target": self.target.to_mm_deg() if self.target else None,
            "joints_deg": [round(math.degrees(q), 4) for q in self.joints],
            "joints_reached_deg": [round(math.degrees(q), 4) for q in self.move.final.angles],
            "reached": self.reached.to_mm_deg() if self.reached else None,
            "error": self.error or None,
            "duration_s": round(self.move.duration_s, 3),
            "loop_overruns": self.move.loop.overruns,  # control ticks that started late
            "loop_missed": self.move.loop.missed,  # control ticks lost to a stall
            "turned_torque_on": self.move.turned_torque_on,
            "failure": self.failure,
        }


class Move:
    """The move controller: ramp, settle, check. Its ``result`` is a :class:`MoveResult`.

    A missed goal raises :class:`PlatformFault` unless ``fail_on_miss`` is False: then the
    result's ``failure`` says so and the caller decides (a load test counts such poses)."""

    def __init__(self, goal: np.ndarray, target: Pose | None = None,
                 settle_s: float = SETTLE_S, fail_on_miss: bool = True):
        self.goal = np.asarray(goal, dtype=float)
        self.target = target
        self.settle_s = settle_s
        self.fail_on_miss = fail_on_miss
        self._config: PlatformConfig | None = None
        self._turned_torque_on = False
        self._t0: float | None = None
        self._start = self.goal
        self._duration = MIN_DURATION_S
        self._loop_before = LoopStats()
        self._ramp_done = False
        self._observed: dict[float, Pose] = {}  # capture stamp -> plate pose, end of settle
        self._result: MoveResult | None = None

    @property
    def result(self) -> MoveResult | None:
        return self._result

    def start(self, platform: Platform, t: float) -> None:
        check_joint_limits(platform.config, self.goal)  # before torque goes on
        self._config = platform.config
        self._turned_torque_on = platform.ensure_torque()

    def step(self, tick: Tick) -> Command:
        config = self._config
        assert config is not None, "start() comes before step()"
        first = self._t0 is None
        if self._t0 is None:
            self._t0 = tick.t
            self._start = np.clip(tick.joints.angles, config.joint_min, config.joint_max)
            span = float(np.max(np.abs(self.goal - self._start)))
            self._duration = max(MIN_DURATION_S, MIN_JERK_PEAK * span / config.max_speed)
            self._loop_before = tick.loop.copy()
        elapsed = tick.t - self._t0
        total = self._duration + self.settle_s
        observation = tick.observation
        if observation.plate_pose is not None and elapsed >= total - AVERAGE_LAST_S:
            self._observed[observation.stamp] = observation.plate_pose  # each frame once
        if elapsed >= total:
            self._finish(tick)
            return Command(done=True)
        if self._ramp_done:
            return Command()  # settling: the goal register holds the goal
        s = min(1.0, elapsed / self._duration)
        self._ramp_done = s >= 1.0
        blend = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        return Command(joints=self._start + (self.goal - self._start) * blend,
                       pose=self.target if first else None)

    def _finish(self, tick: Tick) -> None:
        config = self._config
        assert config is not None
        move = JointMove(self._start, self.goal, tick.joints, self._duration,
                         tick.loop.since(self._loop_before), self._turned_torque_on)
        reached = mean_pose(list(self._observed.values())) if self._observed else None
        error = pose_error(reached, self.target) if reached and self.target else {}
        miss = np.abs(tick.joints.angles - self.goal)
        missed = [int(j) for j in np.flatnonzero(miss > config.goal_tolerance)]
        failure = goal_miss_message(missed, miss, config) if missed else None
        self._result = MoveResult(self.target, self.goal, reached, move, error, failure)
        if failure and self.fail_on_miss:
            raise PlatformFault(failure, servo_id=config.servos.ids[missed[0]],
                                fault="goal missed")


def goal_miss_message(missed: list[int], miss: np.ndarray, config: PlatformConfig) -> str:
    joints = ", ".join(str(j + 1) for j in missed)
    degrees = ", ".join(f"{math.degrees(miss[j]):.1f}" for j in missed)
    tolerance = f"(tolerance {config.limits.goal_tolerance_deg:.1f} deg)"
    if len(missed) == 1:
        where = f"joint {joints} ended {degrees} deg from its goal"
    else:
        where = f"joints {joints} ended {degrees} deg from their goals"
    return f"{where} {tolerance}: stalled, overloaded or torque off"


def move_to_pose(
    platform: Platform,
    kinematics: Kinematics,
    target: Pose,
    recorder: Recorder | None = None,
    settle_s: float = SETTLE_S,
) -> MoveResult:
    """Move through the IK model; raises UnreachablePoseError (nothing moves) if it cannot."""
    joints = reachable_joints(kinematics, target)
    outcome = run(platform, Move(joints, target, settle_s), recorder=recorder)
    assert isinstance(outcome.result, MoveResult)
    return outcome.result


def reachable_joints(kinematics: Kinematics, target: Pose) -> np.ndarray:
    """The IK model's joints for ``target``, or UnreachablePoseError saying why (nothing moved)."""
    solution = kinematics.ik(target)
    if not solution.ok or solution.joints is None:
        raise UnreachablePoseError(f"pose unreachable: {solution.reason}; nothing moved")
    return solution.joints


def move_joints(
    platform: Platform,
    goal: np.ndarray,
    recorder: Recorder | None = None,
    settle_s: float = SETTLE_S,
) -> JointMove:
    """Drive the joints to ``goal`` (rad) under the speed limit, then hold for ``settle_s``."""
    outcome = run(platform, Move(goal, None, settle_s), recorder=recorder)
    assert isinstance(outcome.result, MoveResult)
    return outcome.result.move


def mean_pose(poses: list[Pose]) -> Pose:
    """Mean of nearby poses (angles averaged directly: they differ by far less than a radian)."""
    return Pose.from_array(np.mean([p.as_array() for p in poses], axis=0))


def pose_error(reached: Pose, target: Pose) -> dict[str, float]:
    """Per-axis error reached - target in mm and degrees, keyed like Pose.to_mm_deg()."""
    diff = reached.as_array() - target.as_array()
    diff[3:] = (diff[3:] + math.pi) % (2 * math.pi) - math.pi
    scale = [1000.0] * 3 + [180.0 / math.pi] * 3
    return {key: round(float(d * k), 4) for key, d, k in zip(POSE_FIELDS_MM_DEG, diff, scale,
                                                              strict=True)}
