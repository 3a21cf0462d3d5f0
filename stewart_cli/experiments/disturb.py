"""Disturbance rejection (`stewart disturb`): the ball rests at the plate centre, is pushed, and
the controller brings it back (paper: settled at least 10 s, pushed by hand with a meter stick,
three directions three times; 95 % of each disturbance rejected within 20 s on average).

A trial (:class:`DisturbTrial`) holds the ball at the centre for ``settle_s`` and until it
rests there, then pushes it: on the twin ``push`` hits it (an impulse of mass times the push
speed in the trial's direction); on hardware the operator pushes and the push is the first
measurement faster than :data:`DETECT_SPEED` (it waits :data:`PUSH_WAIT_S` at most). From the
push it records ``duration_s``. Metrics, from the distance ``d(t)`` to the set point after the
push: ``peak_mm`` its largest value, ``t95_s`` the time from the push until it falls below 5 % of
the peak and stays there (None if it never does within the trial), ``final_offset_mm`` its mean
over the trial's last :data:`FINAL_S`. Those are of the measured positions: ``unseen_s`` is the
time after the push with the object out of the camera's view (beyond the tracked area, against
the fence), when its peak is only a lower bound (``peak_is_lower_bound``).

A push too small for its 5 % to stand out of the ball's wander at rest is not judged
(``below_noise``, t95 None). ``noise_mm`` is the RMS distance from the set point over the
rest's last :data:`NOISE_S` before the push (the rest: since the ball last came within the
settle tolerance); a resting ball's distance goes past twice its RMS now and then, so a 5 %
band within :data:`NOISE_MARGIN` times it is crossed by the wander, not by the push. On the
twin the ball rests 0.1-0.2 mm RMS off the centre (0.5-0.9 mm in a run's first trial, its plate
still levelling), far above the camera's own 0.03 mm: a 0.01 m/s push (a 2 mm peak, a 0.1 mm
band) was called not rejected, and 0.02-0.05 m/s ones rejected at whatever time the wander
last left the band (8-9.9 s of 10).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.gains import ObjectControl, ObjectKind
from stewart_cli.control.sequence import Sequence
from stewart_cli.experiments.ball_control import (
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

DETECT_SPEED = 0.1  # m/s: faster than a resting ball's noise, slower than any real push
PUSH_WAIT_S = 60.0  # s: the operator's time to push before the trial gives up
FINAL_S = 1.0  # s: the final offset is the mean distance over the trial's end
REJECTED_FRACTION = 0.05  # t95: the distance falls below 5 % of the peak
NOISE_S = 5.0  # s: the resting noise is the RMS distance over the rest's last this long
NOISE_MARGIN = 2.0  # a push is judged if 5 % of its peak exceeds this many resting RMS
CENTRE = np.zeros(2)

Push = Callable[[np.ndarray], None]  # hit the object along this unit vector (plate frame)


@dataclass(frozen=True)
class DisturbTrialResult:
    direction_deg: float
    trial: int  # 1-based, within its direction
    pushed: bool  # False: no push came (hardware) before PUSH_WAIT_S
    peak_mm: float | None
    t95_s: float | None  # None: not rejected within the trial
    final_offset_mm: float | None
    path: Path  # from the push (t relative to the run's clock)
    tilt_t: np.ndarray  # (M,) s, commanded tilt samples from the push
    tilt: np.ndarray  # (M, 2) rad, (roll, pitch)
    push_t: float | None  # s, platform clock
    unseen_s: float = 0.0  # s after the push without a sighting
    complete: bool = True  # False: the run's stop came before the trial's end (not judged)
    noise_mm: float | None = None  # the resting RMS distance before the push (see the module)

    @property
    def peak_is_lower_bound(self) -> bool:
        """The object went unseen after the push: it may have gone farther than measured."""
        return self.unseen_s > 0.0

    @property
    def below_noise(self) -> bool:
        """The push was too small to judge: see the module."""
        return below_noise(self.peak_mm, self.noise_mm)

    @property
    def judged(self) -> bool:
        """Pushed, followed to the trial's end and above the noise: its t95 says something."""
        return self.pushed and self.complete and not self.below_noise

    def summary(self) -> dict[str, Any]:
        return {"direction_deg": self.direction_deg, "trial": self.trial, "pushed": self.pushed,
                "peak_mm": self.peak_mm, "peak_is_lower_bound": self.peak_is_lower_bound,
                "unseen_s": self.unseen_s, "t95_s": self.t95_s,
                "final_offset_mm": self.final_offset_mm, "complete": self.complete,
                "noise_mm": self.noise_mm, "below_noise": self.below_noise}


def below_noise(peak_mm: float | None, noise_mm: float | None) -> bool:
    """Is 5 % of ``peak_mm`` within :data:`NOISE_MARGIN` resting RMS ``noise_mm``?"""
    return (peak_mm is not None and noise_mm is not None
            and REJECTED_FRACTION * peak_mm <= NOISE_MARGIN * noise_mm)


