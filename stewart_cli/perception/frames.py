"""Frames as the pipeline takes them: 8-bit grey, at the size the camera was calibrated for.

A frame of another size cannot be read with the calibration's intrinsics: a 640x360 frame gave
a plate pose half a metre off. When only the resolution differs (the same aspect ratio: the same
sensor, binned or upscaled) the pinhole is scaled to the frame and callers say so in their
output; any other size is refused, as are frames too small to hold a tag (pupil-apriltags
crashes on some of them) and pixel formats a camera does not deliver.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stewart_cli.errors import ImageFileError
from stewart_cli.perception.camera_config import CameraConfig
from stewart_cli.perception.tags import MIN_TAG_IMAGE_PX


@dataclass(frozen=True, slots=True)
class FittedFrame:
    """A frame and the calibration that reads it."""

    image: np.ndarray  # as given: grey (h, w) or BGR (h, w, 3), 8-bit
    config: CameraConfig  # the calibration, scaled to the frame when ``scale`` is set
    scale: float | None  # frame width / calibrated width when the intrinsics were scaled

    @property
    def size(self) -> tuple[int, int]:
        return self.image.shape[1], self.image.shape[0]


def to_gray8(image: np.ndarray, source: str = "frame") -> np.ndarray:
    """8-bit grey from what cameras and image files deliver: grey, BGR, BGRA, 8 or 16 bits."""
    import cv2

    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.dtype == np.uint16:
        image = ((image.astype(np.uint32) * 255 + 32767) // 65535).astype(np.uint8)
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (
            image.ndim == 3 and image.shape[2] not in (3, 4)):
        raise ImageFileError(f"{source}: a {image.dtype} image of shape {image.shape} is not a "
                             "camera frame (8- or 16-bit grey, BGR or BGRA)")
    if image.ndim == 2:
        return image
    code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
    return cv2.cvtColor(image, code)


def check_frame_size(config: CameraConfig, width: int, height: int) -> None:
    """Refuse a frame that is not the calibrated size (the pipeline's own guard; the camera
    stream names its camera in front of the message)."""
    if (width, height) != config.image_size:
        cal_w, cal_h = config.image_size
        raise ImageFileError(f"{width}x{height} px frames, but the camera calibration is for "
                             f"{cal_w}x{cal_h} px; set the camera to {cal_w}x{cal_h} or "
                             "calibrate it at this size (`stewart calibrate camera`)")


def fit_frame(image: np.ndarray, config: CameraConfig, source: str) -> FittedFrame:
    """``image`` with the calibration that reads it: as calibrated, or with the pinhole scaled
    when only the resolution differs. Anything else is a one-line error naming ``source``."""
    height, width = image.shape[:2]
    cal_w, cal_h = config.image_size
    if min(width, height) < MIN_TAG_IMAGE_PX:
        raise ImageFileError(f"{source}: {width}x{height} px is smaller than the smallest image "
                             f"a tag can be found in ({MIN_TAG_IMAGE_PX}x{MIN_TAG_IMAGE_PX} px); "
                             f"give a camera frame ({cal_w}x{cal_h} px)")
    if (width, height) == (cal_w, cal_h):
        return FittedFrame(image, config, None)
    if abs(height - width * cal_h / cal_w) > 0.5 and abs(width - height * cal_w / cal_h) > 0.5:
        raise ImageFileError(f"{source}: {width}x{height} px does not have the calibrated "
                             f"{cal_w}x{cal_h} px frame's aspect ratio (cropped?); give a full "
                             "camera frame, or set camera.toml's [image] width_px and "
                             "height_px to this size and calibrate the camera at it "
                             "(`stewart calibrate camera`)")
    return FittedFrame(image, config.scaled_to(width, height), width / cal_w)


def read_frame(path: Path, config: CameraConfig) -> FittedFrame:
    """An image file as a frame for ``config`` (grey or BGR as stored, 8-bit)."""
    from stewart_cli.platform.image_files import read_image

    return fit_frame(read_image(path), config, str(path))
