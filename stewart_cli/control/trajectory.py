"""A trajectory: named segments of waypoints in the top plate's frame, in SI units.

Files (``trajectories/*.toml``, schema_version 1, waypoints in mm) are read by
:mod:`stewart_cli.control.trajectory_file`; the tracing experiment takes these values only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stewart_cli.control.gains import ObjectKind

SCORED_FRACTION = 0.25  # the last quarter of each waypoint's dwell is scored (the paper's MSE)


@dataclass(frozen=True)
class Segment:
    name: str  # e.g. "H"
    waypoints: np.ndarray  # (N, 2) m, plate frame x, y, traced in order
    dwell_s: float  # s at each waypoint before the next (with --advance time)
    file_index: int | None = None  # its place among the file's [[segments]] (0-based), for
    # messages that name its line once --segment has picked some


@dataclass(frozen=True)
class Trajectory:
    name: str  # e.g. "HELLO WORLD"
    object: ObjectKind  # what the file was written for (a command may override it)
    segments: tuple[Segment, ...]
    source: Path | None = None  # the file it was read from
    units: str | None = None  # the file's waypoint unit ("mm", "cm", "m"), for its messages
