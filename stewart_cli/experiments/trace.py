"""Waypoint tracing (`stewart trace`): the paper's letters, each traced N times.

A trial (:class:`TraceTrial`) first drives the object to its segment's first waypoint and waits
until it rests there (the settle), then visits the waypoints in order: with ``advance="time"``
each for the segment's dwell (the paper's 8 s); with ``"reached"`` until the waypoint is
reached at the accuracy the metric asks (at most the dwell): the root-mean-square distance over
the stay's last quarter (at least ``reached_hold_s``) is within ``reached_tolerance``. That
window is the one the metric scores, so a waypoint left early scores at most the tolerance
squared; a criterion on the distance alone (within the tolerance for a hold time) leaves as the
object crosses into the circle and scores its approach (on the twin: 0.062 cm2 at 2.5 mm, where
``time`` scores 0.039).

The metric (paper: MSE 0.085 cm2 over its 50 trials): for each waypoint, the mean squared
distance between the measured object and the waypoint over the last quarter of the time spent
at it; a trial's MSE is the mean over its waypoints, in cm2; a segment's and the file's are the
mean over their trials. On the twin the same is computed from the true position.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from stewart_cli.control.gains import ObjectControl, ObjectKind
from stewart_cli.control.sequence import Sequence
from stewart_cli.control.trajectory import SCORED_FRACTION, Segment, Trajectory
from stewart_cli.experiments.ball_control import (
    Approach,
    Measurement,
    Path,
    PathLog,
    Settle,
    TaskStep,
    TwinTruth,
    place_on_twin,
    run_levelled,
    trial_controllers,
)
from stewart_cli.kinematics.base import Kinematics

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder

Advance = Literal["time", "reached"]
ADVANCES: tuple[Advance, ...] = ("time", "reached")
M2_TO_CM2 = 1e4
ESTIMATED_SETTLE_S = 5.0  # s per trial, for progress before the settle has happened


@dataclass(frozen=True)
class TrialResult:
    segment: str
    trial: int  # 1-based
    waypoints: int  # in the segment
    visited: int  # waypoints finished (all of them unless the run was cut short)
    waypoint_mse_cm2: tuple[float | None, ...]  # per visited waypoint; None: not seen
    waypoint_true_mse_cm2: tuple[float | None, ...]  # the twin's truth; () on hardware
    settle_s: float  # s from the trial's start until the object rested at the first waypoint
    settled: bool  # False: the settle timed out and the trial went on anyway
    duration_s: float  # s tracing, after the settle
    path: Path  # the object while tracing

    @property
    def complete(self) -> bool:
        """False for the trial a stop cut short: its MSE is over the waypoints it reached."""
        return self.visited >= self.waypoints

    @property
    def mse_cm2(self) -> float | None:
        return _mean(self.waypoint_mse_cm2)

    @property
    def true_mse_cm2(self) -> float | None:
        return _mean(self.waypoint_true_mse_cm2)

    def summary(self) -> dict[str, Any]:
        return {"segment": self.segment, "trial": self.trial, "waypoints": self.waypoints,
                "visited": self.visited, "complete": self.complete, "mse_cm2": self.mse_cm2,
                "true_mse_cm2": self.true_mse_cm2, "duration_s": self.duration_s,
                "settle_s": self.settle_s, "settled": self.settled,
                "waypoint_mse_cm2": list(self.waypoint_mse_cm2)}


def _mean(values: tuple[float | None, ...] | list[float | None]) -> float | None:
    numbers = [v for v in values if v is not None]
    return float(np.mean(numbers)) if numbers else None


class _Waypoint:
    """The samples taken at one waypoint, as running sums of the squared distances (measured,
    and true; NaN where there is no truth), so any trailing window's mean costs a bisection."""

    def __init__(self, target: np.ndarray, t0: float):
        self.target = target
        self.t0 = t0
        self._times: list[float] = []
        self._summed = [(0.0, 0.0)]  # [i]: sums over the first i samples (measured, true)

    def add(self, t: float, measured: np.ndarray, true: np.ndarray | None) -> None:
        d2 = float(np.sum((measured - self.target) ** 2))
        true_d2 = float(np.sum((true - self.target) ** 2)) if true is not None else math.nan
        measured_sum, true_sum = self._summed[-1]
        self._times.append(t)
        self._summed.append((measured_sum + d2, true_sum + true_d2))

    def mean_d2_since(self, since: float) -> tuple[float, float]:
        """Mean squared (measured, true) distance (m2) of the samples taken at or after
        ``since``; inf when there are none."""
        first = bisect.bisect_left(self._times, since)
        count = len(self._times) - first
        if not count:
            return math.inf, math.inf
        (measured_end, true_end), (measured_start, true_start) = (self._summed[-1],
                                                                  self._summed[first])
        return (measured_end - measured_start) / count, (true_end - true_start) / count

    def scores(self, t_end: float) -> tuple[float | None, float | None]:
        """(measured, true) MSE in cm2 over the last quarter of the stay."""
        measured, true = self.mean_d2_since(t_end - SCORED_FRACTION * (t_end - self.t0))
        if math.isinf(measured):
            return None, None
        return measured * M2_TO_CM2, true * M2_TO_CM2 if math.isfinite(true) else None


