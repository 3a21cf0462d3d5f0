"""Calibration files: pydantic models, loading with file:line:field errors, in-place updates.

Files are TOML in millimetres and degrees (the units people write); the models expose SI
properties for the code. Every loader goes through :func:`load_toml_model`, so a malformed file,
a missing one, or a value out of range all give the same one-line message naming the file, the
line and the field, and what is allowed. Updates (calibration commands) go through
:func:`update_toml`, which keeps the operator's comments and stamps the date and the producer.
"""

from __future__ import annotations

import datetime as dt
import difflib
import json
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
import tomlkit
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from stewart_cli.atomic import write_atomically
from stewart_cli.dynamixel.control_table import BAUD_RATES, POSITION_MODE, TICKS_PER_REV
from stewart_cli.errors import ConfigError, refuse_directory
from stewart_cli.geometry import Pose
from stewart_cli.plausible import ANGLE_LIMIT_DEG, JOINT_LIMIT_DEG, POSITION_LIMIT_MM
from stewart_cli.wording import pass_global, plural

PLATFORM_FILE = "platform.toml"
DEFAULT_CALIBRATION_DIR = Path("calibration")

CURRENT_POSITION_MODE = 5  # like position mode, within one turn of the encoder

Six = Annotated[list[float], Field(min_length=6, max_length=6)]
SixInts = Annotated[list[int], Field(min_length=6, max_length=6)]


class _Model(BaseModel):
    """Base of every calibration file's sections (platform, camera, twin).

    Strict: a value must already have its field's type (``ids = [true]`` is not id 1, and
    ``"1.5"`` is not a number), and no float may be NaN or infinite: a NaN limit would make
    every comparison against it false and silently disable it.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def schema_version_problem(version: int, current: int) -> str | None:
    """What is wrong with a file's ``schema_version`` for a reader of ``current`` (None: it
    reads). A newer file says so and to upgrade, rather than only which number is allowed: the
    operator's stewart-cli is old, the file is fine."""
    if version > current:
        return (f"this file was written for a newer stewart-cli (this one reads schema_version "
                f"{current}); upgrade stewart-cli")
    if version != current:
        return f"must be {current}"
    return None


def known_schema_version(current: int) -> AfterValidator:
    """The validator of a TOML file's ``schema_version`` field, for
    ``Annotated[int, known_schema_version(N)]`` (the message is :func:`schema_version_problem`)."""
    def check(version: int) -> int:
        if problem := schema_version_problem(version, current):
            raise ValueError(problem)
        return version

    return AfterValidator(check)


class Meta(_Model):
    created: str = Field(description="date the file was written (ISO 8601)")
    produced_by: str = Field(description="what wrote the file")
    notes: str = ""
    history: list[str] = Field(
        default_factory=list,
        description="earlier writes, oldest first, as 'created: produced_by': a partial update "
        "(one fit, the changed gains) keeps the provenance of the values it did not touch")


@dataclass(frozen=True)
class Anchors:
    """Where the struts meet the plates: what every model of the platform, rigid or soft, shares."""

    base: np.ndarray  # (6, 3) m, strut bottoms in the base frame L
    plate: np.ndarray  # (6, 3) m, strut tops in the plate frame U

    def strut_vectors(self, pose: Pose) -> np.ndarray:
        """(6, 3) m, from each base anchor to its plate anchor with the plate at ``pose``."""
        return pose.translation + self.plate @ pose.rotation_matrix().T - self.base


# An anchor circle's radius: under 10 mm it is one written in metres (0.0875) or centimetres
# (8.75), which the rigid model would take, home reachable, and drive the platform by.
AnchorRadius = Annotated[float, Field(ge=10.0, le=POSITION_LIMIT_MM)]


