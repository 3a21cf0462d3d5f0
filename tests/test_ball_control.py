"""Ball and puck control end to end on the twin: trace, balance and disturb, their JSON, figures
and recordings, and every bad input (a malformed file, an unreachable waypoint, an object the
twin does not have, a lost ball, an e-stop and Ctrl-C mid-letter)."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stewart_cli.control.control_file import load_control_config
from stewart_cli.control.trajectory import Segment, Trajectory
from stewart_cli.errors import EStopError, ObjectLostError
from stewart_cli.experiments.balance import Balance, BalanceResult, Reference
from stewart_cli.experiments.ball_control import BallControl, Measurement, run_levelled
from stewart_cli.experiments.disturb import DisturbResult, DisturbTrial
from stewart_cli.experiments.trace import TraceResult, run_trace
from stewart_cli.platform.shared_state import STATE_DIR_ENV
from stewart_cli.recording import Recorder, read_recording
from stewart_cli.session import Session, SessionOptions

from clirun import assert_contract, stewart

REPO = Path(__file__).resolve().parents[1]
CALIBRATION = REPO / "calibration"
CONTROL = load_control_config(CALIBRATION)

SHORT = """schema_version = 1
name = "SHORT"
object = "ball"
units = "mm"
frame = "plate"
dwell_s = 1.0

[[segments]]
name = "I"
waypoints = [[0.0, 0.0], [0.0, 15.0], [0.0, 30.0]]

[[segments]]
name = "J"
waypoints = [[20.0, 0.0], [20.0, -15.0]]
"""


@pytest.fixture
def short_file(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def cli(tmp_path: Path, *args: str) -> tuple[int, dict | None, str]:
    argv = ["--backend", "sim", "--calibration", str(CALIBRATION), "--runs",
            str(tmp_path / "runs"), *args]
    result = stewart(argv)
    return result.code, assert_contract(result, argv), result.stderr


def runs(tmp_path: Path) -> list[Path]:
    return sorted((tmp_path / "runs").glob("*.rrd")) if (tmp_path / "runs").exists() else []


def test_trace_prints_the_issue_json_and_writes_the_figure_and_the_recording(tmp_path,
                                                                            short_file):
    code, data, _ = cli(tmp_path, "trace", str(short_file), "--trials", "2", "--json")
    assert code == 0
    assert [s["name"] for s in data["segments"]] == ["I", "J"]
    first = data["segments"][0]
    assert first["waypoints"] == 3 and len(first["trials"]) == 2
    assert first["trials"][0]["duration_s"] == pytest.approx(3.0, abs=0.02)
    assert 0.0 <= first["mse_cm2"] < 1.0 and data["true_mse_cm2"] is not None
    assert data["mse_cm2"] == pytest.approx(np.mean(
        [t["mse_cm2"] for s in data["segments"] for t in s["trials"]]), rel=1e-4)
    assert Path(data["figure"]).stat().st_size > 10_000
    recording = read_recording(data["recording"])
    assert recording.meta["kind"] == "trace" and recording.result["stopped_by"] == "done"
    events = [e.data for e in recording.events()]
    started = [e for e in events if e["event"] == "trace_started"]
    assert [(e["segment"], e["trial"]) for e in started] == [("I", 1), ("I", 2), ("J", 1),
                                                              ("J", 2)]
    waypoints = [e for e in events if e["event"] == "waypoint" and e["segment"] == "J"]
    assert (waypoints[1]["x_mm"], waypoints[1]["y_mm"]) == pytest.approx((20.0, -15.0))
    terms = recording.terms()
    assert {"x_setpoint_mm", "y_setpoint_mm", "roll_deg", "pitch_deg", "waypoint",
            "x_inner_i_deg"} <= set(terms)


def test_trace_with_advance_reached_moves_on_sooner(tmp_path, short_file):
    code, data, _ = cli(tmp_path, "--no-record", "trace", str(short_file), "--segment", "I",
                        "--dwell", "6", "--advance", "reached", "--json")
    assert code == 0 and data["figure"] is None and data["recording"] is None
    assert data["segments"][0]["trials"][0]["duration_s"] < 3 * 6.0 - 3.0


def test_unreachable_waypoint_is_refused_before_anything_moves(tmp_path):
    path = tmp_path / "far.toml"
    path.write_text(SHORT.replace("[20.0, -15.0]", "[20.0, -150.0]"))
    code, _, stderr = cli(tmp_path, "trace", str(path))
    assert code == 3
    assert "'J'" in stderr and "2" in stderr and "nothing moved" in stderr
    assert runs(tmp_path) == []


def test_an_object_the_twin_does_not_have_is_a_usage_error(tmp_path, short_file):
    code, _, stderr = cli(tmp_path, "trace", str(short_file), "--object", "cube")
    assert code == 2 and "ball, puck" in stderr and runs(tmp_path) == []


def test_a_malformed_trajectory_file_is_one_line_before_anything_moves(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(SHORT.replace('units = "mm"', 'units = "mm'))
    code, _, stderr = cli(tmp_path, "trace", str(path))
    assert code == 2 and str(path) in stderr and runs(tmp_path) == []


def test_balance_holds_the_ball_and_reports_rms(tmp_path):
    code, data, _ = cli(tmp_path, "balance", "--at", "30", "-20", "--duration", "5", "--json")
    assert code == 0 and data["rms_mm"] < 2.0 and data["true_rms_mm"] < 2.0
    assert data["at_mm"] == [30.0, -20.0]


def test_balance_follows_a_circle_with_its_motion_fed_forward(tmp_path):
    """Feedback alone followed this circle 7.8 mm RMS behind (its 9.4 mm/s over the outer
    kp); with the circle's velocity and acceleration fed forward, 2.5 mm."""
    code, data, _ = cli(tmp_path, "balance", "--circle", "30", "--period", "20", "--duration",
                        "10", "--json")
    assert code == 0 and data["rms_mm"] < 4.0 and data["true_rms_mm"] < 4.0


