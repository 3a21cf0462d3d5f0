"""Trajectory files (``trajectories/*.toml``, documented in ``trajectories/README.md``).

Read into :class:`~stewart_cli.control.trajectory.Trajectory` values in SI units. Every problem
is one line ``file:line: field: problem``; a bad waypoint names its segment and its place in the
segment (1-based, as an operator counts), because a letter has 40 of them and "segments.2.
waypoints.17" points nowhere useful. The commands check reachability (:func:`check_reachable`)
before they open the platform, so a waypoint off the plate never moves anything.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, Field, ValidationError

from stewart_cli.config import (
    _TABLE,
    _Model,
    known_schema_version,
    line_of,
    load_toml_model,
    read_toml_text,
    reported_error,
    validation_problem,
)
from stewart_cli.control.trajectory import SCORED_FRACTION, Segment, Trajectory
from stewart_cli.errors import ConfigError, UnreachablePoseError
from stewart_cli.plausible import DWELL_MAX_S, DWELL_MIN_S

SCHEMA_VERSION = 1
UNITS_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
USABLE_RADIUS_SOURCE = "control.toml usable_radius_mm"


def _waypoint(value: Any) -> tuple[float, float]:
    """``[x, y]``: two numbers. Checked here rather than by a tuple type so the message says
    what a waypoint is, and a boolean (``true`` is not 1) or a string is refused."""
    if not (isinstance(value, list) and len(value) == 2
            and all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)):
        raise ValueError("must be [x, y]: two numbers")
    if not all(math.isfinite(c) for c in value):
        raise ValueError("must be [x, y]: two finite numbers")
    return float(value[0]), float(value[1])


Waypoint = Annotated[Any, AfterValidator(_waypoint)]


class SegmentFile(_Model):
    name: str = Field(min_length=1, description="what the segment is called, e.g. a letter")
    waypoints: list[Waypoint] = Field(min_length=1, description="[x, y] in the file's units")
    dwell_s: float | None = Field(default=None, ge=DWELL_MIN_S, le=DWELL_MAX_S,
                                  description="the file's dwell_s if unset")


class TrajectoryFile(_Model):
    schema_version: Annotated[int, known_schema_version(SCHEMA_VERSION)]
    name: str = Field(min_length=1)
    object: Literal["ball", "puck"]
    units: Literal["mm", "cm", "m"]
    frame: Literal["plate"]
    dwell_s: float = Field(ge=DWELL_MIN_S, le=DWELL_MAX_S,
                           description="s at each waypoint before the next")
    segments: list[SegmentFile] = Field(min_length=1)

    def trajectory(self, source: Path | None) -> Trajectory:
        scale = UNITS_TO_M[self.units]
        segments = tuple(Segment(s.name, np.asarray(s.waypoints, dtype=float) * scale,
                                 s.dwell_s if s.dwell_s is not None else self.dwell_s, index)
                         for index, s in enumerate(self.segments))
        return Trajectory(self.name, self.object, segments, source, self.units)


def load_trajectory(path: Path) -> Trajectory:
    """Read and validate a trajectory file; ConfigError (exit 2) with one line on any problem."""
    model = load_toml_model(path, TrajectoryFile, "trajectory file",
                            missing="check the path; trajectories/ holds the shipped ones",
                            describe=_describe)
    return model.trajectory(path)


def select_segments(trajectory: Trajectory, names: list[str]) -> Trajectory:
    """The segments called one of ``names``, in file order (a name may repeat in the file:
    HELLO WORLD has three L). No names: all of them. A name the file lacks is a ConfigError
    naming the file and the names it has."""
    if not names:
        return trajectory
    available = list(dict.fromkeys(s.name for s in trajectory.segments))
    for name in names:
        if name not in available:
            raise ConfigError(f"{_where(trajectory)}: no segment named {name!r}; it has "
                              f"{', '.join(available)}")
    kept = tuple(s for s in trajectory.segments if s.name in names)
    return replace(trajectory, segments=kept)


def check_reachable(trajectory: Trajectory, usable_radius_m: float) -> None:
    """UnreachablePoseError (exit 3) for the first waypoint farther than ``usable_radius_m``
    from the plate centre; called before the platform is opened, so nothing has moved."""
    for position, segment in enumerate(trajectory.segments):
        radii = np.linalg.norm(segment.waypoints, axis=1)
        beyond = np.flatnonzero(radii > usable_radius_m)
        if not len(beyond):
            continue
        w_index = int(beyond[0])
        x, y = segment.waypoints[w_index] * 1000.0
        s_index = _in_file(segment, position)
        line = _waypoint_line(trajectory.source, s_index, w_index)
        raise UnreachablePoseError(
            f"{_where(trajectory, line)}: segment {s_index + 1} ({segment.name!r}) waypoint "
            f"{w_index + 1} at ({x:.1f}, {y:.1f}) mm is {radii[w_index] * 1000.0:.1f} mm from "
            f"the plate centre, beyond the usable radius of {usable_radius_m * 1000.0:.1f} mm "
            f"({USABLE_RADIUS_SOURCE}); nothing moved{_units_hint(trajectory, usable_radius_m)}")


def _units_hint(trajectory: Trajectory, usable_radius_m: float) -> str:
    """`` (units = "m": ...)`` when every waypoint would be on the plate in a smaller unit: the
    numbers were most likely written in that one (mm under ``units = "m"``)."""
    if trajectory.units not in UNITS_TO_M:
        return ""
    farthest = max(float(np.linalg.norm(s.waypoints, axis=1).max()) for s in trajectory.segments)
    scale = UNITS_TO_M[trajectory.units]
    for unit, smaller in sorted(UNITS_TO_M.items(), key=lambda item: -item[1]):
        if smaller < scale and farthest * smaller / scale <= usable_radius_m:
            return (f" (units = {trajectory.units!r}: if the numbers are in {unit}, write "
                    f"units = {unit!r})")
    return ""


TRACEABLE_SPAN_M = 2e-3  # a segment smaller than this is within the ball tracker's noise


def scale_warnings(trajectory: Trajectory) -> list[str]:
    """A segment of several waypoints all within a couple of millimetres: nothing the object
    can trace (the camera resolves about a millimetre), most likely numbers written in a larger
    unit than ``units`` says (metres under ``units = "mm"``). Warned, not refused: it is a
    trajectory, only not the one meant."""
    larger = [u for u, scale in UNITS_TO_M.items()
              if trajectory.units in UNITS_TO_M and scale > UNITS_TO_M[trajectory.units]]
    hint = (f"; if the numbers are in {larger[-1]}, write units = {larger[-1]!r}"
            if larger else "")
    warnings = []
    for position, segment in enumerate(trajectory.segments):
        points = segment.waypoints
        span = float(np.ptp(points, axis=0).max()) if len(points) > 1 else math.inf
        if span < TRACEABLE_SPAN_M:
            line = _waypoint_line(trajectory.source, _in_file(segment, position))
            warnings.append(
                f"{_where(trajectory, line)}: segment "
                f"{segment.name!r}: its {len(points)} waypoints lie within {span * 1e3:.2f} mm, "
                f"less than the object can be placed (units = {trajectory.units!r}){hint}")
    return warnings


# Of the time before a waypoint's scored last quarter, the share a step's travel at the object's
# top speed may take: the object needs about as long again to slow, stop and settle (the puck's
# stick-slip, the loop's approach). On the twin the puck's steps at 60 mm/s scored well up to a
# travel of a third of the dwell and badly from 0.375 of it (docs/NOTES.md, "Long steps in a
# trajectory"): the share is between (0.44-0.5).
TRAVEL_SHARE = 0.46


def step_warnings(trajectory: Trajectory, object_name: str, top_speed_m_s: float) -> list[str]:
    """Per segment, its first step between waypoints too long for the dwell: at the object's
    top speed (the outer loop's output limit) the object arrives too late to have settled when
    the scored last quarter begins, and the MSE counts the approach. Warned, not refused: a
    trajectory may mean it, and `--advance reached` or a longer ``dwell_s`` makes room."""
    warnings = []
    reach_per_s = TRAVEL_SHARE * (1.0 - SCORED_FRACTION) * top_speed_m_s  # m a step may be per s
    for position, segment in enumerate(trajectory.segments):
        steps = np.linalg.norm(np.diff(segment.waypoints, axis=0), axis=1)
        allowed = reach_per_s * segment.dwell_s
        long = np.flatnonzero(steps > allowed)
        if not len(long):
            continue
        k = int(long[0]) + 1  # the waypoint the first long step goes to
        s_index = _in_file(segment, position)
        line = _waypoint_line(trajectory.source, s_index, k)
        dwell = math.ceil(steps.max() / reach_per_s)
        more = f" (and {len(long) - 1} more)" if len(long) > 1 else ""
        warnings.append(
            f"{_where(trajectory, line)}: segment {s_index + 1} ({segment.name!r}) waypoint "
            f"{k + 1} is {steps[k - 1] * 1e3:.0f} mm from the one before{more}: at the "
            f"{object_name}'s top speed of {top_speed_m_s * 1e3:.0f} mm/s (control.toml "
            f"{object_name}.outer.output_limit) it has not settled when the scored last "
            f"{SCORED_FRACTION:.0%} of the {segment.dwell_s:g} s dwell begins, and the MSE counts "
            f"its approach; put waypoints between, or give the segment dwell_s = {dwell} or more")
    return warnings


@dataclass(frozen=True)
class SegmentSummary:
    """What an operator checks before tracing a segment."""

    name: str
    waypoints: int
    dwell_s: float
    max_radius: float  # m, farthest waypoint from the plate centre
    duration_s: float  # one trial with --advance time: every waypoint held for its dwell


def summarize(trajectory: Trajectory) -> list[SegmentSummary]:
    return [SegmentSummary(s.name, len(s.waypoints), s.dwell_s,
                           float(np.linalg.norm(s.waypoints, axis=1).max()),
                           len(s.waypoints) * s.dwell_s) for s in trajectory.segments]


def _where(trajectory: Trajectory, line: int | None = None) -> str:
    source = str(trajectory.source) if trajectory.source else f"trajectory {trajectory.name!r}"
    return f"{source}:{line}" if line else source


def _in_file(segment: Segment, position: int) -> int:
    """The segment's index among the file's (its position in the trajectory if it has none)."""
    return position if segment.file_index is None else segment.file_index


def _waypoint_line(source: Path | None, segment: int, waypoint: int | None = None
                   ) -> int | None:
    """The line of a segment's header, or of one of its waypoints (None: no file to read)."""
    try:
        text = read_toml_text(source) if source else ""
    except (OSError, UnicodeDecodeError):
        return None  # the message still names segment and waypoint
    if waypoint is None:
        return segment_line(text, segment) if text else None
    return segment_line(text, segment, "waypoints", waypoint)


def _describe(exc: ValidationError, path: Path, text: str) -> str:
    err = reported_error(exc)
    loc = tuple(err["loc"])
    if len(loc) >= 2 and loc[0] == "segments" and isinstance(loc[1], int):
        index, rest = loc[1], loc[2:]
        key = str(rest[0]) if rest else None
        item = rest[1] if len(rest) > 1 and isinstance(rest[1], int) else None
        line = segment_line(text, index, key, item) or line_of(text, loc)
        field = f"segment {index + 1}{_segment_name(text, index)}"
        if key == "waypoints" and item is not None:
            field += f" waypoint {item + 1}"
        elif rest:
            field += " " + ".".join(str(p) for p in rest)
        if (err["type"] == "extra_forbidden" and len(rest) == 1
                and key in TrajectoryFile.model_fields):
            where = f"{path}:{line}" if line else str(path)
            return (f"{where}: {field}: a top-level field, not a segment's: move it above the "
                    "first [[segments]] (every key below a [[segments]] header belongs to that "
                    "segment)")
    else:
        line = line_of(text, loc)
        field = ".".join(str(p) for p in loc)
    where = f"{path}:{line}" if line else str(path)
    return f"{where}: {field + ': ' if field else ''}{validation_problem(err)}{_fix(err, loc)}"


_SEGMENT_TABLE = "[[segments]] table with its name and waypoints (trajectories/README.md)"


def _fix(err: Any, loc: tuple[Any, ...]) -> str:
    """What to write: a missing field or an empty value is a line to add, not only a name."""
    if err["type"] == "too_short" and loc == ("segments",):
        return f"; write a {_SEGMENT_TABLE} in its place"
    if err["type"] == "too_short" and loc[2:] == ("waypoints",):
        return ("; give it at least one [x, y] in the file's units, or delete the segment "
                "(its [[segments]] header, name and waypoints)")
    if err["type"] == "string_too_short" and loc[-1] == "name":
        called = ("what --segment NAME selects" if len(loc) > 1
                  else "what the recording calls the trajectory")
        return f"; give it a name ({called})"
    if err["type"] != "missing":
        return ""
    if loc == ("segments",):
        return f"; add a {_SEGMENT_TABLE}"
    if len(loc) == 1:
        return "; add it above the first [[segments]] (the fields: trajectories/README.md)"
    return "; add it below this segment's [[segments]] header"


def _segment_name(text: str, index: int) -> str:
    """`` ('H')`` when the failing segment has a readable name (the text parsed already)."""
    segments = tomllib.loads(text).get("segments")
    segment = segments[index] if isinstance(segments, list) else None
    name = segment.get("name") if isinstance(segment, dict) else None
    return f" ({name!r})" if isinstance(name, str) and name else ""


_SEGMENT_HEADER = re.compile(r"^\s*\[\[\s*segments\s*\]\]")


def segment_line(text: str, index: int, key: str | None = None,
                 item: int | None = None) -> int | None:
    """Line (1-based) of the ``index``-th ``[[segments]]`` table (0-based), of its ``key``, and
    of that key's ``item``-th array element (a waypoint may sit on any line of the array)."""
    lines = text.splitlines()
    headers = [n for n, raw in enumerate(lines) if _SEGMENT_HEADER.match(raw)]
    if index >= len(headers):
        return None
    start = headers[index]
    if key is None:
        return start + 1
    depth = 0  # inside a multi-line array, whose "[0.0, 1.0]," lines are not table headers
    for number in range(start + 1, len(lines)):
        code = lines[number].split("#", 1)[0]
        if depth == 0 and _TABLE.match(code):
            break  # the next table: the key is not in this segment
        if depth == 0 and re.match(rf'^\s*"?{re.escape(key)}"?\s*=', code):
            found = _item_line(lines, number, item) if item is not None else None
            return (found or number) + 1
        depth = max(depth + _bracket_balance(code), 0)
    return start + 1


def _bracket_balance(code: str) -> int:
    """Opened minus closed brackets on a line (comment removed), outside strings."""
    balance, quote = 0, None
    for char in code:
        if quote:
            quote = None if char == quote else quote
        elif char in "\"'":
            quote = char
        elif char in "[{":
            balance += 1
        elif char in "]}":
            balance -= 1
    return balance


def _item_line(lines: list[str], first: int, item: int) -> int | None:
    """0-based line where element ``item`` of the array value starting on line ``first``
    begins: counts the elements at the array's top level, skipping strings and comments."""
    depth, expecting, count = 0, False, -1
    for number in range(first, len(lines)):
        text = lines[number] if number > first else lines[number].split("=", 1)[1]
        in_string = False
        for char in text:
            if in_string:
                in_string = char != '"'
                continue
            if char == "#":
                break
            if depth == 1 and expecting and char not in " \t,]":
                count, expecting = count + 1, False
                if count == item:
                    return number
            if char == '"':
                in_string = True
            elif char == "[":
                depth += 1
                expecting = expecting or depth == 1
            elif char == "]":
                depth -= 1
                if depth == 0:
                    return None
            elif char == "," and depth == 1:
                expecting = True
    return None
