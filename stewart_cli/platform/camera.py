"""Frames from a camera, a video file or a folder of images, behind one interface.

The live camera is asked for 1280x720 MJPG at 90 Hz (what the paper's Logitech Brio delivers);
recorded footage goes through the same :class:`FrameSource`, so it can be re-processed by the same
pipeline. Time stamps come from the capture (``CAP_PROP_POS_MSEC``) when the backend provides
them and from the wall clock otherwise; a gap of more than 1.5 frame periods counts as dropped
frames. OpenCV's and FFmpeg's own messages are silenced (:func:`~stewart_cli.platform.
image_files.quiet_opencv`): what goes wrong is raised as one line naming the source.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np

from stewart_cli.errors import BackendError
from stewart_cli.platform.image_files import (
    IMAGE_SUFFIXES,
    native_stderr_silenced,
    quiet_opencv,
    read_image,
)


@dataclass(frozen=True, slots=True)
class Frame:
    index: int  # frames read so far from this source, from 0
    stamp: float  # s, from the first frame
    image: np.ndarray = field(repr=False)  # BGR or greyscale, as delivered


class FrameSource:
    """``FrameSource(0)`` (device index), ``"/dev/video2"``, ``"run.mp4"`` or ``"frames/"``."""

    def __init__(self, source: int | str | Path, width: int = 1280, height: int = 720,
                 fps: float = 90.0):
        self.source = source
        self.fps = fps
        self.dropped = 0
        self._index = 0
        self._first: float | None = None
        self._last: float | None = None
        self._files: list[Path] | None = None
        self._capture = None
        path = Path(str(source))
        if isinstance(source, str | Path) and path.is_dir():
            self._files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self._files:
                raise BackendError(f"{path}: no images ({', '.join(IMAGE_SUFFIXES)}) in folder")
        elif path.is_file() and path.suffix.lower() in IMAGE_SUFFIXES:
            self._files = [path]  # one frame: read as images are, a damaged one said so
        else:
            self._capture = _open_capture(source, width, height, fps)
        self.live = self._capture is not None and not path.is_file()

    def read(self) -> Frame | None:
        """The next frame, or None at the end of a file or folder."""
        if self._files is not None:
            return self._read_file()
        ok, image = self._capture.read()
        if not ok:
            if self.live:
                raise BackendError(f"camera {self.source}: stopped delivering frames "
                                   "(unplugged, or in use by another program?)")
            return None
        return self._stamped(image, self._capture_time())

    def __iter__(self) -> Iterator[Frame]:
        while (frame := self.read()) is not None:
            yield frame

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read_file(self) -> Frame | None:
        if self._index >= len(self._files):
            return None
        image = read_image(self._files[self._index])
        return self._stamped(image, self._index / self.fps)

    def _capture_time(self) -> float:
        import cv2

        if self.live:
            return time.perf_counter()
        return self._capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0

    def _stamped(self, image: np.ndarray, t: float) -> Frame:
        if self._first is None:
            self._first = t
        if self._last is not None:
            periods = (t - self._last) * self.fps
            if periods > 1.5:
                self.dropped += round(periods) - 1
        self._last = t
        frame = Frame(self._index, t - self._first, image)
        self._index += 1
        return frame


def _open_capture(source: int | str | Path, width: int, height: int, fps: float) -> Any:
    quiet_opencv()
    import cv2

    device = int(source) if isinstance(source, int) or str(source).isdigit() else str(source)
    is_file = isinstance(device, str) and Path(device).is_file()
    with native_stderr_silenced():
        capture = cv2.VideoCapture(device)
    if not capture.isOpened():
        if is_file:
            raise BackendError(f"{device}: not a video OpenCV can read")
        raise BackendError(f"camera {device}: cannot open ({_why_not_open(device)})")
    if not is_file:
        capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*"MJPG"))
        capture.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        capture.set(cv2.CAP_PROP_FPS, fps)
    return capture


def _why_not_open(device: int | str) -> str:
    """Why a camera did not open, as far as the file system tells: a missing device node (an
    index is /dev/videoN on Linux) or a path that is neither device, video nor folder."""
    if isinstance(device, int):
        node = Path(f"/dev/video{device}")
        if sys.platform.startswith("linux") and not node.exists():
            return f"no such device: {node} does not exist; `ls /dev/video*` lists the cameras"
    elif not Path(device).exists():
        if device.startswith("/dev/"):
            return "no such device"
        return "no such device, video file or folder of frames"
    return "unplugged, in use by another program, or no permission (video group?)"
