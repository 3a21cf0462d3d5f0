"""The closed-loop ball and puck controller on the runner: a Task says where the object should
be, the cascade (:mod:`stewart_cli.control.cascade`) says how to tilt the plate to get it there.

Every tick (100 Hz) :class:`BallControl` reads the tick's observation. A fresh one (the ball
seen, with its velocity, captured at most :data:`STALE_S` ago) updates the cascade at the
frame's own stamp, so the 45 Hz measurements are each used once; the plate pose is the home
pose with the cascade's roll and pitch (with a tilt fit, control.toml's ``plate_tilt_gain``,
the command fitted to give the plate that tilt: :mod:`stewart_cli.control.tilt_response`),
through ``session.kinematics`` (rigid by default, ``--ik`` chooses) to joint goals. A stale or
missing measurement holds the last tilt for ``hold_lost_s`` (a dropped frame or two), then
levels the plate and forgets the loops' state;
lost for ``lost_s`` the run stops with :class:`~stewart_cli.errors.ObjectLostError` (exit 5),
the plate already level.

Tasks (the tracing trial, the balance, the disturbance trial) share :class:`Settle`: a trial
starts once the object has rested within ``settle_tolerance`` of its start for
``settle_hold_s``; while it settles, the tracing trial's and the balance's set point moves to
the start at ``approach_speed`` (:class:`Approach`), not in one jump.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from stewart_cli.control.cascade import Cascade, CascadeOutput, SetpointMotion, level_output
from stewart_cli.control.gains import ObjectControl, ObjectKind
from stewart_cli.control.runner import (
    DEFAULT_RATE_HZ,
    Command,
    Controller,
    Result,
    RunOutcome,
    Tick,
    run,
)
from stewart_cli.control.sequence import Sequence
from stewart_cli.control.tilt_response import TiltResponse
from stewart_cli.errors import ObjectLostError, StewartError, UnreachablePoseError
from stewart_cli.experiments.move import Move, reachable_joints
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.base import Kinematics
from stewart_cli.kinematics.level import level_pose

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder

STALE_S = 0.1  # s: an observation captured longer ago than this (4.5 frames at 45 Hz) is stale
WAKE_FRACTION = 0.5  # of the interval between measurements: asleep after a new one
SETTLE_TIMEOUT_S = 60.0  # s: a trial that has not settled by then starts anyway, and says so
TILT_BISECTIONS = 12  # halvings of the largest reachable tilt a refusal names (under 0.01 deg)


@dataclass(frozen=True, slots=True)
class Measurement:
    """The object as the camera saw it (plate frame)."""

    stamp: float  # s, capture time
    position: np.ndarray  # (2,) m
    velocity: np.ndarray  # (2,) m/s


@dataclass(frozen=True)
class TaskStep:
    setpoint: np.ndarray  # (2,) m, plate frame
    done: bool = False
    events: tuple[Mapping[str, Any], ...] = ()
    terms: Mapping[str, float] = field(default_factory=dict)  # recorded with the cascade's
    motion: SetpointMotion | None = None  # the set point's, fed forward; None: a fixed point


class Task(Protocol):
    """What the object should do; :class:`BallControl` runs it."""

    def begin(self, platform: Platform, t: float) -> None: ...

    def update(self, t: float, measurement: Measurement | None, new: bool,
               tilt: tuple[float, float]) -> TaskStep:
        """Tick at ``t``: the latest fresh measurement (None while stale), whether it is new
        since the last tick, and the plate's commanded (roll, pitch) so far (rad)."""
        ...

    @property
    def result(self) -> Result | None: ...


def tilted_pose(home: Pose, roll: float, pitch: float) -> Pose:
    return Pose(home.x, home.y, home.z, roll, pitch, home.yaw)


def _tilt_refusal(kinematics: Kinematics, level: Pose, max_tilt: float) -> str | None:
    """Why ``level`` tilted by ``max_tilt`` is unreachable at some corner of the tilt square
    (None: every corner is)."""
    for roll, pitch in itertools.product((-max_tilt, max_tilt), repeat=2):
        solution = kinematics.ik(tilted_pose(level, roll, pitch))
        if not solution.ok:
            return solution.reason
    return None


