"""Write the letter trajectory files: hello_world.toml, more_letters.toml and square.toml.

Run ``python trajectories/make_letters.py`` after changing a stroke; tests/test_trajectory_file.py
checks that the files are exactly what this script writes and that every letter keeps the rules
below.

Each letter is one continuous path (a puck cannot lift off the plate the way a pen does: where a pen
would lift, the path goes back over a stroke it has drawn, e.g. E's bars), drawn in a box
LETTER_HEIGHT_MM high and at most MAX_WIDTH_MM wide, narrowed by WIDTH_SCALE, then centred on the
plate on its own: the letters are traced one after another, each spanning the plate. A path is a
list of pieces: a straight line to a corner, or an elliptic arc. Corners and arc ends are kept as
waypoints; each piece is cut into equal steps of about STEP_MM, the step chosen per letter so that a
letter has MIN_WAYPOINTS to MAX_WAYPOINTS waypoints (the issue's 24 to 44).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

LETTER_HEIGHT_MM = 220.0  # the paper's letters are 22 cm high
HALF_H = LETTER_HEIGHT_MM / 2.0
MAX_WIDTH_MM = 150.0  # the widest letter as drawn (W)
# Letters are drawn up to 15 cm wide, then narrowed by this: the corners then lie within 128 mm
# of the centre (sqrt(110^2 + 64^2)), so the 6-10 mm a puck overshoots a corner by stays inside
# the tracker's 140 mm (drawn 15 cm wide, W's corners at 133 mm sent the puck to 141 mm).
WIDTH_SCALE = 6.0 / 7.0
STEP_MM = 20.0  # preferred spacing of waypoints along the path
MIN_WAYPOINTS, MAX_WAYPOINTS = 24, 44
DENSE_ARC_POINTS = 400  # an arc is measured along this many chords before it is cut


@dataclass(frozen=True)
class Line:
    """A straight stroke from the current point to ``to`` (mm)."""

    to: tuple[float, float]


@dataclass(frozen=True)
class Arc:
    """An elliptic arc about ``centre`` with semi-axes ``rx``, ``ry`` (mm), from angle
    ``start_deg`` to ``end_deg`` (counter-clockwise if end > start). The path jumps nowhere: its
    start must be the current point (checked)."""

    centre: tuple[float, float]
    rx: float
    ry: float
    start_deg: float
    end_deg: float

    def point(self, deg: float) -> np.ndarray:
        a = math.radians(deg)
        return np.array([self.centre[0] + self.rx * math.cos(a),
                         self.centre[1] + self.ry * math.sin(a)])


Piece = Line | Arc
H, W = HALF_H, 70.0  # half height, usual half width

# Each letter: its start point and its pieces, in a box centred near the origin (mm).
LETTERS: dict[str, tuple[tuple[float, float], list[Piece]]] = {
    # left stem up, back down to the bar, across, right stem up, then all the way down
    "H": ((-W, -H), [Line((-W, H)), Line((-W, 0.0)), Line((W, 0.0)), Line((W, H)),
                     Line((W, -H))]),
    # bottom bar leftwards, stem up to the middle bar, out and back, stem up, top bar
    "E": ((W, -H), [Line((-W, -H)), Line((-W, 0.0)), Line((50.0, 0.0)), Line((-W, 0.0)),
                    Line((-W, H)), Line((W, H))]),
    "L": ((-W, H), [Line((-W, -H)), Line((W, -H))]),
    # an ellipse from the top, counter-clockwise, back to the top
    "O": ((0.0, H), [Arc((0.0, 0.0), W, H, 90.0, 450.0)]),
    "W": ((-75.0, H), [Line((-37.5, -H)), Line((0.0, 40.0)), Line((37.5, -H)),
                       Line((75.0, H))]),
    # stem up, bowl, bar back to the stem, along the bar again, leg
    "R": ((-65.0, -H), [Line((-65.0, H)), Line((5.0, H)), Arc((5.0, 55.0), 60.0, 55.0, 90.0, -90.0),
                        Line((-65.0, 0.0)), Line((-5.0, 0.0)), Line((65.0, -H))]),
    # stem up, top bar, the bowl down, bottom bar back to the stem
    "D": ((-65.0, -H), [Line((-65.0, H)), Line((-5.0, H)), Arc((-5.0, 0.0), 70.0, H, 90.0, -90.0),
                        Line((-65.0, -H))]),
    # left leg up to the bar, across and back, up to the apex, down the right leg
    "A": ((-W, -H), [Line((-35.0, 0.0)), Line((35.0, 0.0)), Line((-35.0, 0.0)), Line((0.0, H)),
                     Line((W, -H))]),
    "S": ((56.3, 82.5), [Arc((0.0, 55.0), 65.0, 55.0, 30.0, 270.0),
                         Arc((0.0, -55.0), 65.0, 55.0, 90.0, -150.0)]),
    "Z": ((-W, H), [Line((W, H)), Line((-W, -H)), Line((W, -H))]),
    "3": ((-56.3, 82.5), [Arc((0.0, 55.0), 65.0, 55.0, 150.0, -90.0),
                          Arc((0.0, -55.0), 65.0, 55.0, 90.0, -150.0)]),
    # the bottom loop clockwise from the waist, then the top loop counter-clockwise
    "8": ((0.0, 0.0), [Arc((0.0, -55.0), 65.0, 55.0, 90.0, -270.0),
                       Arc((0.0, 55.0), 55.0, 55.0, -90.0, 270.0)]),
}


def piece_points(start: np.ndarray, piece: Piece, step: float) -> np.ndarray:
    """The piece cut into equal steps of about ``step`` mm along it, without its start."""
    if isinstance(piece, Line):
        end = np.asarray(piece.to, dtype=float)
        pieces = max(1, round(float(np.linalg.norm(end - start)) / step))
        t = np.arange(1, pieces + 1)[:, None] / pieces
        return start + t * (end - start)
    if np.linalg.norm(piece.point(piece.start_deg) - start) > 0.5:
        raise ValueError(f"arc starts at {piece.point(piece.start_deg)}, not at {start}")
    # cut at every quarter turn, so the extremes of the ellipse (top, bottom, sides) are
    # waypoints and a round letter is as high as a straight one
    a, b = piece.start_deg, piece.end_deg
    quarters = [q for q in np.arange(90.0 * math.ceil(min(a, b) / 90.0), max(a, b), 90.0)
                if min(a, b) < q < max(a, b)]
    bounds = [a, *(quarters if b > a else quarters[::-1]), b]
    return np.concatenate([_arc_points(piece, lo, hi, step)
                           for lo, hi in zip(bounds, bounds[1:], strict=False)])


def _arc_points(arc: Arc, start_deg: float, end_deg: float, step: float) -> np.ndarray:
    dense = np.array([arc.point(a) for a in np.linspace(start_deg, end_deg, DENSE_ARC_POINTS)])
    along = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))]
    pieces = max(1, round(along[-1] / step))
    at = np.linspace(0.0, along[-1], pieces + 1)[1:]
    return np.c_[np.interp(at, along, dense[:, 0]), np.interp(at, along, dense[:, 1])]


def narrowed(piece: Piece) -> Piece:
    """The piece with its x coordinates scaled by WIDTH_SCALE (before it is cut into steps)."""
    if isinstance(piece, Line):
        return Line((piece.to[0] * WIDTH_SCALE, piece.to[1]))
    return Arc((piece.centre[0] * WIDTH_SCALE, piece.centre[1]), piece.rx * WIDTH_SCALE, piece.ry,
               piece.start_deg, piece.end_deg)


def path(letter: str, step: float) -> np.ndarray:
    """(N, 2) mm: the letter's waypoints, its bounding box centred on the origin."""
    start, pieces = LETTERS[letter]
    points = [np.array([start[0] * WIDTH_SCALE, start[1]])[None, :]]
    for piece in pieces:
        points.append(piece_points(points[-1][-1], narrowed(piece), step))
    waypoints = np.concatenate(points)
    return waypoints - (waypoints.min(axis=0) + waypoints.max(axis=0)) / 2.0


