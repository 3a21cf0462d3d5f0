"""The paper's raster: every combination of {0, 90, 180, 270} deg over the six joints, visited.

Paper, Workspace Analysis: 4096 combinations in a shuffled order (so slow drift, wear or heating
does not line up with one joint's value), each held 3 s before its state is recorded, the
platform returning to neutral after each. The visits are the one visit loop's
(:class:`~stewart_cli.experiments.visits.VisitRunner`: ramp under the speed limit, one sleep
through the hold, the camera over the end of it, back to neutral), and :class:`RasterScan`
judges each measurement, so the load test's usable fraction and the workspace scan visit the
raster the same way.

A visit says whether the platform *holds* the combination: it stood still at the end of the
hold (a stable equilibrium: drift below :data:`STEADY_MM` / :data:`STEADY_DEG` over the measured
window), no servo reported a hardware error, and no strut buckled. A servo that ends a little
off its goal, held back by struts that fight each other (conflicting combinations load them to
100 N and more), still holds the plate: such visits are counted (``goal_missed``) but stay
usable; a stalled or overloaded one reports it in its hardware error bits. A buckle is a
:class:`~stewart_cli.errors.PlatformFault` (``fault="buckled"``) that the scan expects: passed
to the runner as ``tolerate=scan.note_fault``, it marks the visit and the scan goes on. On
hardware a fault latches the e-stop, and the runner stops there anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.runner import Command, Tick
from stewart_cli.datasets.sampling import RASTER_DEG
from stewart_cli.errors import PlatformFault
from stewart_cli.experiments.protocols import Measurement, Visit, collection
from stewart_cli.experiments.visits import VisitRunner, VisitTiming
from stewart_cli.geometry import Pose

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform

RASTER_SIZE = len(RASTER_DEG) ** 6
HOLD_S = 3.0  # paper: each pose held 3 s before recording
MEASURE_S = 1.0  # the end of the hold the pose and its drift are taken over (at most a third)
RETURN_SETTLE_S = 0.3  # at neutral after a visit, before the next one ramps out
STEADY_MM = 1.0  # drift over the measured window that still counts as standing still
STEADY_DEG = 0.5
BUCKLED = "buckled"  # PlatformFault.fault of a strut past its critical load
VERDICTS = ("usable", "buckled", "servo_error", "unseen", "unsteady")


def raster_timing(hold_s: float = HOLD_S) -> VisitTiming:
    """The scan's visit: ``hold_s`` at the combination, its last third (at most
    :data:`MEASURE_S`) measured, :data:`RETURN_SETTLE_S` at neutral."""
    return VisitTiming(hold_s=hold_s, window_s=min(MEASURE_S, hold_s / 3.0),
                       neutral_s=RETURN_SETTLE_S)


@dataclass(frozen=True)
class VisitResult:
    """One combination: what the camera saw at the end of its hold, and the verdict."""

    joints: np.ndarray  # rad, commanded
    pose: np.ndarray | None  # (6,) SI, mean over the measured window; None if not seen
    drift: np.ndarray | None  # (6,) SI, mean of the window's second half minus its first's
    fault: str | None  # the tolerated fault during the visit (a buckle), if any
    failure: str | None  # a servo that ended off its goal (informative), if any
    hardware_errors: int  # Hardware Error Status bits seen during the visit

    @classmethod
    def of(cls, measurement: Measurement) -> VisitResult:
        """A visit loop's measurement; its pose only when it saw enough frames to tell the
        drift."""
        seen = measurement.drift is not None
        return cls(measurement.commanded, measurement.pose if seen else None,
                   measurement.drift, measurement.fault, measurement.goal_miss,
                   measurement.hardware_errors)

    @property
    def verdict(self) -> str:
        """One of :data:`VERDICTS`: why the platform does not hold it, or "usable"."""
        if self.fault is not None:
            return "buckled"
        if self.hardware_errors:
            return "servo_error"
        if self.pose is None or self.drift is None:
            return "unseen"
        drift = np.abs(self.drift)
        if drift[:3].max() > STEADY_MM / 1000.0 or drift[3:].max() > math.radians(STEADY_DEG):
            return "unsteady"
        return "usable"

    @property
    def usable(self) -> bool:
        return self.verdict == "usable"

    def summary(self) -> dict[str, Any]:
        pose = None if self.pose is None else Pose.from_array(self.pose).to_mm_deg()
        drift = None if self.drift is None else Pose.from_array(self.drift).to_mm_deg()
        return {"joints_deg": [round(math.degrees(q), 4) for q in self.joints], "pose": pose,
                "drift": drift, "verdict": self.verdict, "fault": self.fault,
                "failure": self.failure}


@dataclass(frozen=True)
class ScanResult:
    visits: tuple[VisitResult, ...]  # in visiting order
    planned: int  # combinations the scan was to visit

    @property
    def usable_fraction(self) -> float | None:
        if not self.visits:
            return None
        return sum(v.usable for v in self.visits) / len(self.visits)

    @property
    def interval95(self) -> tuple[float, float] | None:
        """Wilson 95 % interval of the usable fraction when the visits sample the raster (None
        for the whole raster: then the fraction is exact)."""
        n = len(self.visits)
        if n == 0 or n >= RASTER_SIZE:
            return None
        return wilson_interval(sum(v.usable for v in self.visits), n)

    def counts(self) -> dict[str, int]:
        """Visits by verdict, and (across verdicts) those with a servo off its goal."""
        counts = {verdict: sum(v.verdict == verdict for v in self.visits) for verdict in VERDICTS}
        return {**counts, "goal_missed": sum(v.failure is not None for v in self.visits)}

    def summary(self) -> dict[str, Any]:
        return {"usable_fraction": self.usable_fraction, "usable_interval95": self.interval95,
                "visited": len(self.visits), "planned": self.planned, "verdicts": self.counts()}


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (good for proportions near 0 or 1)."""
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


class RasterScan:
    """Visit ``joints`` (rows, rad) one after the other, from ``neutral`` and back to it, each
    measurement judged as it comes (:class:`VisitResult`)."""

    def __init__(self, joints: np.ndarray, neutral: np.ndarray, hold_s: float = HOLD_S):
        rows = np.atleast_2d(np.asarray(joints, dtype=float))
        self._planned = len(rows)
        self._visits: list[VisitResult] = []
        self._runner = VisitRunner(collection(rows, "raster"), neutral, raster_timing(hold_s),
                                   self._judge, tolerate=(BUCKLED,))

    @property
    def result(self) -> ScanResult:
        return ScanResult(tuple(self._visits), self._planned)

    @property
    def visited(self) -> int:
        return len(self._visits)

    def note_fault(self, fault: PlatformFault) -> bool:
        """The runner's ``tolerate``: a buckle marks the current visit and the scan goes on;
        any other fault stops it."""
        return self._runner.note_fault(fault)

    def start(self, platform: Platform, t: float) -> None:
        self._runner.start(platform, t)

    def step(self, tick: Tick) -> Command:
        return self._runner.step(tick)

    def _judge(self, visit: Visit, measurement: Measurement) -> None:
        self._visits.append(VisitResult.of(measurement))
