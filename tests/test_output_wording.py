"""How results read: counts in words, no negative zero, a command's own title and help, the
paper's tracing figure said as the puck's, and the tracing and disturbance figures readable."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stewart_cli.analysis import tracking
from stewart_cli.cli.context import console, fmt, table
from stewart_cli.wording import plural

from clirun import stewart

REPO = Path(__file__).resolve().parents[1]
CALIBRATION = REPO / "calibration"


def test_counts_of_one_are_singular():
    assert plural(1, "trial") == "1 trial" and plural(2, "trial") == "2 trials"
    assert plural(1, "iteration") == "1 iteration" and plural(1, "push", "pushes") == "1 push"
    assert plural(3, "push", "pushes") == "3 pushes" and plural(0, "correction") == "0 corrections"


def test_a_report_headline_of_one_trial_says_trial():
    from stewart_cli.reports.traces import describe

    text = describe({"trials": 1, "mse_cm2": 0.1, "worst_segment": "I",  # type: ignore[typeddict-item]
                     "worst_segment_mse_cm2": 0.1})
    assert "over 1 trial " in text


@pytest.mark.parametrize(("value", "shown"), [(-1e-9, "0.000"), (-0.0, "0.000"),
                                              (-0.0004, "0.000"), (-0.0006, "-0.001")])
def test_a_table_never_shows_negative_zero(value, shown):
    assert fmt(value) == shown


LONG_PATH = "/tmp/runs/a_folder_named_at_length/20261225T143954_move_with_a_long_suffix.rrd"


def test_a_narrow_terminal_folds_a_long_value_and_cuts_none():
    """At 40 columns rich's default cut the path to "/tmp/runs/a_fold…": nothing to copy."""
    from rich.console import Console

    out = Console(width=40, force_terminal=True, record=True, markup=False)
    out.print(table(f"recordings under {LONG_PATH}", ["run", "file"], [["1", LONG_PATH]]))
    text = out.export_text()
    assert "…" not in text
    body = [line.split("│") for line in text.splitlines() if line.startswith("│")]
    assert "".join(cells[2].strip() for cells in body) == LONG_PATH
    assert "".join(text.split("┏")[0].split()) == f"recordingsunder{LONG_PATH}"


def test_output_that_is_not_a_terminal_wraps_no_value(capsys, monkeypatch):
    """Piped, even with COLUMNS=40 (or from a terminal that narrow), each row and the title are
    one line each: the path is one token to grep, not folded into the table's width."""
    monkeypatch.setenv("COLUMNS", "40")
    console().print(table(f"recordings under {LONG_PATH}", ["run", "file (path)"],
                          [["1", LONG_PATH]]))
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"recordings under {LONG_PATH}"
    assert [line for line in lines if LONG_PATH in line and line.startswith("│ 1 ")]


def test_doctor_piped_keeps_a_long_port_on_its_row(monkeypatch):
    port = "/tmp/no/such/serial/by-id/usb-FTDI_USB__-__Serial_Converter_FT1234-if00-port0"
    monkeypatch.setenv("COLUMNS", "40")
    result = stewart(["--calibration", str(CALIBRATION), "--port", port, "doctor"])
    row = next(line for line in result.stdout.splitlines() if line.startswith("│ port"))
    assert f"{port} does not exist: plug in the U2D2" in row and row.endswith("│")


def _cli(tmp_path: Path, *args: str) -> Any:
    return stewart(["--backend", "sim", "--calibration", str(CALIBRATION), "--runs",
                    str(tmp_path / "runs"), *args])


def test_home_is_titled_home(tmp_path):
    result = _cli(tmp_path, "--no-record", "home")
    assert result.code == 0 and result.stdout.splitlines()[0].strip() == "home"


@pytest.mark.parametrize(("command", "default"), [("balance", "Default: ball."),
                                                  ("trace", "Default: the file's.")])
def test_object_help_gives_the_commands_own_default(tmp_path, command, default):
    text = " ".join(_cli(tmp_path, command, "--help").stdout.split())
    assert default in text and "(trace)" not in text and "(balance, disturb)" not in text