@pytest.mark.parametrize(("args", "named", "not_named"), [
    (["--at", "200", "0"], "--at 200 0:", "--circle"),
    (["--circle", "150"], "--circle 150:", "--at"),
    (["--at", "100", "0", "--circle", "50"], "--at 100 0 --circle 50:", None),
])
def test_an_unreachable_balance_names_only_the_options_given(tmp_path, args, named, not_named):
    code, _, stderr = cli(tmp_path, "balance", *args, "--json")
    assert code == 3 and named in stderr and "nothing moved" in stderr
    assert not_named is None or not_named not in stderr
    assert runs(tmp_path) == []


@pytest.mark.parametrize(("args", "words"), [
    (["--at", "30", "--duration", "3"], ["'--at'", "takes two numbers X Y in mm",
                                         "'--duration' is not a number"]),
    (["--at", "30", "y"], ["'--at'", "takes two numbers X Y in mm"]),
    (["--period", "5"], ["--period", "--circle"]),
    (["--circle", "0", "--period", "5"], ["--period", "--circle"]),
])
def test_balance_usage_errors_say_what_the_option_takes(tmp_path, args, words):
    code, data, stderr = cli(tmp_path, "balance", *args, "--duration", "0.5", "--json")
    assert code == 2 and all(word in stderr for word in words), stderr
    assert data["status"] == "error" and runs(tmp_path) == []


def test_disturb_reports_peak_t95_and_final_offset_and_draws_the_rows(tmp_path):
    code, data, _ = cli(tmp_path, "disturb", "--directions", "90", "--trials", "1",
                        "--settle", "2", "--duration", "8", "--json")
    assert code == 0
    (trial,) = data["trials"]
    assert trial["direction_deg"] == 90 and trial["peak_mm"] > 20.0
    assert 0.0 < trial["t95_s"] < 8.0 and trial["final_offset_mm"] < 0.05 * trial["peak_mm"]
    assert data["t95_max_s"] == trial["t95_s"]
    assert Path(data["figure"]).exists()
    events = [e.data["event"] for e in read_recording(data["recording"]).events()]
    assert "pushed" in events


@pytest.mark.parametrize(("directions", "words"), [
    ("0,400", "-360..360 (got 400)"), ("0,east", "expected degrees values"), ("nan", "finite")])
def test_bad_directions_are_usage_errors_naming_the_option(tmp_path, directions, words):
    code, data, stderr = cli(tmp_path, "disturb", "--directions", directions, "--json")
    assert code == 2 and "--directions" in stderr and words in stderr
    assert data["status"] == "error" and runs(tmp_path) == []


# ---------------------------------------------------------------------- --plot
QUICK_DISTURB = ("disturb", "--directions", "0", "--trials", "1", "--settle", "1",
                 "--duration", "2")


def _quick(command: str, short_file: Path) -> tuple[str, ...]:
    return (("trace", str(short_file), "--segment", "J", "--dwell", "0.5")
            if command == "trace" else QUICK_DISTURB)


@pytest.mark.parametrize("command", ["trace", "disturb"])
@pytest.mark.parametrize(("plot", "words"), [
    ("missing/folder/x.png", "is not an existing folder"),
    ("out.txt", "use a .png name"),
    ("myfig", "use a .png name"),
    ("a_folder", "is a folder"),
    ("a_folder.png", "is a folder"),
])
def test_a_bad_plot_path_is_refused_before_anything_moves(tmp_path, short_file, command,
                                                          plot, words):
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "a_folder.png").mkdir()
    code, data, stderr = cli(tmp_path, *_quick(command, short_file), "--plot",
                             str(tmp_path / plot), "--json")
    assert code == 2 and "'--plot'" in stderr and words in stderr
    assert data["status"] == "error" and runs(tmp_path) == []


@pytest.mark.parametrize("command", ["trace", "disturb"])
def test_the_figure_reported_is_the_file_written(tmp_path, short_file, command):
    figure = tmp_path / "fig.png"
    code, data, _ = cli(tmp_path, *_quick(command, short_file), "--plot", str(figure), "--json")
    assert code == 0 and data["figure"] == str(figure) and figure.stat().st_size > 1000
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".png"] == ["fig.png"]


def test_a_figure_that_cannot_be_written_after_the_run_keeps_the_result(tmp_path, short_file,
                                                                      monkeypatch):
    from stewart_cli.analysis import tracking

    def refuse(*args: object) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tracking, "plot_trace", refuse)
    code, data, stderr = cli(tmp_path, *_quick("trace", short_file), "--plot",
                             str(tmp_path / "fig.png"), "--json")
    assert code == 2 and "--plot" in stderr and "cannot write the figure" in stderr
    assert data["figure"] is None and data["segments"][0]["name"] == "J"
    assert data["recording"] is not None

