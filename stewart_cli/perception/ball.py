"""The ball: find it on the top plate, put it in the plate frame, smooth it as the paper does.

Detection is by contrast: a light ball on the dark top plate. The search is limited to the ball
area of the plate (projected with the plate's pose), or to a small window around the last sighting
when there is one; an Otsu threshold adapts to the lighting, and a blob must be round, of the
size the ball would have at that distance, and clearly brighter than the plate around it.

The ball centre is not the centre of its outline: a sphere's outline is the base of a circular
cone of rays from the camera whose axis passes through the sphere's centre. The outline's pixels
are turned into (undistorted) rays and the axis is the direction making equal angles with all of
them (linear least squares); the axis then meets the plane of ball centres, the plate's top
surface raised by the ball radius.

The paper publishes a 4-sample moving average of the ball at 45 Hz (every second 90 Hz frame);
:class:`BallFilter` does that, with a velocity from the line fitted through the same samples.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from stewart_cli.perception.camera_config import CameraConfig

MIN_CONTRAST = 40.0  # grey levels between the ball and the plate around it
MIN_ROUNDNESS = 0.75  # 4 pi area / perimeter^2 of the blob (1 for a disc)
AREA_RANGE = (0.5, 1.8)  # blob area relative to the expected outline of the ball
OUTLINE_POINTS = 32


@dataclass(frozen=True, slots=True)
class BallSighting:
    position: np.ndarray  # (2,) m, ball centre in the plate frame
    centre_px: np.ndarray  # (2,) the ball centre projected into the frame
    radius_px: float


class BallDetector:
    def __init__(self, config: CameraConfig):
        self._K = config.camera_matrix
        self._dist = config.dist_coeffs
        self._radius = config.ball_radius
        self._centre_height = config.top_surface_offset + config.ball_radius
        self._area_radius = config.ball_area_radius
        # The search area holds the whole outline of a ball whose centre is inside the ball area.
        search = self._area_radius + 1.5 * self._radius
        angles = np.linspace(0.0, 2.0 * math.pi, OUTLINE_POINTS, endpoint=False)
        self._area_outline = np.column_stack(
            [np.cos(angles) * search, np.sin(angles) * search,
             np.full(OUTLINE_POINTS, self._centre_height)])
        self._last_px: np.ndarray | None = None

    def detect(self, gray: np.ndarray, camera_from_top: np.ndarray) -> BallSighting | None:
        """The ball on the plate at ``camera_from_top``; the last sighting narrows the search."""
        found = None
        if self._last_px is not None:
            found = self._search(gray, camera_from_top, self._window_near(gray, camera_from_top))
        if found is None:
            found = self._search(gray, camera_from_top, self._area_polygon(camera_from_top))
        self._last_px = None if found is None else found.centre_px
        return found

    # ------------------------------------------------------------------ search regions
    def _area_polygon(self, camera_from_top: np.ndarray) -> np.ndarray:
        return self._project(self._area_outline, camera_from_top)

    def _window_near(self, gray: np.ndarray, camera_from_top: np.ndarray) -> np.ndarray:
        half = 3.0 * self._expected_radius_px(camera_from_top)
        x, y = self._last_px
        return np.array([[x - half, y - half], [x + half, y - half], [x + half, y + half],
                         [x - half, y + half]])

    def _expected_radius_px(self, camera_from_top: np.ndarray) -> float:
        distance = float(np.linalg.norm(camera_from_top[:3, 3]))
        return float(self._K[0, 0]) * self._radius / distance

    # ------------------------------------------------------------------ detection
    def _search(self, gray: np.ndarray, camera_from_top: np.ndarray,
                polygon: np.ndarray) -> BallSighting | None:
        height, width = gray.shape
        x0, y0 = np.clip(np.floor(polygon.min(axis=0)).astype(int), 0, [width, height])
        x1, y1 = np.clip(np.ceil(polygon.max(axis=0)).astype(int) + 1, 0, [width, height])
        if x1 - x0 < 4 or y1 - y0 < 4:
            return None
        roi = gray[y0:y1, x0:x1]
        mask = np.zeros(roi.shape, np.uint8)
        cv2.fillPoly(mask, [np.round(polygon - [x0, y0]).astype(np.int32)], 255)
        inside = roi[mask > 0]
        if inside.size < 16:
            return None
        threshold, _ = cv2.threshold(inside.reshape(1, -1), 0, 255,
                                     cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        binary = np.where((roi > threshold) & (mask > 0), 255, 0).astype(np.uint8)
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        expected = math.pi * self._expected_radius_px(camera_from_top) ** 2
        best = None
        for contour in contours:
            x, y, w, h = cv2.boundingRect(contour)
            if x == 0 or y == 0 or x + w == roi.shape[1] or y + h == roi.shape[0]:
                continue  # cut by the search window: its centre would be wrong
            area = cv2.contourArea(contour)
            if not AREA_RANGE[0] * expected <= area <= AREA_RANGE[1] * expected:
                continue
            perimeter = cv2.arcLength(contour, True)
            if 4.0 * math.pi * area / perimeter**2 < MIN_ROUNDNESS:
                continue
            if best is None or abs(area - expected) < abs(cv2.contourArea(best) - expected):
                best = contour
        if best is None or not self._contrasted(roi, binary, best, mask):
            return None
        return self._locate(best.reshape(-1, 2).astype(float) + [x0, y0], camera_from_top)

    @staticmethod
    def _contrasted(roi: np.ndarray, binary: np.ndarray, contour: np.ndarray,
                    mask: np.ndarray) -> bool:
        blob = np.zeros(roi.shape, np.uint8)
        cv2.drawContours(blob, [contour], -1, 255, cv2.FILLED)
        ring = cv2.dilate(blob, np.ones((9, 9), np.uint8)) & ~blob & mask & ~binary
        if not ring.any():
            return False
        return float(roi[blob > 0].mean()) - float(roi[ring > 0].mean()) >= MIN_CONTRAST

    def _locate(self, outline_px: np.ndarray,
                camera_from_top: np.ndarray) -> BallSighting | None:
        rays = cv2.undistortPoints(outline_px.reshape(-1, 1, 2), self._K, self._dist).reshape(-1, 2)
        rays = np.column_stack([rays, np.ones(len(rays))])
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        axis = np.linalg.lstsq(rays, np.ones(len(rays)), rcond=None)[0]
        axis /= np.linalg.norm(axis)
        rotation, origin = camera_from_top[:3, :3], camera_from_top[:3, 3]
        normal = rotation[:, 2]
        plane_point = origin + normal * self._centre_height
        along = float(normal @ axis)
        if abs(along) < 1e-6:
            return None
        centre = axis * float(normal @ plane_point) / along
        position = rotation.T @ (centre - origin)
        if math.hypot(position[0], position[1]) > self._area_radius:
            return None
        centre_px = self._project(centre[None, :], np.eye(4))[0]
        radius_px = float(np.sqrt(cv2.contourArea(outline_px.astype(np.float32)) / math.pi))
        return BallSighting(position[:2].copy(), centre_px, radius_px)

    def _project(self, points: np.ndarray, camera_from_frame: np.ndarray) -> np.ndarray:
        rvec = cv2.Rodrigues(camera_from_frame[:3, :3])[0]
        image, _ = cv2.projectPoints(points, rvec, camera_from_frame[:3, 3], self._K, self._dist)
        return image.reshape(-1, 2)


class BallFilter:
    """The paper's moving average over the last ``window`` frames, and a velocity.

    A frame without the ball empties the window: the published value is never older than the
    last frame that saw the ball, and never mixes positions from before a gap.
    """

    def __init__(self, window: int = 4):
        self._samples: deque[tuple[float, np.ndarray]] = deque(maxlen=window)

    def add(self, stamp: float, position: np.ndarray | None) -> None:
        if position is None:
            self._samples.clear()
        else:
            self._samples.append((stamp, np.asarray(position, dtype=float)))

    def position(self) -> np.ndarray | None:
        if not self._samples:
            return None
        return np.mean([p for _, p in self._samples], axis=0)

    def velocity(self) -> np.ndarray | None:
        """Slope (m/s) of the least-squares line through the window; needs two samples."""
        if len(self._samples) < 2:
            return None
        t = np.array([s for s, _ in self._samples])
        p = np.array([q for _, q in self._samples])
        t = t - t.mean()
        return (t @ (p - p.mean(axis=0))) / (t @ t)
