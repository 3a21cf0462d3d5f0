"""FrameSource: folders and files replay like the camera; a missing camera is one clear line."""

import cv2
import numpy as np
import pytest

from stewart_cli.errors import BackendError
from stewart_cli.platform.camera import FrameSource


def test_folder_of_images_replays_in_order_with_stamps(tmp_path) -> None:
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"f{k:03d}.png"), np.full((72, 128), 10 * k, np.uint8))
    with FrameSource(tmp_path, fps=90) as source:
        frames = list(source)
    assert [f.index for f in frames] == [0, 1, 2]
    assert [f.stamp for f in frames] == pytest.approx([0.0, 1 / 90, 2 / 90])
    assert [int(f.image.mean()) for f in frames] == [0, 10, 20]
    assert source.dropped == 0


def test_video_file_replays(tmp_path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 90, (128, 72))
    for k in range(5):
        writer.write(np.full((72, 128, 3), 40 * k, np.uint8))
    writer.release()
    with FrameSource(path) as source:
        frames = list(source)
    assert len(frames) == 5 and frames[-1].stamp == pytest.approx(4 / 90, abs=1e-3)
    assert source.dropped == 0


def test_a_camera_that_does_not_open_names_the_device() -> None:
    with pytest.raises(BackendError, match=r"camera /dev/video97: cannot open \(no such device\)"):
        FrameSource("/dev/video97")
