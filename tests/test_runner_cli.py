"""move, home and demo on the runner, from the command line: recordings, signals, refusals."""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from stewart_cli.config import load_platform_config, update_toml
from stewart_cli.dynamixel.emulator import EmulatedBus
from stewart_cli.experiments.demo import TOUR_MM_DEG
from stewart_cli.jsonable import CLI_SIGNIFICANT_DIGITS, clean
from stewart_cli.recording import read_recording

from clirun import stewart
from conftest import CALIBRATION, REPO


def one_json(result):
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1, result.stdout + result.stderr
    return json.loads(lines[0])


def test_a_demo_recording_holds_every_move_the_command_line_and_the_calibration(tmp_path):
    args = ["--runs", str(tmp_path), "demo", "--json"]
    result = stewart(args)
    assert result.code == 0, result.stderr
    data = one_json(result)
    recording = read_recording(data["recording"])
    assert not recording.truncated
    assert recording.meta["command_line"] == f"stewart --runs {tmp_path} demo --json"
    assert recording.meta["argv"] == args and recording.meta["kind"] == "demo"
    files = recording.meta["calibration"]["files"]
    assert set(files) == {p.name for p in CALIBRATION.glob("*.toml")}
    for name, entry in files.items():
        data_bytes = (CALIBRATION / name).read_bytes()
        assert entry["text"] == data_bytes.decode() and entry["sha256"] == hashlib.sha256(
            data_bytes).hexdigest()
    for key in ("package_version", "backend", "seed", "ik"):
        assert recording.meta[key] is not None
    parts = recording.result["result"]["parts"]
    assert len(parts) == len(TOUR_MM_DEG) and recording.result["stopped_by"] == "done"
    assert [p["target"]["x_mm"] for p in parts] == [float(t[0]) for t in TOUR_MM_DEG]
    # the recording holds what the command printed (which rounds to 6 significant digits)
    assert clean(parts, CLI_SIGNIFICANT_DIGITS) == data["moves"]
    # joint states at the servos' own 30 Hz, commands at the loop's 100 Hz
    states = recording.joint_states()
    assert np.median(np.diff(states.t)) == pytest.approx(1 / 30, rel=1e-6)
    commands = recording.joint_commands()
    assert np.median(np.diff(commands.t)) == pytest.approx(0.01, rel=1e-6)
    assert len(states.t) > 0.25 * len(commands.t)


def test_a_move_reports_torque_it_turned_back_on(tmp_path):
    script = "move --x 5 --json\nmove --x 6 --json\nestop\nestop --reset\nmove --x 7\n"
    result = stewart(["--no-record", "--backend", "sim", "shell"], stdin=script)
    assert result.code == 0, result.stderr
    first, second = (json.loads(line) for line in result.stdout.splitlines()[:2])
    assert first["turned_torque_on"] is True and second["turned_torque_on"] is False
    # the e-stop dropped torque: the third (human) move turns it back on and says so
    assert result.stdout.count("torque was off: re-enabled") == 1


def test_a_refused_move_leaves_no_recording(tmp_path):
    result = stewart(["--runs", str(tmp_path), "shell"], stdin="estop\nmove --x 5\n")
    assert result.code == 4
    assert not list(tmp_path.glob("*.rrd"))


@pytest.mark.parametrize("where", ["file", "file/below"])
def test_runs_at_a_file_is_a_one_line_error_before_anything_moves(tmp_path, where):
    (tmp_path / "file").write_text("not a folder")
    result = stewart(["--runs", str(tmp_path / where), "move", "--x", "5", "--json"])
    assert result.code == 2 and result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith(f"error: --runs {tmp_path / where}: ")
    assert "Traceback" not in result.stderr
    assert one_json(result)["status"] == "error"


