"""The twin's camera with pixels: render each frame and run the real perception pipeline on it.

Slower than the fast measurement model (a frame takes a few hundred milliseconds to draw), but
what it reports has been through exactly the code that runs on the real camera: detection
failures, occlusions by the ball, the moving average and the 45 Hz publication included. A puck
is drawn as the ring around the ball, and the pipeline finds the ball inside it. The pipeline's
output reaches the controller ``latency_frames`` later (the twin passes sim.toml's camera
latency, the fast model's): the time a real camera spends on exposure, transfer and detection,
which drawing and detecting on the twin's clock would otherwise leave out.
"""

from __future__ import annotations

import numpy as np

from stewart_cli.perception.camera_config import CameraConfig
from stewart_cli.perception.pipeline import Perception
from stewart_cli.platform.types import Observation
from stewart_cli.sim.observation import Transport, Truth
from stewart_cli.sim.render import WEBCAM, Lighting, Renderer, Scene, Sensor


class RenderedObservation:
    """An :class:`~stewart_cli.sim.observation.ObservationModel` that draws every frame."""

    def __init__(self, config: CameraConfig, seed: int = 0, sensor: Sensor | None = None,
                 vary_lighting: bool = True, latency_frames: int = 0):
        self._renderer = Renderer(config)
        self._perception = Perception(config)
        self._rng = np.random.default_rng(seed)
        self._sensor = sensor or WEBCAM
        self._vary_lighting = vary_lighting
        self._transport = Transport(latency_frames)

    def update(self, truth: Truth) -> None:
        kind = "puck" if truth.object_kind == "puck" else "ball"
        ball = truth.ball if truth.object_kind is not None else None
        lighting = Lighting.random(self._rng) if self._vary_lighting else Lighting()
        frame = self._renderer.render(Scene(truth.plate_pose, ball, kind=kind), lighting,
                                      self._sensor, self._rng)
        before = self._perception.published
        self._perception.process(frame, truth.stamp)
        published = self._perception.published
        self._transport.frame(published if published is not before else None)

    def latest(self) -> Observation:
        return self._transport.latest
