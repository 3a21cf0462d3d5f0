"""The exceptions an operator can see.

Every error that reaches the CLI is a :class:`StewartError` whose message is one line saying what
went wrong, where (file and line, field, servo, joint) and what to do; the CLI prints it without a
traceback and exits non-zero. Anything else escaping is a bug.
"""

import tempfile
from pathlib import Path
from typing import Literal


class StewartError(Exception):
    """Base of all operator-facing errors; ``str(error)`` is the one-line message."""

    exit_code = 1


class ConfigError(StewartError):
    """A calibration or trajectory file is missing, malformed or out of range."""

    exit_code = 2


class ImageFileError(StewartError):
    """An input image (a frame, footage, a checkerboard view) is missing, unreadable, or does not
    fit the camera calibration; or an output image cannot be written."""

    exit_code = 2


class UnreachablePoseError(StewartError):
    """A requested pose is outside the joint limits or near a singularity; nothing moved."""

    exit_code = 3


class LimitError(StewartError):
    """A joint command outside the calibrated limits reached the platform and was refused."""

    exit_code = 3


class EStopError(StewartError):
    """The emergency stop is latched; motion is refused until it is reset."""

    exit_code = 4


class PlatformFault(StewartError):
    """The hardware (or its twin) reported a fault: servo error bits, a bus failure, a buckle."""

    exit_code = 5

    def __init__(self, message: str, servo_id: int | None = None, fault: str | None = None):
        super().__init__(message)
        self.servo_id = servo_id
        self.fault = fault


class ObjectLostError(PlatformFault):
    """The camera lost the ball (or puck) for longer than the controller may wait: the plate
    was levelled first; the message says where it was last seen."""

    def __init__(self, message: str):
        super().__init__(message, fault="object lost")


class BackendError(StewartError):
    """The backend could not be opened (wrong port, no device, unknown backend name)."""

    exit_code = 6


class PortInUseError(BackendError):
    """Another `stewart` process owns the servo bus port: the bus is there, only busy, so the
    advice for a port with no bus behind it (start `stewart sim bus`) does not apply."""


def refuse_directory(path: Path, wanted: str) -> None:
    """ConfigError when ``path``, given as a file, is a directory: said as such, with the kind
    of file ``wanted`` (e.g. "a .parquet file"), rather than as a missing or unreadable file."""
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory; give {wanted}")


FileKind = Literal["dataset", "model", "recording"]
# The project's own kinds of file, by their first bytes: what each is called and what to pass
# where it is wanted. A model given where a dataset goes (or the reverse) is then named as what
# it is, not as a corrupt file of the wanted kind with its reader's own jargon.
_FILE_KINDS: dict[FileKind, tuple[bytes, str, str]] = {
    "dataset": (b"PAR1", "a pose dataset (.parquet, from stewart scan or stewart collect)",
                "pass the .parquet datasets that stewart scan and stewart collect write"),
    "model": (b"PK\x03\x04", "a learned IK model (.npz, from stewart ik train)",
              "pass the .npz that stewart ik train wrote (it trains one from datasets)"),
    "recording": (b"RRF2", "a run's recording (.rrd)",
                  "pass a run: its id, 'last' or its .rrd file (stewart runs lists them)"),
}


def refuse_other_kind(path: Path, wanted: FileKind) -> None:
    """ConfigError when ``path`` is another of the project's kinds of file than ``wanted``
    (told by its first bytes): what it is and what to pass instead. A file it cannot read, or
    of no kind it knows, is left to the reader of ``wanted`` to refuse."""
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError:
        return
    for kind, (magic, what, _) in _FILE_KINDS.items():
        if kind != wanted and head == magic:
            _, wanted_what, advice = _FILE_KINDS[wanted]
            raise ConfigError(f"{path}: is {what}, not {wanted_what}; {advice}")


def refuse_unwritable(path: Path, wanted: str) -> None:
    """ConfigError when ``path`` cannot be written as ``wanted`` (a directory; the nearest
    existing folder above it is a file or cannot be written in), checked before the work
    that produces the file, so minutes or hours of it are never lost to a bad path. The
    folders a writer would make are not made here."""
    refuse_directory(path, wanted)
    folder = path.absolute().parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ConfigError(f"{path}: {folder} is not a folder; cannot write {wanted} there")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write {wanted} in {folder} "
                          f"({exc.strerror or exc})") from None


def write_failed(path: Path, wanted: str, exc: OSError) -> ConfigError:
    """The one-line error for an OS error writing ``path`` (a full disk, a folder removed)."""
    return ConfigError(f"{path}: cannot write {wanted} ({exc.strerror or exc})")
