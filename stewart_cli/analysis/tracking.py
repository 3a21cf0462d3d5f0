"""The tracing and disturbance figures (paper: the HELLO WORLD letters, every trial overlaid on
its waypoints; the disturbance rows: path in the plane with the push, x and y against time,
commanded roll and pitch against time), from a command's result or from its recording.

The figure data (:class:`Letter`, :class:`PushTrace`) is built either way, so `stewart trace`
and `stewart report` draw the same figure: :func:`letters_of` / :func:`pushes_of` take a
result in memory, :func:`letters_in` / :func:`pushes_in` read a recording's events (the trial
boundaries) and its ball positions and controller terms. matplotlib is imported when a figure
is drawn (an Agg canvas, no display).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.recording import schema

if TYPE_CHECKING:
    from stewart_cli.experiments.disturb import DisturbResult
    from stewart_cli.experiments.trace import TraceResult
    from stewart_cli.recording import Recording

TRACE_ENTITIES = (schema.EVENTS, schema.BALL_POSITION_MM)
LABEL_SIZE = 8  # pt: every axis label of the tracing and disturbance figures
LEGEND_ENTRY_IN = 1.05  # a trace legend entry's width: a row holds as many as fit
ARROW_MM = 40.0  # the push arrow's length in the path panel
PATH_MARGIN = 0.1  # of the path panel's half-width, beyond the farthest point it shows
LETTER_MIN_ASPECT = 0.5  # a letter panel's narrower side, at least this share of the wider
LETTER_MIN_HALF_MM = 10.0  # and at least this half-width: a single waypoint still has axes
# s between two sightings of the ball (4.5 frames at 45 Hz, the controller's stale age) beyond
# which the path is broken there: a straight line across drew where the camera never saw it
UNSEEN_GAP_S = 0.1
ROLL, PITCH = schema.controller_entity("roll_deg"), schema.controller_entity("pitch_deg")
DISTURB_ENTITIES = (schema.EVENTS, schema.BALL_POSITION_MM, ROLL, PITCH)


@dataclass(frozen=True)
class Letter:
    name: str
    waypoints: np.ndarray  # (N, 2) m
    trials: tuple[np.ndarray, ...]  # (M, 2) m each, the object while tracing
    mse_cm2: float | None
    # (visited, waypoints) of a trial the run's stop cut short (None: every trial finished):
    # its score is over the waypoints it reached, and a lost ball's panel otherwise showed a
    # good score with nothing to say the letter was not traced
    cut_short: tuple[int, int] | None = None


@dataclass(frozen=True)
class PushTrace:
    direction_deg: float
    trial: int
    t: np.ndarray  # (M,) s since the push
    position: np.ndarray  # (M, 2) m
    tilt_t: np.ndarray  # (K,) s since the push
    tilt: np.ndarray  # (K, 2) rad, commanded (roll, pitch)
    t95_s: float | None


def letters_of(result: TraceResult) -> list[Letter]:
    return [Letter(s.segment.name, s.segment.waypoints,
                   tuple(t.path.measured for t in s.trials), s.mse_cm2,
                   next(((t.visited, t.waypoints) for t in s.trials if not t.complete), None))
            for s in result.segments]


def pushes_of(result: DisturbResult) -> list[PushTrace]:
    return [PushTrace(t.direction_deg, t.trial, t.path.t - t.push_t, t.path.measured,
                      t.tilt_t - t.push_t, t.tilt, t.t95_s)
            for t in result.trials if t.push_t is not None]


def _windows(recording: Recording, start_event: str) -> list[tuple[dict[str, Any], float,
                                                                   float, dict[str, Any]]]:
    """(start event, its time, the end time, the part's result) per trial: from a trial's
    ``start_event`` to its part_done (or the recording's end)."""
    events = recording.events()
    end_of_run = events[-1].t if events else np.inf
    out = []
    for i, event in enumerate(events):
        if event.data.get("event") != start_event:
            continue
        done = next((e for e in events[i + 1:] if e.data.get("event") == "part_done"), None)
        end = done.t if done is not None else end_of_run
        result = (done.data.get("result") or {}) if done is not None else {}
        out.append((event.data, event.t, end, result))
    return out


def _ball(recording: Recording) -> tuple[np.ndarray, np.ndarray]:
    ball = recording.series(schema.BALL_POSITION_MM)
    if not len(ball):
        return np.zeros(0), np.zeros((0, 2))
    return ball.t, ball.values / 1000.0


def letters_in(recording: Recording) -> list[Letter]:
    """A trace recording's letters, one per segment traced, as `stewart trace` draws them: the
    waypoints from its ``waypoint`` events, each trial's ball positions between its
    ``trace_started`` and its end. A segment's trials follow one another (trial 1, 2, ...), so
    a trial numbered no higher than the one before begins the next segment: names repeat
    (HELLO WORLD's three L), and keyed by name the report drew one L with 'trial 1..3' and two
    segments of one name on the first one's waypoints."""
    t, ball = _ball(recording)
    names: list[str] = []
    waypoints: list[dict[int, tuple[float, float]]] = []
    owner: list[int] = []  # per trace_started, in order: the letter it belongs to
    last_trial = None
    for event in recording.events():
        data = event.data
        if data.get("event") == "trace_started":
            trial = data.get("trial")
            if (not names or names[-1] != data["segment"] or not isinstance(trial, int)
                    or not isinstance(last_trial, int) or trial <= last_trial):
                names.append(data["segment"])
                waypoints.append({})
            owner.append(len(names) - 1)
            last_trial = trial
        elif data.get("event") == "waypoint" and waypoints:
            waypoints[-1][int(data["index"])] = (data["x_mm"] / 1000.0, data["y_mm"] / 1000.0)
    # A trial the run's stop cut short has no part_done: its score is in meta/result's parts
    # (over the waypoints it reached), as the report's table shows it.
    summary = (recording.result or {}).get("result")
    parts = summary.get("parts", []) if isinstance(summary, dict) else []
    scored = {(p.get("segment"), p.get("trial")): p for p in parts if isinstance(p, dict)}
    trials: list[list[tuple[np.ndarray, float | None]]] = [[] for _ in names]
    cut_short: list[tuple[int, int] | None] = [None for _ in names]
    for letter, (start, t0, t1, result) in zip(owner, _windows(recording, "trace_started"),
                                               strict=True):
        inside = (t >= t0) & (t <= t1) & np.all(np.isfinite(ball), axis=1)
        part = result or scored.get((start["segment"], start.get("trial")), {})
        trials[letter].append((ball[inside], part.get("mse_cm2")))
        visited, count = part.get("visited"), part.get("waypoints")
        if isinstance(visited, int) and isinstance(count, int) and visited < count:
            cut_short[letter] = (visited, count)
    letters = []
    for name, points, runs, short in zip(names, waypoints, trials, cut_short, strict=True):
        scores = [m for _, m in runs if m is not None]
        letters.append(Letter(name, np.array([points[k] for k in sorted(points)]).reshape(-1, 2),
                              tuple(p for p, _ in runs),
                              float(np.mean(scores)) if scores else None, short))
    return letters


def pushes_in(recording: Recording) -> list[PushTrace]:
    """A disturb recording's pushes: ball positions and commanded tilt from each ``pushed``
    event to its trial's end."""
    t, ball = _ball(recording)
    roll, pitch = recording.series(ROLL), recording.series(PITCH)
    out = []
    for start, _, t1, result in _windows(recording, "pushed"):
        push_t = float(start["t_s"])
        inside = (t >= push_t) & (t <= t1) & np.all(np.isfinite(ball), axis=1)
        if len(roll) and len(roll) == len(pitch):
            window = (roll.t >= push_t) & (roll.t <= t1)
            tilt_t = roll.t[window] - push_t
            tilt = np.radians(np.column_stack([roll.values[window, 0],
                                               pitch.values[window, 0]]))
        else:
            tilt_t, tilt = np.zeros(0), np.zeros((0, 2))
        out.append(PushTrace(float(start["direction_deg"]), int(start["trial"]),
                             t[inside] - push_t, ball[inside], tilt_t, tilt,
                             result.get("t95_s")))
    return out


def new_figure(width_in: float, height_in: float) -> Any:
    from stewart_cli.reports.plots import new_figure as figure

    return figure(width_in, height_in)


def trace_title(name: str, kind: str, advance: str | None = None) -> str:
    """A tracing figure's title: the trajectory and object, and ``advance reached`` when the
    waypoints moved on once reached (the paper's timed advance goes unsaid), for the two
    score differently."""
    reached = ", advance reached" if advance == "reached" else ""
    return f"{name} ({kind}{reached})"


def plot_trace(letters: list[Letter], path: Path, title: str = "") -> Path:
    """The letters in a row, each trial overlaid (one colour per trial, as the legend says)
    on its waypoints (black dots)."""
    count = max(len(letters), 1)
    width = min(max(2.2 * count, 3.3), 24.0)  # one letter still fits its legend
    figure = new_figure(width, 3.4)
    axes = np.atleast_1d(figure.subplots(1, count, sharex=True, sharey=True))
    handles: dict[str, Any] = {}
    for ax, letter in zip(axes, letters, strict=False):
        mm = letter.waypoints * 1e3
        for n, trial in enumerate(letter.trials):
            (line,) = ax.plot(trial[:, 0] * 1e3, trial[:, 1] * 1e3, lw=0.8, color=f"C{n}",
                              alpha=0.8)
            handles.setdefault(f"trial {n + 1}", line)
        (dots,) = ax.plot(mm[:, 0], mm[:, 1], "k.", ms=3)
        handles.setdefault("waypoints", dots)
        ax.set_title(f"{letter.name}{_panel_score(letter)}", fontsize=9)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        ax.set_xlabel("x (mm)", fontsize=LABEL_SIZE)
    _letter_limits(axes[0], letters)
    axes[0].set_ylabel("y (mm)", fontsize=LABEL_SIZE)
    if handles:
        names = sorted(handles, key=lambda name: name == "waypoints")  # the trials first
        figure.legend([handles[name] for name in names], names, loc="outside lower center",
                      ncols=max(1, min(len(names), int(width / LEGEND_ENTRY_IN))), fontsize=7,
                      frameon=False)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.savefig(path, dpi=120)
    return path


def _panel_score(letter: Letter) -> str:
    """A panel's second title line: the letter's MSE, and where a trial was cut short how far
    it got, as the table marks it ('1/6, cut short')."""
    score = "" if letter.mse_cm2 is None else f"{letter.mse_cm2:.3f} cm²"
    if letter.cut_short is not None:
        visited, count = letter.cut_short
        score = f"{score}{', ' if score else ''}{visited}/{count}, cut short"
    return f"\n{score}" if score else ""


def _letter_limits(ax: Any, letters: list[Letter]) -> None:
    """Shared limits (mm) over every letter's waypoints and trials, neither axis narrower than
    ``LETTER_MIN_ASPECT`` of the other: a letter cut short after a straight stroke (the first
    ten waypoints of an H) otherwise squashes its panel to a sliver whose ticks run together."""
    points = [p for letter in letters for p in (letter.waypoints, *letter.trials) if len(p)]
    finite = np.concatenate(points) * 1e3 if points else np.zeros((0, 2))
    finite = finite[np.all(np.isfinite(finite), axis=1)]
    if not len(finite):
        return
    low, high = finite.min(axis=0), finite.max(axis=0)
    half = np.maximum((high - low) / 2.0, LETTER_MIN_HALF_MM)
    half = np.maximum(half, LETTER_MIN_ASPECT * half.max()) * (1.0 + PATH_MARGIN)
    centre = (low + high) / 2.0
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])


