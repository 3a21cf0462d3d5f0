"""Draw what the pipeline saw onto a frame: tag outlines and ids, plate axes, the ball circle.

Each set of axes is named (``base``, ``plate``) and its ends lettered; the legend in the corner
gives the numbers, with units: the plate pose (mm, deg), the ball (mm, plate frame), the base
tags the camera pose came from, and what the axes' colours and length are."""

from __future__ import annotations

import cv2
import numpy as np

from stewart_cli.perception.camera_config import CameraConfig
from stewart_cli.perception.pipeline import FrameResult

AXIS_LENGTH = 0.08  # m
MAX_DRAW_PX = 1e5  # projected points beyond this are not drawn (and would overflow OpenCV's ints)
GREEN, RED, BLUE, YELLOW, CYAN = (0, 200, 0), (0, 0, 255), (255, 0, 0), (0, 255, 255), (255, 255, 0)


def annotate(image: np.ndarray, result: FrameResult, config: CameraConfig) -> np.ndarray:
    """A BGR copy of ``image`` with the result drawn on it; "not seen" is written, not drawn."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    for s in result.sightings:
        cv2.polylines(out, [np.round(s.corners).astype(np.int32)], True, GREEN, 2)
        cv2.circle(out, tuple(np.round(s.corners[0]).astype(int)), 4, RED, -1)
        cv2.putText(out, str(s.id), tuple(np.round(s.corners.mean(axis=0)).astype(int)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.6, YELLOW, 2)
    for name, fix in (("base", result.base), ("plate", result.top)):
        if fix is not None:
            _axes(out, fix.camera_from_plate, config, name)
    if result.ball is not None:
        centre = tuple(np.round(result.ball.centre_px).astype(int))
        cv2.circle(out, centre, round(result.ball.radius_px), CYAN, 2)
        cv2.drawMarker(out, centre, CYAN, cv2.MARKER_CROSS, 10, 1)
    scale = max(0.4, 0.6 * out.shape[1] / 1280)  # the legend fits a scaled-down frame too
    for row, text in enumerate(legend(result)):
        cv2.putText(out, text, (10, round((25 + 25 * row) * scale / 0.6)),
                    cv2.FONT_HERSHEY_SIMPLEX, scale, YELLOW, 2)
    return out


def legend(result: FrameResult) -> list[str]:
    """The lines written in the frame's corner: what was seen, in numbers with units."""
    pose = result.plate_pose
    if pose is None:
        plate = "plate not seen"
    else:
        v = pose.to_mm_deg()
        plate = (f"plate x {_num(v['x_mm'], 1)} y {_num(v['y_mm'], 1)} z {_num(v['z_mm'], 1)} "
                 f"mm, roll {_num(v['roll_deg'], 2)} pitch {_num(v['pitch_deg'], 2)} "
                 f"yaw {_num(v['yaw_deg'], 2)} deg")
    ball_mm = [] if result.ball is None else [float(c) * 1000.0 for c in result.ball.position]
    ball = ("ball not seen" if result.ball is None else
            f"ball x {_num(ball_mm[0], 1)} y {_num(ball_mm[1], 1)} mm (plate frame)")
    base = ("base not seen: camera pose from camera.toml" if result.base is None else
            f"base tags {' '.join(map(str, result.base.tag_ids))}")
    return [plate, ball, base,
            f"axes {AXIS_LENGTH * 1000:.0f} mm: x red, y green, z blue"]


def _num(value: float, decimals: int) -> str:
    """``value`` to ``decimals`` places, without the "-0.00" of a small negative number."""
    return f"{round(value, decimals) + 0.0:.{decimals}f}"


def _axes(out: np.ndarray, camera_from_plate: np.ndarray, config: CameraConfig,
          name: str) -> None:
    points = np.vstack([np.zeros(3), np.eye(3) * AXIS_LENGTH])
    rvec = cv2.Rodrigues(camera_from_plate[:3, :3])[0]
    image, _ = cv2.projectPoints(points, rvec, camera_from_plate[:3, 3], config.camera_matrix,
                                 config.dist_coeffs)
    image = image.reshape(-1, 2)
    if not np.all(np.isfinite(image)) or np.abs(image).max() > MAX_DRAW_PX:
        return  # a plate pose the axes cannot be drawn for (behind or beside the camera)
    origin, *ends = np.round(image).astype(int)
    for end, colour, letter in zip(ends, (RED, GREEN, BLUE), "xyz", strict=True):
        cv2.line(out, tuple(origin), tuple(end), colour, 2)
        cv2.putText(out, letter, (int(end[0]) + 4, int(end[1]) - 4), cv2.FONT_HERSHEY_SIMPLEX,
                    0.5, colour, 2)
    z_end = ends[2]
    cv2.putText(out, name, (int(z_end[0]) + 16, int(z_end[1]) - 4), cv2.FONT_HERSHEY_SIMPLEX,
                0.6, YELLOW, 2)
