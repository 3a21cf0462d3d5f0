"""Send a recording's joint commands again, at their recorded ticks, as a controller on the
runner, and compare what the joints and the plate did then with what they do now.

The recorded commands are checked before anything moves: every one against the present
calibration's joint limits and, when ``speed`` makes them faster than they were sent, their
joint speeds against the calibrated maximum. If the platform does not stand where the recorded
run started (within the goal tolerance), a speed-limited move takes it there first, in the same
run; the replay's clock starts when that move has settled.

A load or speed test's run records its payload: a replay on the twin puts it on the twin's
plate first (:func:`load_twin`); on hardware the operator must.

The comparison is made by the controller as it runs (every new joint-state sample and every
observation that saw the plate, the samples the recorder writes): each recorded sample, at its
time since the recorded run started scaled by ``1 / speed``, against the new run's samples
interpolated to that time. On the twin with the seed and calibration of a twin run, the
difference is zero up to the servo quantisation (one tick, 2 pi / 4096 rad); a hardware run
replayed on the twin shows per joint and per axis where the twin is wrong.
"""

from __future__ import annotations

import math
from collections.abc import Sequence as Seq
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.runner import DEFAULT_RATE_HZ, Command, Tick, run
from stewart_cli.control.sequence import Sequence
from stewart_cli.errors import LimitError
from stewart_cli.geometry import POSE_FIELDS_MM_DEG
from stewart_cli.platform.base import check_joint_limits
from stewart_cli.recording.schema import JOINT_NAMES

if TYPE_CHECKING:
    from stewart_cli.config import PlatformConfig
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording import Recording
    from stewart_cli.recording.writer import Recorder

SPEED_RANGE = (0.05, 4.0)  # --speed: slower than a twentieth is a still; faster, a servo lags
_POSE_SCALE = np.array([1000.0] * 3 + [180.0 / math.pi] * 3)  # SI -> mm, deg


@dataclass(frozen=True)
class Difference:
    """New minus recorded, per axis: RMS and largest magnitude over the compared samples."""

    names: tuple[str, ...]  # the axes (j1..j6, or x_mm..yaw_deg)
    rms: np.ndarray  # per axis, in the unit its name (or ``unit``) says
    max: np.ndarray
    samples: int  # recorded samples that fell inside the new run
    unit: str = ""  # for axes whose names carry none (joints: deg)

    def summary(self) -> dict[str, Any]:
        suffix = f"_{self.unit}" if self.unit else ""
        return {"samples": self.samples,
                f"rms{suffix}": dict(zip(self.names, self.rms.tolist(), strict=True)),
                f"max{suffix}": dict(zip(self.names, self.max.tolist(), strict=True))}


def difference(recorded_t: np.ndarray, recorded: np.ndarray, new_t: np.ndarray,
               new: np.ndarray, names: Seq[str], unit: str = "") -> Difference | None:
    """Compare ``recorded`` (N, k) at ``recorded_t`` with ``new`` (M, k) interpolated to the
    same times; samples outside the new run's span are left out. None if none overlap."""
    if len(new_t) < 1 or len(recorded_t) < 1:
        return None
    order = np.argsort(new_t, kind="stable")
    new_t, new = new_t[order], new[order]
    inside = (recorded_t >= new_t[0] - 1e-9) & (recorded_t <= new_t[-1] + 1e-9)
    if not inside.any():
        return None
    at = np.clip(recorded_t[inside], new_t[0], new_t[-1])
    diff = np.column_stack([np.interp(at, new_t, new[:, k]) for k in range(new.shape[1])])
    diff -= recorded[inside]
    return Difference(tuple(names), np.sqrt(np.mean(diff ** 2, axis=0)),
                      np.max(np.abs(diff), axis=0), int(inside.sum()), unit)


@dataclass(frozen=True)
class Plan:
    """What a replay sends, on the replay's own tick grid (tick 0: the replay's first)."""

    source: str  # the recording's file name
    rate_hz: float  # the recorded run's rate: the replay runs on the same grid
    speed: float
    due: np.ndarray  # (N,) int: the replay tick each recorded command is sent on
    joints: np.ndarray  # (N, 6) rad
    end: int  # the replay tick the recorded run ended on (scaled)
    initial: np.ndarray | None  # rad, the joints when the recorded run started
    # Recorded samples for the comparison: times since the recorded start, scaled by 1/speed.
    states_t: np.ndarray
    states: np.ndarray  # (N, 6) rad
    poses_t: np.ndarray
    poses: np.ndarray  # (M, 6) m, rad; only observations that saw the plate