class GeometryConfig(_Model):
    base_radius_mm: AnchorRadius = Field(description="radius of the bottom anchor circle")
    plate_radius_mm: AnchorRadius = Field(description="radius of the top anchor circle")
    anchor_offset_deg: float = Field(gt=0, lt=60, description="anchor angle from its corner")
    plate_rotation_deg: float = Field(ge=0, le=120, description="top corners vs bottom corners")
    base_first_corner_deg: float = 0.0

    def anchors(self) -> Anchors:
        """The anchor points of the paper's geometry, with two errors of its text fixed: the strut
        tops lie on the *upper* radius R_u (the paper reuses R_l), and the anchor offset's sign
        alternates between the two struts of a pair."""
        rb = self.base_radius_mm / 1000.0
        rp = self.plate_radius_mm / 1000.0
        offset = math.radians(self.anchor_offset_deg)
        plate_rotation = math.radians(self.plate_rotation_deg)
        corner = math.radians(self.base_first_corner_deg) + 2.0 * math.pi / 3.0 * (
            np.arange(6) // 2)
        sign = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0])  # alternates within a pair
        base_angles = corner + sign * offset
        plate_angles = corner + sign * (plate_rotation - offset)
        zeros = np.zeros(6)
        return Anchors(np.c_[rb * np.cos(base_angles), rb * np.sin(base_angles), zeros],
                       np.c_[rp * np.cos(plate_angles), rp * np.sin(plate_angles), zeros])


Millimetres = Annotated[float, Field(ge=-POSITION_LIMIT_MM, le=POSITION_LIMIT_MM)]
Degrees = Annotated[float, Field(ge=-ANGLE_LIMIT_DEG, le=ANGLE_LIMIT_DEG)]


class HomeConfig(_Model):
    x_mm: Millimetres = 0.0
    y_mm: Millimetres = 0.0
    z_mm: float = Field(gt=0, le=POSITION_LIMIT_MM)
    roll_deg: Degrees = 0.0
    pitch_deg: Degrees = 0.0
    yaw_deg: Degrees = 0.0

    def pose(self) -> Pose:
        return Pose.from_mm_deg(**self.model_dump())


class StrutConfig(_Model):
    """Strut length (anchor to anchor) = length_at_zero_mm + mm_per_deg * joint angle."""

    length_at_zero_mm: Six
    mm_per_deg: Six

    @model_validator(mode="after")
    def _positive(self) -> StrutConfig:
        for i, (l0, k) in enumerate(zip(self.length_at_zero_mm, self.mm_per_deg, strict=True)):
            if l0 <= 0:
                raise ValueError(f"length_at_zero_mm[{i}] must be > 0 (got {l0})")
            if k <= 0:
                raise ValueError(f"mm_per_deg[{i}] must be > 0 (got {k}): lengths must grow")
        return self


class ServoConfig(_Model):
    ids: SixInts
    directions: SixInts
    zero_offset_ticks: SixInts
    port: str = Field(default="/dev/ttyUSB0", min_length=1)
    baud_rate: int = Field(default=4_000_000, description="bps: one of the XM430's rates")
    latency_timer_ms: int = Field(default=1, ge=1, le=16)
    model_number: int = Field(default=1020, description="expected model (XM430-W350 is 1020)")
    operating_mode: Literal[3, 4, 5] = Field(
        default=3, description="3 position, 4 extended position, 5 current-based position")
    profile_velocity_deg_s: float = Field(
        default=0.0, ge=0, le=1500, description="servo-side speed profile; 0 = none (the "
        "software trajectory limits speed)")
    profile_acceleration_deg_s2: float = Field(
        default=0.0, ge=0, le=700_000, description="servo-side acceleration profile; 0 = none")
    retries: int = Field(default=2, ge=0, le=10,
                         description="bus retries after a lost or corrupt reply, then a fault")
    on_fault: Literal["hold", "torque_off"] = Field(
        default="hold", description="after a bus fault or servo error: hold the present "
        "position, or drop torque")

    @field_validator("baud_rate")
    @classmethod
    def _xm430_rate(cls, rate: int) -> int:
        if rate not in BAUD_RATES.values():
            raise ValueError("must be one of the XM430's rates: "
                             + ", ".join(str(r) for r in BAUD_RATES.values()))
        return rate

    @model_validator(mode="after")
    def _check(self) -> ServoConfig:
        if len(set(self.ids)) != 6 or not all(0 <= i <= 252 for i in self.ids):
            raise ValueError(f"ids must be six distinct ids in 0..252 (got {self.ids})")
        if any(d not in (-1, 1) for d in self.directions):
            raise ValueError(f"directions must each be 1 or -1 (got {self.directions})")
        if self.operating_mode in (POSITION_MODE, CURRENT_POSITION_MODE) and not all(
                0 <= t < TICKS_PER_REV for t in self.zero_offset_ticks):
            raise ValueError(f"zero_offset_ticks must each be in 0..{TICKS_PER_REV - 1} in "
                             f"operating mode {self.operating_mode} (got {self.zero_offset_ticks})")
        return self


