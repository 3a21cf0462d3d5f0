"""Run a protocol (:mod:`~stewart_cli.experiments.protocols`) on the platform, as one run.

:class:`VisitRunner` is the runner's Controller for every experiment that visits joint
combinations: the scan and random collections, the learned-IK evaluation and closed loop, and
the raster visits of the load test (:mod:`~stewart_cli.experiments.raster`). For each visit
the protocol yields it ramps the joints there (minimum jerk under the calibrated speed limit,
as `move` does), holds them, averages the camera over the end of the hold (the settle window),
sends the measurement back to the protocol (with the joints the servos actually hold: under load
they sit a degree or two off their goals, which the data keep and the result counts) and,
a visit that asks to start from neutral (every sample of a collection or an evaluation: the
paper returns to neutral after each pose, so every sample starts from the same state of the
struts' hysteresis) is preceded by a ramp back to neutral and a dwell there; a closed loop's
corrections start where the last one ended. The still parts of a hold are one ``wake_at`` each:
a 3 s hold costs one sleep of the platform's clock, not 300 idle ticks, and the twin skips ahead
instead of ticking.

What a visit measured also says whether the platform held it: the drift of the pose over the
settle window (second half minus first), the servos' Hardware Error Status bits seen during the
visit, the servos that ended beyond the goal tolerance (informative: the visit goes on, the
data keep the measured joints) and, for a run that expects some platform faults (the load
test's buckles: ``tolerate``, given to the runner as ``tolerate=runner.note_fault``), the
fault, marking the visit in progress: from the return to neutral that precedes it to its
measurement. Any other fault ends the run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.runner import Command, Tick
from stewart_cli.errors import PlatformFault
from stewart_cli.experiments.move import MIN_DURATION_S, MIN_JERK_PEAK, goal_miss_message
from stewart_cli.experiments.protocols import Measurement, Visit
from stewart_cli.platform.base import check_joint_limits

if TYPE_CHECKING:
    from stewart_cli.config import PlatformConfig
    from stewart_cli.platform.base import Platform

OnMeasurement = Callable[[Visit, Measurement], None]
TO_DISPLAY = np.array([1000.0] * 3 + [180.0 / math.pi] * 3)
MIN_DRIFT_FRAMES = 4  # frames in the settle window needed to tell its drift


@dataclass(frozen=True)
class VisitTiming:
    hold_s: float = 3.0  # after the ramp, before the sample is taken (the paper's 3 s)
    window_s: float = 0.5  # the end of the hold the camera is averaged over
    neutral_s: float = 1.0  # the dwell at neutral between visits

    def __post_init__(self) -> None:
        if not 0.0 < self.window_s <= self.hold_s:
            raise ValueError(f"the settle window ({self.window_s} s) must be within the hold "
                             f"({self.hold_s} s)")


@dataclass(frozen=True)
class VisitsResult:
    visits: int  # measured so far
    outcome: Any  # the protocol's result once it has finished, else None
    goal_misses: int = 0  # visits whose servos held farther than limits.goal_tolerance_deg
    worst_miss_deg: float = 0.0  # the largest |measured - commanded| joint at a sample
    faults_tolerated: int = 0  # platform faults the run expected and went on after
    seen: int = 0  # visits whose measurement has a pose (the camera saw the plate)

    def summary(self) -> dict[str, Any]:
        summary = getattr(self.outcome, "summary", None)
        return {"visits": self.visits, "goal_misses": self.goal_misses,
                "worst_miss_deg": round(self.worst_miss_deg, 3),
                "faults_tolerated": self.faults_tolerated, "seen": self.seen,
                "result": summary() if summary else None}


class _Ramp:
    """A minimum-jerk joint trajectory whose duration keeps every joint under the speed limit."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, t0: float, max_speed: float):
        self.start, self.goal, self.t0 = start, goal, t0
        span = float(np.max(np.abs(goal - start)))
        self.duration = max(MIN_DURATION_S, MIN_JERK_PEAK * span / max_speed)

    @property
    def end(self) -> float:
        return self.t0 + self.duration

    def at(self, t: float) -> np.ndarray:
        s = min(1.0, (t - self.t0) / self.duration)
        return self.start + (self.goal - self.start) * (s * s * s * (10.0 - 15.0 * s + 6.0 * s * s))


