"""AprilTags to plate poses: detect tag36h11 with pupil-apriltags, fuse each plate's tags in one
PnP.

One small tag gives a noisy, sometimes ambiguous pose; all the visible corners of a plate's tags
together span the plate, so one PnP over all of them (SQPnP, then Levenberg-Marquardt on the
lens model) is far better conditioned. A tag whose own corners then miss the fused pose by more
than ``max_tag_error_px`` (a misdecode, a tag partly hidden, a bad corner) is dropped and the
pose solved again, worst tag first.

pupil-apriltags reports corners with pixel centres at half-integers; OpenCV (the intrinsics, the
renderer, solvePnP) puts them at integers, so corners are shifted by half a pixel on the way in.

pupil-apriltags 1.0.4 dies with a segmentation fault (no exception, no message) on images of a
few pixels a side and on thin strips, so :meth:`TagDetector.detect` never hands it an image that
could not hold a tag anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Any

import cv2
import numpy as np

from stewart_cli.perception.camera_config import CameraConfig, PlateName, TagPlacement

PUPIL_TO_OPENCV_PX = -0.5
FAMILY = "tag36h11"
# Corner order of pupil-apriltags in the tag's own frame (x right, y up on the printed tag).
TAG_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) / 2.0
TAG_CELLS = 8  # tag36h11: 6x6 data cells inside a 1-cell black border
MARGIN_CELLS = 1  # white quiet zone printed around the black border
# The smallest image pupil-apriltags decodes a tag36h11 in: a 16 px black square inside its
# quiet zone, 20 px a side (measured at quad_decimate 1; decimation only raises it). pupil
# segfaults on images a few rows high (measured: up to 2 rows at quad_decimate 1, 4 at 2, 5 at
# 1.5, 8 at 4), whatever their width; 3 * ceil(quad_decimate) rows keeps clear of that.
MIN_TAG_IMAGE_PX = 20


@dataclass(frozen=True, slots=True)
class TagSighting:
    """One decoded tag: its id and corners (4, 2) in OpenCV pixel coordinates."""

    id: int
    corners: np.ndarray
    decision_margin: float


@dataclass(frozen=True, slots=True)
class PlateFix:
    """A plate's pose in the camera frame from the corners of its tags."""

    plate: PlateName
    camera_from_plate: np.ndarray  # 4x4, metres
    tag_ids: tuple[int, ...]  # tags the pose was solved from
    rejected_ids: tuple[int, ...]  # tags seen but dropped as outliers
    rms_px: float  # reprojection error over the corners used


def corner_points(tag: TagPlacement) -> np.ndarray:
    """The four corners (4, 3) of a tag's black square in its plate's frame, in pupil's order."""
    local = np.column_stack([TAG_CORNERS * tag.size, np.zeros(4), np.ones(4)])
    return np.ascontiguousarray((local @ tag.plate_from_tag.T)[:, :3])


class TagDetector:
    """pupil-apriltags with the calibration's settings, restricted to the configured ids."""

    def __init__(self, config: CameraConfig):
        d = config.detector
        self._detector = _pupil_detector(d.nthreads, d.quad_decimate, d.quad_sigma,
                                         d.decode_sharpening)
        self._known = frozenset(t.id for t in config.tags)
        self._min_side = max(MIN_TAG_IMAGE_PX, 3 * math.ceil(d.quad_decimate))

    def detect(self, gray: np.ndarray, offset: tuple[int, int] = (0, 0)) -> list[TagSighting]:
        """Tags in ``gray`` (8-bit, 2-D; a crop whose top-left pixel is ``offset`` = (x, y) in
        the frame). An image too small to hold a tag holds none."""
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f"tag detection needs an 8-bit grey image (got {gray.dtype} "
                             f"{gray.shape})")
        if min(gray.shape) < self._min_side:
            return []
        shift = np.array(offset, dtype=float) + PUPIL_TO_OPENCV_PX
        return [TagSighting(d.tag_id, np.asarray(d.corners, dtype=float) + shift,
                            float(d.decision_margin))
                for d in self._detector.detect(gray)
                if d.hamming == 0 and d.tag_id in self._known]


