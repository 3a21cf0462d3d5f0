"""``calibration/control.toml``: the ball and puck controllers' gains and limits.

The file is in mm, deg and s (each value's unit in its comment); :class:`ControlConfig` is SI.
Values are named by their dotted path in the file (``ball.inner.kp``), which is also what
``gains set`` takes, so an operator reads and types the same names and units. Conversions go
through one table (:data:`FIELDS`), so a unit can never be converted one way and displayed
another.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, model_validator

from stewart_cli.config import Meta, _Model, load_toml_model, update_toml, validation_problem
from stewart_cli.control.gains import (
    ACCELERATION_PER_SLOPE,
    OBJECTS,
    ControlConfig,
    ObjectControl,
    ObjectKind,
    PidGains,
)
from stewart_cli.errors import ConfigError

CONTROL_FILE = "control.toml"
TRACKER_REACH_MM = 140.0  # the ball tracker finds the ball up to this far from the centre
MAX_TILT_LIMIT_DEG = 15.0  # the platform's smallest tilt bound (paper: -15.5 deg roll)
# An object unseen this long is off the plate, not behind a hand: a longer lost_s (1e9, a typo)
# would keep a run going for ever once the ball fell off.
MAX_LOST_S = 60.0

_DEG = math.pi / 180.0
_DEG_PER_MM = _DEG * 1000.0  # deg per mm-based unit -> rad per m-based unit


@dataclass(frozen=True)
class FieldSpec:
    """One value of the file: its dotted path's last part, the attribute it fills in the SI
    value, its unit in the file, and the factor from the file's unit to SI."""

    key: str
    attribute: str
    unit: str
    to_si: float


LOOP_FIELDS = {
    "outer": (FieldSpec("kp", "kp", "1/s", 1.0), FieldSpec("ki", "ki", "1/s^2", 1.0),
              FieldSpec("kd", "kd", "-", 1.0),
              FieldSpec("derivative_filter_s", "derivative_filter_s", "s", 1.0),
              FieldSpec("output_limit", "output_limit", "mm/s", 1e-3),
              FieldSpec("deadband", "deadband", "mm", 1e-3)),
    "inner": (FieldSpec("kp", "kp", "deg/(mm/s)", _DEG_PER_MM),
              FieldSpec("ki", "ki", "deg/mm", _DEG_PER_MM),
              FieldSpec("kd", "kd", "deg/(mm/s^2)", _DEG_PER_MM),
              FieldSpec("derivative_filter_s", "derivative_filter_s", "s", 1.0),
              FieldSpec("output_limit", "output_limit", "deg", _DEG),
              FieldSpec("deadband", "deadband", "mm/s", 1e-3)),
}
OBJECT_FIELDS = (FieldSpec("max_tilt_deg", "max_tilt", "deg", _DEG),
                 FieldSpec("hold_lost_s", "hold_lost_s", "s", 1.0),
                 FieldSpec("lost_s", "lost_s", "s", 1.0),
                 FieldSpec("reached_tolerance_mm", "reached_tolerance", "mm", 1e-3),
                 FieldSpec("reached_hold_s", "reached_hold_s", "s", 1.0),
                 FieldSpec("settle_tolerance_mm", "settle_tolerance", "mm", 1e-3),
                 FieldSpec("settle_hold_s", "settle_hold_s", "s", 1.0),
                 FieldSpec("tilt_filter_s", "tilt_filter_s", "s", 1.0),
                 FieldSpec("friction_static_deg", "friction_static", "deg", _DEG),
                 FieldSpec("friction_kinetic_deg", "friction_kinetic", "deg", _DEG),
                 FieldSpec("friction_speed_mm_s", "friction_speed", "mm/s", 1e-3),
                 FieldSpec("friction_fade_mm_s", "friction_fade", "mm/s", 1e-3),
                 FieldSpec("approach_speed_mm_s", "approach_speed", "mm/s", 1e-3),
                 FieldSpec("plate_tilt_gain", "plate_tilt_gain", "-", 1.0),
                 FieldSpec("tilt_fit_window_s", "tilt_fit_window_s", "s", 1.0),
                 FieldSpec("tilt_fit_lag_ms", "tilt_fit_lag_s", "ms", 1e-3))
