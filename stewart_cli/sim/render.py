"""Synthetic camera frames: the plates, their AprilTags and the ball or puck, seen by the calibrated
camera.

A ray caster rather than a rasteriser, because the lens distorts: every pixel (and every
supersampled subpixel) carries its undistorted viewing ray, computed once from the calibration's
intrinsics and distortion with OpenCV, and each object is intersected with those rays inside its
projected bounding box. Objects are composited back to front (base, its tags, top plate, its
tags, ball): the camera looks down on the platform, so nearer objects always cover farther ones.
The puck (the paper's plastic ring placed over the ball) is the one object that both covers and
is covered by another: its ring and the ball inside are drawn together, each ray taking the
nearest of the ball, the ring's top, its outer wall and the far side of its inner wall.

Edges are anti-aliased so corner and circle positions are right to a small fraction of a pixel
(that is what lets the tests hold the pipeline to sub-millimetre errors), two ways by cost: the
small objects (tags, ball, puck, a checkerboard) are traced at 3x3 subpixels in their window
and area-averaged into a colour and a coverage that are composited over the frame; the two plate
discs, which fill most of the frame and carry no feature the pipeline measures, are traced once
per pixel with their edge coverage from the distance to the rim in pixels. The base plate never
moves, so its layer (disc and tags) is drawn once per set of hidden tags and reused. A frame
costs tens of milliseconds instead of the ~300 ms of tracing every subpixel of the frame.

Tags are the official tag36h11 layout (:func:`~stewart_cli.perception.tags.tag_cells`), so
pupil-apriltags decodes the id and corner order of the real printed tags.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Literal

import cv2
import numpy as np

from stewart_cli.geometry import Pose
from stewart_cli.perception.camera_config import CameraConfig, TagPlacement
from stewart_cli.perception.tags import TAG_CELLS, tag_cells

SUPERSAMPLE = 3

# Radiance of each material before lighting, in 8-bit grey levels.
BACKGROUND = 110.0
BASE_PLATE = 70.0
TOP_PLATE = 45.0
TAG_BLACK = 25.0
TAG_WHITE = 235.0
BALL = 230.0
PUCK_TOP = 150.0  # a light grey plastic ring: brighter than the plate, darker than the ball
PUCK_WALL = 120.0

Shader = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, slots=True)
class Lighting:
    """Illumination of one frame: overall gain, a linear gradient across the image, an offset."""

    gain: float = 1.0
    gradient: tuple[float, float] = (0.0, 0.0)  # relative change per image width (x) / height (y)
    offset: float = 0.0  # grey levels

    @classmethod
    def random(cls, rng: np.random.Generator) -> Lighting:
        return cls(gain=float(rng.uniform(0.7, 1.1)),
                   gradient=(float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2))),
                   offset=float(rng.uniform(-10.0, 10.0)))


@dataclass(frozen=True, slots=True)
class Sensor:
    """Optics and sensor: Gaussian blur (px) before Gaussian read noise (grey levels), then the
    camera's MJPG compression (JPEG quality, None for a raw frame)."""

    blur_sigma: float = 0.7
    noise_std: float = 2.0
    jpeg_quality: int | None = None


# A Logitech Brio streaming MJPG 1280x720 at 90 Hz (the paper's camera): the short exposure of
# 90 Hz raises the read noise, the MJPG stream adds block artefacts at edges and corners.
WEBCAM = Sensor(blur_sigma=0.9, noise_std=4.0, jpeg_quality=80)


@dataclass(frozen=True, slots=True)
class Scene:
    """What is in front of the camera: the plate pose, the ball (plate frame) and hidden tags.
    A puck is the ball with the ring around it."""

    plate_pose: Pose
    ball: np.ndarray | None = None  # (2,) m, ball centre in the plate frame
    hidden_tags: frozenset[int] = field(default_factory=frozenset)
    kind: Literal["ball", "puck"] = "ball"