@cache
def tag_cells(tag_id: int) -> np.ndarray:
    """The printed tag, one cell per element, True where white: the official tag36h11 layout
    inside its white quiet zone ((TAG_CELLS + 2 MARGIN_CELLS) square, row 0 at the tag's +y
    edge, column 0 at its -x edge). OpenCV's aruco image of the tag is the official layout
    rotated by 180 degrees; it is rotated back."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(dictionary, tag_id, TAG_CELLS, borderBits=1)
    official = cv2.rotate(marker, cv2.ROTATE_180)
    cells = np.pad(official > 127, MARGIN_CELLS, constant_values=True)
    cells.flags.writeable = False
    return cells


@cache
def _pupil_detector(nthreads: int, quad_decimate: float, quad_sigma: float,
                    decode_sharpening: float) -> Any:
    """One native detector per setting for the whole process (it also skips the set-up cost)."""
    import pupil_apriltags

    class Detector(pupil_apriltags.Detector):
        """pupil-apriltags 1.0.4 frees the tag families before the detector that still uses
        them, which corrupts the C heap when a detector is destroyed (the process aborted at
        exit: "corrupted size vs. prev_size"). Upstream fix, pupil-labs/apriltags PR #65:
        destroy the detector first, then its families."""

        def __del__(self) -> None:
            if self.tag_detector_ptr is None:
                return
            self.libc.apriltag_detector_destroy.restype = None
            self.libc.apriltag_detector_destroy(self.tag_detector_ptr)
            self.tag_detector_ptr = None
            for family, handle in self.tag_families.items():
                destroy = getattr(self.libc, f"{family}_destroy")
                destroy.restype = None
                destroy(handle)

    return Detector(
        families=FAMILY, nthreads=nthreads, quad_decimate=quad_decimate, quad_sigma=quad_sigma,
        refine_edges=1, decode_sharpening=decode_sharpening)


def fit_plate(plate: PlateName, sightings: list[TagSighting],
              placements: dict[int, TagPlacement], camera_matrix: np.ndarray,
              dist_coeffs: np.ndarray, max_tag_error_px: float) -> PlateFix | None:
    """The plate's pose from all its visible tags, dropping outlier tags; None if none is left."""
    mine = [s for s in sightings if placements[s.id].plate == plate]
    rejected: list[int] = []
    while mine:
        objects = np.concatenate([corner_points(placements[s.id]) for s in mine])
        images = np.concatenate([s.corners for s in mine])
        try:
            ok, rvec, tvec = cv2.solvePnP(objects, images, camera_matrix, dist_coeffs,
                                          flags=cv2.SOLVEPNP_SQPNP)
        except cv2.error:  # SQPnP asserts on a camera or tags no pose fits (fx 3.6 px, tags
            return None    # 0.04 mm: metres in a mm field), as on corners it cannot place
        if not ok:
            return None
        rvec, tvec = cv2.solvePnPRefineLM(objects, images, camera_matrix, dist_coeffs, rvec, tvec)
        projected, _ = cv2.projectPoints(objects, rvec, tvec, camera_matrix, dist_coeffs)
        residual = np.sum((projected.reshape(-1, 2) - images) ** 2, axis=1)
        per_tag = np.sqrt(residual.reshape(-1, 4).mean(axis=1))
        worst = int(np.argmax(per_tag))
        if per_tag[worst] > max_tag_error_px:
            rejected.append(mine.pop(worst).id)
            continue
        transform = np.eye(4)
        transform[:3, :3] = cv2.Rodrigues(rvec)[0]
        transform[:3, 3] = tvec.ravel()
        return PlateFix(plate, transform, tuple(s.id for s in mine), tuple(rejected),
                        float(np.sqrt(residual.mean())))
    return None