class VisitRunner:
    """The Controller that runs a protocol's visits (module docstring); ``on_measurement`` sees
    each measurement as it is taken (progress, the dataset on disk). ``neutral_at_end``: ramp
    back to neutral when the protocol is done (a collection) or stay (a closed-loop move).
    ``tolerate``: the kinds of platform fault (``PlatformFault.fault``) the run expects."""

    def __init__(self, protocol: Generator[Visit, Measurement, Any], neutral: np.ndarray,
                 timing: VisitTiming = VisitTiming(), on_measurement: OnMeasurement | None = None,
                 neutral_at_end: bool = True, tolerate: tuple[str, ...] = ()):
        self.protocol = protocol
        self.neutral = np.asarray(neutral, dtype=float)
        self.timing = timing
        self.on_measurement = on_measurement
        self.neutral_at_end = neutral_at_end
        self.tolerate = tolerate
        self._config: PlatformConfig | None = None
        self._visit: Visit | None = None  # None once the protocol is done
        # "back" (ramp to neutral) -> "dwell" -> "out" (ramp to the visit) -> "hold" -> "window"
        self._phase = "out"
        self._ramp: _Ramp | None = None
        self._at_neutral = False  # the joints stand at neutral (after a dwell there)
        self._hold_end = 0.0
        self._seen: dict[float, np.ndarray] = {}  # capture stamp -> pose, within the window
        self._visits = 0
        self._pending: Measurement | None = None  # the last measurement, for the protocol
        self._outcome: Any = None
        self._misses = 0  # visits whose servos ended beyond the goal tolerance
        self._worst_miss = 0.0  # rad
        self._errors = 0  # Hardware Error Status bits seen during the present visit
        self._fault: str | None = None  # the tolerated fault of the present visit
        self._tolerated = 0
        self._seen_visits = 0

    @property
    def result(self) -> VisitsResult:
        return VisitsResult(self._visits, self._outcome, self._misses,
                            math.degrees(self._worst_miss), self._tolerated,
                            self._seen_visits)

    def note_fault(self, fault: PlatformFault) -> bool:
        """The runner's ``tolerate``: an expected fault marks the visit in progress (none after
        the last one: the final return) and the run goes on; any other ends it."""
        if fault.fault not in self.tolerate:
            return False
        self._tolerated += 1
        if self._visit is not None and self._fault is None:
            self._fault = str(fault)
        return True

    def start(self, platform: Platform, t: float) -> None:
        check_joint_limits(platform.config, self.neutral)
        self._config = platform.config
        try:  # a protocol that refuses a target does so here, before anything moves
            visit = next(self.protocol)
        except StopIteration as finished:
            self._outcome = finished.value
            self._phase = "done"
            return
        platform.ensure_torque()
        self._begin(visit)

    def step(self, tick: Tick) -> Command:
        config = self._config
        assert config is not None, "start() comes before step()"
        if self._phase == "done":
            return Command(done=True)
        for bits in tick.joints.hardware_errors:
            self._errors |= int(bits)
        if self._phase in ("back", "out"):
            if self._ramp is None:
                goal = self.neutral if self._phase == "back" else self._visit_joints()
                start = np.clip(tick.joints.angles, config.joint_min, config.joint_max)
                self._ramp = _Ramp(start, goal, tick.t, config.max_speed)
            if tick.t < self._ramp.end:
                return Command(joints=self._ramp.at(tick.t))
            goal, self._ramp = self._ramp.goal, None
            if self._phase == "back":
                self._phase = "dwell"
                return Command(joints=goal, wake_at=tick.t + self.timing.neutral_s)
            self._phase, self._hold_end = "hold", tick.t + self.timing.hold_s
            return Command(joints=goal, wake_at=self._hold_end - self.timing.window_s)
        if self._phase == "dwell":
            self._at_neutral = True
            if self._visit is None:
                self._phase = "done"
                return Command(done=True)
            self._phase = "out"
            return Command()  # the ramp out starts on the next tick
        if self._phase == "hold":
            self._phase, self._seen = "window", {}
        pose = tick.observation.plate_pose
        if pose is not None:
            self._seen[tick.observation.stamp] = pose.as_array()  # each frame once
        if tick.t < self._hold_end - 1e-9:
            return Command()
        event = self._measure(tick, config)
        try:
            visit = self.protocol.send(self._pending)
        except StopIteration as finished:
            self._outcome, self._visit = finished.value, None
            if self.neutral_at_end:
                self._phase = "back"
                return Command(events=(event,))
            self._phase = "done"
            return Command(done=True, events=(event,))
        self._begin(visit)
        return Command(events=(event,))

    def _begin(self, visit: Visit) -> None:
        """Start a visit: from neutral if it asks to be and the joints are elsewhere."""
        assert self._config is not None
        check_joint_limits(self._config, visit.joints)
        self._visit, self._ramp = visit, None
        self._errors, self._fault = 0, None
        self._phase = "back" if visit.from_neutral and not self._at_neutral else "out"

    def _visit_joints(self) -> np.ndarray:
        assert self._visit is not None
        self._at_neutral = False
        return self._visit.joints

    def _measure(self, tick: Tick, config: PlatformConfig) -> dict[str, Any]:
        visit = self._visit
        assert visit is not None
        misses = np.abs(tick.joints.angles - visit.joints)
        missed = [int(j) for j in np.flatnonzero(misses > config.goal_tolerance)]
        self._worst_miss = max(self._worst_miss, float(misses.max()))
        self._misses += bool(missed)
        stamps = sorted(self._seen)
        poses = np.array([self._seen[stamp] for stamp in stamps]) if stamps else None
        measurement = Measurement(
            commanded=visit.joints, measured_joints=np.array(tick.joints.angles),
            pose=None if poses is None else poses.mean(axis=0),
            pose_std=np.zeros(6) if poses is None else poses.std(axis=0),
            pose_count=0 if poses is None else len(poses), time_s=tick.t,
            unix_time_s=time.time(), drift=_drift(np.array(stamps), poses),
            hardware_errors=self._errors,
            goal_miss=goal_miss_message(missed, misses, config) if missed else None,
            fault=self._fault)
        self._visits += 1
        self._seen_visits += measurement.pose is not None
        if self.on_measurement is not None:
            self.on_measurement(visit, measurement)
        self._pending = measurement
        shown = None if measurement.pose is None else [
            round(v, 4) for v in (measurement.pose * TO_DISPLAY).tolist()]
        event = {"event": "sample", "source": visit.source, "pose_mm_deg": shown,
                 "joints_deg": [round(math.degrees(q), 4) for q in visit.joints],
                 "observations": measurement.pose_count}
        flags = {"fault": measurement.fault, "goal_miss": measurement.goal_miss,
                 "hardware_errors": measurement.hardware_errors}
        return {**event, **{key: value for key, value in flags.items() if value}}


def _drift(stamps: np.ndarray, poses: np.ndarray | None) -> np.ndarray | None:
    """The settle window's mean pose over its second half minus over its first (by capture
    time): how far the plate still moved; None with too few frames to tell."""
    if poses is None or len(stamps) < MIN_DRIFT_FRAMES:
        return None
    middle = stamps[0] + 0.5 * (stamps[-1] - stamps[0])
    first, second = poses[stamps <= middle], poses[stamps > middle]
    if not (len(first) and len(second)):
        return None
    return second.mean(axis=0) - first.mean(axis=0)