def plan(recording: Recording, config: PlatformConfig, speed: float = 1.0) -> Plan:
    """The replay of ``recording`` at ``speed``; LimitError (nothing moved) if a command is
    outside the joint limits, or faster than the calibrated joint speed at this ``speed``."""
    if not SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]:
        raise ValueError(f"speed {speed} outside {SPEED_RANGE}")
    rate = float(recording.meta.get("rate_hz") or DEFAULT_RATE_HZ)
    start = recorded_start(recording, rate)
    commands = recording.joint_commands()
    ticks = (commands.tick.astype(np.int64) if commands.tick is not None
             else np.rint((commands.t - start) * rate).astype(np.int64))
    joints = np.asarray(commands.values, dtype=float).reshape(-1, 6)
    _check_limits(config, recording, commands.t - start, joints)
    _check_speed(config, ticks, joints, rate, speed)
    result = recording.result
    ended = (float(result["ended_s"]) - start if result and result.get("ended_s") is not None
             else (ticks[-1] / rate if len(ticks) else 0.0))
    states = recording.joint_states()
    observations = recording.observations()
    seen = np.all(np.isfinite(observations.plate_pose), axis=1)
    return Plan(recording.path.name, rate, speed,
                due=np.rint(ticks / speed).astype(np.int64), joints=joints,
                end=int(round(ended * rate / speed)),
                initial=states.angles[0].copy() if len(states.t) else
                (joints[0].copy() if len(joints) else None),
                states_t=(states.t - start) / speed, states=states.angles,
                poses_t=(observations.t[seen] - start) / speed,
                poses=observations.plate_pose[seen])


def recorded_start(recording: Recording, rate_hz: float) -> float:
    """When the recorded run's tick 0 was due (s, its platform clock): from its result, else
    from the ticks it logged (a run cut short has no result)."""
    if recording.result and recording.result.get("started_s") is not None:
        return float(recording.result["started_s"])
    lateness = recording.series("loop/lateness_ms")
    if len(lateness) and lateness.tick is not None:
        return float(lateness.t[0] - lateness.tick[0] / rate_hz)
    commands = recording.joint_commands()
    return float(commands.t[0]) if len(commands) else 0.0


def _check_limits(config: PlatformConfig, recording: Recording, t: np.ndarray,
                  joints: np.ndarray) -> None:
    bad = ~np.isfinite(joints) | (joints < config.joint_min - 1e-9) | (
        joints > config.joint_max + 1e-9)
    rows = np.flatnonzero(bad.any(axis=1))
    if not len(rows):
        return
    row = int(rows[0])
    try:
        check_joint_limits(config, joints[row])
    except LimitError as exc:
        raise LimitError(f"{recording.path.name}: recorded command {row + 1} (at {t[row]:.3f} s) "
                         f"and {len(rows) - 1} more are outside the present limits: "
                         f"{exc}; nothing moved") from None


def _check_speed(config: PlatformConfig, ticks: np.ndarray, joints: np.ndarray, rate: float,
                 speed: float) -> None:
    """Faster than recorded is refused where it drives a joint past the calibrated speed."""
    if speed <= 1.0 or len(ticks) < 2:
        return
    gaps = np.diff(ticks)
    joint_speed = np.abs(np.diff(joints, axis=0)) / (np.maximum(gaps, 1) / rate)[:, None]
    peak = joint_speed.max(axis=0) * speed
    worst = int(np.argmax(peak))
    if peak[worst] > config.max_speed * (1 + 1e-6):
        fastest = math.floor(100 * speed * config.max_speed / peak[worst]) / 100
        raise LimitError(
            f"at --speed {speed:g} the recorded commands would drive joint {worst + 1} at "
            f"{math.degrees(peak[worst]):.0f} deg/s, above the calibrated "
            f"{config.limits.max_speed_deg_s:.0f} deg/s; use --speed {max(1.0, fastest):g} or "
            "less; nothing moved")


@dataclass(frozen=True)
class ReplayResult:
    source: str
    speed: float
    commands: int  # recorded commands
    sent: int  # commands sent (several due in one tick: only the last is sent)
    skipped: int  # commands overtaken by a later one due in the same tick, or by a stall
    started_s: float | None  # platform clock when the replay's first tick was due
    joints: Difference | None  # measured joint angles, new - recorded (deg)
    pose: Difference | None  # measured plate pose, new - recorded (mm, deg)

    def summary(self) -> dict[str, Any]:
        return {"of": self.source, "speed": self.speed, "commands": self.commands,
                "sent": self.sent, "skipped": self.skipped, "started_s": self.started_s,
                "joints": self.joints.summary() if self.joints else None,
                "pose": self.pose.summary() if self.pose else None}