# ---------------------------------------------------------------------- library-level stops
@pytest.fixture
def twin():
    session = Session(SessionOptions(calibration_dir=CALIBRATION, backend="sim"))
    yield session
    session.close()


def letter(n: int = 4) -> Trajectory:
    waypoints = np.array([[0.0, 0.01 * k] for k in range(n)])
    return Trajectory("T", "ball", (Segment("I", waypoints, 2.0),))


def tilt_deg(session: Session) -> float:
    pose, home = session.platform.true_pose, session.kinematics.home
    return math.degrees(max(abs(pose.roll - home.roll), abs(pose.pitch - home.pitch)))


def test_a_lost_ball_levels_the_plate_then_stops_with_exit_5(twin, tmp_path):
    control = CONTROL.ball
    platform = twin.platform
    platform.place_object("ball", (0.0, 0.0))
    task = Balance(Reference(np.array([0.04, 0.0])), 30.0, control)
    removed = []

    def watch(t, sequence, done):  # noqa: ANN001
        if t > 4.0 and not removed:
            removed.append(platform.object_state.position)
            platform.remove_object()

    recorder = Recorder(tmp_path / "lost.rrd", "balance")
    with pytest.raises(ObjectLostError) as caught:
        run_levelled(platform, twin.kinematics, [BallControl(task, twin.kinematics, control)],
                     recorder, watch=watch)
    assert caught.value.exit_code == 5
    seen = re.search(r"ball lost at \((-?\d+), (-?\d+)\) mm", str(caught.value))
    assert seen is not None  # where it was last seen: where it was taken, to the camera's noise
    assert np.allclose([float(seen[1]), float(seen[2])], removed[0] * 1000, atol=1.5)
    assert platform.clock.now() == pytest.approx(4.0 + control.lost_s, abs=0.2)
    assert tilt_deg(twin) < 0.5  # levelled before it gave up
    result = read_recording(tmp_path / "lost.rrd").result
    assert result["stopped_by"] == "fault" and "ball lost" in result["stop_reason"]


def test_the_controller_sleeps_through_the_ticks_that_cannot_see_a_new_frame(twin):
    """45 Hz frames on a 100 Hz tick grid: after a frame the next tick (10 ms on) cannot see
    the next one (22 ms on), so the controller sleeps it: about 1.2 ticks per frame, not 2."""
    twin.platform.place_object("ball", (0.0, 0.0))
    task = Balance(Reference(np.zeros(2)), 6.0, CONTROL.ball)
    start = twin.platform.clock.now()
    outcome = run_levelled(twin.platform, twin.kinematics,
                           [BallControl(task, twin.kinematics, CONTROL.ball)])
    frames = (twin.platform.clock.now() - start) * 45.0
    assert outcome.loop.ticks < 1.4 * frames
    assert outcome.loop.slept > 0.6 * frames
    assert task.result is not None and task.result.rms_mm < 3.0


def test_an_estop_mid_letter_stops_the_trace_and_the_recording_says_so(twin, tmp_path):
    platform = twin.platform
    partial: list[TraceResult] = []

    def progress(done, total, what):  # noqa: ANN001
        if "waypoint 2" in what:
            platform.emergency_stop("test e-stop")

    with pytest.raises(EStopError) as caught:
        run_trace(platform, twin.kinematics, letter(), CONTROL.ball, "ball",
                  recorder=Recorder(tmp_path / "estop.rrd", "trace"), progress=progress,
                  partial=partial)
    assert caught.value.exit_code == 4
    result = read_recording(tmp_path / "estop.rrd").result
    assert result["stopped_by"] == "estop"
    assert partial[0].trials[0].visited in (1, 2)
    platform.latch.clear()


def test_ctrl_c_mid_letter_levels_the_plate_and_keeps_what_was_done(twin, tmp_path):
    platform = twin.platform
    partial: list[TraceResult] = []

    def progress(done, total, what):  # noqa: ANN001
        if "waypoint 3" in what:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_trace(platform, twin.kinematics, letter(), CONTROL.ball, "ball",
                  recorder=Recorder(tmp_path / "stop.rrd", "trace"), progress=progress,
                  partial=partial)
    platform.clock.sleep_until(platform.clock.now() + 1.0)
    assert tilt_deg(twin) < 0.5
    assert read_recording(tmp_path / "stop.rrd").result["stopped_by"] == "interrupted"
    (trial,) = partial[0].trials
    assert trial.visited == 2 and trial.mse_cm2 is not None