def rejection_metrics(t: np.ndarray, distance: np.ndarray, push_t: float
                      ) -> tuple[float | None, float | None, float | None]:
    """(peak, t95, final offset) of a distance series after a push (units of ``distance``,
    seconds); see the module."""
    if not len(t):
        return None, None, None
    peak = float(np.max(distance))
    above = np.flatnonzero(distance >= REJECTED_FRACTION * peak)
    last = int(above[-1]) if len(above) else -1
    t95 = float(t[last + 1] - push_t) if last + 1 < len(t) else None
    final = float(np.mean(distance[t >= t[-1] - FINAL_S]))
    return peak, t95, final


class DisturbTrial:
    """The Task of one push."""

    def __init__(self, direction_deg: float, trial: int, control: ObjectControl,
                 settle_s: float, duration_s: float, push: Push | None = None):
        self.direction_deg = direction_deg
        angle = math.radians(direction_deg)
        self.direction = np.array([math.cos(angle), math.sin(angle)])
        self.trial = trial
        self.settle_s = settle_s
        self.duration_s = duration_s
        self.push = push
        self.settle = Settle(control.settle_tolerance, control.settle_hold_s)
        self._truth: TwinTruth | None = None
        self._t0 = 0.0
        self._t_now = 0.0
        self._ready_t: float | None = None  # settled: pushing (twin) or waiting for the push
        self._push_t: float | None = None
        self._unseen_s = 0.0
        self._rest: deque[tuple[float, float]] = deque()  # (stamp s, distance m), last NOISE_S
        self._log = PathLog()
        self._tilts: list[tuple[float, float, float]] = []
        self._done = False

    @property
    def planned_s(self) -> float:
        return self.settle_s + self.duration_s

    def progress_s(self) -> float:
        if self._done:
            return self.planned_s
        if self._push_t is None:
            return min(self._t_now - self._t0, self.settle_s)
        return self.settle_s + min(self._t_now - self._push_t, self.duration_s)

    @property
    def done(self) -> bool:
        return self._done

    @property
    def waiting_for_push(self) -> bool:
        return self._ready_t is not None and self._push_t is None

    @property
    def result(self) -> DisturbTrialResult | None:
        if self._ready_t is None:
            return None
        path = self._log.path()
        peak = t95 = final = noise = None
        if self._push_t is not None:
            distance = np.linalg.norm(path.measured - CENTRE, axis=1)
            peak, t95, final = rejection_metrics(path.t, distance * 1e3, self._push_t)
            noise = self._noise_mm(self._push_t)
            t95 = None if below_noise(peak, noise) else t95
        tilts = np.array(self._tilts).reshape(-1, 3)
        return DisturbTrialResult(self.direction_deg, self.trial, self._push_t is not None,
                                  peak, t95, final, path, tilts[:, 0], tilts[:, 1:],
                                  self._push_t, self._unseen_s, self._done, noise)

    def _rested(self, measurement: Measurement) -> None:
        """Log a distance before the push; the rest starts anew whenever the ball is farther
        than the settle tolerance (the plate levelling at the start, the last push)."""
        distance = float(np.linalg.norm(measurement.position - CENTRE))
        if distance > self.settle.tolerance:
            self._rest.clear()
            return
        self._rest.append((measurement.stamp, distance))
        while self._rest[0][0] < measurement.stamp - NOISE_S:
            self._rest.popleft()

    def _noise_mm(self, push_t: float) -> float | None:
        """The RMS distance over the rest's last NOISE_S before ``push_t`` (None: unseen)."""
        rest = [d for stamp, d in self._rest if push_t - NOISE_S <= stamp < push_t]
        return float(np.sqrt(np.mean(np.square(rest)))) * 1e3 if rest else None

    def begin(self, platform: Platform, t: float) -> None:
        self._truth = TwinTruth(platform)
        self._t0 = self._t_now = t

    def update(self, t: float, measurement: Measurement | None, new: bool,
               tilt: tuple[float, float]) -> TaskStep:
        since_last_tick = t - self._t_now
        self._t_now = t
        if self._push_t is None and new and measurement is not None:
            self._rested(measurement)
        if self._ready_t is None:
            settled = self.settle.update(t, CENTRE, measurement)
            if not (settled and t - self._t0 >= self.settle_s):
                return TaskStep(CENTRE)
            self._ready_t = t
            if self.push is None:
                return TaskStep(CENTRE, events=(self._event("push_wanted", t),))
            self.push(self.direction)
            self._push_t = t
            return TaskStep(CENTRE, events=(self._event("pushed", t),))
        if self._push_t is None:
            detected = (new and measurement is not None
                        and float(np.linalg.norm(measurement.velocity)) > DETECT_SPEED)
            if detected:
                assert measurement is not None
                self._push_t = measurement.stamp
                return TaskStep(CENTRE, events=(self._event("pushed", measurement.stamp),))
            if t - self._ready_t >= PUSH_WAIT_S:
                self._done = True
                return TaskStep(CENTRE, done=True, events=(self._event("no_push", t),))
            return TaskStep(CENTRE)
        if new and measurement is not None:
            assert self._truth is not None
            self._log.add(measurement.stamp, measurement.position, self._truth.position())
        elif measurement is None:  # out of view since the last tick: the peak may be missed
            self._unseen_s += since_last_tick
        self._tilts.append((t, *tilt))
        if t - self._push_t >= self.duration_s:
            self._done = True
            return TaskStep(CENTRE, done=True)
        return TaskStep(CENTRE)

    def _event(self, name: str, t: float) -> dict[str, Any]:
        return {"event": name, "direction_deg": self.direction_deg, "trial": self.trial,
                "t_s": t}