def _path_limits(ax: Any, mm: np.ndarray) -> None:
    """Equal axes about the set point, square, wide enough for the path and the push arrow
    plus a margin: a push along one axis otherwise squashes the other to a sliver whose tick
    labels run together."""
    finite = mm[np.all(np.isfinite(mm), axis=1)]
    reach = max(float(np.max(np.abs(finite))) if len(finite) else 0.0, ARROW_MM)
    half = reach * (1.0 + PATH_MARGIN)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal", adjustable="box")


def _broken_at_gaps(t: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t`` and ``points`` with a NaN row (a break in the drawn line) wherever more than
    :data:`UNSEEN_GAP_S` passed between two sightings: a push out of the camera's view."""
    gaps = np.flatnonzero(np.diff(t) > UNSEEN_GAP_S) + 1
    if not len(gaps):
        return t, points
    return (np.insert(t.astype(float), gaps, np.nan),
            np.insert(points.astype(float), gaps, np.nan, axis=0))


def plot_disturb(pushes: list[PushTrace], path: Path, title: str = "") -> Path:
    """One row per push: the path in the plane with the push direction (red arrow), x and y
    against time, the commanded roll and pitch against time."""
    rows = max(len(pushes), 1)
    figure = new_figure(11.0, 2.4 * rows)
    grid = np.atleast_2d(figure.subplots(rows, 3, squeeze=False))
    for (plane, position, control), push in zip(grid, pushes, strict=False):
        t, mm = _broken_at_gaps(push.t, push.position * 1e3)
        plane.plot(mm[:, 0], mm[:, 1], lw=0.8)
        plane.plot([0.0], [0.0], "k+")
        angle = np.radians(push.direction_deg)
        plane.annotate("", xy=(ARROW_MM * np.cos(angle), ARROW_MM * np.sin(angle)),
                       xytext=(0, 0),
                       arrowprops={"color": "red", "arrowstyle": "->", "lw": 1.5})
        _path_limits(plane, mm)
        plane.set_xlabel("x (mm)")
        plane.set_ylabel("y (mm)")
        plane.set_title(f"push {push.direction_deg:g} deg, trial {push.trial}", fontsize=9)
        position.plot(t, mm[:, 0], label="x")
        position.plot(t, mm[:, 1], label="y")
        if push.t95_s is not None:
            position.axvline(push.t95_s, color="grey", ls="--", lw=0.8, label="t95")
        position.set_xlabel("time since the push (s)")
        position.set_ylabel("position (mm)")
        position.legend(fontsize=7)
        # The controller commands a tilt only while it sees the ball: broken there too, not
        # ramped across the gap.
        tilt_t, degrees = _broken_at_gaps(push.tilt_t, np.degrees(push.tilt))
        control.plot(tilt_t, degrees[:, 0], lw=0.7, label="roll")
        control.plot(tilt_t, degrees[:, 1], lw=0.7, label="pitch")
        control.set_xlabel("time since the push (s)")
        control.set_ylabel("commanded tilt (deg)")
        control.legend(fontsize=7)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.savefig(path, dpi=110)
    return path
