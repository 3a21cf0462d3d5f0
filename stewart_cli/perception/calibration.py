"""Camera calibration: intrinsics from checkerboard views, the camera pose from the base tags."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stewart_cli.errors import ConfigError, ImageFileError
from stewart_cli.perception.camera_config import CAMERA_FILE, CameraConfig
from stewart_cli.perception.frames import to_gray8
from stewart_cli.perception.tags import MIN_TAG_IMAGE_PX, TagDetector, fit_plate
from stewart_cli.plausible import MAX_BOARD_CORNERS, MIN_BOARD_CORNERS

MIN_VIEWS = 3
MIN_EXTRINSICS_TAGS = 3  # base tags; one or two leave the camera pose millimetres off
SAME_VIEW_PX = 0.5  # a view whose every corner is within this of an earlier one's adds nothing
MAX_EDGE_WIDTH_PX = 12.0  # black-to-white transition (OpenCV's sharpness); sharp views: 2-4 px


@dataclass(frozen=True, slots=True)
class Intrinsics:
    camera_matrix: np.ndarray  # 3x3, px
    dist_coeffs: np.ndarray  # (5,) k1, k2, p1, p2, k3
    rms_px: float  # reprojection error over all views
    views: tuple[str, ...]  # the images the board was found in
    skipped: tuple[tuple[str, str], ...] = ()  # (image, why it was not used)


def read_gray(path: Path) -> np.ndarray:
    """An image file as 8-bit grey; an unreadable file is a one-line error naming it."""
    from stewart_cli.platform.image_files import read_image

    return to_gray8(read_image(path), str(path))


def calibrate_intrinsics(images: list[Path], inner_corners: tuple[int, int], square: float,
                         image_size: tuple[int, int] | None = None) -> Intrinsics:
    """OpenCV's calibrateCamera on the views where the whole board is found. ``image_size``
    (width, height px: the camera calibration's) refuses views of another size, whose
    intrinsics would be wrong for the camera's frames. A view that repeats an earlier one (the
    same file twice, or a copy) is skipped: three copies of one view fit nonsense; so is a
    blurred one (edges wider than ``MAX_EDGE_WIDTH_PX``): six put fx 3.5 % and cx 15 px off."""
    cols, rows = inner_corners
    if not MIN_BOARD_CORNERS <= min(cols, rows) <= max(cols, rows) <= MAX_BOARD_CORNERS:
        raise ValueError(f"a board has {MIN_BOARD_CORNERS}..{MAX_BOARD_CORNERS} inner corners "
                         "each way")
    board = np.zeros((cols * rows, 3), np.float32)
    board[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    found: list[np.ndarray] = []
    names: list[str] = []
    skipped: list[tuple[str, str]] = []
    size: tuple[int, int] | None = None
    for path in images:
        gray = read_gray(path)
        if size is not None and gray.shape[::-1] != size:
            raise ImageFileError(f"{path}: {gray.shape[1]}x{gray.shape[0]} differs from the "
                                 f"first image's {size[0]}x{size[1]}")
        size = gray.shape[::-1]
        if min(size) < MIN_TAG_IMAGE_PX:
            raise ImageFileError(f"{path}: {size[0]}x{size[1]} px is not a camera frame")
        if image_size is not None and size != tuple(image_size):
            raise ImageFileError(
                f"{path}: {size[0]}x{size[1]} px, but the camera is calibrated for "
                f"{image_size[0]}x{image_size[1]} px frames (camera.toml [image]); nothing was "
                "written: take the views at that size, or set [image] width_px and height_px "
                "to the size the camera delivers")
        ok, corners = cv2.findChessboardCornersSB(gray, inner_corners,
                                                  flags=cv2.CALIB_CB_ACCURACY)
        if not ok:
            skipped.append((str(path), "no checkerboard found"))
            continue
        corners = corners.reshape(-1, 2).astype(np.float32)
        edge_px = float(cv2.estimateChessboardSharpness(gray, inner_corners, corners)[0][0])
        if not edge_px <= MAX_EDGE_WIDTH_PX:
            skipped.append((str(path), f"blurred: edges {edge_px:.1f} px wide, above "
                                       f"{MAX_EDGE_WIDTH_PX:g} px"))
            continue
        same = next((name for name, seen in zip(names, found, strict=True)
                     if np.abs(seen - corners).max() < SAME_VIEW_PX), None)
        if same is not None:
            skipped.append((str(path), f"the same view as {same}"))
            continue
        found.append(corners)
        names.append(str(path))
    if len(found) < MIN_VIEWS:
        kinds = {"repeating an earlier view": "the same view", "blurred": "blurred"}
        counts = {kind: sum(why.startswith(start) for _, why in skipped)
                  for kind, start in kinds.items()}
        unused = "".join(f", {n} of them {kind}" for kind, n in counts.items() if n)
        raise ImageFileError(f"the {cols}x{rows} board was found in "
                             f"{len(found) + sum(counts.values())} of {len(images)} "
                             f"images{unused}; need at least {MIN_VIEWS} different sharp views "
                             "(check --board, the focus and the lighting, and move or tilt the "
                             "board between views)")
    rms, matrix, dist, _, _ = cv2.calibrateCamera([board] * len(found), found, size, None, None)
    if not (np.all(np.isfinite(matrix)) and np.all(np.isfinite(dist)) and np.isfinite(rms)):
        raise ImageFileError(f"the calibration from {len(found)} views diverged (not finite); "
                           "nothing was written: add views with the board tilted and near the "
                           "frame's corners")
    return Intrinsics(matrix, dist.ravel()[:5], float(rms), tuple(names), tuple(skipped))


@dataclass(frozen=True, slots=True)
class Extrinsics:
    base_from_camera: np.ndarray  # T_L_C, 4x4, m
    tags: tuple[int, ...]  # the base tags the pose was solved from
    rejected: tuple[int, ...]  # base tags seen but left out as outliers


def camera_extrinsics(gray: np.ndarray, config: CameraConfig, source: str) -> Extrinsics:
    """T_L_C from the base tags in one frame. Fewer than ``MIN_EXTRINSICS_TAGS`` is refused: a
    single 40 mm tag put the camera 7 mm and 0.6 deg off, and every plate pose with it."""
    sightings = TagDetector(config).detect(gray)
    fix = fit_plate("base", sightings, config.placements(), config.camera_matrix,
                    config.dist_coeffs, config.detector.max_tag_error_px)
    tags = () if fix is None else fix.tag_ids
    detected = sorted(s.id for s in sightings if config.placements()[s.id].plate == "base")
    if fix is None and len(detected) >= MIN_EXTRINSICS_TAGS:
        raise ConfigError(f"{source}: base tags {' '.join(map(str, detected))} were detected, "
                          f"but no camera pose fits their corners; nothing was written: check "
                          f"{CAMERA_FILE}'s [intrinsics] (`stewart config check` warns of a "
                          "lens no camera has), the base tags' size_mm and places, and "
                          "[detector] max_tag_error_px")
    if len(tags) < MIN_EXTRINSICS_TAGS:
        base = sorted(i for i, placement in config.placements().items()
                      if placement.plate == "base")
        seen = f"only {len(tags)} ({' '.join(map(str, tags)) or 'none'})"
        raise ImageFileError(f"{source}: {seen} of the base tags {' '.join(map(str, base))} "
                             f"seen; nothing was written: the camera pose needs at least "
                             f"{MIN_EXTRINSICS_TAGS}, so take the frame with the base plate's "
                             "tags in view and uncovered")
    assert fix is not None
    return Extrinsics(np.linalg.inv(fix.camera_from_plate), fix.tag_ids, fix.rejected_ids)