def _start_realtime_demo(runs, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1"}
    return subprocess.Popen([sys.executable, "-m", "stewart_cli", "--realtime", "--runs",
                             str(runs), "demo", *extra], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _signal_a_running_demo(runs, signals: list[int], gap_s: float = 0.0, *extra: str):
    """Start a real-time demo (``extra`` its options), send ``signals`` (``gap_s`` apart) once
    its recording exists; returns the recording's path and the process's stderr."""
    process = _start_realtime_demo(runs, *extra)
    try:
        deadline = time.monotonic() + 120.0  # start-up on a loaded machine
        while not list(runs.glob("*.rrd")) and time.monotonic() < deadline:
            assert process.poll() is None, process.communicate()
            time.sleep(0.05)  # polling for the file, with a deadline
        (path,) = runs.glob("*.rrd")  # the runner creates it as the first tick starts
        for n, signum in enumerate(signals):
            if n:
                time.sleep(gap_s)
            process.send_signal(signum)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    if "--json" in extra:
        assert json.loads(out) == {"status": "interrupted", "recording": str(path),
                                   "error": "interrupted; the platform was halted"}
    return path, err


@pytest.mark.parametrize(("signum", "stopped_by"), [(signal.SIGTERM, "terminated"),
                                                    (signal.SIGINT, "interrupted"),
                                                    (signal.SIGHUP, "terminated")])
def test_a_signal_stops_a_running_demo_and_the_recording_says_so(tmp_path, signum,
                                                                 stopped_by):
    """SIGHUP (the terminal or ssh session closed) killed the run mid-motion: no halt, and a
    recording cut short with no result; now it stops as SIGTERM does."""
    path, err = _signal_a_running_demo(tmp_path, [signum])
    # where the run stopped is where to look: its recording, named in the one line
    assert err.strip() == f"error: interrupted; the platform was halted; its recording: {path}"
    recording = read_recording(path)
    assert not recording.truncated
    assert recording.result["stopped_by"] == stopped_by
    if stopped_by == "terminated":
        assert recording.result["stop_reason"] == signal.Signals(signum).name
    assert recording.result["result"]["completed"] < len(TOUR_MM_DEG)
    assert recording.events()[-1].data["stopped_by"] == stopped_by


def test_a_stopped_demos_json_names_its_recording(tmp_path):
    """Nothing printed said where the stopped run's recording was (`replay last` found it)."""
    path, _ = _signal_a_running_demo(tmp_path, [signal.SIGTERM], 0.0, "--json")
    assert read_recording(path).result["stopped_by"] == "terminated"


@pytest.mark.parametrize("gap_s", [0.0, 0.2])
def test_ctrl_c_pressed_three_times_stops_a_demo_once_without_a_traceback(tmp_path, gap_s):
    """The first stops the run; the others land wherever the shutdown is (the halt, the
    recording's close, the stream's __del__, the interpreter's teardown) and change nothing:
    the outcome is the same whichever moment each hits, so this cannot flake."""
    path, err = _signal_a_running_demo(tmp_path, [signal.SIGINT] * 3, gap_s)
    assert err == f"error: interrupted; the platform was halted; its recording: {path}\n"
    recording = read_recording(path)
    assert not recording.truncated and recording.result["stopped_by"] == "interrupted"


@pytest.fixture
def hardware_calibration(tmp_path):
    """The shipped calibration with the SDK's default 16 ms latency timer (as the bus tests)."""
    folder = tmp_path / "calibration"
    shutil.copytree(CALIBRATION, folder)
    update_toml(folder / "platform.toml", {("servos", "latency_timer_ms"): 16}, "tests")
    return folder


def test_without_a_camera_the_demo_says_its_errors_were_not_measured(hardware_calibration,
                                                                     tmp_path):
    with EmulatedBus(load_platform_config(hardware_calibration)) as bus:
        hardware = ["--calibration", str(hardware_calibration), "--backend", "hardware",
                    "--port", bus.port, "--runs", str(tmp_path / "runs")]
        moved = stewart([*hardware, "move", "--x", "5", "--json"])
        demo = stewart([*hardware, "demo"])
    assert moved.code == 0 and demo.code == 0, moved.stderr + demo.stderr
    data = one_json(moved)
    assert data["reached"] is None and data["error"] is None
    assert demo.stdout.count("not measured") == 2 * len(TOUR_MM_DEG) + 1  # + the note below
    assert "0.000 │" not in demo.stdout
    (recording,) = (tmp_path / "runs").glob("*_demo.rrd")
    parts = read_recording(recording).result["result"]["parts"]
    assert [p["error"] for p in parts] == [None] * len(TOUR_MM_DEG)


def test_verbose_shows_bus_retries_and_late_replies_and_is_silent_otherwise(
        hardware_calibration):
    import logging

    logger = logging.getLogger("stewart_cli")
    handlers, level = list(logger.handlers), logger.level
    try:
        with EmulatedBus(load_platform_config(hardware_calibration)) as bus:
            hardware = ["--calibration", str(hardware_calibration), "--backend", "hardware",
                        "--port", bus.port]
            bus.faults.target, bus.faults.late_s = 2, 0.05  # past the 34 ms timeout
            bus.faults.late = 1
            quiet = stewart([*hardware, "status", "--json"])
            bus.faults.late = 1
            verbose = stewart(["-v", *hardware, "status", "--json"])
    finally:
        logger.handlers[:], logger.level = handlers, level
    assert quiet.code == 0 and verbose.code == 0, quiet.stderr + verbose.stderr
    assert quiet.stderr == ""
    assert "bus: no reply to" in verbose.stderr and "retry 1 of 2" in verbose.stderr
    assert "discarded" in verbose.stderr and "late reply" in verbose.stderr