def test_a_push_cut_short_by_ctrl_c_is_not_judged_not_rejected(twin, tmp_path):
    """Ctrl-C just after the push: the command said 'some pushes were not rejected within the
    trial', `stewart runs` '1 push, none rejected': the ball was not given the time to be."""
    from stewart_cli.experiments.disturb import run_disturb

    def progress(done, total, what):  # noqa: ANN001
        if "rejecting" in what:
            raise KeyboardInterrupt

    path = tmp_path / "runs" / "stop.rrd"
    path.parent.mkdir()
    partial: list[Any] = []
    with pytest.raises(KeyboardInterrupt):
        run_disturb(twin.platform, twin.kinematics, CONTROL.ball, "ball", [0.0], 1, 0.3, 2.0,
                    8.0, recorder=Recorder(path, "disturb"), progress=progress,
                    partial=partial)
    (trial,) = partial[0].trials
    assert trial.pushed and not trial.complete and trial.summary()["complete"] is False
    code, listing, _ = cli(tmp_path, "runs", "--json")
    assert listing["runs"][0]["headline_text"] == "1 push, 1 cut short"
    code, report, _ = cli(tmp_path, "report", str(path), "--out", str(tmp_path / "report"),
                          "--json")
    assert code == 0 and "| cut short |" in (tmp_path / "report" / "report.md").read_text()


def test_the_report_marks_a_trial_cut_short_by_ctrl_c(twin, tmp_path):
    def progress(done, total, what):  # noqa: ANN001
        if "waypoint 3" in what:
            raise KeyboardInterrupt

    path = tmp_path / "runs" / "stop.rrd"
    path.parent.mkdir()
    with pytest.raises(KeyboardInterrupt):
        run_trace(twin.platform, twin.kinematics, letter(), CONTROL.ball, "ball",
                  recorder=Recorder(path, "trace"), progress=progress)
    code, report, _ = cli(tmp_path, "report", str(path), "--out", str(tmp_path / "report"),
                          "--json")
    assert code == 0
    text = (tmp_path / "report" / "report.md").read_text()
    assert "| I | 1 | 2/4, interrupted |" in text and "cut short" in text
    code, summary, _ = cli(tmp_path, "replay", str(path), "--json")
    (trial,) = summary["metrics"]["trials"]
    assert trial["complete"] is False and (trial["visited"], trial["waypoints"]) == (2, 4)
    assert summary["metrics"]["headline"]["cut_short"] == 1
    code, listing, _ = cli(tmp_path, "runs", "--json")
    assert "1 cut short" in listing["runs"][0]["headline_text"]


class _Stream:
    """Collects what the viewer scene logs (entity paths)."""

    def __init__(self) -> None:
        self.entities: set[str] = set()

    def log(self, entity: str, *args: object, **kwargs: object) -> None:
        self.entities.add(entity)

    def send_columns(self, entity: str, *args: object, **kwargs: object) -> None:
        self.entities.add(entity)


def test_the_viewer_scene_shows_the_set_point(tmp_path, short_file):
    from stewart_cli.replay import view

    code, data, _ = cli(tmp_path, "trace", str(short_file), "--segment", "J", "--json")
    assert code == 0
    stream = _Stream()
    view._log_scene(stream, read_recording(data["recording"]))
    assert {view.SETPOINT, view.BALL} <= stream.entities


def test_runs_and_report_show_the_trace_and_the_disturbance(tmp_path, short_file):
    assert cli(tmp_path, "trace", str(short_file), "--segment", "J", "--trials", "2",
               "--json")[0] == 0
    assert cli(tmp_path, "disturb", "--directions", "0", "--trials", "1", "--settle", "2",
               "--duration", "6", "--json")[0] == 0
    code, listing, _ = cli(tmp_path, "runs", "--json")
    texts = {row["command"].split()[0] if row.get("command") else row["id"]: row["headline_text"]
             for row in listing["runs"]}
    assert any("MSE" in (text or "") and "2 trials" in text for text in texts.values()), texts
    assert any("t95 mean" in (text or "") for text in texts.values()), texts
    ids = [row["id"] for row in listing["runs"]]
    code, report, _ = cli(tmp_path, "report", *ids, "--out", str(tmp_path / "report"), "--json")
    assert code == 0
    assert set(report["sections"]) == {"Waypoint tracing: MSE per segment and trial",
                                       "Disturbance rejection: t95 per push"}
    names = {Path(f).name for f in report["figures"]}
    assert any(n.endswith("_letters.png") for n in names)
    assert any(n.endswith("_pushes.png") for n in names)
    text = (tmp_path / "report" / "report.md").read_text()
    assert "| J | 1 | 2 |" in text and "| 0.00 | 1 |" in text


def test_on_hardware_the_push_is_detected_from_the_ball_speed():
    """No twin to push: the trial waits after the settle and takes the first measurement
    faster than DETECT_SPEED as the push."""
    from stewart_cli.experiments.ball_control import Measurement
    from stewart_cli.experiments.disturb import DETECT_SPEED, DisturbTrial

    control = CONTROL.ball
    trial = DisturbTrial(90.0, 1, control, settle_s=1.0, duration_s=2.0, push=None)

    class Hardware:  # not a SimPlatform: no truth, no impulse
        pass

    trial.begin(Hardware(), 0.0)  # type: ignore[arg-type]
    still = np.zeros(2)
    events = []
    for k in range(1, 400):
        t = k * 0.01
        moving = t >= 2.0
        velocity = np.array([0.0, 2 * DETECT_SPEED]) if moving else still
        position = np.array([0.0, 0.2 * (t - 2.0)]) if moving else still
        step = trial.update(t, Measurement(t, position, velocity), True, (0.0, 0.0))
        events += [e["event"] for e in step.events]
        if step.done:
            break
    assert events == ["push_wanted", "pushed"]
    result = trial.result
    assert result.pushed and result.push_t == pytest.approx(2.0)
    assert result.peak_mm == pytest.approx(0.2 * 2.0 * 1000, rel=0.02)
    assert result.t95_s is None  # it never came back: not rejected


