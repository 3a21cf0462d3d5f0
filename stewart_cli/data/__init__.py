"""Files shipped inside the package: the default calibration that `stewart init` writes.

``calibration/`` here is a copy of the repository's ``calibration/`` folder (a test keeps the
two byte-for-byte equal), so an installed stewart-cli can start a calibration folder anywhere.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from stewart_cli.atomic import write_atomically
from stewart_cli.errors import ConfigError

CALIBRATION_FILES = ("platform.toml", "camera.toml", "sim.toml", "control.toml",
                     "learned_ik.npz", "residual_ik.npz")


def default_calibration() -> dict[str, bytes]:
    """The shipped calibration files: name -> bytes."""
    folder = resources.files(__package__) / "calibration"
    return {name: (folder / name).read_bytes() for name in CALIBRATION_FILES}


def write_default_calibration(folder: Path, force: bool = False) -> list[Path]:
    """Write the default calibration into ``folder`` (created if needed). Without ``force``
    it never overwrites: a folder holding some of the files gets only the missing ones (a
    calibrated folder from an older stewart-cli gains control.toml), and one holding all of
    them is a one-line ConfigError with nothing written."""
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{folder}: is a file, not a folder; choose another DIR")
    files = default_calibration()
    in_the_way = [name for name in files if (folder / name).is_dir()]
    if in_the_way:  # kept as if a file, it left a folder no command could read
        raise ConfigError(f"{folder / in_the_way[0]}: is a folder, not a calibration file; "
                          "nothing was written: move it away and run init again")
    existing = [name for name in files if (folder / name).exists()]
    if not force:
        files = {name: data for name, data in files.items() if name not in existing}
    if not files:
        raise ConfigError(f"{folder}: already holds {', '.join(existing)}; nothing was "
                          "written (pass --force to overwrite them with the defaults: "
                          "calibrated values would be lost)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        for name, data in files.items():
            write_atomically(folder / name, data)  # --force over a calibrated file
            written.append(folder / name)
    except OSError as exc:
        raise ConfigError(f"{folder}: cannot write the calibration there "
                          f"({(exc.strerror or str(exc)).lower()})") from None
    return written