# A joint limit beyond the XM430's +-256 turns is no limit: no servo can reach it, and in
# extended position mode (where the servo enforces none) nothing else would stop a goal there.
JointLimit = Annotated[float, Field(ge=-JOINT_LIMIT_DEG, le=JOINT_LIMIT_DEG)]


class LimitsConfig(_Model):
    joint_min_deg: JointLimit = 0.0
    joint_max_deg: JointLimit = 270.0
    max_speed_deg_s: float = Field(default=240.0, ge=1, le=276,
                                   description="the XM430-W350's no-load speed is 276 deg/s")
    goal_tolerance_deg: float = Field(
        default=2.0, gt=0, le=45,
        description="a move whose servos end farther than this from their goals failed "
        "(stall, overload, torque dropped by an e-stop)")
    min_jacobian_ratio: float = Field(
        default=0.05, gt=0, lt=1,
        description="refuse poses whose strut-Jacobian Hadamard ratio falls below this "
        "fraction of its value at home (a singularity has 0)",
    )

    @model_validator(mode="after")
    def _ordered(self) -> LimitsConfig:
        if self.joint_min_deg >= self.joint_max_deg:
            raise ValueError(
                f"joint_min_deg ({self.joint_min_deg}) must be below joint_max_deg "
                f"({self.joint_max_deg})"
            )
        return self


class PlatformConfig(_Model):
    """``calibration/platform.toml``."""

    schema_version: Annotated[int, known_schema_version(1)] = 1
    backend: Literal["sim", "hardware"] = "sim"
    meta: Meta
    geometry: GeometryConfig
    home: HomeConfig
    struts: StrutConfig
    servos: ServoConfig
    limits: LimitsConfig = LimitsConfig()

    @property
    def joint_min(self) -> float:
        return math.radians(self.limits.joint_min_deg)

    @property
    def joint_max(self) -> float:
        return math.radians(self.limits.joint_max_deg)

    @property
    def max_speed(self) -> float:
        return math.radians(self.limits.max_speed_deg_s)

    @property
    def goal_tolerance(self) -> float:
        return math.radians(self.limits.goal_tolerance_deg)

    @property
    def length_at_zero(self) -> np.ndarray:
        return np.asarray(self.struts.length_at_zero_mm) / 1000.0

    @property
    def length_per_rad(self) -> np.ndarray:
        """Metres of strut length per radian of joint angle."""
        return np.asarray(self.struts.mm_per_deg) / 1000.0 * (180.0 / math.pi)

    def home_joints(self) -> np.ndarray:
        """Joint angles (rad) of the home pose through the calibrated length map: where the
        servos stand at rest, by the calibration's own definition."""
        lengths = np.linalg.norm(self.geometry.anchors().strut_vectors(self.home.pose()), axis=1)
        return (lengths - self.length_at_zero) / self.length_per_rad


M = TypeVar("M", bound=BaseModel)


Describe = Callable[[ValidationError, Path, str], str]


def load_toml_model(path: Path, model: type[M], what: str = "file",
                    missing: str | None = None, describe: Describe | None = None) -> M:
    """Read and validate one TOML file; every failure is a one-line :class:`ConfigError`.

    ``missing`` is the hint when the file does not exist (default: create it, or another
    calibration folder); ``describe`` turns a validation
    error into the one line (default :func:`describe_validation_error`), for files whose
    layout needs its own locator (arrays of tables)."""
    text, data = read_toml_file(path, what, missing)
    missing = missing or _missing_hint()
    if not data:
        try:
            return model.model_validate(data)  # a file whose every field has a default
        except ValidationError:
            comments = " (only comments)" if text.strip() else ""
            raise ConfigError(f"{path}: the file is empty{comments}, not a {what} "
                              f"({missing})") from None
    return validate_model(data, model, path, text, describe)