TOP_FIELDS = (FieldSpec("rate_hz", "rate_hz", "Hz", 1.0),
              FieldSpec("usable_radius_mm", "usable_radius", "mm", 1e-3))


class PidFile(_Model):
    kp: float = Field(gt=0, description="a loop without a proportional term does nothing")
    ki: float = Field(ge=0)
    kd: float = Field(ge=0)
    derivative_filter_s: float = Field(ge=0, le=10)
    output_limit: float = Field(gt=0)
    deadband: float = Field(ge=0)


class ObjectFile(_Model):
    outer: PidFile
    inner: PidFile
    max_tilt_deg: float = Field(gt=0, le=MAX_TILT_LIMIT_DEG)
    hold_lost_s: float = Field(ge=0, le=MAX_LOST_S)
    lost_s: float = Field(gt=0, le=MAX_LOST_S)
    reached_tolerance_mm: float = Field(gt=0)
    reached_hold_s: float = Field(ge=0)
    settle_tolerance_mm: float = Field(gt=0)
    settle_hold_s: float = Field(ge=0)
    # optional: files written before these have none
    tilt_filter_s: float = Field(0.0, ge=0, le=1)
    friction_static_deg: float = Field(0.0, ge=0, le=MAX_TILT_LIMIT_DEG)
    friction_kinetic_deg: float = Field(0.0, ge=0, le=MAX_TILT_LIMIT_DEG)
    friction_speed_mm_s: float = Field(5.0, ge=0)
    friction_fade_mm_s: float = Field(5.0, gt=0)
    approach_speed_mm_s: float = Field(0.0, ge=0)
    plate_tilt_gain: float = Field(0.0, ge=0, le=2)
    tilt_fit_window_s: float = Field(3.0, gt=0, le=60)
    tilt_fit_lag_ms: float = Field(65.0, ge=0, le=500)

    @model_validator(mode="after")
    def _lost_after_hold(self) -> ObjectFile:
        if self.lost_s <= self.hold_lost_s:
            raise ValueError(f"lost_s ({self.lost_s}) must be above hold_lost_s "
                             f"({self.hold_lost_s}): the plate holds, then levels, then stops")
        return self


class ControlValues(_Model):
    """The values of control.toml (everything but ``[meta]``), in the file's units."""

    rate_hz: float = Field(gt=0, le=1000)
    usable_radius_mm: float = Field(gt=0, le=TRACKER_REACH_MM,
                                    description="the ball tracker reaches 140 mm")
    ball: ObjectFile
    puck: ObjectFile


class ControlFile(ControlValues):
    meta: Meta


def load_control_config(calibration_dir: Path) -> ControlConfig:
    """control.toml of ``calibration_dir`` in SI; ConfigError (exit 2, file:line) on a problem."""
    path = calibration_dir / CONTROL_FILE
    if calibration_dir.is_dir() and not path.exists():
        raise ConfigError(f"{path}: control calibration not found; run 'stewart init "
                          f"{calibration_dir}' to add the default control.toml (it keeps the "
                          "files already there), or copy one into the folder")
    return _to_si(load_toml_model(path, ControlFile, "control calibration"))


def _to_si(values: ControlValues) -> ControlConfig:
    def convert(model: _Model, specs: tuple[FieldSpec, ...]) -> dict[str, float]:
        return {s.attribute: getattr(model, s.key) * s.to_si for s in specs}

    def object_control(obj: ObjectFile, kind: ObjectKind) -> ObjectControl:
        loops = {loop: PidGains(**convert(getattr(obj, loop), specs))
                 for loop, specs in LOOP_FIELDS.items()}
        return ObjectControl(**loops, **convert(obj, OBJECT_FIELDS),
                             acceleration_per_slope=ACCELERATION_PER_SLOPE[kind])

    return ControlConfig(ball=object_control(values.ball, "ball"),
                         puck=object_control(values.puck, "puck"), **convert(values, TOP_FIELDS))