def test_the_paper_line_is_said_as_the_pucks_on_hello_world(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text('schema_version = 1\nname = "ONE"\nobject = "ball"\nunits = "mm"\n'
                    'frame = "plate"\ndwell_s = 0.5\n\n[[segments]]\nname = "I"\n'
                    "waypoints = [[0.0, 0.0], [0.0, 10.0]]\n")
    result = _cli(tmp_path, "--no-record", "trace", str(path))
    text = " ".join(result.stdout.split())
    assert result.code == 0 and "for comparison: the paper's puck on HELLO WORLD" in text
    assert "(paper: MSE" not in text


def _capture_figures(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    figures: list[Any] = []
    new_figure = tracking.new_figure

    def keep(width: float, height: float) -> Any:
        figures.append(new_figure(width, height))
        return figures[-1]

    monkeypatch.setattr(tracking, "new_figure", keep)
    return figures


@pytest.mark.parametrize("direction", [0.0, 90.0])
def test_a_push_along_an_axis_keeps_its_path_panel_square_and_readable(tmp_path, monkeypatch,
                                                                       direction):
    """Finding 4: a push along x squashed the path panel to a sliver (y ticks "-2" and "0"
    overlapping); along y its x ticks "-5" and "5" ran together."""
    figures = _capture_figures(monkeypatch)
    t = np.linspace(0.0, 2.0, 50)
    along = 0.13 * np.sin(np.pi * t)
    angle = np.radians(direction)
    position = np.column_stack([along * np.cos(angle), along * np.sin(angle)])
    position[:, 1 - int(direction == 90.0)] += 0.002 * np.sin(5 * t)  # a little sideways
    push = tracking.PushTrace(direction, 1, t, position, t, np.zeros((50, 2)), 1.0)
    tracking.plot_disturb([push], tmp_path / "pushes.png")
    plane = figures[0].axes[0]
    assert plane.get_xlim() == plane.get_ylim()
    low, high = plane.get_xlim()
    assert high > 130.0 and low < -130.0  # the excursion with a margin, both ways
    assert plane.get_aspect() == 1.0


def test_the_trace_figure_tells_its_trials_and_waypoints_apart(tmp_path, monkeypatch):
    figures = _capture_figures(monkeypatch)
    waypoints = np.array([[0.0, -0.05], [0.0, 0.05]])
    trial = np.column_stack([np.zeros(10), np.linspace(-0.05, 0.05, 10)])
    letters = [tracking.Letter(name, waypoints, (trial, trial + 0.001), 0.1) for name in "HE"]
    title = tracking.trace_title("HELLO WORLD", "ball", "reached")
    tracking.plot_trace(letters, tmp_path / "letters.png", title)
    figure = figures[0]
    (legend,) = figure.legends
    assert [t.get_text() for t in legend.get_texts()] == ["trial 1", "trial 2", "waypoints"]
    assert figure.get_suptitle() == "HELLO WORLD (ball, advance reached)"
    labels = [ax.xaxis.label for ax in figure.axes] + [figure.axes[0].yaxis.label]
    assert len({label.get_fontsize() for label in labels}) == 1
    assert tracking.trace_title("HELLO WORLD", "puck", "time") == "HELLO WORLD (puck)"


def test_a_letter_cut_short_after_a_straight_stroke_keeps_a_readable_panel(tmp_path,
                                                                           monkeypatch):
    """`stewart report` on a trace interrupted in the H's first stroke drew its panel a sliver
    wide: every waypoint it had reached shares x = -62.5 mm, the x ticks ran together."""
    figures = _capture_figures(monkeypatch)
    y = np.linspace(-0.11, 0.09, 10)
    stroke = np.column_stack([np.full(10, -0.0625), y])
    tracking.plot_trace([tracking.Letter("H", stroke, (stroke + 0.001,), 0.012)],
                        tmp_path / "letters.png")
    ax = figures[0].axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x1 - x0 >= 0.5 * (y1 - y0) and x0 < -62.5 < x1 and y0 < -110.0 and y1 > 90.0


class _CutShortTrace:
    """A trace recording interrupted in its first trial: the trial has no part_done; its
    score is in meta/result's parts."""

    result = {"stopped_by": "interrupted", "result": {"parts": [
        {"segment": "H", "trial": 1, "waypoints": 41, "visited": 2, "mse_cm2": 0.0125}]}}

    def events(self) -> list[Any]:
        from stewart_cli.recording.reader import Event

        return [Event(0.0, 0, {"event": "trace_started", "segment": "H", "trial": 1}),
                Event(0.0, 0, {"event": "waypoint", "segment": "H", "index": 0,
                               "x_mm": -62.5, "y_mm": -110.0}),
                Event(1.0, 100, {"event": "waypoint", "segment": "H", "index": 1,
                                 "x_mm": -62.5, "y_mm": -90.0})]

    def series(self, entity: str) -> Any:
        from stewart_cli.recording.reader import Series

        t = np.linspace(0.0, 2.0, 5)
        return Series(t, np.column_stack([np.full(5, -62.5), np.linspace(-110, -90, 5)]))


def test_the_report_figure_scores_a_trial_cut_short_as_its_table_does():
    """The table said H 0.0125 cm2 (10/41, interrupted) but the figure's panel had no score:
    a trial without part_done was drawn unscored."""
    (letter,) = tracking.letters_in(_CutShortTrace())  # type: ignore[arg-type]
    assert letter.mse_cm2 == pytest.approx(0.0125) and len(letter.trials[0]) == 3


def test_the_trace_figure_says_a_letter_was_cut_short_as_its_table_does(tmp_path, monkeypatch):
    """A ball lost after the first of six waypoints: the table said '1/6, cut short', the
    figure's panel only '0.001 cm²', a good score for a letter that was never traced. Both the
    command's figure (from its result) and the report's (from the recording) now say so."""
    from stewart_cli.control.trajectory import Segment, Trajectory
    from stewart_cli.experiments.ball_control import Path as ObjectPath
    from stewart_cli.experiments.trace import SegmentResult, TraceResult, TrialResult

    figures = _capture_figures(monkeypatch)
    waypoints = np.array([[-0.125, 0.0], [0.125, 0.0], [0.0, 0.125], [0.0, -0.125],
                          [0.05, 0.0], [-0.05, 0.0]])
    segment = Segment("X", waypoints, 4.0, 0)
    path = ObjectPath(np.linspace(0.0, 1.0, 5), np.zeros((5, 2)), None)
    trial = TrialResult("X", 1, 6, 1, (0.001,), (), 5.0, True, 7.0, path)
    result = TraceResult(Trajectory("jump", "ball", (segment,), None, "mm"), "ball", "time", 1,
                         (SegmentResult(segment, (trial,)),), 12.0)
    (letter,) = tracking.letters_of(result)
    (recorded,) = tracking.letters_in(_CutShortTrace())  # type: ignore[arg-type]
    assert letter.cut_short == (1, 6) and recorded.cut_short == (2, 41)
    tracking.plot_trace([letter, recorded], tmp_path / "letters.png")
    titles = [ax.get_title() for ax in figures[0].axes]
    assert titles == ["X\n0.001 cm², 1/6, cut short", "H\n0.013 cm², 2/41, cut short"]


class _RepeatedNamesTrace:
    """A trace recording of two segments both named C (names may repeat: HELLO WORLD's three
    L), one trial each, then a segment L traced twice."""

    result = {"stopped_by": "done", "result": {"parts": []}}

    def events(self) -> list[Any]:
        from stewart_cli.recording.reader import Event

        def trial(t: float, segment: str, number: int, points: list[tuple[float, float]],
                  mse: float) -> list[Event]:
            started = Event(t, 0, {"event": "trace_started", "segment": segment,
                                   "trial": number})
            visits = [Event(t + i, 0, {"event": "waypoint", "segment": segment, "index": i,
                                       "x_mm": x, "y_mm": y})
                      for i, (x, y) in enumerate(points)]
            done = Event(t + 5.0, 0, {"event": "part_done", "result": {
                "segment": segment, "trial": number, "waypoints": len(points),
                "visited": len(points), "mse_cm2": mse}})
            return [started, *visits, done]

        return [*trial(0.0, "C", 1, [(0.0, 0.0), (40.0, 0.0), (40.0, 40.0)], 0.05),
                *trial(10.0, "C", 1, [(0.0, 0.0), (-40.0, 0.0)], 0.07),
                *trial(20.0, "L", 1, [(0.0, 0.0), (0.0, -40.0)], 0.01),
                *trial(30.0, "L", 2, [(0.0, 0.0), (0.0, -40.0)], 0.03)]

    def series(self, entity: str) -> Any:
        from stewart_cli.recording.reader import Series

        t = np.linspace(0.0, 40.0, 41)
        return Series(t, np.zeros((41, 2)))


def test_the_report_figure_draws_each_segment_of_a_repeated_name_as_the_trace_does():
    """Keyed by name, the report drew both segments named C as one panel with 'trial 1' and
    'trial 2' on the second one's waypoints (the first's (40, 40) mm gone), where `stewart
    trace` drew two panels of one trial each; HELLO WORLD's three L became one."""
    letters = tracking.letters_in(_RepeatedNamesTrace())  # type: ignore[arg-type]
    assert [(letter.name, len(letter.trials)) for letter in letters] == [
        ("C", 1), ("C", 1), ("L", 2)]
    assert letters[0].waypoints[-1] * 1e3 == pytest.approx([40.0, 40.0])
    assert [letter.mse_cm2 for letter in letters] == pytest.approx([0.05, 0.07, 0.02])


def test_the_disturbance_figure_breaks_the_path_where_the_ball_was_unseen(tmp_path,
                                                                          monkeypatch):
    """A push at 2 m/s took the ball out of the camera's view for 0.3 s: the figure joined the
    last sighting to the next with a straight line, a path the ball never took, and ramped the
    commanded tilt across the gap, where the controller commanded none."""
    figures = _capture_figures(monkeypatch)
    t = np.concatenate([np.arange(0.0, 0.5, 0.022), np.arange(0.8, 2.0, 0.022)])
    position = np.column_stack([0.1 * np.sin(t), np.zeros_like(t)])
    push = tracking.PushTrace(0.0, 1, t, position, t, np.zeros((len(t), 2)), None)
    tracking.plot_disturb([push], tmp_path / "pushes.png")
    plane, against_time, tilt = figures[0].axes
    for line in (plane.lines[0], against_time.lines[0], tilt.lines[0], tilt.lines[1]):
        drawn = np.asarray(line.get_xydata())
        assert np.isnan(drawn).any(axis=1).sum() == 1 and len(drawn) == len(t) + 1