def _missing_hint() -> str:
    """What to do about a calibration file that is not there (worded when it is found
    missing: in the shell the calibration folder is the one it was started with)."""
    return f"create it or {pass_global('--calibration', 'DIR')}"


def read_toml_file(path: Path, what: str = "file",
                   missing: str | None = None) -> tuple[str, dict[str, Any]]:
    """A TOML file's text and what it parses to; every failure to read or parse it (a folder,
    not UTF-8, missing, unreadable, bad syntax) is a one-line :class:`ConfigError` naming it."""
    refuse_directory(path, f"a {what} (a .toml file)")
    try:
        text = read_toml_text(path)
    except UnicodeDecodeError as exc:
        raise ConfigError(not_utf8(path, exc, what)) from None
    except FileNotFoundError:
        folder = path.parent
        if what.endswith("calibration") and not folder.is_dir():
            init = "stewart init" + ("" if folder == DEFAULT_CALIBRATION_DIR else f" {folder}")
            raise ConfigError(f"{folder}: no calibration folder; run '{init}' to write the "
                              f"defaults, or {pass_global('--calibration', 'DIR')}") from None
        raise ConfigError(f"{path}: {what} not found ({missing or _missing_hint()})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror}") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(toml_syntax_error(path, text, exc)) from None


def not_utf8(path: Path, exc: UnicodeDecodeError, what: str, form: str = "a .toml file",
             why: str = " (TOML files are UTF-8)") -> str:
    """Where a text file (``what``, written as ``form``) stops being UTF-8, as a line and
    column like a syntax error's: a byte offset ("byte 412") is nothing an editor can go to.
    A NUL byte means binary data (an image, an archive), not text in another encoding."""
    data, offset = exc.object, exc.start  # both without a byte-order mark, as the text is
    if b"\0" in data:
        return f"{path}: not a text file: binary data (a NUL byte); give a {what} ({form})"
    start = data.rfind(b"\n", 0, offset) + 1
    line = data.count(b"\n", 0, offset) + 1
    column = len(data[start:offset].decode("utf-8", errors="replace")) + 1
    return (f"{path}:{line}: not UTF-8 text: byte 0x{data[offset]:02x} at column {column}; "
            f"save the file as UTF-8{why} or retype that character")


_TOML_AT = re.compile(r"\s*\((?:at line (\d+), column (\d+)|at end of document)\)$")
_CLOSE_WITH = {"Unclosed array": ("']'", "','"), "Unclosed inline table": ("'}'", "','"),
               "Unterminated string": ("its quotes", None)}


def toml_syntax_error(path: Path, text: str, exc: tomllib.TOMLDecodeError) -> str:
    """``file:line: not valid TOML: problem; what to do``, the line where the operator's edit
    went wrong: tomllib's position, except where tomllib gave up only at the end of the file or
    at the start of the next statement (a value never closed): then the line of the statement
    it could not finish."""
    message = str(exc)
    at = _TOML_AT.search(message)
    problem = message[:at.start()] if at else message
    line = int(at.group(1)) if at and at.group(1) else None
    column = int(at.group(2)) if at and at.group(2) else None
    close = next((hint for start, hint in _CLOSE_WITH.items() if problem.startswith(start)),
                 None)
    at_end = bool(at) and line is None
    if at and (at_end or (close and column == 1)):
        line, column = _statement_line(text, line), None
    if problem.startswith("Cannot overwrite a value"):
        fix = ("this key is already set in its table: keep one (a key below a [table] or "
               "[[table]] header belongs to that table)")
    elif at_end and not close:
        fix = "the file ends before this statement does (a ']', '}' or quote missing?)"
    elif close and column is None:
        fix = f"close it with {close[0]}"
    elif close and close[1]:
        fix = f"at column {column}: separate its items with {close[1]} or close it with {close[0]}"
    else:
        fix = "fix the syntax" + (f" at column {column}" if column else " on that line")
    return f"{path}:{line}: not valid TOML: {problem}; {fix}" if line else \
        f"{path}: not valid TOML: {problem}; {fix}"