class Renderer:
    def __init__(self, config: CameraConfig, supersample: int = SUPERSAMPLE):
        config.check_finite()
        self.config = config
        self.ss = supersample
        self._K = config.camera_matrix
        self._dist = config.dist_coeffs
        width, height = config.image_size
        self._size = (height, width)
        self._rays_x, self._rays_y = _ray_map(width, height, supersample,
                                              tuple(self._K.ravel()), tuple(self._dist))
        self._pixel_rays = _ray_map(width, height, 1, tuple(self._K.ravel()),
                                    tuple(self._dist))
        self._camera_from_base = np.linalg.inv(config.base_from_camera)
        self._placements = config.placements()
        self._base_layers: dict[frozenset[int], np.ndarray] = {}

    # ------------------------------------------------------------------ public
    def render(self, scene: Scene, lighting: Lighting = Lighting(), sensor: Sensor = Sensor(),
               rng: np.random.Generator | None = None) -> np.ndarray:
        """One 8-bit greyscale frame (height, width) of the platform in ``scene``."""
        plates = self.config.plates
        canvas = self._base_layer(scene.hidden_tags).copy()
        camera_from_top = self._camera_from_base @ scene.plate_pose.matrix()
        surface = _translate_z(camera_from_top, self.config.top_surface_offset)
        self._disc(canvas, surface, plates.top_radius_mm / 1000.0, TOP_PLATE)
        self._tags(canvas, "top", camera_from_top, scene.hidden_tags)
        if scene.ball is not None:
            if scene.kind == "puck":
                self._puck(canvas, _translate_xy(surface, scene.ball))
            else:
                r = self.config.ball_radius
                centre = camera_from_top @ np.array([scene.ball[0], scene.ball[1],
                                                     self.config.top_surface_offset + r, 1.0])
                self._sphere(canvas, centre[:3], r, BALL)
        return self._expose(canvas, lighting, sensor, rng)

    def render_board(self, camera_from_board: np.ndarray, inner_corners: tuple[int, int],
                     square: float, lighting: Lighting = Lighting(), sensor: Sensor = Sensor(),
                     rng: np.random.Generator | None = None) -> np.ndarray:
        """A checkerboard (``inner_corners`` = (columns, rows)) whose first inner corner is the
        board frame's origin, squares along +x and +y, with a one-square white border."""
        cols, rows = inner_corners
        canvas = self._canvas()

        def shade(lx: np.ndarray, ly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            i = np.floor(lx / square).astype(int)
            j = np.floor(ly / square).astype(int)
            inside = (i >= -1) & (i <= cols - 1) & (j >= -1) & (j <= rows - 1)
            border = (i == -2) | (i == cols) | (j == -2) | (j == rows)
            black = inside & ((i + j) % 2 == 0)
            covered = (i >= -2) & (i <= cols) & (j >= -2) & (j <= rows)
            return np.where(black & ~border, TAG_BLACK, TAG_WHITE), covered

        lo = np.array([-2 * square, -2 * square])
        hi = np.array([(cols + 1) * square, (rows + 1) * square])
        self._plane(canvas, camera_from_board, lo, hi, shade)
        return self._expose(canvas, lighting, sensor, rng)

    # ------------------------------------------------------------------ objects
    def _canvas(self) -> np.ndarray:
        return np.full(self._size, BACKGROUND, dtype=np.float32)

    def _base_layer(self, hidden: frozenset[int]) -> np.ndarray:
        """The background, the base disc and its visible tags (drawn once per hidden set)."""
        key = frozenset(i for i in hidden
                        if i in self._placements and self._placements[i].plate == "base")
        layer = self._base_layers.get(key)
        if layer is None:
            layer = self._base_layers[key] = self._canvas()
            self._disc(layer, self._camera_from_base,
                       self.config.plates.base_radius_mm / 1000.0, BASE_PLATE)
            self._tags(layer, "base", self._camera_from_base, key)
        return layer

    def _disc(self, canvas: np.ndarray, camera_from_plane: np.ndarray, radius: float,
              value: float) -> None:
        """A uniform disc on a plane's z = 0, traced per pixel: the coverage of a pixel is its
        centre's distance inside the rim over the rim's distance per pixel there (clipped to
        0..1), which anti-aliases the rim like supersampling does."""
        corners = np.array([[x, y, 0.0] for x in (-radius, radius) for y in (-radius, radius)])
        window = self._window(camera_from_plane, corners, 1)
        if window is None:
            return
        rows, cols = window
        rays_x, rays_y = self._pixel_rays
        lx, ly, ahead = _on_plane(rays_x[rows, cols], rays_y[rows, cols], camera_from_plane)
        rho = np.hypot(lx, ly)
        per_row, per_col = np.gradient(rho)
        per_pixel = np.maximum(np.hypot(per_row, per_col), 1e-12)
        coverage = np.clip(0.5 + (radius - rho) / per_pixel, 0.0, 1.0)
        coverage[~ahead] = 0.0
        view = canvas[rows, cols]
        view += coverage * (value - view)

    def _tags(self, canvas: np.ndarray, plate: str, camera_from_plate: np.ndarray,
              hidden: frozenset[int]) -> None:
        for tag in self._placements.values():
            if tag.plate == plate and tag.id not in hidden:
                self._tag(canvas, camera_from_plate @ tag.plate_from_tag, tag)

    def _tag(self, canvas: np.ndarray, camera_from_tag: np.ndarray, tag: TagPlacement) -> None:
        texture = tag_texture(tag.id)
        cells = texture.shape[0]
        cell = tag.size / TAG_CELLS
        half = cells * cell / 2.0

        def shade(lx: np.ndarray, ly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            col = np.floor(lx / cell + cells / 2.0).astype(int)
            row = np.floor(cells / 2.0 - ly / cell).astype(int)  # image rows run along -y
            inside = (col >= 0) & (col < cells) & (row >= 0) & (row < cells)
            values = texture[np.clip(row, 0, cells - 1), np.clip(col, 0, cells - 1)]
            return values, inside

        self._plane(canvas, camera_from_tag, np.array([-half] * 2), np.array([half] * 2), shade)

    def _plane(self, canvas: np.ndarray, camera_from_plane: np.ndarray, lo: np.ndarray,
               hi: np.ndarray, shade: Shader) -> None:
        """Paint the rectangle [lo, hi] of a plane's z = 0 through ``shade`` (supersampled)."""
        corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        window = self._window(camera_from_plane, np.column_stack([corners, np.zeros(4)]),
                              self.ss)
        if window is None:
            return
        rows, cols = window
        lx, ly, ahead = _on_plane(self._rays_x[rows, cols], self._rays_y[rows, cols],
                                  camera_from_plane)
        values, mask = shade(lx, ly)
        self._composite(canvas, window, values, mask & ahead)

    def _sphere(self, canvas: np.ndarray, centre: np.ndarray, radius: float,
                albedo: float) -> None:
        offsets = radius * np.array([[dx, dy, 0.0] for dx in (-1, 1) for dy in (-1, 1)])
        window = self._window(np.eye(4), centre + offsets * 1.5, self.ss)
        if window is None:
            return
        rows, cols = window
        depth, shade = _sphere_hits(self._rays_x[rows, cols], self._rays_y[rows, cols], centre,
                                    radius, albedo)
        self._composite(canvas, window, shade, np.isfinite(depth))

    def _puck(self, canvas: np.ndarray, camera_from_puck: np.ndarray) -> None:
        """The ball and the ring around it; ``camera_from_puck`` sits on the plate's surface at
        the ball's (x, y), z up."""
        r = self.config.ball_radius
        inner, outer, height = self.config.puck_ring
        box = np.array([[x, y, z] for x in (-outer, outer) for y in (-outer, outer)
                        for z in (0.0, 2.0 * r)])
        window = self._window(camera_from_puck, box, self.ss)
        if window is None:
            return
        rows, cols = window
        rx, ry = self._rays_x[rows, cols], self._rays_y[rows, cols]
        centre = camera_from_puck[:3, :3] @ np.array([0.0, 0.0, r]) + camera_from_puck[:3, 3]
        depth, shade = _sphere_hits(rx, ry, centre, r, BALL)
        # The ray in the puck's frame: origin o (the camera), direction d, point o + t d.
        rotation, origin = camera_from_puck[:3, :3], camera_from_puck[:3, 3]
        o = -rotation.T @ origin
        d = np.stack([rx, ry, np.ones_like(rx)], axis=-1) @ rotation  # rows: R^T (rx, ry, 1)
        dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_top = (height - o[2]) / dz
        rho2 = (o[0] + t_top * dx) ** 2 + (o[1] + t_top * dy) ** 2
        top = (t_top > 0) & (rho2 >= inner * inner) & (rho2 <= outer * outer)
        candidates = [(np.where(top, t_top, np.inf), PUCK_TOP)]
        for radius, side in ((outer, -1.0), (inner, 1.0)):  # outer: near root; inner: far root
            t = _cylinder_root(o, dx, dy, radius, side)
            z = o[2] + t * dz
            candidates.append((np.where((z >= 0.0) & (z <= height), t, np.inf), PUCK_WALL))
        # The sphere's depth is along the unnormalised ray (x, y, 1): the same parameter t.
        for t, value in candidates:
            nearer = t < depth
            depth = np.where(nearer, t, depth)
            shade = np.where(nearer, value, shade)
        self._composite(canvas, window, shade, np.isfinite(depth))

    def _composite(self, canvas: np.ndarray, window: tuple[slice, slice], values: np.ndarray,
                   mask: np.ndarray) -> None:
        """Area-average a supersampled window's ``values`` where ``mask`` and paint the result
        over the frame with the covered fraction of each pixel as its opacity."""
        rows, cols = window
        ss = self.ss
        shape = ((rows.stop - rows.start) // ss, ss, (cols.stop - cols.start) // ss, ss)
        covered = mask.reshape(shape).mean(axis=(1, 3), dtype=np.float32)
        paint = np.where(mask, values, 0.0).reshape(shape).mean(axis=(1, 3), dtype=np.float32)
        view = canvas[rows.start // ss : rows.stop // ss, cols.start // ss : cols.stop // ss]
        view *= 1.0 - covered
        view += paint

    def _window(self, camera_from_object: np.ndarray, points: np.ndarray,
                ss: int) -> tuple[slice, slice] | None:
        """Rows and columns, in ``ss`` subpixels per pixel and whole pixels, covering the
        projection of ``points`` with a pixel to spare."""
        camera = points @ camera_from_object[:3, :3].T + camera_from_object[:3, 3]
        if np.any(camera[:, 2] <= 0.01):
            return None
        image, _ = cv2.projectPoints(camera, np.zeros(3), np.zeros(3), self._K, self._dist)
        image = image.reshape(-1, 2)
        height, width = self._size
        c0, r0 = np.floor(image.min(axis=0) + 0.5).astype(int) - 1
        c1, r1 = np.ceil(image.max(axis=0) + 0.5).astype(int) + 1
        c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, width), min(r1, height)
        if c0 >= c1 or r0 >= r1:
            return None
        return slice(r0 * ss, r1 * ss), slice(c0 * ss, c1 * ss)

    # ------------------------------------------------------------------ exposure
    def _expose(self, image: np.ndarray, lighting: Lighting, sensor: Sensor,
                rng: np.random.Generator | None) -> np.ndarray:
        height, width = self._size
        gx = np.linspace(-0.5, 0.5, width, dtype=np.float32) * lighting.gradient[0]
        gy = np.linspace(-0.5, 0.5, height, dtype=np.float32)[:, None] * lighting.gradient[1]
        image = image * (lighting.gain * (1.0 + gx + gy)) + lighting.offset
        if sensor.blur_sigma > 0:
            image = cv2.GaussianBlur(image, (0, 0), sensor.blur_sigma)
        if sensor.noise_std > 0:
            rng = rng or np.random.default_rng()
            image += rng.standard_normal(image.shape, dtype=np.float32) * sensor.noise_std
        frame = np.clip(image + 0.5, 0, 255).astype(np.uint8)
        if sensor.jpeg_quality is not None:
            quality = [cv2.IMWRITE_JPEG_QUALITY, sensor.jpeg_quality]
            _, encoded = cv2.imencode(".jpg", frame, quality)
            frame = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)
        return frame


def _on_plane(rx: np.ndarray, ry: np.ndarray, camera_from_plane: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the rays (rx, ry, 1) meet a plane's z = 0, in its (x, y), and which rays meet it
    in front of the camera."""
    rotation, origin = camera_from_plane[:3, :3], camera_from_plane[:3, 3]
    normal = rotation[:, 2]
    along = normal[0] * rx + normal[1] * ry + normal[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (normal @ origin) / along
    px, py, pz = t * rx - origin[0], t * ry - origin[1], t - origin[2]
    lx = rotation[0, 0] * px + rotation[1, 0] * py + rotation[2, 0] * pz
    ly = rotation[0, 1] * px + rotation[1, 1] * py + rotation[2, 1] * pz
    return lx, ly, t > 0


@cache
def tag_texture(tag_id: int) -> np.ndarray:
    """The printed tag, one texel per cell, in grey levels."""
    return np.where(tag_cells(tag_id), TAG_WHITE, TAG_BLACK).astype(np.float32)


def _sphere_hits(rx: np.ndarray, ry: np.ndarray, centre: np.ndarray, radius: float,
                 albedo: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameter t (point t (rx, ry, 1)) of the nearest hit, inf on a miss, and the shade.
    A matte white ball lit from the camera's side: bright centre, a limb that stays well above
    the dark plate, and no shading asymmetry that would shift its outline."""
    norm2 = rx * rx + ry * ry + 1.0
    along = (centre[0] * rx + centre[1] * ry + centre[2]) / np.sqrt(norm2)
    miss2 = centre @ centre - along * along
    inside = radius * radius - miss2
    hit = inside >= 0.0
    t = (along - np.sqrt(np.where(hit, inside, 0.0))) / np.sqrt(norm2)
    facing = np.sqrt(np.clip(inside / (radius * radius), 0.0, 1.0))
    return np.where(hit, t, np.inf), (albedo * (0.8 + 0.2 * facing)).astype(np.float32)


def _cylinder_root(o: np.ndarray, dx: np.ndarray, dy: np.ndarray, radius: float,
                   side: float) -> np.ndarray:
    """Where the ray o + t d meets the vertical cylinder of ``radius`` about the z axis: the
    near root (side -1) or the far one (+1); inf where it misses or the root is behind."""
    a = dx * dx + dy * dy
    b = 2.0 * (o[0] * dx + o[1] * dy)
    c = o[0] ** 2 + o[1] ** 2 - radius * radius
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (-b + side * np.sqrt(np.where(disc >= 0.0, disc, 0.0))) / (2.0 * a)
    return np.where((disc >= 0.0) & (t > 0.0), t, np.inf)


@cache
def _ray_map(width: int, height: int, ss: int, k: tuple[float, ...],
             dist: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalised ray (x, y, 1) of every supersampled pixel, computed once."""
    u = (np.arange(width * ss, dtype=np.float64) + 0.5) / ss - 0.5
    v = (np.arange(height * ss, dtype=np.float64) + 0.5) / ss - 0.5
    grid = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9)
    rays = cv2.undistortPoints(grid, np.array(k).reshape(3, 3), np.array(dist), None, None, None,
                                   criteria).reshape(height * ss, width * ss, 2)
    return rays[..., 0].astype(np.float32), rays[..., 1].astype(np.float32)


def _translate_z(transform: np.ndarray, dz: float) -> np.ndarray:
    """``transform`` moved by ``dz`` along its own z axis."""
    moved = transform.copy()
    moved[:3, 3] += transform[:3, 2] * dz
    return moved


def _translate_xy(transform: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """``transform`` moved by ``xy`` along its own x and y axes."""
    moved = transform.copy()
    moved[:3, 3] += transform[:3, :2] @ np.asarray(xy, dtype=float)
    return moved
