"""`stewart balance`: hold the object at a point, or lead it round a circle, and report the RMS
distance from the set point.

The run settles the object at its start (the point, or the circle's start at angle 0), its set
point moving there from where the object was first seen at control.toml's
``approach_speed_mm_s`` (a ball stepped 125 mm out at once overshot past the tracker), then
follows the reference for ``duration_s``, a circle's velocity and acceleration fed forward
(control/cascade.py); the RMS is over that time, from the measured position
(and on the twin from the true one as well).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.cascade import SetpointMotion
from stewart_cli.control.gains import ObjectControl, ObjectKind
from stewart_cli.experiments.ball_control import (
    Approach,
    BallControl,
    Measurement,
    Path,
    PathLog,
    Settle,
    TaskStep,
    TwinTruth,
    place_on_twin,
    run_levelled,
)
from stewart_cli.kinematics.base import Kinematics

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder


@dataclass(frozen=True)
class Reference:
    """A point (``radius`` 0) or a circle about ``centre`` (m), once per ``period_s``."""

    centre: np.ndarray  # (2,) m
    radius: float = 0.0  # m
    period_s: float = 10.0

    def at(self, t: float) -> np.ndarray:
        angle = 2.0 * math.pi * t / self.period_s
        return self.centre + self.radius * np.array([math.cos(angle), math.sin(angle)])

    def motion(self, t: float) -> SetpointMotion | None:
        """The circle's velocity and acceleration at ``t`` for the cascade to feed forward;
        None for a point, which does not move."""
        if self.radius == 0.0:
            return None
        rate = 2.0 * math.pi / self.period_s
        cos, sin = math.cos(rate * t), math.sin(rate * t)
        speed, centripetal = self.radius * rate, self.radius * rate * rate
        return SetpointMotion((-speed * sin, speed * cos), (-centripetal * cos, -centripetal * sin))

    def summary(self) -> dict[str, Any]:
        return {"at_mm": [float(c) * 1e3 for c in self.centre], "radius_mm": self.radius * 1e3,
                "period_s": self.period_s if self.radius else None}


@dataclass(frozen=True)
class BalanceResult:
    reference: Reference
    duration_s: float  # s followed (after settling)
    settled: bool  # False: the settle timed out and the run started anyway
    rms_mm: float | None
    true_rms_mm: float | None  # the twin's true position; None on hardware
    path: Path

    def summary(self) -> dict[str, Any]:
        return {**self.reference.summary(), "duration_s": self.duration_s,
                "settled": self.settled, "rms_mm": self.rms_mm, "true_rms_mm": self.true_rms_mm}


def rms_mm(path: Path, reference: Reference, t0: float, true: bool = False) -> float | None:
    positions = path.true if true else path.measured
    if positions is None or not len(path.t):
        return None
    known = np.all(np.isfinite(positions), axis=1)  # the twin's truth can go missing
    targets = np.array([reference.at(t - t0) for t in path.t[known]])
    if not len(targets):
        return None
    return float(np.sqrt(np.mean(np.sum((positions[known] - targets) ** 2, axis=1)))) * 1e3


class Balance:
    """The Task: settle at the reference's start, then follow it for ``duration_s``."""

    def __init__(self, reference: Reference, duration_s: float, control: ObjectControl):
        self.reference = reference
        self.duration_s = duration_s
        self.settle = Settle(control.settle_tolerance, control.settle_hold_s)
        self._approach = Approach(control.approach_speed)
        self._truth: TwinTruth | None = None
        self._t0: float | None = None  # when following began
        self._settled = False
        self._log = PathLog()
        self._result: BalanceResult | None = None

    @property
    def result(self) -> BalanceResult | None:
        return self._result if self._result is not None else self._partial()

    def progress_s(self, t: float) -> float:
        """Seconds of the duration behind it."""
        return 0.0 if self._t0 is None else min(t - self._t0, self.duration_s)

    def begin(self, platform: Platform, t: float) -> None:
        self._truth = TwinTruth(platform)

    def update(self, t: float, measurement: Measurement | None, new: bool,
               tilt: tuple[float, float]) -> TaskStep:
        if self._t0 is None:
            start = self.reference.at(0.0)
            if not self.settle.update(t, start, measurement):
                return TaskStep(self._approach.point(t, start, measurement))
            self._t0 = t
            self._settled = not self.settle.timed_out(t)
            return TaskStep(start, events=({"event": "balance_started",
                                            "settled": self._settled},))
        elapsed = t - self._t0
        if new and measurement is not None:
            assert self._truth is not None
            self._log.add(t, measurement.position, self._truth.position())
        step = TaskStep(self.reference.at(elapsed), motion=self.reference.motion(elapsed))
        if elapsed >= self.duration_s:
            self._result = self._partial()
            return replace(step, done=True)
        return step

    def _partial(self) -> BalanceResult | None:
        if self._t0 is None:
            return None
        path = self._log.path()
        duration = float(path.t[-1] - self._t0) if len(path.t) else 0.0
        return BalanceResult(self.reference, duration, self._settled,
                             rms_mm(path, self.reference, self._t0),
                             rms_mm(path, self.reference, self._t0, true=True), path)


def run_balance(platform: Platform, kinematics: Kinematics, control: ObjectControl,
                kind: ObjectKind, reference: Reference, duration_s: float,
                recorder: Recorder | None = None,
                progress: Callable[[float], None] | None = None,
                rate_hz: float = 100.0,
                partial: list[BalanceResult] | None = None) -> BalanceResult | None:
    """Settle, follow ``reference`` for ``duration_s``, level the plate; on the twin the object
    is placed at the plate centre first. None if it never settled (an interrupted run).
    Whatever stops the run once following has begun, ``partial`` (if given) receives the
    result so far before the error goes on up: the command prints it."""
    task = Balance(reference, duration_s, control)
    place_on_twin(platform, kind)
    watch = None if progress is None else (lambda t, sequence, done: progress(task.progress_s(t)))
    try:
        run_levelled(platform, kinematics, [BallControl(task, kinematics, control)], recorder,
                     rate_hz, watch)
    except BaseException:
        if partial is not None and task.result is not None:
            partial.append(task.result)
        raise
    return task.result