def _statement_line(text: str, before: int | None) -> int | None:
    """1-based line of the statement tomllib could not finish: the first line with content
    after the longest run of lines (ending before line ``before``) that is valid TOML."""
    lines = text.splitlines()
    end = len(lines) if before is None else min(before - 1, len(lines))
    for kept in range(end, -1, -1):
        try:
            tomllib.loads("\n".join(lines[:kept]))
        except tomllib.TOMLDecodeError:
            continue
        rest = (n for n in range(kept, len(lines))
                if lines[n].split("#", 1)[0].strip())
        return next(rest, kept) + 1
    return None


def read_toml_text(path: Path) -> str:
    """A TOML file's text. A leading byte-order mark (what some Windows editors write) is
    dropped: TOML forbids it, but the operator meant the text after it."""
    return path.read_text(encoding="utf-8-sig")


def validate_model(data: dict[str, Any], model: type[M], path: Path, text: str,
                   describe: Describe | None = None) -> M:
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError((describe or describe_validation_error)(exc, path, text)) from None


def validate_json_meta(raw: bytes, model: type[M], path: Path, what: str, schema_version: int,
                       not_json: str) -> M:
    """A file's JSON metadata document (a dataset's, a model's) as ``model``: one-line errors
    naming the file for text that is not JSON (``not_json`` says what), another ``what``
    schema version, or the first field that does not validate."""
    try:
        data = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        raise ConfigError(f"{path}: {not_json}") from None
    version = data.get("schema_version", schema_version) if isinstance(data, dict) else None
    if version is not None and version != schema_version:
        problem = (schema_version_problem(version, schema_version)
                   if isinstance(version, int) and not isinstance(version, bool)
                   else f"must be {schema_version}")
        raise ConfigError(f"{path}: {what} schema_version {version!r}: {problem}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "(top level)"
        raise ConfigError(f"{path}: metadata {where}: {err['msg']}") from None


def describe_validation_error(exc: ValidationError, path: Path, text: str) -> str:
    """The reported validation error as ``file:line: field: problem (got value)``."""
    err = reported_error(exc)
    loc = tuple(err["loc"])
    field = ".".join(str(p) for p in loc)
    line = line_of(text, loc)
    where = f"{path}:{line}" if line else str(path)
    return f"{where}: {field + ': ' if field else ''}{validation_problem(err)}"


def reported_error(exc: ValidationError) -> Any:
    """The one error of ``exc`` the operator sees: the first, unless a key of the same table is
    unknown. A misspelt required key (``nme`` for ``name``) gives both "missing" and "unknown",
    and the unknown key is what the operator typed and must fix; it then carries
    ``did_you_mean``, the closest missing key of its table, for :func:`validation_problem`."""
    errors = exc.errors()
    first = errors[0]
    table = tuple(first["loc"][:-1])
    unknown = [e for e in errors if e["type"] == "extra_forbidden"
               and tuple(e["loc"][:-1]) == table]
    if first["type"] != "missing" or not unknown:
        return first
    missing = [str(e["loc"][-1]) for e in errors
               if e["type"] == "missing" and tuple(e["loc"][:-1]) == table]
    for err in unknown:
        close = difflib.get_close_matches(str(err["loc"][-1]), missing, n=1)
        if close:
            return {**err, "did_you_mean": close[0]}
    return unknown[0]


def validation_problem(err: Any) -> str:
    """What is wrong in one pydantic error (``ValidationError.errors()`` item), with the value
    given when it is short enough to read: the part after ``field:`` of a one-line error."""
    message = err["msg"].removeprefix("Value error, ")
    if err["type"] == "missing":
        message = "required field is missing"
    elif err["type"] in _LENGTH:
        message = _length_problem(err["type"], err.get("ctx", {}))
    elif err["type"] == "extra_forbidden":
        hint = (f"did you mean {err['did_you_mean']!r}?" if err.get("did_you_mean")
                else "check the spelling")
        message = f"unknown field ({hint})"
    got = err.get("input")
    empty = isinstance(got, str | list) and not got  # "is empty" says it already
    shown = err["type"] not in ("missing", "model_type") and _short(got) and not empty
    return message + (f" (got {got!r})" if shown else "")


_LENGTH = ("too_short", "too_long", "string_too_short")


def _length_problem(kind: str, ctx: dict[str, Any]) -> str:
    """A list or string of the wrong length in the operator's words; pydantic's ("List should
    have at least 1 item after validation, not 0") speaks of its own validation."""
    least = ctx.get("min_length", 1)
    if kind == "string_too_short":
        return "is empty" if least == 1 else f"must be at least {least} characters"
    count = ctx.get("actual_length")
    if kind == "too_short":
        needs = f"needs at least {plural(least, 'item')}"
        if count == 0:
            return "is empty" if least == 1 else f"is empty: {needs}"
        return f"has {plural(count, 'item')}: {needs}"
    return f"has {plural(count, 'item')}: at most {plural(ctx.get('max_length'), 'item')}"


def _short(value: Any) -> bool:
    return not isinstance(value, dict) and len(repr(value)) <= 60


_TABLE = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+")


def line_of(text: str, loc: tuple[Any, ...]) -> int | None:
    """Best-effort line number of a validation location in a TOML text (1-based).

    Finds the table whose dotted name is the longest matching prefix of ``loc`` and then the key
    inside it; falls back to the table header, so a missing key still points at its table.
    """
    keys = [str(p) for p in loc if not isinstance(p, int)]
    table: list[str] = []
    header_line: int | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0]
        if match := _TABLE.match(line):
            table = [part.strip().strip('"') for part in match.group(1).split(".")]
            if keys[: len(table)] == table:
                header_line = number
            continue
        if len(keys) > len(table) and keys[: len(table)] == table:
            key = keys[len(table)]
            if re.match(rf"^\s*\"?{re.escape(key)}\"?\s*=", line):
                return number
    return header_line