def file_values(config: ControlConfig) -> dict[str, float]:
    """Dotted path -> value in the file's unit, in the file's order (12 significant digits:
    the SI round trip must not turn a typed 0.8 into 0.8000000000000002)."""
    values: dict[str, float] = {}
    for path, spec, owner in _LEAVES:
        source: Any = config
        for name in owner:
            source = getattr(source, name)
        values[path] = float(f"{getattr(source, spec.attribute) / spec.to_si:.12g}")
    return values


def _leaves() -> list[tuple[str, FieldSpec, tuple[str, ...]]]:
    """(dotted path, spec, attributes from a ControlConfig to the value's owner) of every
    value, in the file's order."""
    leaves = [(s.key, s, ()) for s in TOP_FIELDS]
    for kind in OBJECTS:
        leaves += [(f"{kind}.{s.key}", s, (kind,)) for s in OBJECT_FIELDS]
        for loop, specs in LOOP_FIELDS.items():
            leaves += [(f"{kind}.{loop}.{s.key}", s, (kind, loop)) for s in specs]
    return leaves


_LEAVES = _leaves()
UNITS = {path: spec.unit for path, spec, _ in _LEAVES}  # dotted path -> unit in the file


def set_value(config: ControlConfig, path: str, value: float) -> ControlConfig:
    """``config`` with the value at dotted ``path`` (file units, e.g. ``ball.inner.kp``) set,
    validated like the file. ConfigError (exit 2) for an unknown path or a value the file
    would refuse; ``config`` itself is never changed."""
    values = file_values(config)
    if path not in values:
        raise ConfigError(f"{path}: no such gain or limit; the names are {valid_names()}")
    values[path] = value
    try:
        model = ControlValues.model_validate(_nested(values))
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        where = "" if field == path else f" ({field})"
        raise ConfigError(f"{path} = {value!r}{where}: {validation_problem(err)}") from None
    return _to_si(model)


def valid_names() -> str:
    """Every settable path, in a compact form for one line."""
    loops = "|".join(LOOP_FIELDS)
    pid = "|".join(s.key for s in LOOP_FIELDS["outer"])
    limits = "|".join(s.key for s in OBJECT_FIELDS)
    objects = "|".join(OBJECTS)
    return (f"{{{objects}}}.{{{loops}}}.{{{pid}}}, {{{objects}}}.{{{limits}}}, "
            + ", ".join(s.key for s in TOP_FIELDS))


def _nested(values: dict[str, float]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for path, value in values.items():
        *tables, key = path.split(".")
        node = tree
        for table in tables:
            node = node.setdefault(table, {})
        node[key] = value
    return tree


def changed(config: ControlConfig, reference: ControlConfig) -> dict[str, tuple[float, float]]:
    """Dotted path -> (reference value, config value) in file units, where they differ."""
    old, new = file_values(reference), file_values(config)
    return {path: (old[path], new[path]) for path in new if new[path] != old[path]}


def save_control_config(path: Path, config: ControlConfig, produced_by: str,
                        paths: Collection[str]) -> list[str]:
    """Write the values of ``config`` at ``paths`` that differ from the file into it, keeping
    its comments and layout, and stamp ``[meta]``; returns the paths written. Values the file
    already holds are left as they are written (``0`` stays ``0``, not ``0.0``); values not in
    ``paths`` are the file's, whatever ``config`` says (another process may have written
    them since ``config`` was read)."""
    on_disk = _to_si(load_toml_model(path, ControlFile, "control calibration"))
    updates = {p: v for p, v in changed(config, on_disk).items() if p in paths}
    update_toml(path, {tuple(p.split(".")): new for p, (_, new) in updates.items()}, produced_by)
    return list(updates)


@dataclass(frozen=True)
class GainRow:
    """One value for display: its dotted path, value and unit as in the file."""

    path: str
    value: float
    unit: str


def describe(config: ControlConfig) -> list[GainRow]:
    """Every value of ``config`` in file units and order, for tables and JSON."""
    return [GainRow(p, v, UNITS[p]) for p, v in file_values(config).items()]
