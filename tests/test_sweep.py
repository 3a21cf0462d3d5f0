"""`stewart sweep` and sweep recordings read by `stewart bode`: the protocol, the workspace check,
the recording's layout, analysis against known answers, and one-line errors for bad input."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.analysis.bode import bode
from stewart_cli.analysis.sources import read_sweeps
from stewart_cli.errors import ConfigError, UnreachablePoseError
from stewart_cli.experiments.sweep import (
    BLOCK_EVENT,
    RECORDING_KIND,
    check_sweep,
    plan_sweep,
)
from stewart_cli.geometry import Pose
from stewart_cli.platform.types import Observation, PlateFrame
from stewart_cli.recording import Recorder, read_recording, schema

from clirun import assert_contract, stewart

PNG = b"\x89PNG\r\n\x1a\n"
QUICK = ["--freqs", "1:4:3", "--seconds", "2", "--gap", "0.5"]


def sweep_json(tmp_path: Path, *args: str) -> dict:
    argv = ["--runs", str(tmp_path), "sweep", *args, "--json"]
    result = stewart(argv)
    data = assert_contract(result, argv)
    assert result.code == 0, result.stderr
    return data


# ------------------------------------------------------------------ the protocol
def test_the_default_plan_is_the_papers_protocol(kinematics):
    plan = plan_sweep("roll", kinematics.home)
    f = np.array(plan.frequencies_hz)
    assert len(f) == 30 and f[0] == pytest.approx(0.1) and f[-1] == pytest.approx(30.0)
    assert np.allclose(np.diff(np.log(f)), np.log(300.0) / 29)  # constant spacing in log
    assert math.degrees(plan.amplitude) == pytest.approx(3.40)  # 10 % of 34.0 deg
    assert plan.centre.z - kinematics.home.z == pytest.approx(0.2 * 0.079)
    assert (plan.seconds, plan.gap_s, plan.rate_hz) == (60.0, 3.0, 100.0)
    assert plan.duration_s == pytest.approx(30 * 63.0)
    assert math.degrees(plan_sweep("pitch", kinematics.home).amplitude) == pytest.approx(3.43)
    assert math.degrees(plan_sweep("yaw", kinematics.home).amplitude) == pytest.approx(2.97)


def test_a_block_commands_the_centre_plus_the_sine_on_its_axis_only(kinematics):
    plan = plan_sweep("pitch", kinematics.home, (2.0, 4.0), seconds=1.0)
    poses = plan.block_poses(2.0)
    t = np.arange(100) / 100.0
    assert np.allclose(poses[:, 4], plan.amplitude * np.sin(2 * np.pi * 2.0 * t))
    centre = plan.centre.as_array()
    assert np.allclose(poses[:, [0, 1, 2, 3, 5]], centre[[0, 1, 2, 3, 5]])


def test_the_check_names_the_frequency_the_time_and_the_joint(kinematics, config):
    plan = plan_sweep("roll", kinematics.home, (0.5, 2.0), amplitude_pct=60.0, seconds=2.0)
    with pytest.raises(UnreachablePoseError) as caught:
        check_sweep(plan, kinematics, config.max_speed)
    message = str(caught.value)
    assert "0.5 Hz at t = " in message and "joint " in message and "nothing moved" in message
    # the time it names is the first pose out of reach: the pose just before it is reachable
    t = float(message.split("t = ")[1].split(" s")[0])
    before = plan.block_poses(0.5)[round(t * 100) - 1]
    assert kinematics.ik(Pose.from_array(before)).ok
    assert not kinematics.ik(Pose.from_array(plan.block_poses(0.5)[round(t * 100)])).ok


def test_the_check_reports_where_the_sine_asks_for_more_than_the_servos_speed(kinematics,
                                                                              config):
    plan = plan_sweep("roll", kinematics.home, (0.5, 2.0, 8.0, 16.0), seconds=1.0)
    demand = check_sweep(plan, kinematics, config.max_speed).demand
    speeds = np.degrees(demand.peak_joint_speed)
    assert np.all(np.diff(speeds) > 0)  # the demand grows with frequency
    # a sine of amplitude A at f asks up to 2 pi f A of the joint: proportional to f
    assert speeds[3] / speeds[1] == pytest.approx(8.0, rel=0.05)
    assert demand.limited_from_hz == next(f for f, s in zip(plan.frequencies_hz, speeds,
                                                            strict=True)
                                          if s > config.limits.max_speed_deg_s)
    # a -3 dB crossing where the speed limit answers is the servos', and the note says what
    # the paper's 16 Hz would ask of a joint: what the 16 Hz block asks
    assert demand.bandwidth_note(None) is None
    assert demand.bandwidth_note(demand.limited_from_hz - 0.1) is None
    note = demand.bandwidth_note(demand.limited_from_hz + 0.5)
    asked = float(re.search(r"about (\d+) deg/s", note).group(1))
    assert asked == pytest.approx(speeds[3], rel=0.05) and "not the plate's" in note


# ------------------------------------------------------------------ on the twin
@pytest.fixture(scope="module")
def quick_sweep(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("sweep")
    return sweep_json(folder, "roll", *QUICK)


def test_a_sweep_is_recorded_with_a_block_event_per_frequency(quick_sweep):
    data = quick_sweep
    recording = read_recording(data["recording"])
    assert recording.meta["kind"] == RECORDING_KIND and not recording.truncated
    assert recording.meta["sweep"]["axis"] == "roll"
    blocks = [e.data for e in recording.events() if e.data.get("event") == BLOCK_EVENT]
    assert [b["frequency_hz"] for b in blocks] == pytest.approx([1.0, 2.0, 4.0])
    commanded = recording.series("plate/commanded_mm_deg")
    for block in blocks:
        inside = (commanded.t >= block["start_s"] - 1e-6) & (commanded.t <= block["end_s"] + 1e-6)
        assert inside.sum() == 200  # 2 s at the loop's 100 Hz
        roll = commanded.values[inside, 3]
        assert roll.max() == pytest.approx(3.4, abs=0.01)  # 10 % of 34 deg
        assert block["end_s"] - block["start_s"] == pytest.approx(1.99)
    # the blocks are apart by the gap (at least) and the camera saw the whole sweep
    starts = [b["start_s"] for b in blocks]
    ends = [b["end_s"] for b in blocks]
    assert all(s - e >= 0.5 for s, e in zip(starts[1:], ends[:-1], strict=False))
    observed = recording.observations()
    assert np.isfinite(observed.plate_pose[:, 3]).all() and observed.t[-1] > ends[-1]


def test_the_sweep_prints_the_bode_of_its_own_recording_and_draws_it_beside(quick_sweep):
    data = quick_sweep
    assert data["completed"] == data["total"] == 3
    figure = Path(data["figure"])
    assert figure.parent == Path(data["recording"]).parent and figure.read_bytes()[:8] == PNG
    again = stewart(["bode", data["recording"], "--json"])
    assert again.code == 0
    assert json.loads(again.stdout)["magnitude_db"] == data["bode"]["magnitude_db"]


def test_the_sweep_figure_marks_the_frequencies_the_text_warns_are_speed_limited(
        tmp_path, monkeypatch):
    """The figure's hollow markers are the list the warning is made from: 4 Hz at 10 % of
    roll asks a joint for more than its calibrated speed (8 Hz too), 2 Hz does not."""
    marked: list[dict] = []
    monkeypatch.setattr("stewart_cli.analysis.figures.plot_bode",
                        lambda results, path, speed_limited=None: marked.append(speed_limited))
    data = sweep_json(tmp_path, "roll", "--freqs", "2:8:3", "--seconds", "1", "--gap", "0.5")
    assert data["speed_limited_hz"] == [4.0, 8.0] and data["speed_limited_from_hz"] == 4.0
    assert len(marked) == 1 and list(marked[0]) == ["roll"]
    assert marked[0]["roll"] == pytest.approx((4.0, 8.0))
    # its -3 dB crossing (about 4.2 Hz) is the servos': the note says so beside it
    assert data["bode"]["bandwidth_hz"] >= 4.0
    assert any("not the plate's" in note for note in data["bode"]["notes"])
    report = stewart(["report", data["recording"], "--out", str(tmp_path / "report")])
    assert report.code == 0, report.stderr
    assert "not the plate's" in (tmp_path / "report" / "report.md").read_text()  # as it said
    # and `stewart bode` on the recording says it too, and marks the same frequencies
    again = stewart(["bode", data["recording"], "--plot", str(tmp_path / "again.png"),
                     "--json"])
    assert again.code == 0, again.stderr
    assert json.loads(again.stdout)["notes"] == data["bode"]["notes"]
    assert len(marked) == 3 and marked[1] == marked[2] == marked[0]


def test_the_bode_figure_draws_speed_limited_frequencies_hollow_with_a_legend_entry(
        tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from stewart_cli.analysis.bode import BodeResult
    from stewart_cli.analysis.figures import SPEED_LIMITED, plot_bode

    saved: list[Figure] = []
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: saved.append(self))
    result = BodeResult(np.array([1.0, 2.0, 4.0, 8.0]), np.array([0.0, -1.0, -4.0, -9.0]),
                        np.array([-10.0, -30.0, -90.0, -170.0]), 3.0, None, "fit", 0.0)
    plot_bode({"roll": result}, tmp_path / "b.png", {"roll": [4.0, 8.0]})
    for axes in saved[0].axes:
        (line,) = [ln for ln in axes.get_lines() if ln.get_label() == SPEED_LIMITED]
        assert list(line.get_xdata()) == [4.0, 8.0] and line.get_markerfacecolor() == "white"
        assert SPEED_LIMITED in [t.get_text() for t in axes.get_legend().get_texts()]


def test_a_sweep_not_recorded_still_prints_its_bode(quick_sweep):
    """--no-record: the run keeps the samples a recording would hold, and they give the same
    Bode as the recorded run of the same sweep; no figure (it is drawn beside a recording)."""
    argv = ["--no-record", "sweep", "roll", *QUICK, "--json"]
    result = stewart(argv)
    data = assert_contract(result, argv)
    assert result.code == 0 and data["recording"] is None and data["figure"] is None
    for key in ("freq_hz", "magnitude_db", "phase_deg"):
        assert data["bode"][key] == pytest.approx(quick_sweep["bode"][key], abs=0.05), key
    text = stewart(["--no-record", "sweep", "roll", "--freqs", "2:4:2", "--seconds", "1",
                    "--gap", "0.2"])
    out = " ".join(text.stdout.split())
    assert text.code == 0 and "roll: bandwidth (-3 dB)" in out and "no Bode" not in out
    assert "figure: none (--no-record" in out


def test_a_sweep_without_a_gap_runs_every_block():
    """--gap 0 (in the help's 0..60 s): the servos still trail the ramp to the centre when the
    next block begins; that is no stalled servo (it was exit 5 after the first block)."""
    argv = ["--no-record", "sweep", "roll", "--freqs", "1:10:3", "--seconds", "2", "--gap", "0",
            "--json"]
    result = stewart(argv)
    data = assert_contract(result, argv)
    assert result.code == 0, result.stderr
    assert data["completed"] == data["total"] == 3


def test_a_sweep_from_above_the_modes_does_not_blame_its_gain_on_the_ik(tmp_path):
    """The lowest block's gain is the IK's static error only where the plate is quasi-static;
    at 20 Hz it is the resonance's, and the note says only what the bandwidth is against."""
    result = stewart(["--runs", str(tmp_path), "sweep", "roll", "--freqs", "20:30:2",
                      "--seconds", "1", "--gap", "0.2", "--amplitude-pct", "0.75"])
    assert result.code == 0, result.stderr
    text = " ".join(result.stdout.split())
    assert "the lowest frequency's gain is" in text and "static error" not in text


def test_the_twin_follows_a_slow_roll_and_lags_a_fast_one(quick_sweep):
    bode_summary = quick_sweep["bode"]
    magnitude, phase = bode_summary["magnitude_db"], bode_summary["phase_deg"]
    # 1 Hz is below the plate's modes (4 Hz and up) and the servos' 18 Hz: the plate follows
    # within the rigid IK's error (a few dB) and lags by some degrees (9 ms of latency and
    # zero-order hold, the servo loop, the first plate mode)
    assert -3.5 < magnitude[0] < 0.5 and -25.0 < phase[0] < 0.0
    # at 4 Hz the 3.4 deg sine asks for more than the servos' speed: less gain and more lag,
    # though the lightly damped sway and tilt modes near 4 Hz give some of the gain back
    assert magnitude[2] < magnitude[0] - 0.3 and phase[2] < phase[0] - 20.0


# ------------------------------------------------------------------ reading recordings
def write_sweep_recording(path: Path, frequencies: list[float], gain: float, delay_s: float,
                          seconds: float = 3.0, camera_hz: float = 45.0, jitter_s: float = 0.002,
                          seed: int = 0, publish_every: int = 0,
                          planned: list[float] | None = None, seen: bool = True) -> None:
    """A sweep recording of a known plant: measured roll = gain x commanded roll, delayed.
    ``planned``: the plan's frequencies in meta/run when the run stopped before them all.
    ``seen`` False: the camera never saw the plate (every observation without its pose).
    ``publish_every`` > 0: the camera's frames come at ``camera_hz`` and every
    ``publish_every``-th is published carrying the plate poses of the frames before it, as the
    pipeline publishes (0: observations at ``camera_hz`` without them, as recorded before)."""
    rng = np.random.default_rng(seed)
    amplitude = 3.4
    recorder = Recorder(path, RECORDING_KIND, {"sweep": {
        "axis": "roll", "frequencies_hz": planned if planned is not None else frequencies}})
    recorder.begin()
    t0, tick = 1.0, 0
    for frequency in frequencies:
        ticks = round(seconds * 100)
        end = t0 + (ticks - 1) / 100
        recorder.event(t0, tick, {"event": BLOCK_EVENT, "axis": "roll", "frequency_hz": frequency,
                                  "start_s": t0, "end_s": end})
        for k in range(ticks):
            roll = amplitude * math.sin(2 * math.pi * frequency * k / 100)
            recorder.commanded_pose(t0 + k / 100, tick + k, Pose.from_mm_deg(0, 0, 290, roll))
        stamps = np.arange(t0 - 0.5, end + 0.5, 1 / camera_hz)
        stamps = np.sort(stamps + rng.uniform(-jitter_s, jitter_s, len(stamps)))
        frames = []
        for stamp in stamps:
            roll = 0.3 + gain * amplitude * math.sin(2 * math.pi * frequency
                                                      * (stamp - t0 - delay_s))
            frames.append(PlateFrame(float(stamp), Pose.from_mm_deg(0, 0, 290, roll)))
            if not seen:
                recorder.observation(Observation(frames.pop().stamp, None))
            elif not publish_every:
                recorder.observation(Observation(frames[-1].stamp, frames.pop().pose))
            elif len(frames) == publish_every:
                recorder.observation(Observation(frames[-1].stamp, frames[-1].pose,
                                                 plate_frames=tuple(frames)))
                frames.clear()
        t0, tick = end + 2.0, tick + ticks + 200
    recorder.set_result(stopped_by="done")
    recorder.close()


def test_a_recording_of_a_known_plant_gives_its_gain_and_phase(tmp_path):
    path = tmp_path / "known.rrd"
    frequencies = [0.5, 2.0, 8.0, 14.0, 20.0]
    write_sweep_recording(path, frequencies, gain=0.5, delay_s=0.02)
    (sweep,) = read_sweeps(path)
    assert sweep.name == "roll" and sweep.notes == ()
    result = bode(sweep)
    assert np.allclose(result.magnitude_db, 20 * math.log10(0.5), atol=0.1)
    assert np.allclose(result.phase_deg, -360 * np.array(frequencies) * 0.02, atol=1.5)
    # the -180 deg crossing of a pure 20 ms delay is at 25 Hz: beyond this sweep
    assert result.phase180_hz is None


def test_frequencies_the_camera_cannot_resolve_are_left_out_with_a_note(tmp_path):
    path = tmp_path / "fast.rrd"
    write_sweep_recording(path, [1.0, 5.0, 25.0, 30.0], gain=1.0, delay_s=0.0)
    (sweep,) = read_sweeps(path)
    assert list(sweep.frequencies) == [1.0, 5.0]
    assert any("Nyquist" in note and "25, 30 Hz" in note for note in sweep.notes)


def test_every_frames_plate_pose_resolves_the_papers_whole_range(tmp_path):
    """Published at 45 Hz, the plate pose cannot show 25 or 30 Hz; the plate poses of every 90 Hz
    frame that each publication carries (camera/plate_frames_mm_deg) can, and are what is read."""
    path = tmp_path / "frames.rrd"
    frequencies = [1.0, 5.0, 20.0, 25.0, 30.0]
    write_sweep_recording(path, frequencies, gain=0.5, delay_s=0.01, camera_hz=90.0,
                          publish_every=2)
    recording = read_recording(path)
    assert len(recording.series(schema.CAMERA_PLATE_FRAMES_MM_DEG)) == pytest.approx(
        2 * len(recording.series(schema.PLATE_MEASURED_MM_DEG)), abs=1)
    (sweep,) = read_sweeps(path)
    assert list(sweep.frequencies) == frequencies and sweep.notes == ()
    result = bode(sweep)
    assert np.allclose(result.magnitude_db, 20 * math.log10(0.5), atol=0.1)
    assert np.allclose(result.phase_deg, -360 * np.array(frequencies) * 0.01, atol=2.0)


def test_bode_shows_the_notes_of_a_recording(tmp_path):
    path = tmp_path / "fast.rrd"
    write_sweep_recording(path, [1.0, 5.0, 25.0], gain=1.0, delay_s=0.0)
    data = json.loads(stewart(["bode", str(path), "--json"]).stdout)
    assert data["freq_hz"] == [1.0, 5.0] and "Nyquist" in data["notes"][0]
    text = stewart(["bode", str(path)]).stdout
    assert "Nyquist" in " ".join(text.split())


def truncate(source: Path, target: Path, keep: float) -> None:
    data = source.read_bytes()
    target.write_bytes(data[:int(len(data) * keep)])


def test_a_truncated_recording_is_read_up_to_its_last_complete_block(tmp_path):
    """A killed run: the recorder sends columns every 5 s of platform time, so the file stops
    inside a later block; what it holds of the earlier blocks is analysed, with notes."""
    source = tmp_path / "whole.rrd"
    recorder_blocks = [0.5, 1.0, 2.0, 4.0, 8.0]
    write_sweep_recording(source, recorder_blocks, gain=0.8, delay_s=0.01)
    whole = read_sweeps(source)[0]
    for keep in (0.9, 0.75, 0.6):
        cut = tmp_path / f"cut_{keep}.rrd"
        truncate(source, cut, keep)
        try:
            (sweep,) = read_sweeps(cut)
        except ConfigError as exc:  # too little left: one line naming the file
            assert str(exc).startswith(f"{cut}: ") and "two or more" in str(exc)
            continue
        assert any("killed" in note for note in sweep.notes)
        assert set(sweep.frequencies) <= set(whole.frequencies)
        assert np.allclose(bode(sweep).magnitude_db, 20 * math.log10(0.8), atol=0.1)


def test_a_recording_cut_before_its_second_block_is_a_one_line_error(tmp_path):
    source = tmp_path / "whole.rrd"
    write_sweep_recording(source, [0.5, 1.0, 2.0], gain=1.0, delay_s=0.0)
    # keep the header, meta/run and nothing of the data: no block at all
    cut = tmp_path / "cut.rrd"
    truncate(source, cut, 0.05)
    argv = ["bode", str(cut), "--json"]
    result = stewart(argv)
    assert_contract(result, argv)
    assert result.code == 2 and str(cut) in result.stderr


def test_a_sweep_stopped_after_one_block_says_how_many_it_planned(tmp_path):
    """A killed 4-frequency sweep's bode error said '1 analysable pitch frequency block(s) of
    1', as if the run had planned one."""
    path = tmp_path / "stopped.rrd"
    write_sweep_recording(path, [1.0], gain=1.0, delay_s=0.0, planned=[1.0, 2.0, 4.0, 8.0])
    result = stewart(["bode", str(path)])
    assert result.code == 2 and "block(s) of 4 planned (1 started)" in result.stderr


def test_bode_of_a_runs_folder_compares_one_axis_twice_and_skips_an_interrupted_run(
        tmp_path, monkeypatch):
    """`stewart bode runs/*_sweep.rrd`: two roll sweeps (two wear levels, say) are both shown,
    named by their run, on the figure too; a run cut before its second block is skipped."""
    runs = tmp_path / "runs"
    runs.mkdir()
    worn, fresh = runs / "20261225T055454_sweep.rrd", runs / "20261226T101010_sweep.rrd"
    write_sweep_recording(worn, [0.5, 1.0, 2.0], gain=0.5, delay_s=0.0)
    write_sweep_recording(fresh, [0.5, 1.0, 2.0], gain=1.0, delay_s=0.0)
    cut = runs / "20261227T000000_sweep.rrd"
    truncate(worn, cut, 0.05)
    drawn: list[list[str]] = []
    monkeypatch.setattr("stewart_cli.analysis.figures.plot_bode",
                        lambda results, path, speed_limited=None: drawn.append(list(results)))
    argv = ["bode", *map(str, sorted(runs.glob("*_sweep.rrd"))), "--plot",
            str(tmp_path / "b.png"), "--json"]
    result = stewart(argv)
    data = assert_contract(result, argv)
    names = ["roll (20261225T055454)", "roll (20261226T101010)"]
    assert result.code == 0 and list(data["axes"]) == names and drawn == [names]
    assert data["axes"][names[0]]["magnitude_db"] == pytest.approx([-6.02] * 3, abs=0.1)
    assert data["axes"][names[1]]["magnitude_db"] == pytest.approx([0.0] * 3, abs=0.1)
    assert [s["source"] for s in data["skipped"]] == [str(cut)]
    assert "holds no sweep block" in data["skipped"][0]["reason"]
    assert result.stderr.startswith(f"skipped {cut}: ") and result.stderr.count("\n") == 1
    text = stewart(argv[:-1])
    assert text.code == 0 and "roll (20261226T101010): bandwidth (-3 dB)" in text.stdout


def test_a_report_names_one_axis_swept_twice_by_run_as_bode_does(tmp_path):
    """`stewart report` of two roll sweeps: both rows and curves named by their run, as
    `stewart bode` names them (it named the first "roll" and the second by its file stem)."""
    runs = tmp_path / "runs"
    runs.mkdir()
    for name, gain in (("20261225T055454_sweep.rrd", 0.5), ("20261226T101010_sweep.rrd", 1.0)):
        write_sweep_recording(runs / name, [0.5, 1.0, 2.0], gain=gain, delay_s=0.0)
    result = stewart(["--runs", str(runs), "report", "20261225T055454", "20261226T101010",
                      "--out", str(tmp_path / "report")])
    assert result.code == 0, result.stderr
    text = (tmp_path / "report" / "report.md").read_text()
    for label in ("roll (20261225T055454)", "roll (20261226T101010)"):
        assert f"| {label} |" in text and f"**{label}**" in text
    assert "| roll |" not in text and "**roll**" not in text
    assert "| phase -180 deg | resonant peaks |" in text
    assert text.count("none (no peak 1 dB above the trend beside it)") == 2  # a flat gain


def test_a_recording_below_minus_3_db_throughout_says_so(tmp_path):
    path = tmp_path / "yaw.rrd"
    write_sweep_recording(path, [1.0, 2.0, 4.0], gain=0.18, delay_s=0.0)  # -15 dB
    text = " ".join(stewart(["bode", str(path)]).stdout.split())
    assert "bandwidth (-3 dB): below -3 dB from the lowest frequency (1 Hz)" in text


def test_a_recording_that_is_not_a_sweep_is_refused(tmp_path):
    moved = stewart(["--runs", str(tmp_path), "home", "--json"])
    path = json.loads(moved.stdout)["recording"]
    argv = ["bode", path]
    result = stewart(argv)
    assert_contract(result, argv)
    assert result.code == 2 and "a 'home' recording, not a sweep" in result.stderr


def test_a_file_that_is_not_a_recording_is_refused(tmp_path):
    path = tmp_path / "junk.rrd"
    path.write_bytes(b"not a recording at all")
    argv = ["bode", str(path)]
    result = stewart(argv)
    assert_contract(result, argv)
    assert result.code == 2 and str(path) in result.stderr


def test_a_sweep_with_a_constant_response_names_the_entity_and_the_time(tmp_path):
    path = tmp_path / "flat.rrd"
    write_sweep_recording(path, [0.5, 1.0], gain=0.0, delay_s=0.0)
    with pytest.raises(ConfigError) as caught:
        read_sweeps(path)
    assert "plate/measured_mm_deg at t = " in str(caught.value)
    assert "constant" in str(caught.value)


def test_a_sweep_the_camera_never_saw_is_a_one_line_error_naming_the_block(tmp_path):
    """A camera that never saw the plate (pointed away, the tags covered) left the recording
    without a single plate pose, and reading it was an internal error (IndexError)."""
    path = tmp_path / "blind_sweep.rrd"
    write_sweep_recording(path, [0.5, 1.0], gain=1.0, delay_s=0.0, seen=False)
    argv = ["bode", str(path), "--json"]
    result = stewart(argv)
    assert_contract(result, argv)
    assert result.code == 2 and "the camera did not see the plate during the 0.5 Hz block" \
        in result.stderr


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(("args", "words"), [
    (["spin"], "choose one of roll, pitch, yaw"),
    (["roll", "--freqs", "1:2"], "LO:HI:N"),
    (["roll", "--freqs", "1:2:1"], "two frequencies or more"),
    (["roll", "--freqs", "0:2:5"], "LO <= HI"),
    (["roll", "--freqs", "3:2:5"], "LO <= HI"),
    (["roll", "--freqs", "1:nan:5"], "finite"),
    (["roll", "--seconds", "5"], "shorter than 2 periods"),
    (["roll", "--amplitude-pct", "0"], "--amplitude-pct"),
    (["roll", "--gap", "-1"], "--gap"),
])
def test_bad_options_are_usage_errors_and_nothing_runs(tmp_path, args, words):
    argv = ["--runs", str(tmp_path), "sweep", *args, "--json"]
    result = stewart(argv)
    assert_contract(result, argv)
    assert result.code == 2 and words in result.stderr
    if "--freqs" in args:  # the error names the option, as the number options' do
        assert "Invalid value for --freqs: " in result.stderr
    assert not list(tmp_path.glob("*.rrd"))


def test_a_sweep_beyond_the_workspace_is_refused_before_anything_moves(tmp_path):
    argv = ["--runs", str(tmp_path), "sweep", "roll", "--freqs", "1:4:3", "--seconds", "2",
            "--amplitude-pct", "60", "--json"]
    result = stewart(argv)
    assert_contract(result, argv)
    assert result.code == 3 and "1 Hz at t = " in result.stderr and "joint" in result.stderr
    assert not list(tmp_path.glob("*.rrd"))


def test_an_interrupted_sweep_leaves_a_recording_bode_reads_with_notes(tmp_path, config,
                                                                      kinematics):
    """Ctrl-C in the third block: the recording ends with the interruption; the two finished
    blocks are analysed, the cut one is left out, and the notes say both."""
    from stewart_cli.experiments.sweep import run_sweep
    from stewart_cli.sim.platform import SimPlatform

    plan = plan_sweep("roll", kinematics.home, (1.0, 1.5, 2.0), seconds=2.0, gap_s=0.5)

    def interrupt(elapsed: float, label: str) -> None:
        if "(3/3)" in label and "Hz" in label:
            raise KeyboardInterrupt

    path = tmp_path / "cut.rrd"
    with SimPlatform(config) as sim, pytest.raises(KeyboardInterrupt):
        run_sweep(sim, kinematics, plan, recorder=Recorder(path, RECORDING_KIND),
                  progress=interrupt)
    assert read_recording(path).result["stopped_by"] == "interrupted"
    (sweep,) = read_sweeps(path)
    assert list(sweep.frequencies) == [1.0, 1.5]
    assert any("interrupted" in note for note in sweep.notes)
    assert any("2 Hz block is incomplete" in note for note in sweep.notes)


@pytest.mark.parametrize("as_json", [True, False])
def test_an_interrupted_sweep_command_shows_its_blocks_so_far_and_its_recording(
        tmp_path, monkeypatch, as_json):
    """Ctrl-C in the third block of `stewart sweep`: exit 130, and before the error line the
    Bode of the two finished blocks and where the (closed) recording is, which it used to
    leave unsaid ("interrupted; the platform was halted" alone; no path in the JSON)."""
    import contextlib

    from stewart_cli.cli import sweep_cmd

    @contextlib.contextmanager
    def interrupting_bar(label: str, total: float, as_json: bool, unit: str):
        def update(completed: float, description: str) -> None:
            if "(3/3)" in description and "Hz" in description:
                raise KeyboardInterrupt
        yield update

    monkeypatch.setattr(sweep_cmd, "progress_bar", interrupting_bar)
    argv = ["--runs", str(tmp_path), "sweep", "roll", "--freqs", "1:2:3", "--seconds", "2",
            "--gap", "0.5", *(["--json"] if as_json else [])]
    result = stewart(argv)
    assert result.code == 130
    assert result.stderr == "error: interrupted; the platform was halted\n"
    (recording,) = tmp_path.glob("*_sweep.rrd")
    assert read_recording(recording).result["stopped_by"] == "interrupted"
    if as_json:
        (line,) = result.stdout.splitlines()
        data = json.loads(line)
        assert data["status"] == "interrupted" and data["completed"] == 2
        assert data["recording"] == str(recording)
        assert data["bode"]["freq_hz"] == pytest.approx([1.0, 1.414], abs=1e-3)
    else:
        text = " ".join(result.stdout.split())
        assert "roll sweep (interrupted): 2 of 3 frequencies" in text
        assert "recording: " in text and "again: stewart bode" in text and "1.414" in text


def test_replay_of_a_sweep_too_short_to_analyse_says_why_it_has_no_bode(tmp_path):
    """`stewart replay` of a killed sweep showed no Bode and no reason (only --json had its
    bode_error)."""
    path = tmp_path / "stopped.rrd"
    write_sweep_recording(path, [1.0], gain=1.0, delay_s=0.0, planned=[1.0, 2.0, 4.0, 8.0])
    result = stewart(["replay", str(path)])
    text = " ".join(result.stdout.split())
    assert result.code == 0 and "Bode: not analysed:" in text and "4 planned" in text