def check_tilt_reachable(kinematics: Kinematics, max_tilt: float) -> None:
    """Refuse a max_tilt the IK cannot command about its level pose (every corner of the tilt
    square), saying how far it can: a learned model's data may cover only a few degrees."""
    level = level_pose(kinematics)
    reason = _tilt_refusal(kinematics, level, max_tilt)
    if reason is None:
        return
    low, high = 0.0, max_tilt
    for _ in range(TILT_BISECTIONS):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if _tilt_refusal(kinematics, level, middle) is None else (
            low, middle)
    raise UnreachablePoseError(
        f"control.toml max_tilt_deg {math.degrees(max_tilt):.1f}: the home pose tilted that far "
        f"is unreachable ({reason}); the {kinematics.name} IK model reaches "
        f"{math.floor(math.degrees(low) * 10.0) / 10.0:.1f} deg there: set max_tilt_deg at most "
        "to that (control.toml, or `gains set` in the shell); nothing moved")


def tilt_response_for(control: ObjectControl) -> TiltResponse | None:
    """A fit of the plate's tilt response for ``control`` (None when it commands its tilts as
    they are)."""
    if control.plate_tilt_gain <= 0.0:
        return None
    return TiltResponse(control.plate_tilt_gain, control.tilt_fit_window_s,
                        control.tilt_fit_lag_s)


def trial_controllers(tasks: Iterable[Task], kinematics: Kinematics, control: ObjectControl
                      ) -> list[BallControl]:
    """One controller per trial of a run, sharing one tilt fit and one cascade: the plate is
    the same from one trial to the next, so each starts from what the ones before learnt about
    it. The cascade's inner integrals hold the tilt that keeps the object still on this plate
    (the twin's level pose is off by 1-2 deg for some seeds); a trial that started them from
    zero levelled the plate under an object resting where the last trial ended, and a ball at
    H's last waypoint, 125 mm out, rolled outward past the tracker before they had it again
    (seeds 1 and 2, at E's start). An object with static friction (a puck) rests where it is
    at the handover and its integrals are dropped at breakaway anyway (cascade.py): each of its
    trials starts with a fresh cascade, as its gains were tuned."""
    response = tilt_response_for(control)
    cascade = Cascade(control) if control.friction_static == 0.0 else None
    return [BallControl(task, kinematics, control, response, cascade) for task in tasks]