def test_a_waypoint_is_scored_over_the_last_quarter_of_its_dwell():
    from stewart_cli.experiments.ball_control import Measurement
    from stewart_cli.experiments.trace import TraceTrial

    segment = Segment("I", np.array([[0.0, 0.0], [0.01, 0.0]]), 4.0)
    control = replace(CONTROL.ball, settle_hold_s=0.0)
    trial = TraceTrial(segment, 1, control)

    class Hardware:
        pass

    trial.begin(Hardware(), 0.0)  # type: ignore[arg-type]
    started = None
    for k in range(0, 1000):
        t = k * 0.01
        index = trial.waypoint_index
        if index >= 0 and started is None:
            started = t
        target = segment.waypoints[max(index, 0)]
        late = started is not None and t - started - 4.0 * index >= 2.9  # the last 1.1 s
        offset = np.array([0.0, 0.002 if late or started is None else 0.01])  # 2 mm, else 10
        step = trial.update(t, Measurement(t, target + offset, np.zeros(2)), True, (0.0, 0.0))
        if step.done:
            break
    result = trial.result
    assert result.visited == 2
    assert result.waypoint_mse_cm2 == pytest.approx((0.04, 0.04), rel=0.05)  # (0.2 cm)^2
    assert result.mse_cm2 == pytest.approx(0.04, rel=0.05)


def test_advance_reached_leaves_once_the_scored_window_meets_the_tolerance():
    """The object sits 6 mm off each waypoint for its first second, then 1 mm off. It crosses
    into a 2 mm circle at 1 s; leaving then would score the approach (the stay's last quarter
    would hold 6 mm samples). It leaves once the last quarter's RMS is within 2 mm (about
    1.3 s), so each waypoint scores at most (2 mm)^2, far sooner than the 8 s dwell."""
    from stewart_cli.experiments.ball_control import Measurement
    from stewart_cli.experiments.trace import TraceTrial

    segment = Segment("I", np.array([[0.0, 0.0], [0.01, 0.0], [0.02, 0.0]]), 8.0)
    control = replace(CONTROL.puck, settle_hold_s=0.0, reached_tolerance=0.002,
                      reached_hold_s=0.1)
    trial = TraceTrial(segment, 1, control, advance="reached")

    class Hardware:
        pass

    trial.begin(Hardware(), 0.0)  # type: ignore[arg-type]
    arrived, stays = 0.0, []
    for k in range(2000):
        t = k * 0.02
        index = trial.waypoint_index
        if index >= 0 and len(stays) < index:
            stays.append(t - arrived)
            arrived = t
        target = segment.waypoints[max(index, 0)]
        off = 0.006 if index >= 0 and len(stays) == index and t - arrived < 1.0 else 0.001
        step = trial.update(t, Measurement(t, target + np.array([0.0, off]), np.zeros(2)), True,
                            (0.0, 0.0))
        if step.done:
            break
    result = trial.result
    assert result.visited == 3
    assert all(m <= 0.04 for m in result.waypoint_mse_cm2)
    assert result.duration_s == pytest.approx(3 * 1.3, abs=0.3)


def test_rejection_metrics():
    from stewart_cli.experiments.disturb import rejection_metrics

    t = np.linspace(10.0, 20.0, 1001)
    distance = 80.0 * np.exp(-(t - 10.0))  # mm: 5 % of the peak at ln(20) = 3.0 s
    peak, t95, final = rejection_metrics(t, distance, push_t=10.0)
    assert peak == pytest.approx(80.0)
    assert t95 == pytest.approx(np.log(20.0), abs=0.02)
    assert final == pytest.approx(np.mean(distance[t >= 19.0]))


def test_a_trial_approaches_its_start_at_the_approach_speed_while_settling():
    """The object first seen 100 mm from the segment's start: the settle's set point moves
    toward the start at approach_speed (30 mm/s) and stays there once reached."""
    from stewart_cli.experiments.ball_control import Measurement
    from stewart_cli.experiments.trace import TraceTrial

    start = np.array([0.06, 0.08])
    segment = Segment("I", np.array([start, [0.0, 0.0]]), 4.0)
    trial = TraceTrial(segment, 1, replace(CONTROL.puck, approach_speed=0.03))

    class Hardware:
        pass

    trial.begin(Hardware(), 0.0)  # type: ignore[arg-type]
    here = Measurement(0.0, np.zeros(2), np.zeros(2))  # the object stays put: never settles
    assert trial.update(0.0, None, False, (0.0, 0.0)).setpoint.tolist() == start.tolist()
    points = {t: trial.update(t, replace(here, stamp=t), True, (0.0, 0.0)).setpoint
              for t in (1.0, 2.0, 3.0, 5.0)}
    assert np.allclose(points[1.0], [0.0, 0.0])  # first seen at 1 s: the ramp starts there
    assert np.allclose(points[2.0], 0.3 * start)  # 30 mm of the 100
    assert np.allclose(points[3.0], 0.6 * start)
    assert np.allclose(points[5.0], start)  # reached by 4.33 s, held
    jumped = TraceTrial(segment, 1, replace(CONTROL.puck, approach_speed=0.0))
    jumped.begin(Hardware(), 0.0)  # type: ignore[arg-type]
    assert jumped.update(1.0, here, True, (0.0, 0.0)).setpoint.tolist() == start.tolist()