def letter_waypoints(letter: str) -> np.ndarray:
    """The letter at the step nearest STEP_MM that gives it MIN..MAX_WAYPOINTS waypoints."""
    for step in sorted(np.arange(10.0, 30.01, 0.25), key=lambda s: (abs(s - STEP_MM), s)):
        waypoints = path(letter, float(step))
        if MIN_WAYPOINTS <= len(waypoints) <= MAX_WAYPOINTS:
            return waypoints
    raise ValueError(f"{letter}: no step gives {MIN_WAYPOINTS}..{MAX_WAYPOINTS} waypoints")


HEADER = """\
# {title}
# Written by trajectories/make_letters.py (edit the strokes there and run it again); the
# schema is documented in trajectories/README.md.
schema_version = 1
name = "{name}"
object = "{object}"      # "ball" or "puck"
units = "mm"         # waypoint units
frame = "plate"      # top plate frame: origin at the plate centre, x, y in its surface
dwell_s = {dwell:.1f}        # time at each waypoint before the next{dwell_note}
"""
PER_LINE = 4


def render(name: str, title: str, segments: list[tuple[str, np.ndarray]], object_: str,
           dwell_s: float, dwell_note: str = "") -> str:
    """The TOML text of a trajectory file (waypoints rounded to 0.1 mm)."""
    out = [HEADER.format(title=title, name=name, object=object_, dwell=dwell_s,
                         dwell_note=dwell_note)]
    for index, (segment, waypoints) in enumerate(segments):
        out.append("\n[[segments]]" + ("         # traced in order; a segment may set its own "
                                       "dwell_s" if index == 0 else "") + "\n")
        out.append(f'name = "{segment}"\n')
        pairs = [f"[{x:.1f}, {y:.1f}]" for x, y in np.round(waypoints, 1) + 0.0]
        rows = [", ".join(pairs[i:i + PER_LINE]) for i in range(0, len(pairs), PER_LINE)]
        out.append(f"waypoints = [  # {len(pairs)} waypoints\n    "
                   + ",\n    ".join(rows) + ",\n]\n")
    return "".join(out)


