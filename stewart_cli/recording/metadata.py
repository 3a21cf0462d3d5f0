"""What a recording says about its run: the command line, the calibration it ran with (each
file's text and SHA-256), the package version and the session's choices (backend, seed, IK).

Enough to tell, months later, exactly what produced a recording, and to run it again.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import shlex
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stewart_cli.session import Session, SessionOptions


def calibration_files(folder: Path) -> dict[str, dict[str, str]]:
    """Every ``*.toml`` in ``folder``: its text and the SHA-256 of its bytes."""
    files = {}
    for path in sorted(Path(folder).glob("*.toml")):
        data = path.read_bytes()
        files[path.name] = {"sha256": hashlib.sha256(data).hexdigest(),
                            "text": data.decode("utf-8", errors="replace")}
    return files


def model_record(path: Path) -> dict[str, str]:
    """The learned IK model a run commands through: its file and the SHA-256 of its bytes, so
    a replay or a report can tell it from another model written to the same path since (ik
    train replaces the calibration folder's model in place)."""
    return {"file": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


def package_version() -> str:
    try:
        return metadata.version("stewart-cli")
    except metadata.PackageNotFoundError:
        return "unknown"


def command_line(argv: Sequence[str], in_shell: bool = False) -> dict[str, Any]:
    """The command as typed: ``stewart ...`` (or a line of ``stewart shell``)."""
    return {"command_line": shlex.join(["stewart", *argv]), "argv": list(argv),
            "in_shell": in_shell}


def session_metadata(session: Session) -> dict[str, Any]:
    """The session's side of a run's metadata (reads the calibration folder, opens nothing)."""
    options = session.options
    return {
        "started_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "package_version": package_version(),
        "backend": session.backend_name,
        "seed": options.seed,
        "ik": options.ik,
        "realtime": options.realtime,
        "sim_camera": options.sim_camera if session.backend_name == "sim" else None,
        "wear_hours": options.wear_hours if session.backend_name == "sim" else None,
        "camera": options.camera,
        "port": options.port,
        "ik_model": (model_record(model) if (model := _ik_model_path(options)) else None),
        "calibration": {"folder": str(options.calibration_dir),
                        "files": calibration_files(options.calibration_dir)},
        # gains set in the shell and not saved: the run used these, not the recorded
        # control.toml's (dotted path -> {"file", "used"}, file units)
        "gains_set": {path: {"file": old, "used": new}
                      for path, (old, new) in session.unsaved_gains().items()},
    }


def _ik_model_path(options: SessionOptions) -> Path | None:
    """The model file behind ``--ik`` (None for the rigid model, or a file not there)."""
    from stewart_cli.kinematics.registry import model_path

    if options.ik == "rigid":
        return None
    path = model_path(options.ik, options.calibration_dir)
    return path if path.is_file() else None


def ran_with(run: dict[str, Any]) -> str:
    """What a run ran on, in words: the backend, the twin's seed and the IK model
    (``sim backend, seed 0, --ik learned``); a shell line's command line holds none of them."""
    words = [f"{run.get('backend') or 'unknown'} backend"]
    if run.get("backend") == "sim" and run.get("seed") is not None:
        words.append(f"seed {run['seed']}")
    if run.get("ik"):
        words.append(f"--ik {run['ik']}")
    return ", ".join(words)