class BallControl:
    """The Controller: ``task`` says the set point; the cascade tilts the plate (through
    ``response``, the run's tilt fit, when the control has one) about ``level``, the pose
    the IK model rests the plate at at the home joints (kinematics/level.py). ``cascade``: the
    run's, carried on from the trial before (None: a fresh one)."""

    def __init__(self, task: Task, kinematics: Kinematics, control: ObjectControl,
                 response: TiltResponse | None = None, cascade: Cascade | None = None):
        self.task = task
        self.kinematics = kinematics
        self.level = level_pose(kinematics)
        self.control = control
        self.cascade = cascade if cascade is not None else Cascade(control)
        self._tilt = (0.0, 0.0)
        self._last: Measurement | None = None
        self._since = 0.0  # s: when the last fresh measurement was captured (or the start)
        self._levelled = False
        self._first = True  # the first tick commands the plate whatever it sees
        self._interval: float | None = None  # s between the last two measurements' captures
        self.response = response if response is not None else tilt_response_for(control)

    @property
    def result(self) -> Result | None:
        return self.task.result

    def start(self, platform: Platform, t: float) -> None:
        check_tilt_reachable(self.kinematics, self.control.max_tilt)
        platform.ensure_torque()
        self._since = t
        self.task.begin(platform, t)

    def step(self, tick: Tick) -> Command:
        obs = tick.observation
        fresh = (obs.ball is not None and obs.ball_velocity is not None
                 and tick.t - obs.stamp <= STALE_S)
        new = fresh and (self._last is None or obs.stamp > self._last.stamp)
        if new:
            self._interval = None if self._last is None else obs.stamp - self._last.stamp
            self._last = Measurement(obs.stamp, np.asarray(obs.ball, dtype=float),
                                     np.asarray(obs.ball_velocity, dtype=float))
            self._since = obs.stamp
            self._levelled = False
            if self.response is not None and obs.plate_pose is not None:
                self.response.measured(obs.stamp, obs.plate_pose.roll, obs.plate_pose.pitch)
        measurement = self._last if fresh else None
        step = self.task.update(tick.t, measurement, new, self._tilt)
        output = self._output(tick.t, step, measurement, new)
        if output is None and not self._first:  # the goal register holds the last command
            return Command(events=step.events, done=step.done)
        self._first = False
        pose = tilted_pose(self.level, *self._tilt)
        solution = self.kinematics.ik(pose)
        if not solution.ok or solution.joints is None:
            raise UnreachablePoseError(f"tilt roll {math.degrees(pose.roll):.1f} deg, pitch "
                                       f"{math.degrees(pose.pitch):.1f} deg unreachable: "
                                       f"{solution.reason}")
        terms = ({**(output.terms() if output is not None else {}),
                  "seen": 1.0 if fresh else 0.0, **self._response_terms(), **step.terms}
                 if tick.recording else {})
        if self.response is not None:
            self.response.commanded(tick.t, *self._tilt)
        return Command(joints=solution.joints, pose=pose, terms=terms, events=step.events,
                       done=step.done, wake_at=self._wake_at(tick.t) if new else None)

    def _wake_at(self, t: float) -> float | None:
        """After a new measurement the next one is at least half the camera's interval away
        (45 Hz: 22 ms): nothing to do until then (the runner sleeps, the twin runs longer
        chunks). The interval is the one between the last two frames' captures: the ticks that
        saw them are on the 100 Hz grid, 20 ms apart for most 22 ms frames, and half of that
        would wake at the very next tick, which cannot see a new frame."""
        if self._interval is None or self._interval > STALE_S:
            return None
        return t + WAKE_FRACTION * self._interval

    def _command_for(self, roll: float, pitch: float) -> tuple[float, float]:
        """The commanded tilt that gives the plate the cascade's (rad), within max_tilt."""
        if self.response is None:
            return roll, pitch
        limit = self.control.max_tilt
        roll, pitch = self.response.command_for(roll, pitch)
        return min(max(roll, -limit), limit), min(max(pitch, -limit), limit)

    def _response_terms(self) -> dict[str, float]:
        """The command and the fitted plate response, recorded with the cascade's terms."""
        if self.response is None:
            return {}
        return {"roll_command_deg": math.degrees(self._tilt[0]),
                "pitch_command_deg": math.degrees(self._tilt[1]), **self.response.terms()}

    def _output(self, t: float, step: TaskStep, measurement: Measurement | None,
                new: bool) -> CascadeOutput | None:
        """The cascade's output on a new measurement; holding, levelling or giving up without
        one. None: nothing new to record this tick."""
        if measurement is not None:
            if not new:
                return None
            output = self.cascade.update(step.setpoint, measurement.position,
                                         measurement.velocity, measurement.stamp, step.motion)
            self._tilt = self._command_for(output.roll, output.pitch)
            return output
        lost_for = t - self._since
        where = self._last.position if self._last is not None else None
        if lost_for > self.control.lost_s:
            seen = (f"at ({where[0] * 1e3:.0f}, {where[1] * 1e3:.0f}) mm" if where is not None
                    else "before it was ever seen")
            raise ObjectLostError(f"ball lost {seen}: not seen for {lost_for:.1f} s "
                                  f"(control.toml lost_s {self.control.lost_s:g}); the plate "
                                  "was levelled")
        if lost_for > self.control.hold_lost_s and not self._levelled:
            self._levelled = True
            self._tilt = (0.0, 0.0)
            self.cascade.reset()
            return level_output(step.setpoint, where if where is not None else step.setpoint)
        return None


class Approach:
    """The set point while the object settles at a start: from where it was first seen toward
    the start at ``speed`` (m/s; 0: the start itself, at once).

    A set point that jumps far (a letter's start across the plate, a balance point 125 mm out)
    saturates the outer loop: the object runs at the loop's top speed, the inner integral winds
    up on the velocity it lags by, and the object overshoots the start (a ball stepped 125 mm at
    150 mm/s went 20-30 mm past it, out of the tracker's 140 mm). A set point moving at
    ``speed`` keeps the loops in their linear range, so the object arrives at that speed with
    next to no overshoot."""

    def __init__(self, speed: float):
        self.speed = speed
        self._origin: tuple[np.ndarray, float] | None = None  # where and when first seen

    def point(self, t: float, start: np.ndarray, measurement: Measurement | None) -> np.ndarray:
        if self.speed <= 0.0:
            return start
        if self._origin is None:
            if measurement is None:
                return start
            self._origin = (measurement.position.copy(), t)
        origin, t0 = self._origin
        distance = float(np.linalg.norm(start - origin))
        if distance <= 0.0:
            return start
        return origin + min(1.0, (t - t0) * self.speed / distance) * (start - origin)