@dataclass
class Replay:
    """The controller: sends each recorded command on its tick, holds after the last until
    the recorded run's end, and gathers the new samples for the comparison."""

    plan: Plan
    approached: bool = False  # a move took the platform to the recorded start first
    _first: int | None = None
    _t0: float | None = None
    _next: int = 0
    _sent: int = 0
    _skipped: int = 0
    _states: dict[float, np.ndarray] = field(default_factory=dict)
    _poses: dict[float, np.ndarray] = field(default_factory=dict)

    def start(self, platform: Platform, t: float) -> None:
        platform.ensure_torque()

    def step(self, tick: Tick) -> Command:
        if self._first is None:
            self._first, self._t0 = tick.index, tick.t
        self._states.setdefault(tick.joints.stamp, tick.joints.angles)
        pose = tick.observation.plate_pose
        if pose is not None:
            self._poses.setdefault(tick.observation.stamp, pose.as_array())
        j = tick.index - self._first
        due = int(np.searchsorted(self.plan.due, j, side="right"))
        joints = None
        if due > self._next:
            joints = self.plan.joints[due - 1]
            self._skipped += due - 1 - self._next
            self._sent += 1
            self._next = due
        return Command(joints=joints, done=j >= self.plan.end and self._next >= len(
            self.plan.due))

    @property
    def result(self) -> ReplayResult | None:
        if self._t0 is None:
            return None
        plan, t0 = self.plan, self._t0
        joints = pose = None
        if self._states:
            stamps = np.fromiter(self._states, float) - t0
            new = np.array(list(self._states.values()))
            joints = difference(plan.states_t, np.degrees(plan.states), stamps,
                                np.degrees(new), JOINT_NAMES, unit="deg")
        if self._poses:
            stamps = np.fromiter(self._poses, float) - t0
            new = np.array(list(self._poses.values()))
            pose = difference(plan.poses_t, plan.poses * _POSE_SCALE, stamps,
                              new * _POSE_SCALE, POSE_FIELDS_MM_DEG)
        return ReplayResult(plan.source, plan.speed, len(plan.due), self._sent, self._skipped,
                            t0, joints, pose)


def recorded_payload(recording: Recording) -> float | None:
    """The payload (kg) a load or speed test's run had on the plate, if it says."""
    payload = recording.meta.get("payload_kg")
    return float(payload) if isinstance(payload, int | float) and payload >= 0 else None


def history_note(recording: Recording) -> str | None:
    """Why a replay on a fresh twin cannot reproduce this run exactly, if it cannot: a load or
    speed test's later trials ran on a twin that had run the trials before them (its struts'
    memory and its servos' heat), which a fresh twin with the same seed has not."""
    trial, trials = recording.meta.get("trial"), recording.meta.get("trials")
    if not isinstance(trial, int) or not isinstance(trials, int) or trial == 0:
        return None
    return (f"trial {trial + 1} of {trials}: the recorded twin had run the trials before it "
            "and this fresh one has not, so expect differences beyond a servo tick")


def load_twin(platform: Platform, payload_kg: float) -> None:
    """Put the recorded payload on the twin the way the load test does before its trial's
    first command: checked at rest (PlatformFault if the twin cannot hold it), then on."""
    from stewart_cli.experiments.load import TwinPayload

    twin = TwinPayload(platform)  # type: ignore[arg-type] - the twin-only payload
    twin.check([payload_kg])
    twin(payload_kg)


def needs_approach(plan: Plan, present: np.ndarray, config: PlatformConfig) -> bool:
    """The platform stands away from where the recorded run started."""
    return plan.initial is not None and bool(
        np.max(np.abs(present - plan.initial)) > config.goal_tolerance)


def replay(platform: Platform, plan: Plan, recorder: Recorder | None = None,
           partial: list[Replay] | None = None) -> tuple[ReplayResult | None, bool]:
    """Run ``plan`` on ``platform`` (moving to the recorded start first if needed); returns
    the result and whether it approached. Raises what stopped the run, like :func:`run`;
    ``partial`` is given the controller first, whose ``result`` is then the comparison so far."""
    from stewart_cli.experiments.move import Move

    approach = needs_approach(plan, platform.read_joints().angles, platform.config)
    controller = Replay(plan, approached=approach)
    if partial is not None:
        partial.append(controller)
    assert plan.initial is not None or not approach
    top = (Sequence([Move(np.clip(plan.initial, platform.config.joint_min,
                                  platform.config.joint_max)), controller])
           if approach else controller)
    run(platform, top, rate_hz=plan.rate_hz, recorder=recorder)
    return controller.result, approach
