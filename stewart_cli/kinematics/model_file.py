"""The learned IK model file: an ``.npz`` of the network, its standardisation and its domain, the
forward network (joints to pose: the validation's check and the closed loop's sensitivity), with
JSON metadata; it loads with numpy alone (no torch on the control path).

The metadata (:class:`ModelMeta`) says what the model is (``learned``: pose to joints;
``residual``: pose to the correction added to the rigid model's joints), what it was made from
(the datasets' SHA-256, the calibration hash, the platform, and for a residual the rigid
model's hash), its architecture, its validation errors and the date. Loading validates all of
it: a missing, corrupt or truncated file, another calibration, another rigid model under a
residual, a model trained on too few samples, or arrays that do not match the architecture are
each one-line :class:`ConfigError` naming the file.

The file is written byte for byte the same for the same content (fixed zip entry dates, the date
without a time), so one seed trains one file.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from stewart_cli.atomic import replacing
from stewart_cli.config import validate_json_meta
from stewart_cli.errors import ConfigError, refuse_directory, refuse_other_kind, write_failed
from stewart_cli.identity import calibration_change
from stewart_cli.kinematics.domain import PoseDomain
from stewart_cli.kinematics.network import MlpWeights
from stewart_cli.wording import pass_global

FORMAT = "stewart-learned-ik"
SCHEMA_VERSION = 1
KINDS = ("learned", "residual")
MODEL_FILES = {"learned": "learned_ik.npz", "residual": "residual_ik.npz"}
MIN_TRAIN_SAMPLES = 200  # fewer cannot cover a 6-D workspace: the file is refused
ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed entry dates: same content, same bytes


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PlatformMeta(_Strict):
    backend: str
    seed: int | None = None
    twin_hash: str | None = None


class DatasetRef(_Strict):
    file: str
    sha256: str
    samples: int


class Architecture(_Strict):
    inputs: list[str]  # the pose, SI: x_m ... yaw_rad (Euler angles, the project's convention)
    hidden: list[int]
    activation: Literal["relu"] = "relu"
    outputs: Literal["joints_rad", "joints_minus_rigid_rad"]
    halfspaces: int  # faces of the domain polytope
    forward_hidden: list[int]  # the forward network's layers (joints_rad in, the pose out)


class ValidationErrors(_Strict):
    """Errors on the held-out split. The pose errors are those of the pose the model's joints
    would reach according to a forward *check* model (joints to pose, trained on the same
    training split): the joint errors alone mislead where several joint combinations reach one
    pose. ``check_mm`` and ``check_deg`` are the check model's own held-out errors, the
    resolution of the pose figures."""

    samples: int
    joints_deg: float  # mean |joint error| over joints and samples
    per_joint_deg: list[float]
    pose_mm: float  # mean over x, y, z of the per-axis mean |error|
    pose_deg: float  # mean over roll, pitch, yaw
    per_axis: dict[str, float]  # keyed like Pose.to_mm_deg()
    check_mm: float
    check_deg: float


class ModelMeta(_Strict):
    format: Literal["stewart-learned-ik"] = FORMAT
    schema_version: Literal[1] = SCHEMA_VERSION
    kind: Literal["learned", "residual"]
    created: str  # ISO date
    produced_by: str
    calibration_hash: str
    rigid_hash: str  # the rigid model at training time (a residual's base; a learned model's
    # comparison in `ik eval`)
    platform: PlatformMeta
    datasets: list[DatasetRef]
    samples: dict[str, int]  # "train", "validation"
    architecture: Architecture
    training: dict[str, Any]
    validation: ValidationErrors
    workspace_bounds: dict[str, list[float]]  # per-axis [min, max] of the data, mm and deg

    @property
    def total_samples(self) -> int:
        return sum(self.samples.values())


@dataclass(frozen=True)
class LearnedModel:
    meta: ModelMeta
    mlp: MlpWeights  # pose to joints (or to the rigid model's correction)
    domain: PoseDomain
    forward: MlpWeights  # joints to pose, trained on the same split


def save_model(path: Path, model: LearnedModel) -> None:
    """Write the model file atomically (a temporary sibling, then a rename)."""
    domain = model.domain
    arrays: dict[str, np.ndarray] = {
        "metadata": np.frombuffer(model.meta.model_dump_json(indent=1).encode(), dtype=np.uint8),
        "domain_center": domain.center, "domain_scale": domain.scale,
        "domain_normals": domain.normals, "domain_offsets": domain.offsets,
    }
    for prefix, mlp in (("", model.mlp), ("forward_", model.forward)):
        arrays |= {f"{prefix}input_mean": mlp.input_mean, f"{prefix}input_scale": mlp.input_scale,
                   f"{prefix}output_mean": mlp.output_mean,
                   f"{prefix}output_scale": mlp.output_scale}
        for i, (w, b) in enumerate(zip(mlp.weights, mlp.biases, strict=True)):
            arrays[f"{prefix}weight_{i}"], arrays[f"{prefix}bias_{i}"] = w, b
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path) as tmp, \
                zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for name, array in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                with archive.open(info, "w") as handle:
                    np.lib.format.write_array(handle, np.ascontiguousarray(array),
                                              allow_pickle=False)
    except OSError as exc:
        raise write_failed(path, "the model file", exc) from None


def load_model(path: Path, kind: str | None = None, calibration_hash: str | None = None,
               rigid_hash: str | None = None) -> LearnedModel:
    """Read and validate a model file; each given expectation must hold (module docstring)."""
    arrays = _read_arrays(path, kind)
    meta = _meta(path, arrays.pop("metadata", None))
    if kind is not None and meta.kind != kind:
        raise ConfigError(f"{path}: a {meta.kind} model, not a {kind} one (--ik {kind} loads "
                          f"{MODEL_FILES[kind]}; train one with 'stewart ik train --kind {kind}')")
    if calibration_hash is not None and meta.calibration_hash != calibration_hash:
        raise ConfigError(
            f"{path}: trained for calibration {meta.calibration_hash}, but the current "
            f"calibration is {calibration_hash} ({calibration_change(calibration_hash)}); train "
            "it again on datasets collected with the current calibration")
    if meta.kind == "residual" and rigid_hash is not None and meta.rigid_hash != rigid_hash:
        raise ConfigError(
            f"{path}: a residual on rigid model {meta.rigid_hash}, but platform.toml's rigid "
            f"model is now {rigid_hash} (geometry, struts or home changed since, e.g. by "
            "calibrate rigid); train the residual again")
    if meta.total_samples < MIN_TRAIN_SAMPLES:
        raise ConfigError(f"{path}: trained on {meta.total_samples} samples; a model needs at "
                          f"least {MIN_TRAIN_SAMPLES} (collect more and train again)")
    architecture = meta.architecture
    return LearnedModel(meta, _mlp(path, arrays, architecture.hidden, ""),
                        _domain(path, arrays, meta),
                        _mlp(path, arrays, architecture.forward_hidden, "forward_"))


def _read_arrays(path: Path, kind: str | None) -> dict[str, np.ndarray]:
    train = "stewart ik train DATASET..." + (" --kind residual" if kind == "residual" else "")
    refuse_directory(path, "a learned IK model file (.npz)")
    if not path.is_file():
        raise ConfigError(f"{path}: learned IK model not found (train one with '{train}', or "
                          f"{pass_global('--ik', 'rigid')})")
    refuse_other_kind(path, "model")
    try:
        archive = np.load(path, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError("a single .npy array, not an .npz archive")
        with archive:
            return {name: archive[name] for name in archive.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError):
        # numpy's own reason is no help here: for a file that is not an archive it suggests
        # loading it with allow_pickle, which would run whatever code the file holds
        raise ConfigError(f"{path}: not a valid learned IK model (corrupt, truncated or not a "
                          f"model file); rebuild it with '{train}' from pose datasets, or "
                          f"{pass_global('--ik', 'rigid')}") from None


def _meta(path: Path, raw: np.ndarray | None) -> ModelMeta:
    if raw is None or raw.dtype != np.uint8 or raw.ndim != 1:
        raise ConfigError(f"{path}: not a learned IK model file (no metadata)")
    return validate_json_meta(raw.tobytes(), ModelMeta, path, "model", SCHEMA_VERSION,
                              "its metadata is not JSON (corrupt file)")


def _array(path: Path, arrays: dict[str, np.ndarray], name: str, shape: tuple[int, ...]
           ) -> np.ndarray:
    if name not in arrays:
        raise ConfigError(f"{path}: array {name!r} is missing (corrupt model file)")
    value = arrays[name]
    if value.shape != shape or value.dtype.kind != "f":
        raise ConfigError(f"{path}: array {name!r} is {value.dtype}{list(value.shape)}, the "
                          f"architecture needs float{list(shape)}")
    if not np.isfinite(value).all():
        raise ConfigError(f"{path}: array {name!r} has non-finite values")
    return value


def _mlp(path: Path, arrays: dict[str, np.ndarray], hidden: list[int], prefix: str
         ) -> MlpWeights:
    widths = [6, *hidden, 6]
    weights, biases = [], []
    for i, (n_in, n_out) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
        weights.append(_array(path, arrays, f"{prefix}weight_{i}", (n_in, n_out))
                       .astype(np.float32))
        biases.append(_array(path, arrays, f"{prefix}bias_{i}", (n_out,)).astype(np.float32))
    six = (6,)
    scales = {n: _array(path, arrays, f"{prefix}{n}", six) for n in ("input_scale",
                                                                     "output_scale")}
    if any((s <= 0).any() for s in scales.values()):
        raise ConfigError(f"{path}: a standardisation scale is not positive (corrupt file)")
    return MlpWeights(tuple(weights), tuple(biases),
                      _array(path, arrays, f"{prefix}input_mean", six), scales["input_scale"],
                      _array(path, arrays, f"{prefix}output_mean", six), scales["output_scale"])


def _domain(path: Path, arrays: dict[str, np.ndarray], meta: ModelMeta) -> PoseDomain:
    k = meta.architecture.halfspaces
    scale = _array(path, arrays, "domain_scale", (6,))
    if (scale <= 0).any():
        raise ConfigError(f"{path}: a domain scale is not positive (corrupt file)")
    return PoseDomain(_array(path, arrays, "domain_center", (6,)), scale,
                      _array(path, arrays, "domain_normals", (k, 6)),
                      _array(path, arrays, "domain_offsets", (k,)))
