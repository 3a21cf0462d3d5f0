"""``calibration/camera.toml``: intrinsics, where the camera sits, where the tags are, the ball.

The file is in pixels, millimetres and degrees (what people measure and what OpenCV's calibration
prints); the model exposes SI arrays for the pipeline. Loading goes through
:func:`stewart_cli.config.load_toml_model`, so a bad value reads ``file:line: field: problem``.
Every number must be finite: TOML can spell ``nan`` and ``inf``, and either would reach OpenCV's
solvers and come back as a pose of NaNs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import ConfigDict, Field, model_validator

from stewart_cli.config import Meta, _Model, known_schema_version, load_toml_model
from stewart_cli.errors import ConfigError
from stewart_cli.geometry import Pose

CAMERA_FILE = "camera.toml"
PlateName = Literal["base", "top"]


class _Finite(_Model):
    model_config = ConfigDict(allow_inf_nan=False)


# Beyond these a value is a typo, not a camera: a 16K sensor is 15360 px wide, and a width of
# 1e9 px made the twin's renderer ask for a 47 TiB frame; sim.toml's frame rate has the same
# 1..1000 Hz; a detector thread per core of the largest workstation is far below 64 (100000
# threads aborted the process in pthread_create).
MAX_IMAGE_SIDE_PX = 16384
MAX_FPS = 1000.0
MAX_DETECTOR_THREADS = 64


class ImageConfig(_Finite):
    width_px: int = Field(gt=0, le=MAX_IMAGE_SIDE_PX)
    height_px: int = Field(gt=0, le=MAX_IMAGE_SIDE_PX)
    fps: float = Field(ge=1.0, le=MAX_FPS)


class IntrinsicsConfig(_Finite):
    fx_px: float = Field(gt=0)
    fy_px: float = Field(gt=0)
    cx_px: float
    cy_px: float
    distortion: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]],
                          Field(min_length=4, max_length=8)]
    reprojection_error_px: float = Field(default=0.0, ge=0)


class ExtrinsicsConfig(_Finite):
    """The camera frame (OpenCV: x right, y down, z forward) expressed in the base frame L."""

    x_mm: float
    y_mm: float
    z_mm: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float


class PlatesConfig(_Finite):
    top_surface_offset_mm: float = Field(ge=0)
    top_radius_mm: float = Field(gt=0)
    base_radius_mm: float = Field(gt=0)
    ball_radius_mm: float = Field(gt=0)
    ball_area_radius_mm: float = Field(gt=0)
    # The puck (the paper's "plastic ring placed over the ball"): what the renderer draws.
    puck_inner_radius_mm: float = Field(default=21.5, gt=0)
    puck_outer_radius_mm: float = Field(default=32.0, gt=0)
    puck_height_mm: float = Field(default=8.0, gt=0)

    @model_validator(mode="after")
    def _ring_fits(self) -> PlatesConfig:
        if not self.ball_radius_mm < self.puck_inner_radius_mm < self.puck_outer_radius_mm:
            raise ValueError("the puck ring must fit over the ball: ball_radius_mm < "
                             "puck_inner_radius_mm < puck_outer_radius_mm")
        return self


class DetectorConfig(_Finite):
    quad_decimate: float = Field(default=2.0, ge=1.0)
    quad_sigma: float = Field(default=0.8, ge=0.0)
    decode_sharpening: float = Field(default=0.25, ge=0.0)
    nthreads: int = Field(default=1, ge=1, le=MAX_DETECTOR_THREADS)
    max_tag_error_px: float = Field(default=1.5, gt=0)


class TagConfig(_Finite):
    id: int = Field(ge=0, le=586, description="tag36h11 id")
    plate: PlateName
    size_mm: float = Field(gt=0, description="edge of the black square")
    x_mm: float
    y_mm: float
    z_mm: float = 0.0
    yaw_deg: float = 0.0


@dataclass(frozen=True, slots=True)
class TagPlacement:
    """One tag in SI: its plate, black-square edge (m) and pose in the plate frame (4x4)."""

    id: int
    plate: PlateName
    size: float
    plate_from_tag: np.ndarray


class CameraConfig(_Finite):
    schema_version: Annotated[int, known_schema_version(1)] = 1
    meta: Meta
    image: ImageConfig
    intrinsics: IntrinsicsConfig
    extrinsics: ExtrinsicsConfig
    plates: PlatesConfig
    detector: DetectorConfig = DetectorConfig()
    tags: list[TagConfig]

    @model_validator(mode="after")
    def _distinct_ids(self) -> CameraConfig:
        ids = [t.id for t in self.tags]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"tag ids must be distinct (repeated: {duplicates})")
        for plate in ("base", "top"):
            if not any(t.plate == plate for t in self.tags):
                raise ValueError(f"no tag is placed on the {plate} plate")
        return self

    @model_validator(mode="after")
    def _principal_point_in_image(self) -> CameraConfig:
        i, image = self.intrinsics, self.image
        if not (0 <= i.cx_px < image.width_px and 0 <= i.cy_px < image.height_px):
            raise ValueError(f"intrinsics: the principal point ({i.cx_px}, {i.cy_px}) px is "
                             f"outside the {image.width_px}x{image.height_px} image")
        return self

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels, the order OpenCV takes."""
        return self.image.width_px, self.image.height_px

    @property
    def camera_matrix(self) -> np.ndarray:
        i = self.intrinsics
        return np.array([[i.fx_px, 0.0, i.cx_px], [0.0, i.fy_px, i.cy_px], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.asarray(self.intrinsics.distortion, dtype=float)

    @property
    def base_from_camera(self) -> np.ndarray:
        """T_L_C: the calibrated camera pose in the base frame (4x4, metres)."""
        return Pose.from_mm_deg(**self.extrinsics.model_dump()).matrix()

    @property
    def top_surface_offset(self) -> float:
        return self.plates.top_surface_offset_mm / 1000.0

    @property
    def ball_radius(self) -> float:
        return self.plates.ball_radius_mm / 1000.0

    @property
    def ball_area_radius(self) -> float:
        return self.plates.ball_area_radius_mm / 1000.0

    @property
    def puck_ring(self) -> tuple[float, float, float]:
        """(inner radius, outer radius, height) of the puck's ring, metres."""
        p = self.plates
        return (p.puck_inner_radius_mm / 1000.0, p.puck_outer_radius_mm / 1000.0,
                p.puck_height_mm / 1000.0)

    def placements(self) -> dict[int, TagPlacement]:
        return {t.id: _placement(t) for t in self.tags}

    def scaled_to(self, width: int, height: int) -> CameraConfig:
        """The same camera delivering (width, height) frames: the pinhole scaled, pixel centres
        kept at integers (OpenCV's convention); the distortion, on normalised coordinates, is
        unchanged. The tag detector's decimation scales too (not below 1), so tags keep the
        size in pixels the detector was set up for."""
        sx, sy = width / self.image.width_px, height / self.image.height_px
        i = self.intrinsics
        intrinsics = i.model_copy(update={
            "fx_px": i.fx_px * sx, "fy_px": i.fy_px * sy,
            "cx_px": (i.cx_px + 0.5) * sx - 0.5, "cy_px": (i.cy_px + 0.5) * sy - 0.5})
        image = self.image.model_copy(update={"width_px": width, "height_px": height})
        detector = self.detector.model_copy(
            update={"quad_decimate": max(1.0, self.detector.quad_decimate * min(sx, sy))})
        return self.model_copy(update={"image": image, "intrinsics": intrinsics,
                                       "detector": detector})

    def check_finite(self) -> None:
        """Refuse a configuration whose camera model is not finite (one built in code without
        validation, or a calibration that diverged); the file's own values were checked on
        load."""
        for what, values in (("intrinsics", self.camera_matrix), ("distortion", self.dist_coeffs),
                             ("extrinsics", self.base_from_camera)):
            if not np.all(np.isfinite(values)):
                raise ConfigError(f"{CAMERA_FILE}: the camera's {what} are not finite numbers; "
                                  "run `stewart calibrate camera` / `stewart calibrate "
                                  "extrinsics` again")


def _placement(tag: TagConfig) -> TagPlacement:
    pose = Pose(tag.x_mm / 1000.0, tag.y_mm / 1000.0, tag.z_mm / 1000.0,
                yaw=math.radians(tag.yaw_deg))
    return TagPlacement(tag.id, tag.plate, tag.size_mm / 1000.0, pose.matrix())


# What a lens fitted to our 1280x720 camera can plausibly be: a reprojection RMS above a pixel
# means the corners were not found where the model says (blur, a wrong board size); a field of
# view outside 20..150 degrees means the fit diverged (fx 65283 px is a 1 degree lens).
MAX_FIT_RMS_PX = 1.0
FIELD_OF_VIEW_DEG = (20.0, 150.0)
MAX_ASPECT = 1.25  # fx / fy of square pixels, give or take the fit's error


def fit_problems(fx: float, fy: float, cx: float, cy: float, rms: float, width: int,
                 height: int) -> list[str]:
    """Why an intrinsics fit is implausible (empty if it is not): what a calibration command
    refuses to write unless told to (``--force``)."""
    problems = []
    if not rms <= MAX_FIT_RMS_PX:
        problems.append(f"reprojection RMS {rms:.2f} px is above {MAX_FIT_RMS_PX} px")
    low, high = FIELD_OF_VIEW_DEG
    for name, focal, size in (("fx", fx, width), ("fy", fy, height)):
        fov = 2.0 * math.degrees(math.atan2(size / 2.0, focal)) if focal > 0 else math.nan
        if not low <= fov <= high:
            problems.append(f"{name} {focal:.1f} px gives a {fov:.1f} deg field of view over "
                            f"{size} px, outside {low:g}..{high:g} deg")
    if not (fx > 0 and fy > 0 and 1 / MAX_ASPECT <= fx / fy <= MAX_ASPECT):
        problems.append(f"fx / fy = {fx:.1f} / {fy:.1f} px is not square pixels")
    if (off := principal_point_off(cx, cy, width, height)) is not None:
        problems.append(off)
    return problems


def principal_point_off(cx: float, cy: float, width: int, height: int) -> str | None:
    """Why a principal point is off the image (None: it is on it). camera.toml refuses to load
    one, so unlike the rest of :func:`fit_problems` no --force may write it: every later
    command would stop on the file."""
    if 0 <= cx < width and 0 <= cy < height:
        return None
    return f"the principal point ({cx:.1f}, {cy:.1f}) px is outside the {width}x{height} image"


def camera_problems(camera: CameraConfig) -> list[str]:
    """What :func:`fit_problems` finds in a file as it stands (a hand edit, or a fit written
    with --force): a file that reads is not yet a lens that can be."""
    i = camera.intrinsics
    return fit_problems(i.fx_px, i.fy_px, i.cx_px, i.cy_px, i.reprojection_error_px,
                        *camera.image_size)


def extrinsics_fields(base_from_camera: np.ndarray) -> dict[str, float]:
    """T_L_C as the [extrinsics] keys of the file (mm, deg), rounded to what is meaningful."""
    values = Pose.from_matrix(base_from_camera).to_mm_deg()
    return {key: round(value, 3) for key, value in values.items()}


def load_camera_config(calibration_dir: Path) -> CameraConfig:
    return load_toml_model(calibration_dir / CAMERA_FILE, CameraConfig, "camera calibration")
