"""The fast camera model: what the perception pipeline would publish, without drawing pixels.

Per 90 Hz frame: the plate pose and the ball centre (plate frame) with Gaussian measurement
noise; the ball goes through the pipeline's own :class:`~stewart_cli.perception.ball_filter.
BallFilter` (the 4-sample moving average, and the velocity fitted through the same samples);
every second frame is published (45 Hz) with the plate poses of the frames since the last
publication (as the pipeline does), and a published observation becomes visible
``latency_frames`` frames after its capture (detection and transport time). Latency is counted
in frames because the ObservationModel protocol has no clock of its own: ``update`` is its only
notion of time. Like the pipeline (camera.toml ``ball_area_radius_mm``), it sees no ball whose
centre is beyond ``reach`` from the plate centre.

Frames are measured when an observation is asked for, not as they arrive: what ``latest``
returns depends only on the last few frames (the publication that is due, the moving average
behind it), so a run that does not look (a raster hold, a teleoperation sequence) keeps those
and skips the rest, drawing their noise all the same: the same observations, bit for bit.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from stewart_cli.geometry import Pose
from stewart_cli.perception.ball_filter import BallFilter
from stewart_cli.platform.types import Observation, PlateFrame
from stewart_cli.sim.observation import Transport, Truth
from stewart_cli.sim.params import CameraParams

NOISE_BLOCK = 64  # frames of measurement noise drawn per generator call


class FastObservation:
    """:class:`~stewart_cli.sim.observation.ObservationModel` with noise, averaging, latency."""

    def __init__(self, params: CameraParams, seed: int = 0, reach: float | None = None):
        self.params = params
        self.reach = reach  # m: no ball is seen whose centre is farther from the plate centre
        self._rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
        self._frames = 0
        self._filter = BallFilter(params.moving_average)
        self._noise_scale = np.array([params.pose_noise_m] * 3 + [params.pose_noise_rad] * 3
                                     + [params.ball_noise_m] * 2)
        self._transport = Transport(params.latency_frames)
        self._noise: list[list[float]] = []
        # Frames not measured yet; the older ones are skipped (see _catch_up): what a later
        # ``latest`` can depend on is the due publication and the moving average behind it.
        self._pending: deque[Truth] = deque(
            maxlen=params.latency_frames + params.publish_every + params.moving_average)
        self._arrived = 0  # frames that arrived since the last catch-up
        self._plate_frames: list[PlateFrame] = []  # measured since the last publication

    def _draw_block(self) -> None:
        """NOISE_BLOCK frames of noise, the next frame's last: the generator gives the same
        stream in blocks as frame by frame, at a fraction of the per-call cost."""
        block = self._rng.standard_normal((NOISE_BLOCK, 8)) * self._noise_scale
        self._noise = block.tolist()[::-1]

    def _next_noise(self) -> list[float]:
        """One frame's 8 noise samples."""
        if not self._noise:
            self._draw_block()
        return self._noise.pop()

    def _skip_noise(self, frames: int) -> None:
        """Draw and drop ``frames`` frames' noise (the stream stays the one frame by frame)."""
        while frames > 0:
            if not self._noise:
                self._draw_block()
            take = min(frames, len(self._noise))
            del self._noise[len(self._noise) - take :]
            frames -= take

    def update(self, truth: Truth) -> None:
        self._pending.append(truth)
        self._arrived += 1

    def _catch_up(self) -> None:
        """Measure the frames that arrived since the last look; the ones the pending queue
        dropped only advance the frame count, the noise and the transport (nothing they
        published can still be the latest, and the average starts over from frames kept)."""
        skipped = self._arrived - len(self._pending)
        if skipped:
            self._frames += skipped
            self._skip_noise(skipped)
            self._filter.clear()
            self._plate_frames.clear()
            self._transport.skip(skipped)
        self._arrived = 0
        while self._pending:
            self._measure(self._pending.popleft())

    def _measure(self, truth: Truth) -> None:
        p = self.params
        frame = self._frames
        self._frames += 1
        noise = self._next_noise()
        pose = truth.plate_pose
        measured = Pose(pose.x + noise[0], pose.y + noise[1], pose.z + noise[2],
                        pose.roll + noise[3], pose.pitch + noise[4], pose.yaw + noise[5])
        ball = truth.ball
        if ball is not None and self.reach is not None and math.hypot(ball[0], ball[1]) > (
                self.reach):
            ball = None
        self._filter.add(truth.stamp, None if ball is None else
                         (float(ball[0]) + noise[6], float(ball[1]) + noise[7]))
        self._plate_frames.append(PlateFrame(truth.stamp, measured))
        published = None
        if frame % p.publish_every == 0:
            published = Observation(stamp=truth.stamp, plate_pose=measured,
                                    ball=self._filter.position(),
                                    ball_velocity=self._filter.velocity(),
                                    plate_frames=tuple(self._plate_frames))
            self._plate_frames.clear()
        self._transport.frame(published)

    def latest(self) -> Observation:
        if self._arrived:
            self._catch_up()
        return self._transport.latest