class TraceTrial:
    """The Task of one trial of one segment."""

    def __init__(self, segment: Segment, trial: int, control: ObjectControl,
                 advance: Advance = "time", dwell_s: float | None = None):
        if advance not in ADVANCES:
            raise ValueError(f"advance must be one of {ADVANCES} (got {advance!r})")
        self.segment = segment
        self.trial = trial
        self.control = control
        self.advance = advance
        self.dwell_s = dwell_s if dwell_s is not None else segment.dwell_s
        self.settle = Settle(control.settle_tolerance, control.settle_hold_s)
        # the settle's set point: from where the object was first seen toward the start, so a
        # trial that begins across the plate (the last trial ended at the other end of the
        # letter) does not send the object at the loop's top speed past the tracker's edge
        self._approach = Approach(control.approach_speed)
        self._truth: TwinTruth | None = None
        self._t_start = 0.0
        self._t_traced: float | None = None  # when the settle ended
        self._t_now = 0.0
        self._settled = False
        self._index = -1
        self._current: _Waypoint | None = None
        self._scores: list[tuple[float | None, float | None]] = []
        self._log = PathLog()
        self._done = False

    @property
    def planned_s(self) -> float:
        """The trial's length with ``advance="time"`` (an upper bound with "reached")."""
        return ESTIMATED_SETTLE_S + self.dwell_s * len(self.segment.waypoints)

    def progress_s(self) -> float:
        """How much of :attr:`planned_s` is behind it."""
        if self._done:
            return self.planned_s
        if self._t_traced is None:
            return min(self._t_now - self._t_start, ESTIMATED_SETTLE_S)
        at = self._current.t0 if self._current is not None else self._t_now
        return (ESTIMATED_SETTLE_S + self.dwell_s * max(self._index, 0)
                + min(self._t_now - at, self.dwell_s))

    @property
    def done(self) -> bool:
        return self._done

    @property
    def waypoint_index(self) -> int:
        return self._index

    @property
    def result(self) -> TrialResult | None:
        if self._t_traced is None:
            return None
        scores = self._scores
        true = tuple(s[1] for s in scores) if self._truth and self._truth.available else ()
        return TrialResult(self.segment.name, self.trial, len(self.segment.waypoints),
                           len(scores), tuple(s[0] for s in scores), true,
                           self._t_traced - self._t_start, self._settled,
                           self._t_now - self._t_traced, self._log.path())

    def begin(self, platform: Platform, t: float) -> None:
        self._truth = TwinTruth(platform)
        self._t_start = self._t_now = t

    def update(self, t: float, measurement: Measurement | None, new: bool,
               tilt: tuple[float, float]) -> TaskStep:
        self._t_now = t
        waypoints = self.segment.waypoints
        if self._t_traced is None:
            if not self.settle.update(t, waypoints[0], measurement):
                return TaskStep(self._approach.point(t, waypoints[0], measurement),
                                terms={"waypoint": -1.0})
            self._t_traced = t
            self._settled = not self.settle.timed_out(t)
            return self._next(t, ({"event": "trace_started", "segment": self.segment.name,
                                   "trial": self.trial, "settled": self._settled,
                                   "waypoints": len(waypoints)},))
        current = self._current
        assert current is not None
        if new and measurement is not None:
            assert self._truth is not None
            true = self._truth.position()
            current.add(t, measurement.position, true)
            self._log.add(t, measurement.position, true)
        if self._leave(t, current):
            self._scores.append(current.scores(t))
            if self._index + 1 >= len(waypoints):
                self._done = True
                return TaskStep(current.target, done=True,
                                terms={"waypoint": float(self._index)})
            return self._next(t)
        return TaskStep(current.target, terms={"waypoint": float(self._index)})

    def _leave(self, t: float, current: _Waypoint) -> bool:
        if t - current.t0 >= self.dwell_s - 1e-9:
            return True
        if self.advance != "reached":
            return False
        window = max(self.control.reached_hold_s, SCORED_FRACTION * (t - current.t0))
        return (t - current.t0 >= window
                and current.mean_d2_since(t - window)[0] <= self.control.reached_tolerance ** 2)

    def _next(self, t: float, events: tuple[dict[str, Any], ...] = ()) -> TaskStep:
        self._index += 1
        target = self.segment.waypoints[self._index]
        self._current = _Waypoint(target, t)
        event = {"event": "waypoint", "segment": self.segment.name, "trial": self.trial,
                 "index": self._index, "x_mm": float(target[0]) * 1e3,
                 "y_mm": float(target[1]) * 1e3}
        return TaskStep(target, events=(*events, event), terms={"waypoint": float(self._index)})


class _MeanOfTrials:
    """The MSE of a set of trials: the mean of theirs (measured, and the twin's truth)."""

    trials: Any

    @property
    def mse_cm2(self) -> float | None:
        return _mean([t.mse_cm2 for t in self.trials])

    @property
    def true_mse_cm2(self) -> float | None:
        return _mean([t.true_mse_cm2 for t in self.trials])