class Settle:
    """Has the object rested within ``tolerance`` of ``target`` for ``hold_s``?"""

    def __init__(self, tolerance: float, hold_s: float, timeout_s: float = SETTLE_TIMEOUT_S):
        self.tolerance = tolerance
        self.hold_s = hold_s
        self.timeout_s = timeout_s
        self._t0: float | None = None
        self._within_since: float | None = None

    def update(self, t: float, target: np.ndarray, measurement: Measurement | None) -> bool:
        """True once settled (or timed out: see :attr:`timed_out`)."""
        if self._t0 is None:
            self._t0 = t
        close = (measurement is not None
                 and float(np.linalg.norm(measurement.position - target)) <= self.tolerance)
        if not close:
            self._within_since = None
        elif self._within_since is None:
            self._within_since = t
        settled = self._within_since is not None and t - self._within_since >= self.hold_s
        return settled or self.timed_out(t)

    def timed_out(self, t: float) -> bool:
        return self._t0 is not None and t - self._t0 >= self.timeout_s


@dataclass(frozen=True)
class Path:
    """The object's measured (and on the twin, true) positions over part of a run, for the
    figures; not part of any JSON summary."""

    t: np.ndarray  # (N,) s
    measured: np.ndarray  # (N, 2) m
    true: np.ndarray | None = None  # (N, 2) m


class PathLog:
    """Positions appended per new measurement (and the twin's truth at the same tick)."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.measured: list[tuple[float, float]] = []
        self.true: list[tuple[float, float]] = []

    def add(self, t: float, measured: np.ndarray, true: np.ndarray | None) -> None:
        """A sample; a missing truth (hardware, or the twin's object taken off the plate) is
        NaN, so the truth stays row for row with the measurements."""
        self.t.append(t)
        self.measured.append((float(measured[0]), float(measured[1])))
        self.true.append((math.nan, math.nan) if true is None
                         else (float(true[0]), float(true[1])))

    def path(self) -> Path:
        true = np.array(self.true).reshape(-1, 2)
        true = true if np.isfinite(true).any() else None
        return Path(np.array(self.t), np.array(self.measured).reshape(-1, 2), true)


class TwinTruth:
    """The twin's true object position (its twin-only API), or nothing on hardware."""

    def __init__(self, platform: Platform):
        from stewart_cli.sim.platform import SimPlatform

        self._twin = platform if isinstance(platform, SimPlatform) else None

    @property
    def available(self) -> bool:
        return self._twin is not None

    def position(self) -> np.ndarray | None:
        state = self._twin.object_state if self._twin is not None else None
        return None if state is None else state.position


def place_on_twin(platform: Platform, kind: ObjectKind) -> bool:
    """Put the object at rest at the plate centre on the twin (True); on hardware the operator
    has put it on the plate (False)."""
    from stewart_cli.sim.platform import SimPlatform

    if not isinstance(platform, SimPlatform):
        return False
    platform.place_object(kind, (0.0, 0.0))
    return True


Watch = Callable[[float, Sequence, bool], None]  # (tick time, the sequence, done): progress


class Watched:
    """A Sequence whose every tick is shown to ``watch`` after it stepped (progress bars)."""

    def __init__(self, sequence: Sequence, watch: Watch):
        self.sequence = sequence
        self.watch = watch

    @property
    def result(self) -> Result:
        return self.sequence.result

    def start(self, platform: Platform, t: float) -> None:
        self.sequence.start(platform, t)

    def step(self, tick: Tick) -> Command:
        command = self.sequence.step(tick)
        self.watch(tick.t, self.sequence, command.done)
        return command


def run_levelled(platform: Platform, kinematics: Kinematics, parts: list[Controller],
                 recorder: Recorder | None = None, rate_hz: float = DEFAULT_RATE_HZ,
                 watch: Watch | None = None) -> RunOutcome:
    """Run ``parts`` then level the plate at home, as one recorded run. Interrupted (Ctrl-C),
    the runner halts the plate where it is; it is levelled here (unrecorded: the recording is
    closed) before the interruption goes on up."""
    sequence = Sequence([*parts, _level_move(kinematics)])
    controller: Controller = sequence if watch is None else Watched(sequence, watch)
    try:
        return run(platform, controller, rate_hz=rate_hz, recorder=recorder)
    except KeyboardInterrupt:
        level_plate(platform, kinematics)
        raise


def level_plate(platform: Platform, kinematics: Kinematics) -> None:
    """Back to the level home pose after an interruption (best effort: a second Ctrl-C or a
    latched e-stop leaves the plate where it is)."""
    if platform.estop_reason is not None:
        return
    with contextlib.suppress(KeyboardInterrupt, StewartError):
        run(platform, _level_move(kinematics))


def _level_move(kinematics: Kinematics) -> Move:
    """The move to the level pose the controllers tilt about."""
    level = level_pose(kinematics)
    return Move(reachable_joints(kinematics, level), level)
