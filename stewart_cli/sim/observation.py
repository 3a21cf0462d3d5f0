"""The seam between the twin's physics and what its camera reports.

The twin produces the true state at each camera frame (90 Hz); an ObservationModel turns it into
the Observation the real perception pipeline would publish. Two models share this seam: the fast
measurement model (noise, latency, moving average, 45 Hz, no pixels) and the rendered one (draw
a 1280x720 frame, run the real AprilTag and ball pipeline on it).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from stewart_cli.geometry import Pose
from stewart_cli.platform.types import Observation


@dataclass(frozen=True, slots=True)
class Truth:
    """The twin's true state at one camera frame."""

    stamp: float  # s, simulated time of the frame's exposure
    plate_pose: Pose  # plate frame U in base frame L
    ball: np.ndarray | None  # (2,) m, ball centre in the plate frame; None when no ball is placed
    ball_radius: float  # m
    object_kind: str | None  # "ball", "puck" or None


class ObservationModel(Protocol):
    def update(self, truth: Truth) -> None:
        """Feed one camera frame's true state (called at the camera rate, in time order)."""
        ...

    def latest(self) -> Observation:
        """The most recently *published* observation (its stamp is the frame's capture time)."""
        ...


class Transport:
    """Capture-to-publication latency in frames: an observation published at frame k becomes
    visible at frame k + ``latency_frames`` (detection and transport time on the real camera).
    Counted in frames because an ObservationModel has no clock: ``update`` is its only time."""

    def __init__(self, latency_frames: int):
        self.latency_frames = latency_frames
        self._frame = -1
        self._in_flight: deque[tuple[int, Observation]] = deque()
        self.latest = Observation(stamp=0.0, plate_pose=None)

    def skip(self, frames: int) -> None:
        """``frames`` frames that published nothing."""
        self._frame += frames
        self._arrive()

    def frame(self, published: Observation | None = None) -> None:
        """One camera frame: ``published`` (if any) leaves now; whatever is due arrives."""
        self._frame += 1
        if published is not None:
            self._in_flight.append((self._frame + self.latency_frames, published))
        self._arrive()

    def _arrive(self) -> None:
        while self._in_flight and self._in_flight[0][0] <= self._frame:
            self.latest = self._in_flight.popleft()[1]