@dataclass(frozen=True)
class SegmentResult(_MeanOfTrials):
    segment: Segment
    trials: tuple[TrialResult, ...]


@dataclass(frozen=True)
class TraceResult(_MeanOfTrials):
    trajectory: Trajectory
    object: ObjectKind
    advance: Advance
    trials_per_segment: int
    segments: tuple[SegmentResult, ...]  # those with at least one trial begun
    duration_s: float  # s, the whole run
    tilt_fit: dict[str, float] | None = None  # the whole run's tilt fit (None: no fit)

    @property
    def trials(self) -> list[TrialResult]:  # type: ignore[override]
        return [t for s in self.segments for t in s.trials]

    def summary(self) -> dict[str, Any]:
        return {"name": self.trajectory.name, "object": self.object, "advance": self.advance,
                "trials_per_segment": self.trials_per_segment,
                "segments": [{"name": s.segment.name, "waypoints": len(s.segment.waypoints),
                              "mse_cm2": s.mse_cm2, "true_mse_cm2": s.true_mse_cm2,
                              "trials": [t.summary() for t in s.trials]}
                             for s in self.segments],
                "mse_cm2": self.mse_cm2, "true_mse_cm2": self.true_mse_cm2,
                "duration_s": self.duration_s, "tilt_fit": self.tilt_fit}


TraceProgress = Callable[[float, float, str], None]  # (done s, planned s, what runs now)
PROGRESS_EVERY_S = 1.0  # platform seconds between progress reports


class Tracing:
    """The whole trace: every segment's trials in order, as :class:`BallControl` parts of one
    sequence (each one trial), and their progress."""

    def __init__(self, trajectory: Trajectory, trials: int, kinematics: Kinematics,
                 control: ObjectControl, advance: Advance = "time",
                 dwell_s: float | None = None, progress: TraceProgress | None = None):
        self.trajectory = trajectory
        self.trials = trials
        self.advance = advance
        self.tasks = [TraceTrial(segment, n, control, advance, dwell_s)
                      for segment in trajectory.segments for n in range(1, trials + 1)]
        self.parts = trial_controllers(self.tasks, kinematics, control)
        self.response = self.parts[0].response if self.parts else None
        self.planned_s = sum(task.planned_s for task in self.tasks)
        self._progress = progress
        self._next_report = -np.inf

    def report(self, t: float, sequence: Sequence, done: bool = False) -> None:
        """Progress, at most every PROGRESS_EVERY_S of platform time (and at the end)."""
        if self._progress is None or (t < self._next_report and not done):
            return
        self._next_report = t + PROGRESS_EVERY_S
        finished = sum(task.done for task in self.tasks)
        current = self.tasks[finished] if finished < len(self.tasks) else None
        behind = sum(task.planned_s for task in self.tasks[:finished])
        if current is None:
            self._progress(self.planned_s, self.planned_s, "levelling")
            return
        where = ("settling" if current.waypoint_index < 0 else
                 f"waypoint {current.waypoint_index + 1}/{len(current.segment.waypoints)}")
        self._progress(behind + current.progress_s(), self.planned_s,
                       f"{current.segment.name} trial {current.trial}/{self.trials}, {where}")

    def result(self, duration_s: float, kind: ObjectKind) -> TraceResult:
        by_segment: dict[int, list[TrialResult]] = {}
        for n, task in enumerate(self.tasks):
            result = task.result
            if result is not None:
                by_segment.setdefault(n // self.trials, []).append(result)
        segments = tuple(SegmentResult(self.trajectory.segments[i], tuple(trials))
                         for i, trials in sorted(by_segment.items()))
        return TraceResult(self.trajectory, kind, self.advance, self.trials, segments,
                           duration_s,
                           self.response.summary()
                           if self.response is not None and self.response.fitted else None)


def run_trace(platform: Platform, kinematics: Kinematics, trajectory: Trajectory,
              control: ObjectControl, kind: ObjectKind, trials: int = 1,
              advance: Advance = "time", dwell_s: float | None = None,
              recorder: Recorder | None = None, progress: TraceProgress | None = None,
              rate_hz: float = 100.0, partial: list[TraceResult] | None = None) -> TraceResult:
    """Trace every segment ``trials`` times, then level the plate. On the twin the object is
    placed at the plate centre first. Whatever stops the run, ``partial`` (if given) receives
    the result so far before the error goes on up."""
    tracing = Tracing(trajectory, trials, kinematics, control, advance, dwell_s, progress)
    place_on_twin(platform, kind)
    t0 = platform.clock.now()
    try:
        run_levelled(platform, kinematics, tracing.parts, recorder, rate_hz,
                     watch=lambda t, sequence, done: tracing.report(t, sequence, done))
    except BaseException:
        if partial is not None:
            partial.append(tracing.result(platform.clock.now() - t0, kind))
        raise
    return tracing.result(platform.clock.now() - t0, kind)
