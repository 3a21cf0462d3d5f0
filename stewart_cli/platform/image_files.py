"""Image files in and out, with one-line errors and nothing printed by native code.

OpenCV's decoders report damage through the C libraries they wrap, which print straight to file
descriptor 2 ("libpng error: IDAT: CRC error", "Premature end of JPEG file") where no Python
filter can catch them, and a truncated JPEG still decodes into a half-grey frame. Pillow raises
instead, so files are read with Pillow and every failure becomes one :class:`ImageFileError`
naming the file. Writing goes through ``cv2.imencode`` and Python's own file I/O, so a bad suffix
or an unwritable place is an error message too, not an OpenCV warning.

:func:`quiet_opencv` silences OpenCV's own log (the ``[ WARN ]`` lines of its capture backends)
and FFmpeg's decoder messages; the callers turn what went wrong into their one error line.
Setting ``OPENCV_LOG_LEVEL`` or ``OPENCV_FFMPEG_LOGLEVEL`` in the environment overrides it, for
debugging.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stewart_cli.errors import ImageFileError

if TYPE_CHECKING:
    from PIL.Image import Image

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
FORMATS = "PNG, JPEG, BMP or TIFF"
MAX_PIXELS = 64_000_000  # far above any camera frame; bigger files are refused before decoding
AV_LOG_QUIET = "-8"


@cache
def quiet_opencv() -> None:
    """Silence OpenCV's log and FFmpeg's (read when OpenCV first opens a video): once per
    process, before the first capture or codec call."""
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", AV_LOG_QUIET)
    import cv2

    if "OPENCV_LOG_LEVEL" not in os.environ:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)


@contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """File descriptor 2 to /dev/null for the block: OpenCV's AVI parser prints "Unexpected
    element. Expected: LIST. Got: ..." (with the file's raw bytes) with ``fprintf(stderr)``,
    which no log level reaches. Python's own stderr is flushed first and kept."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 to silence
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def read_image(path: Path) -> np.ndarray:
    """An image file as 8 bits per channel: (h, w) if it is stored grey, else (h, w, 3) BGR
    (OpenCV's order). EXIF orientation is applied, as OpenCV's ``imread`` does; 16-bit files are
    scaled to 8 bits; alpha is dropped."""
    path = Path(path)
    if path.is_dir():
        raise ImageFileError(f"{path}: is a folder, not an image file; give one frame "
                             f"({FORMATS})")
    if not path.exists():
        raise ImageFileError(f"{path}: no such image file")
    from PIL import Image, ImageOps, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as image:
                if image.width * image.height > MAX_PIXELS:
                    raise ImageFileError(f"{path}: {image.width}x{image.height} px is far larger "
                                         "than a camera frame")
                return _pixels(ImageOps.exif_transpose(image), path)
    except UnidentifiedImageError:
        raise ImageFileError(f"{path}: not an image file ({FORMATS})") from None
    except PermissionError:
        raise ImageFileError(f"{path}: cannot read the image (permission denied)") from None
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        raise ImageFileError(f"{path}: damaged or truncated image ({_reason(exc)}); "
                             "save the frame again") from None


def check_writable(path: Path) -> None:
    """Refuse, before any work is done, an output path that cannot take an image."""
    path = Path(path)
    if path.is_dir():
        raise ImageFileError(f"{path}: is a folder; give a file name for the image")
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        suffix = f"suffix {path.suffix!r}" if path.suffix else "no suffix"
        raise ImageFileError(f"{path}: cannot write an image with {suffix}; name it with one "
                             f"of {', '.join(IMAGE_SUFFIXES)}")
    parent = path.parent
    if not parent.is_dir():
        what = "is not a folder" if parent.exists() else "does not exist"
        raise ImageFileError(f"{path}: cannot write the image: {parent} {what}")


def write_image(path: Path, image: np.ndarray) -> None:
    """Encode by the suffix (PNG, JPEG, ...) and write; any failure is one line naming the file."""
    path = Path(path)
    check_writable(path)
    quiet_opencv()
    import cv2

    ok, encoded = cv2.imencode(path.suffix.lower(), image)
    if not ok:
        raise ImageFileError(f"{path}: OpenCV cannot encode a {image.dtype} image of shape "
                             f"{image.shape} as {path.suffix}")
    try:
        path.write_bytes(encoded.tobytes())
    except OSError as exc:
        raise ImageFileError(f"{path}: cannot write the image ({exc.strerror or exc})") from None


def _pixels(image: Image, path: Path) -> np.ndarray:
    """Pillow's modes to 8-bit grey or BGR."""
    mode = image.mode
    if mode == "F":
        raise ImageFileError(f"{path}: floating-point pixels are not a camera frame; save it "
                             "as 8- or 16-bit")
    if mode == "I" or mode.startswith("I;16"):
        wide = np.clip(np.asarray(image, dtype=np.int64), 0, 65535)
        return ((wide * 255 + 32767) // 65535).astype(np.uint8)
    if mode in ("1", "L", "LA", "La"):
        return np.asarray(image.convert("L"))
    return np.ascontiguousarray(np.asarray(image.convert("RGB"))[..., ::-1])


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
