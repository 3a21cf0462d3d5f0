"""One camera frame in, what it shows out: tags, both plates, the plate pose, the ball.

:meth:`Perception.process` handles every 90 Hz frame; every ``publish_every``-th frame (45 Hz,
as in the paper) it publishes an :class:`Observation` with the moving-averaged ball and the plate
pose of every frame since the last publication (a sweep reads the plate at 90 Hz). Anything the
frame does not show is None, in the per-frame result and in the published observation: the
pipeline never reports a value it did not measure in that frame.

The plate pose is the top plate in the base frame, from both plates' fused tag poses. When the
base tags are hidden the calibrated camera pose stands in for them (the camera is fixed to the
base), and ``base_seen`` says so.

Tags are searched only where they can be: in a window around the last frame's tags (the plate
moves a few pixels between 90 Hz frames), and in the same frame again over the whole platform
area if the window shows fewer tags than the last full search did; every ``RESCAN_EVERY``
frames the full search runs anyway, so a tag coming back into view is picked up. The platform
area is the part of the frame where the platform can appear at all (the base plate and the top
plate anywhere in a generous workspace box, projected with the calibration). Sensor noise makes
pupil-apriltags' segmentation slow in proportion to the pixels it is given, so this is what
keeps a frame within budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from stewart_cli.geometry import Pose
from stewart_cli.perception.ball import BallDetector, BallSighting
from stewart_cli.perception.ball_filter import BallFilter
from stewart_cli.perception.camera_config import CameraConfig
from stewart_cli.perception.frames import check_frame_size, to_gray8
from stewart_cli.perception.tags import PlateFix, TagDetector, TagSighting, fit_plate
from stewart_cli.platform.types import Observation, PlateFrame

# Where the top plate's rim can be, for the tag search window: beyond the workspace on purpose.
WORKSPACE_HEIGHTS = (0.17, 0.39)  # m, anchor plane height range incl. the rim lifted by a tilt
WORKSPACE_SHIFT = 0.08  # m, horizontal offset of the plate
ROI_MARGIN_PX = 24
TRACK_MARGIN_PX = 40  # around the last frame's tags: 40 px at 90 Hz is ~3 m/s of plate motion
RESCAN_EVERY = 8  # frames


@dataclass(frozen=True, slots=True)
class FrameResult:
    """Everything one frame showed; None where it did not show it."""

    stamp: float
    sightings: tuple[TagSighting, ...]
    base: PlateFix | None
    top: PlateFix | None
    plate_pose: Pose | None  # top plate frame U in base frame L
    ball: BallSighting | None

    @property
    def base_seen(self) -> bool:
        return self.base is not None


class Perception:
    def __init__(self, config: CameraConfig, publish_every: int = 2, moving_average: int = 4):
        config.check_finite()
        self.config = config
        self._tags = TagDetector(config)
        self._balls = BallDetector(config)
        self._filter = BallFilter(moving_average)
        self._placements = config.placements()
        self._K, self._dist = config.camera_matrix, config.dist_coeffs
        self._camera_from_base = np.linalg.inv(config.base_from_camera)
        self._roi = workspace_roi(config)
        self._window: tuple[int, int, int, int] | None = None
        self._expected_tags = 0
        self._publish_every = publish_every
        self._frames = 0
        self._plate_frames: list[PlateFrame] = []  # since the last publication
        self._published: Observation | None = None
        self._last: tuple[FrameResult, np.ndarray] | None = None  # the last frame, for flush()

    def process(self, image: np.ndarray, stamp: float) -> FrameResult:
        """One frame (grey or BGR, 8 or 16 bits, at the calibrated size; anything else is an
        :class:`~stewart_cli.errors.ImageFileError`)."""
        gray = to_gray8(image)
        check_frame_size(self.config, gray.shape[1], gray.shape[0])
        window = None if self._frames % RESCAN_EVERY == 0 else self._window
        sightings = [] if window is None else self._detect(gray, window)
        if len(sightings) < self._expected_tags or window is None:
            sightings = self._detect(gray, self._roi)
            self._expected_tags = len(sightings)
        max_error = self.config.detector.max_tag_error_px
        base = fit_plate("base", sightings, self._placements, self._K, self._dist, max_error)
        top = fit_plate("top", sightings, self._placements, self._K, self._dist, max_error)
        pose = ball = None
        if top is not None:
            camera_from_base = base.camera_from_plate if base else self._camera_from_base
            pose = Pose.from_matrix(np.linalg.inv(camera_from_base) @ top.camera_from_plate)
            ball = self._balls.detect(gray, top.camera_from_plate)
        result = FrameResult(stamp, tuple(sightings), base, top, pose, ball)
        self._window = self._track(sightings) if sightings else None
        self._filter.add(stamp, None if ball is None else ball.position)
        self._plate_frames.append(PlateFrame(stamp, pose))
        self._frames += 1
        self._last = result, image
        if self._frames % self._publish_every == 0:
            self._publish()
        return result

    def flush(self) -> None:
        """Publish the frames processed since the last publication, if any: at the end of
        recorded footage, so that one image, or the odd last frame of a video, is seen rather
        than left waiting for a frame that never comes."""
        if self._plate_frames:
            self._publish()

    def _publish(self) -> None:
        """The last frame's observation, with the plate pose of every frame since the last."""
        result, image = self._last
        base, top = result.base, result.top
        used = tuple(sorted((base.tag_ids if base else ()) + (top.tag_ids if top else ())))
        self._published = Observation(
            result.stamp, result.plate_pose, self._filter.position(), self._filter.velocity(),
            base_pose=Pose.from_matrix(base.camera_from_plate) if base else None,
            tags=used, frame=image, plate_frames=tuple(self._plate_frames))
        self._plate_frames.clear()

    def _detect(self, gray: np.ndarray, box: tuple[int, int, int, int]) -> list[TagSighting]:
        x0, y0, x1, y1 = box
        return self._tags.detect(gray[y0:y1, x0:x1], (x0, y0))

    def _track(self, sightings: list[TagSighting]) -> tuple[int, int, int, int]:
        corners = np.concatenate([s.corners for s in sightings])
        x0, y0 = np.floor(corners.min(axis=0)).astype(int) - TRACK_MARGIN_PX
        x1, y1 = np.ceil(corners.max(axis=0)).astype(int) + TRACK_MARGIN_PX
        rx0, ry0, rx1, ry1 = self._roi
        return max(int(x0), rx0), max(int(y0), ry0), min(int(x1), rx1), min(int(y1), ry1)

    @property
    def published(self) -> Observation | None:
        """The last published observation (None before the first publication)."""
        return self._published


def workspace_roi(config: CameraConfig) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of the frame the base plate and the top plate can appear in."""
    angles = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    points = [np.column_stack([ring * config.plates.base_radius_mm / 1000.0, np.zeros(24)])]
    top = config.plates.top_radius_mm / 1000.0 + WORKSPACE_SHIFT
    points += [np.column_stack([ring * top, np.full(24, z)]) for z in WORKSPACE_HEIGHTS]
    camera_from_base = np.linalg.inv(config.base_from_camera)
    rvec = cv2.Rodrigues(camera_from_base[:3, :3])[0]
    image, _ = cv2.projectPoints(np.concatenate(points), rvec, camera_from_base[:3, 3],
                                 config.camera_matrix, config.dist_coeffs)
    image = image.reshape(-1, 2)
    width, height = config.image_size
    x0, y0 = np.floor(image.min(axis=0)).astype(int) - ROI_MARGIN_PX
    x1, y1 = np.ceil(image.max(axis=0)).astype(int) + ROI_MARGIN_PX
    return max(int(x0), 0), max(int(y0), 0), min(int(x1), width), min(int(y1), height)