HELLO_WORLD = "HELLO WORLD"
MORE_LETTERS = "ASZ38"
SQUARE_MM = 100.0


def files() -> dict[str, str]:
    """File name -> text of every file this script writes."""
    half = SQUARE_MM / 2.0
    square = np.array([[-half, -half], [0.0, -half], [half, -half], [half, 0.0],
                       [half, half], [0.0, half], [-half, half], [-half, 0.0]])
    return {
        "hello_world.toml": render(
            HELLO_WORLD, "The paper's demonstration: the letters of HELLO WORLD, each 22 cm high "
            "and centred on the plate.", [(c, letter_waypoints(c)) for c in HELLO_WORLD
                                          if c != " "], "puck", 8.0, " (the paper's 8 s)"),
        "more_letters.toml": render(
            "MORE LETTERS", "Letters that are not in HELLO WORLD (curves, diagonals, a crossing "
            "waist), to check that the gains are not tuned for HELLO WORLD alone.",
            [(c, letter_waypoints(c)) for c in MORE_LETTERS], "puck", 8.0),
        "square.toml": render(
            "SQUARE", "A 10 cm square for quick tests: its corners and the middles of its sides.",
            [("square", square)], "ball", 3.0),
    }


def main(folder: Path) -> None:
    for name, text in files().items():
        (folder / name).write_text(text, encoding="utf-8")
        print(f"wrote {folder / name}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent)