def load_platform_config(calibration_dir: Path) -> PlatformConfig:
    return load_toml_model(calibration_dir / PLATFORM_FILE, PlatformConfig, "platform calibration")


def config_toml(model: BaseModel) -> str:
    """A loaded file's model as TOML text, in the file's units and layout (``config show``)."""
    return tomlkit.dumps(model.model_dump(exclude_none=True))


META_HISTORY = 20  # stamps kept in [meta] history: enough to trace a file, never a log


def update_toml(path: Path, updates: dict[tuple[str, ...], Any], produced_by: str) -> None:
    """Set values in a TOML file in place, keeping comments, and stamp ``[meta]``.

    ``updates`` maps a key path such as ``("servos", "zero_offset_ticks")`` to its new value.
    The stamp it replaces moves to ``[meta] history``, because the values not updated still
    come from that earlier write. The file is read afresh, since it may have been edited since
    it was loaded (in `stewart shell`); one that no longer reads as TOML, or cannot be written
    (a read-only folder, a full disk), is a one-line :class:`ConfigError` and stays as it was.
    The file is written to a temporary sibling, flushed to disk and renamed, so an interrupted
    write or a power cut never leaves a half-written calibration behind. A symlink is followed:
    the file it points to is rewritten, not replaced by a copy that the link's other users never
    see.
    """
    text, _ = read_toml_file(path, missing="nothing was written")
    document = tomlkit.parse(text)
    meta = document.get("meta", {})
    history = [str(h) for h in meta.get("history", [])]
    if "produced_by" in meta:
        history.append(f"{meta.get('created', '?')}: {meta['produced_by']}")
    for keys, value in {**updates, ("meta", "created"): today(),
                        ("meta", "produced_by"): produced_by,
                        ("meta", "history"): history[-META_HISTORY:]}.items():
        table: Any = document
        for key in keys[:-1]:
            if key not in table:
                table[key] = tomlkit.table()
            table = table[key]
        table[keys[-1]] = value
    try:
        write_atomically(path, tomlkit.dumps(document).encode("utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write it ({exc.strerror or exc}); the file is as it "
                          "was") from None


def today() -> str:
    return dt.date.today().isoformat()