def twin_push(platform: Platform, kind: ObjectKind, speed: float) -> Push | None:
    """On the twin: a hit of mass x ``speed`` (m/s) along the direction; None on hardware."""
    from stewart_cli.sim.platform import SimPlatform

    if not isinstance(platform, SimPlatform):
        return None
    objects = platform.sim_config.objects
    mass = objects.ball_mass_kg if kind == "ball" else objects.puck_mass_kg
    return lambda direction: platform.apply_impulse(mass * speed * direction)


@dataclass(frozen=True)
class DisturbResult:
    object: ObjectKind
    push_speed: float  # m/s (the twin's push; on hardware the operator's)
    trials: tuple[DisturbTrialResult, ...]

    @property
    def t95(self) -> list[float] | None:
        """The judged pushes' t95; None if none was judged or one was not rejected (a push
        cut short or below the noise says nothing either way)."""
        values = [t.t95_s for t in self.trials if t.judged]
        if not values or any(v is None for v in values):
            return None
        return values  # type: ignore[return-value]

    @property
    def t95_mean_s(self) -> float | None:
        values = self.t95
        return float(np.mean(values)) if values else None

    @property
    def t95_max_s(self) -> float | None:
        values = self.t95
        return float(max(values)) if values else None

    def summary(self) -> dict[str, Any]:
        return {"object": self.object, "push_speed_m_s": self.push_speed,
                "trials": [t.summary() for t in self.trials], "t95_mean_s": self.t95_mean_s,
                "t95_max_s": self.t95_max_s}


DisturbProgress = Callable[[float, float, str], None]  # (done s, planned s, what runs now)


class Disturbing:
    """Every direction's trials as parts of one run, with their progress."""

    def __init__(self, directions: list[float], trials: int, kinematics: Kinematics,
                 control: ObjectControl, settle_s: float, duration_s: float,
                 push: Push | None, progress: DisturbProgress | None = None):
        self.tasks = [DisturbTrial(d, n, control, settle_s, duration_s, push)
                      for d in directions for n in range(1, trials + 1)]
        self.parts = trial_controllers(self.tasks, kinematics, control)
        self.planned_s = sum(task.planned_s for task in self.tasks)
        self._progress = progress
        self._next_report = -math.inf

    def report(self, t: float, sequence: Sequence, done: bool) -> None:
        if self._progress is None or (t < self._next_report and not done):
            return
        self._next_report = t + 1.0
        finished = sum(task.done for task in self.tasks)
        if finished >= len(self.tasks):
            self._progress(self.planned_s, self.planned_s, "levelling")
            return
        task = self.tasks[finished]
        behind = sum(t.planned_s for t in self.tasks[:finished])
        what = ("push the ball now" if task.waiting_for_push else
                "settling" if task.result is None else "rejecting")
        self._progress(behind + task.progress_s(), self.planned_s,
                       f"{task.direction_deg:g} deg trial {task.trial}: {what}")

    def result(self, kind: ObjectKind, push_speed: float) -> DisturbResult:
        return DisturbResult(kind, push_speed, tuple(r for task in self.tasks
                                                     if (r := task.result) is not None))


def run_disturb(platform: Platform, kinematics: Kinematics, control: ObjectControl,
                kind: ObjectKind, directions: list[float], trials: int, push_speed: float,
                settle_s: float, duration_s: float, recorder: Recorder | None = None,
                progress: DisturbProgress | None = None, rate_hz: float = 100.0,
                partial: list[DisturbResult] | None = None) -> DisturbResult:
    """Every direction ``trials`` times, then level the plate; on the twin the object is placed
    at the centre and pushed by an impulse. ``partial`` receives the result so far whatever
    stops the run."""
    place_on_twin(platform, kind)
    push = twin_push(platform, kind, push_speed)
    disturbing = Disturbing(directions, trials, kinematics, control, settle_s, duration_s,
                            push, progress)
    try:
        run_levelled(platform, kinematics, disturbing.parts, recorder, rate_hz,
                     watch=disturbing.report)
    except BaseException:
        if partial is not None:
            partial.append(disturbing.result(kind, push_speed))
        raise
    return disturbing.result(kind, push_speed)
