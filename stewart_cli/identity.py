"""What a dataset or a learned model belongs to: a calibration, a platform, a rigid model.

A pose dataset pairs joint angles with measured plate poses. Its numbers mean something only
for the calibration that defined them: the servo calibration (ids, directions, zero offsets)
says what a joint angle is; the tag layout (and the plate's surface offset) says what frame the
camera's pose is in. The *calibration hash* covers exactly that, and nothing that a calibration
command fits *from* such data (the rigid strut map, home, limits): `calibrate rigid` must not
orphan the datasets it was fitted to.

The *platform* is the machine the data came from: the backend, and for the twin its seed (which
draws the struts' scatter) and its parameters (``sim.toml``). A residual model is also tied to
the rigid model it corrects, by the *rigid hash* (geometry, strut map, home). A twin parameter
left unset (None: an optional override such as a per-kind damping ratio) is not part of the
twin's hash, so adding such an option does not orphan the datasets of twins that do not use it.

Hashes are the first 16 hex digits of a SHA-256 over canonical JSON: short enough to read in an
error message, long enough never to collide by accident.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stewart_cli.config import PlatformConfig
from stewart_cli.wording import pass_global

HASH_DIGITS = 16


def digest(value: Any) -> str:
    """Short SHA-256 of a JSON-able value, independent of key order."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_DIGITS]


def file_hash(path: Path) -> str:
    """Short SHA-256 of a file's bytes (datasets are named by it in a model's metadata)."""
    sha = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            sha.update(block)
    return sha.hexdigest()[:HASH_DIGITS]


class CalibrationHash(str):
    """A calibration hash (the string) that remembers the ``camera.toml`` it went without.

    A folder without camera.toml hashes without the tag layout, by design (a platform run
    without a camera has no measured poses to tie), so every model and dataset made with a
    camera stops matching. Said as "the tag layout changed", that sends the operator looking
    for an edit; :func:`calibration_change` says the file is missing instead. A ``str``, so
    the call sites that store or compare the hash need not change."""

    missing_camera: Path | None = None


def calibration_hash(calibration_dir: Path, config: PlatformConfig) -> CalibrationHash:
    """The hash of what gives joint angles and measured poses their meaning (module docstring).

    The camera's part is read from ``camera.toml`` when the folder has one (a platform run
    without a camera has no measured poses to tie).
    """
    from stewart_cli.perception.camera_config import CAMERA_FILE, load_camera_config

    servos = config.servos
    parts: dict[str, Any] = {
        "servo_ids": servos.ids,
        "servo_directions": servos.directions,
        "zero_offset_ticks": servos.zero_offset_ticks,
    }
    camera_file = calibration_dir / CAMERA_FILE
    if camera_file.exists():
        camera = load_camera_config(calibration_dir)
        parts["tags"] = [tag.model_dump() for tag in camera.tags]
        parts["top_surface_offset_mm"] = camera.plates.top_surface_offset_mm
    result = CalibrationHash(digest(parts))
    if not camera_file.exists():
        result.missing_camera = camera_file
    return result


def calibration_change(current: str) -> str:
    """Why a file made for another calibration than ``current`` does not fit it: the end of
    the mismatch messages of datasets and learned models."""
    missing = getattr(current, "missing_camera", None)
    if missing is not None:
        return (f"{missing} is missing, and the tag layout it holds is part of the calibration; "
                f"put it back, or run 'stewart init {missing.parent}' to add the default one")
    return "servo zero, directions or tag layout changed since"


def rigid_hash(config: PlatformConfig) -> str:
    """The hash of everything the rigid IK's answer depends on."""
    return digest({"geometry": config.geometry.model_dump(), "struts": config.struts.model_dump(),
                   "home": config.home.model_dump()})


@dataclass(frozen=True)
class PlatformIdentity:
    """The machine data came from. ``seed`` and ``twin_hash`` only for the twin."""

    backend: str
    seed: int | None = None
    twin_hash: str | None = None

    def describe(self) -> str:
        if self.backend == "sim":
            return f"the twin (seed {self.seed}, parameters {self.twin_hash})"
        return f"the {self.backend} platform"

    def seed_hint(self, session: PlatformIdentity) -> str:
        """What makes ``session`` this platform when only the twin's seed differs ("" else)."""
        if (self.backend == session.backend == "sim" and self.twin_hash == session.twin_hash
                and self.seed is not None and self.seed != session.seed):
            return f"; {pass_global('--seed', self.seed)}"
        return ""


def platform_identity(backend: str, calibration_dir: Path, seed: int) -> PlatformIdentity:
    """The identity of the session's platform: the twin's seed and ``sim.toml`` (its defaults
    when the folder has none), or just the backend's name."""
    if backend != "sim":
        return PlatformIdentity(backend)
    from stewart_cli.sim.params import SIM_FILE, SimConfig, load_sim_config

    path = calibration_dir / SIM_FILE
    sim = load_sim_config(path) if path.exists() else SimConfig()
    return PlatformIdentity("sim", seed, digest(sim.model_dump(exclude_none=True)))