@pytest.mark.parametrize("seed", [3, 5, 10, 12])
def test_a_puck_settling_near_the_trackers_edge_is_kept_with_the_camera_a_frame_late(
        calibration_copy, seed):
    """H's first waypoint is 125 mm out, 15 mm inside the tracker's reach. With the camera 3
    frames late (one more than the twin's) the puck used to stick a few millimetres off it,
    wind the integral up, break away 15-17 mm outward, out of view, and be lost: these seeds
    lost it, 10 of 30 in all. The cascade drops the integral at breakaway."""
    sim = calibration_copy / "sim.toml"
    sim.write_text(sim.read_text().replace("latency_frames = 2 ", "latency_frames = 3 "))
    letter = Segment("H", np.array([[-0.06, -0.11], [-0.06, -0.09]]), 4.0)
    trajectory = Trajectory("H", "puck", (letter,))
    with Session(SessionOptions(calibration_dir=calibration_copy, seed=seed)) as session:
        assert session.platform.sim_config.camera.latency_frames == 3
        result = run_trace(session.platform, session.kinematics, trajectory,
                           load_control_config(calibration_copy).puck, "puck", 1, "time")
    assert result.trials[0].settled and result.mse_cm2 < 0.1


# ---------------------------------------------------------------------- a run stopped early
def _stop_at_begin(monkeypatch: pytest.MonkeyPatch, task: type, starts: Callable[[Any], bool],
                   how: str) -> None:
    """As ``task``'s ``begin`` starts a part that ``starts``: the twin loses the ball (taken off
    the plate: out of view, so lost after lost_s) or the e-stop is pressed."""
    begin = task.begin

    def stopping(self: Any, platform: Any, t: float) -> None:
        begin(self, platform, t)
        if starts(self):
            if how == "lost":
                platform.remove_object()
            else:
                platform.emergency_stop("test e-stop")

    monkeypatch.setattr(task, "begin", stopping)


STOPS = [("lost", 5, "ball lost at"), ("estop", 4, "test e-stop")]


@pytest.mark.parametrize(("how", "code", "words"), STOPS, ids=["object-lost", "estop"])
def test_a_trace_stopped_by_a_fault_prints_and_draws_what_it_did(tmp_path, short_file,
                                                                 monkeypatch, how, code, words):
    """Finding 1: a fault after I's trial printed nothing but its error, with --json only
    {"status": "error", "error": ...}; now the result so far, its figure, then the error."""
    from stewart_cli.experiments.trace import TraceTrial

    _stop_at_begin(monkeypatch, TraceTrial, lambda task: task.segment.name == "J", how)
    got, data, stderr = cli(tmp_path, "trace", str(short_file), "--json")
    assert got == code and words in stderr
    assert data["status"] == "error" and words in data["error"]
    assert [s["name"] for s in data["segments"]] == ["I"] and data["mse_cm2"] is not None
    assert Path(data["figure"]).stat().st_size > 10_000
    assert read_recording(data["recording"]).result["stopped_by"] in ("fault", "estop")
    monkeypatch.setenv(STATE_DIR_ENV, str(tmp_path / "unlatched"))
    out = stewart(["--backend", "sim", "--calibration", str(CALIBRATION), "--runs",
                   str(tmp_path / "runs"), "trace", str(short_file)])
    assert out.code == code and out.stderr.count("\n") == 1
    assert "(stopped early)" in out.stdout and "│ I " in out.stdout and "figure:" in out.stdout


def test_a_trace_stopped_mid_trial_marks_that_trial_cut_short(tmp_path, short_file,
                                                             monkeypatch):
    """The live result said I had its 3 waypoints when the e-stop came at the second (only
    `stewart replay` said '1/3'): the table and the JSON now say the trial was cut short."""
    from stewart_cli.experiments.trace import TraceTrial

    begin, update = TraceTrial.begin, TraceTrial.update
    platforms: list[Any] = []

    def keeping(self: Any, platform: Any, t: float) -> None:
        platforms.append(platform)
        begin(self, platform, t)

    def stopping(self: Any, *args: Any) -> Any:
        if self.segment.name == "I" and self.waypoint_index == 1:
            platforms[-1].emergency_stop("test e-stop")
        return update(self, *args)

    monkeypatch.setattr(TraceTrial, "begin", keeping)
    monkeypatch.setattr(TraceTrial, "update", stopping)
    got, data, _ = cli(tmp_path, "trace", str(short_file), "--json")
    assert got == 4
    (segment,) = data["segments"]
    (trial,) = segment["trials"]
    assert (trial["visited"], trial["complete"], segment["waypoints"]) == (1, False, 3)
    monkeypatch.setenv(STATE_DIR_ENV, str(tmp_path / "unlatched"))
    out = stewart(["--backend", "sim", "--calibration", str(CALIBRATION), "--runs",
                   str(tmp_path / "runs"), "trace", str(short_file)])
    assert out.code == 4 and "│ I       │ 1/3, cut short │" in out.stdout


