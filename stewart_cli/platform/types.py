"""The values that cross the Platform boundary, and the clock they are stamped on.

A leaf module (it imports only geometry): the backends, perception, the twin's camera models and
the control loop all speak these types, so none of them needs to import another to do so.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stewart_cli.geometry import Pose


class Clock(Protocol):
    """Time as the platform sees it: wall time on hardware, simulated time on the twin."""

    # Whether sleeping takes wall time (hardware, a twin run with --realtime): the runner then
    # sleeps a long hold in slices and checks the e-stop between them.
    realtime: bool

    def now(self) -> float:
        """Seconds since the platform connected."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at time ``t``; the simulated clock advances the physics instead of sleeping."""
        ...


class WallClock:
    realtime = True

    def __init__(self) -> None:
        self._start = time.perf_counter()

    def now(self) -> float:
        return time.perf_counter() - self._start

    def sleep_until(self, t: float) -> None:
        delay = t - self.now()
        if delay > 0:
            time.sleep(delay)


@dataclass(frozen=True, slots=True)
class JointState:
    """Present state of the six servos, in calibrated SI units."""

    stamp: float  # s, platform clock, when the state was sampled
    angles: np.ndarray  # rad, calibrated joint angles
    velocities: np.ndarray  # rad/s
    currents: np.ndarray  # A
    temperatures: np.ndarray  # degrees Celsius
    hardware_errors: tuple[int, ...] = (0, 0, 0, 0, 0, 0)  # Hardware Error Status bits per servo

    def __post_init__(self) -> None:
        # A state is a snapshot that backends may hand out more than once: read-only arrays
        # keep a caller from changing what the platform (or the next caller) sees.
        for name in ("angles", "velocities", "currents", "temperatures"):
            array = np.array(getattr(self, name), dtype=float)
            array.flags.writeable = False
            object.__setattr__(self, name, array)


@dataclass(frozen=True, slots=True)
class PlateFrame:
    """The plate pose of one camera frame, published or not."""

    stamp: float  # s, platform clock, capture time
    pose: Pose | None  # None where that frame did not see the plate


@dataclass(frozen=True, slots=True)
class Observation:
    """What the camera pipeline reports; None fields were not seen in that frame."""

    stamp: float  # s, platform clock, capture time of the frame it came from
    plate_pose: Pose | None  # plate frame U in base frame L
    ball: np.ndarray | None = None  # (2,) m, ball centre in the plate frame (x, y)
    ball_velocity: np.ndarray | None = None  # (2,) m/s, plate frame
    base_pose: Pose | None = None  # base frame L in the camera frame, where a camera sees it
    tags: tuple[int, ...] = ()  # ids of the AprilTags the poses were solved from
    frame: np.ndarray | None = field(default=None, repr=False)  # the image, when rendered
    # The plate pose of every frame captured since the previous publication, this one's last:
    # the camera sees the plate at its full frame rate (90 Hz) while observations are published
    # at every second frame, and a frequency sweep needs the full rate to see past 22.5 Hz.
    plate_frames: tuple[PlateFrame, ...] = field(default=(), repr=False)

    @property
    def saw_anything(self) -> bool:
        """Whether the camera saw anything at all: what is worth keeping of the stream (a
        recording keeps these, and so does a sweep that is not recorded)."""
        return (self.plate_pose is not None or self.base_pose is not None
                or self.ball is not None or bool(self.tags)
                or any(f.pose is not None for f in self.plate_frames))


class ObservationSource(Protocol):
    """A camera (or footage standing in for one) that the hardware platform reads from.

    The platform starts it on connect and stops it on close; ``latest`` never blocks and raises
    the one-line error that stopped the source, if one did.
    """

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def latest(self) -> Observation: ...