@pytest.mark.parametrize(("how", "code", "words"), STOPS[:1], ids=["object-lost"])
def test_a_disturb_stopped_by_a_fault_prints_and_draws_its_pushes(tmp_path, monkeypatch, how,
                                                                  code, words):
    from stewart_cli.experiments.disturb import DisturbTrial

    _stop_at_begin(monkeypatch, DisturbTrial, lambda task: task.direction_deg == 90, how)
    got, data, stderr = cli(tmp_path, "disturb", "--directions", "0,90", "--trials", "1",
                            "--settle", "1", "--duration", "2", "--json")
    assert got == code and words in stderr and words in data["error"]
    assert data["status"] == "error" and [t["direction_deg"] for t in data["trials"]] == [0]
    assert Path(data["figure"]).exists()


def test_a_balance_stopped_by_a_fault_prints_what_it_held(tmp_path, monkeypatch):
    """The hold had begun: its RMS so far, then the error line (exit 5)."""
    update = Balance.update
    begin = Balance.begin

    def keep_platform(self: Balance, platform: Any, t: float) -> None:
        self.platform = platform  # type: ignore[attr-defined]
        begin(self, platform, t)

    def lose_after_a_second(self: Balance, t: float, *args: Any) -> Any:
        if self._t0 is not None and t - self._t0 > 1.0:
            self.platform.remove_object()  # type: ignore[attr-defined]
        return update(self, t, *args)

    monkeypatch.setattr(Balance, "begin", keep_platform)
    monkeypatch.setattr(Balance, "update", lose_after_a_second)
    got, data, stderr = cli(tmp_path, "balance", "--duration", "5", "--json")
    assert got == 5 and "ball lost" in stderr and "ball lost" in data["error"]
    assert data["status"] == "error" and data["rms_mm"] is not None
    assert 0.9 < data["duration_s"] < 2.5 and data["recording"] is not None
    out = stewart(["--backend", "sim", "--calibration", str(CALIBRATION), "--no-record",
                   "balance", "--duration", "5"])
    assert out.code == 5 and "of 5 s (stopped early): RMS error" in out.stdout


def test_balance_says_when_the_object_had_not_settled(capsys):
    """Finding 3: a settle that timed out printed only the RMS; the JSON said settled false."""
    from stewart_cli.cli.ball_cmds import DONE, _print_balance
    from stewart_cli.experiments.ball_control import Path as BallPath

    result = BalanceResult(Reference(np.zeros(2)), 5.0, False, 6.17, None,
                           BallPath(np.zeros(0), np.zeros((0, 2))))
    _print_balance("ball", 5.0, result, None, None, False, DONE)
    out = capsys.readouterr().out
    assert "RMS error 6.17 mm" in out and "not settled" in out and "60 s" in out
    _print_balance("ball", 5.0, replace(result, settled=True), None, None, False, DONE)
    assert "not settled" not in capsys.readouterr().out


# ---------------------------------------------------------------------- a peak out of view
def test_a_peak_while_the_ball_was_out_of_view_is_flagged_a_lower_bound(tmp_path):
    """Finding 2: a 1 m/s push takes the ball past the tracked area (out of view for about
    0.1 s); its peak is the last one seen, so it is said to be a lower bound."""
    argv = ("disturb", "--directions", "90", "--trials", "1", "--push-speed", "1.0",
            "--settle", "1", "--duration", "2")
    got, data, _ = cli(tmp_path, "--no-record", *argv, "--json")
    (trial,) = data["trials"]
    assert got == 0 and trial["peak_is_lower_bound"] is True and 0.03 < trial["unseen_s"] < 0.3
    out = stewart(["--backend", "sim", "--calibration", str(CALIBRATION), "--no-record",
                   *argv])
    assert f"≥{trial['peak_mm']:.3f}" in out.stdout and "lower bound" in out.stdout
    assert re.search(r"│\s+90 │ 1 ", out.stdout), out.stdout  # the direction as typed


class NotATwin:
    """A platform without the twin's truth or impulse (hardware, to a trial)."""


def test_a_trial_counts_the_time_the_ball_was_unseen_after_the_push():
    trial = DisturbTrial(0.0, 1, replace(CONTROL.ball, settle_hold_s=0.0), 0.0, 1.0,
                         push=lambda direction: None)
    trial.begin(NotATwin(), 0.0)  # type: ignore[arg-type]
    seen = Measurement(0.0, np.zeros(2), np.zeros(2))
    trial.update(0.0, seen, True, (0.0, 0.0))  # settled: pushed
    for k in range(1, 51):  # 10 ms ticks: seen, then unseen from 0.2 s to 0.3 s
        t = 0.01 * k
        trial.update(t, None if 0.2 < t <= 0.3 else replace(seen, stamp=t), True, (0.0, 0.0))
    result = trial.result
    assert result is not None and result.unseen_s == pytest.approx(0.1, abs=0.011)
    assert result.summary()["peak_is_lower_bound"] is True


def pushed_trial(peak: float, wander: float = 0.0005) -> DisturbTrial:
    """A trial (no twin) whose ball wanders +-``wander`` (m) about the centre throughout: at
    rest for 2 s, then pushed out to ``peak`` (m) along x and back in 1.5 s."""
    trial = DisturbTrial(0.0, 1, replace(CONTROL.ball, settle_hold_s=2.0), 0.0, 5.0,
                         push=lambda direction: None)
    trial.begin(NotATwin(), 0.0)  # type: ignore[arg-type]
    push_t = None
    for k in range(800):  # 10 ms ticks
        t = 0.01 * k
        since = 0.0 if push_t is None else t - push_t
        x = (peak * math.sin(math.pi * since / 1.5) if since < 1.5 else 0.0) + wander * (-1) ** k
        trial.update(t, Measurement(t, np.array([x, 0.0]), np.zeros(2)), True, (0.0, 0.0))
        push_t = trial.result.push_t if trial.result is not None else None
    return trial


def test_a_push_below_the_resting_noise_is_not_judged():
    """A push whose 5 % lies within the ball's wander at rest was called not rejected (or
    rejected whenever the wander last left the band); it is now not judged, and a push well
    above the noise is judged as before."""
    small, large = pushed_trial(0.005).result, pushed_trial(0.05).result
    assert small is not None and large is not None
    assert small.noise_mm == pytest.approx(0.5) and large.noise_mm == pytest.approx(0.5)
    assert small.below_noise and not small.judged and small.t95_s is None
    assert small.summary()["below_noise"] is True and small.summary()["noise_mm"] == 0.5
    assert not large.below_noise and large.judged and large.t95_s is not None
    result = DisturbResult("ball", 0.4, (small, large))
    assert result.t95_mean_s == large.t95_s == result.t95_max_s  # the small one says nothing
    assert DisturbResult("ball", 0.01, (small,)).t95_mean_s is None


def test_disturb_says_a_push_below_the_noise_was_not_judged(tmp_path):
    """A 0.01 m/s push moves the ball 1.5-2.5 mm: 5 % of that is under the ball's wander at
    rest, so the text, the JSON, `runs` and the report say 'below noise', not 'not rejected'."""
    argv = ("disturb", "--directions", "0", "--trials", "1", "--push-speed", "0.01",
            "--settle", "2", "--duration", "5")
    code, data, _ = cli(tmp_path, *argv, "--json")
    (trial,) = data["trials"]
    assert code == 0 and trial["below_noise"] is True and trial["t95_s"] is None
    assert 0.05 * trial["peak_mm"] <= 2.0 * trial["noise_mm"]
    out = stewart(["--backend", "sim", "--calibration", str(CALIBRATION), "--no-record", *argv])
    assert "below the measurement noise: not judged" in out.stdout
    assert "not rejected" not in out.stdout and "below noise" in out.stdout
    code, listing, _ = cli(tmp_path, "runs", "--json")
    assert listing["runs"][0]["headline_text"] == "1 push, 1 below noise"
    code, _, _ = cli(tmp_path, "report", data["recording"], "--out", str(tmp_path / "report"),
                     "--json")
    text = (tmp_path / "report" / "report.md").read_text()
    assert code == 0 and "| below noise |" in text


def test_a_run_refused_before_it_did_anything_prints_only_its_error(tmp_path, short_file):
    """The e-stop latched from before: no empty 'stopped early' table, just the error."""
    cli(tmp_path, "estop", "--json")
    got, data, stderr = cli(tmp_path, "trace", str(short_file), "--json")
    assert got == 4 and "latched" in stderr and set(data) == {"status", "error"}


@pytest.mark.parametrize("at", [(0.125, 0.0), (0.0, 0.125)])
def test_the_ball_is_held_125_mm_out_after_approaching_from_the_centre(twin, at):
    """125 mm out is inside the usable 135 mm. A set point there at once ran the ball at the
    outer loop's 150 mm/s and it overshot 30-50 mm, past the tracker's 140 mm (exit 5); it
    approaches at approach_speed and overshoots a few millimetres."""
    twin.platform.place_object("ball", (0.0, 0.0))
    task = Balance(Reference(np.array(at)), 1.0, CONTROL.ball)
    farthest = [0.0]

    def watch(t, sequence, done):  # noqa: ANN001
        farthest[0] = max(farthest[0], float(np.linalg.norm(twin.platform.object_state.position)))

    run_levelled(twin.platform, twin.kinematics,
                 [BallControl(task, twin.kinematics, CONTROL.ball)], watch=watch)
    assert task.result is not None and task.result.settled and task.result.rms_mm < 3.0
    assert farthest[0] < 0.132


def test_a_ball_trial_starts_where_the_last_one_left_the_plate_125_mm_out(calibration_copy):
    """H ends 125 mm out where E starts. The inner integrals hold the plate's offset from level
    (seed 1: 1.7 deg); a trial that started them from zero let the ball roll outward past the
    tracker at E's start. The run's trials share one cascade."""
    first = Segment("A", np.array([[0.06, -0.09], [0.06, -0.11]]), 3.0)
    second = Segment("B", np.array([[0.06, -0.11], [0.04, -0.11]]), 1.0)
    trajectory = Trajectory("AB", "ball", (first, second))
    with Session(SessionOptions(calibration_dir=calibration_copy, seed=1)) as session:
        result = run_trace(session.platform, session.kinematics, trajectory, CONTROL.ball,
                           "ball", 1, "time")
    assert [(t.settled, t.visited) for t in result.trials] == [(True, 2), (True, 2)]
