"""`stewart motors ...`, `calibrate zero`, `doctor` and `sim bus` against the emulated servos."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from stewart_cli.cli.doctor_cmd import latency_timer_check
from stewart_cli.cli.main import run
from stewart_cli.config import load_platform_config, today
from stewart_cli.dynamixel.control_table import HardwareError
from stewart_cli.dynamixel.driver import DynamixelBus, position_limits
from stewart_cli.dynamixel.emulator import EmulatedBus

from conftest import sdk_latency_calibration


@pytest.fixture
def calibration(tmp_path: Path) -> Path:
    """A copy of the calibration (commands rewrite it) with the SDK's default 16 ms latency:
    the emulator here shares the GIL and two cores with the SDK's busy-poll."""
    return sdk_latency_calibration(tmp_path)


@pytest.fixture
def bus(calibration: Path) -> Iterator[EmulatedBus]:
    with EmulatedBus(load_platform_config(calibration)) as emulated:
        yield emulated


def stewart(capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus,
            *args: str) -> tuple[int, dict]:
    """Run one command with --json in process; its exit code and its one JSON line."""
    code = run(["--calibration", str(calibration), "--port", bus.port, *args, "--json"])
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1, lines
    return code, json.loads(lines[0])


def test_motors_scan_lists_every_servo(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    code, data = stewart(capsys, calibration, bus, "motors", "scan")
    assert code == 0
    assert [(s["id"], s["model_number"], s["firmware"], s["baud_rate"]) for s in data["servos"]
            ] == [(i, 1020, 48, 4_000_000) for i in range(1, 7)]  # the rate they answered at
    assert data["missing"] == []


def test_motors_scan_names_a_missing_servo(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    bus.faults.missing.add(3)
    code, data = stewart(capsys, calibration, bus, "motors", "scan")
    assert data["missing"] == [3]
    assert code == 5 and data["status"] == "error"  # like `motors status` and `doctor`
    code, status = stewart(capsys, calibration, bus, "motors", "status")
    assert code == 5 and status["status"] == "error" and status["missing"] == [3]


def test_motors_scan_does_not_call_a_servo_missing_for_one_lost_reply(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    """The broadcast ping has no retries: a servo whose one reply was lost is asked again."""
    bus.faults.drop, bus.faults.target = 1, 5
    code, data = stewart(capsys, calibration, bus, "motors", "scan")
    assert bus.faults.drop == 0  # the broadcast's reply of servo 5 was lost
    assert (code, data["missing"]) == (0, [])
    assert [s["id"] for s in data["servos"]] == [1, 2, 3, 4, 5, 6]


def test_motors_torque_status_and_reboot(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    assert stewart(capsys, calibration, bus, "motors", "torque", "on") == (
        0, {"status": "ok", "torque": "on", "ids": [1, 2, 3, 4, 5, 6]})
    assert all(servo.memory.torque_on for servo in bus.servos)
    bus.inject_hardware_error(3, HardwareError.OVERHEATING)
    code, status = stewart(capsys, calibration, bus, "motors", "status")
    assert code == 0
    assert status["torque"] == [True, True, False, True, True, True]
    assert status["hardware_errors"][2] == ["overheating"]
    # at home (135 deg); an XM430's proportional loop settles a few ticks short under the HSA's load
    assert status["joints_deg"] == pytest.approx([134.6] * 6, abs=0.3)
    code, rebooted = stewart(capsys, calibration, bus, "motors", "reboot", "3")
    assert (code, rebooted["hardware_error_status"]) == (0, 0)
    assert run(["--calibration", str(calibration), "--port", bus.port, "motors", "torque",
                "off", "--id", "2", "--id", "5"]) == 0
    assert capsys.readouterr().out == "torque off: servo ids 2, 5\n"  # not "off on ids [2, 5]"
    assert stewart(capsys, calibration, bus, "motors", "torque", "off")[0] == 0
    assert not any(servo.memory.torque_on for servo in bus.servos)


def test_torque_on_first_writes_the_settings_so_the_next_move_runs(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus,
        tmp_path: Path) -> None:
    """Fresh servos (factory EEPROM): `motors torque on` then `move` refused the move with
    'EEPROM settings ... need changing but torque is on' and latched the e-stop; torque on
    now writes the settings first, as the platform does."""
    assert bus.servo(1).memory.get("return_delay_time") != 0  # factory default
    assert stewart(capsys, calibration, bus, "motors", "torque", "on")[0] == 0
    limits = load_platform_config(calibration)
    assert all(servo.memory.get("return_delay_time") == 0 for servo in bus.servos)
    low, _ = position_limits(limits.servos, limits.joint_min, limits.joint_max)
    assert [s.memory.get("min_position_limit") for s in bus.servos] == low.tolist()
    code, moved = stewart(capsys, calibration, bus, "--backend", "hardware", "--runs",
                          str(tmp_path / "runs"), "move", "--x", "5")
    assert (code, moved["status"]) == (0, "ok"), moved


def test_new_zero_offsets_with_torque_on_refuse_the_move_without_latching(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus,
        tmp_path: Path) -> None:
    """`calibrate zero` with torque on, then `home`: the new position limits cannot be written
    with torque on, and that refusal latched the e-stop (the first goal counted as commanded
    before the settings were checked), so the remedy it named, torque off, was not enough. It
    now latches nothing and sends no goal."""
    from stewart_cli.config import update_toml

    assert stewart(capsys, calibration, bus, "motors", "torque", "on")[0] == 0
    goals = [servo.memory.get("goal_position") for servo in bus.servos]
    update_toml(calibration / "platform.toml", {("servos", "zero_offset_ticks"): [
        530, 3566, 530, 3566, 530, 3566]}, "tests")  # as `calibrate zero` writes them
    hardware = ["--backend", "hardware", "--runs", str(tmp_path / "runs")]
    code, refused = stewart(capsys, calibration, bus, *hardware, "move", "--x", "3")
    assert code == 5 and "run 'stewart motors torque off'" in refused["error"]
    assert "estop --reset" not in refused["error"]
    held = [servo.memory.get("goal_position") for servo in bus.servos]  # halted where it was
    assert max(abs(a - b) for a, b in zip(held, goals, strict=True)) <= 3
    code, status = stewart(capsys, calibration, bus, *hardware, "status")
    assert (code, status["estop"]) == (0, None)
    assert stewart(capsys, calibration, bus, "motors", "torque", "off")[0] == 0
    code, moved = stewart(capsys, calibration, bus, *hardware, "move", "--x", "3")
    assert (code, moved["status"]) == (0, "ok"), moved


def test_torque_with_a_silent_servo_enables_none_and_disables_the_rest(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    """A servo that does not answer: `torque on` enables none (not the ones before it), and
    `torque off` still drops the ones after it, naming the silent one and those now off."""
    bus.faults.missing.add(3)
    code, data = stewart(capsys, calibration, bus, "motors", "torque", "on")
    assert (code, data["status"]) == (5, "error")
    assert "servo id 3 (joint 3) did not answer" in data["error"]
    assert not any(servo.memory.torque_on for servo in bus.servos)
    for servo in bus.servos:
        if servo.id != 3:
            servo.memory.set("torque_enable", 1)  # on from before the servo fell silent
    code, data = stewart(capsys, calibration, bus, "motors", "torque", "off")
    assert (code, data["status"]) == (5, "error")
    assert "servo id 3 (joint 3)" in data["error"]
    assert "torque is off on ids 1, 2, 4, 5, 6" in data["error"]
    assert not any(servo.memory.torque_on for servo in bus.servos if servo.id != 3)


def test_motors_status_refuses_watch_with_json(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    code = run(["--calibration", str(calibration), "--port", bus.port, "motors", "status",
                "--watch", "--json"])
    assert code == 2
    assert "--watch" in capsys.readouterr().err


def test_motors_status_watch_into_a_pipe_prints_each_refresh(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """`motors status --watch > log` wrote nothing: rich's live table draws only on a
    terminal. Into a pipe each refresh is a table of its own, printed at once."""
    from stewart_cli.cli import motors_cmds

    reads = []
    status_data = motors_cmds._status_data

    def three_then_ctrl_c(driver):  # noqa: ANN001, ANN202
        reads.append(1)
        if len(reads) > 3:
            raise KeyboardInterrupt
        return status_data(driver)

    monkeypatch.setattr(motors_cmds, "_status_data", three_then_ctrl_c)
    code = run(["--calibration", str(calibration), "--port", bus.port, "motors", "status",
                "--watch"])
    assert code == 0 and capsys.readouterr().out.count("┏") == 3  # three tables


def test_motors_status_watch_stops_when_the_port_goes_away(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The U2D2 unplugged under `motors status --watch`: it showed all six servos missing for
    ever (the port cannot come back in that process); now it ends with the fault, exit 5."""
    from stewart_cli.cli import motors_cmds

    reads = []
    status_data = motors_cmds._status_data

    def unplug_after_one(driver):  # noqa: ANN001, ANN202
        reads.append(1)
        if len(reads) > 3:
            raise KeyboardInterrupt  # the bug: still watching; stop it here
        data = status_data(driver)
        bus.stop()
        return data

    monkeypatch.setattr(motors_cmds, "_status_data", unplug_after_one)
    code = run(["--calibration", str(calibration), "--port", bus.port, "motors", "status",
                "--watch"])
    captured = capsys.readouterr()
    assert code == 5 and captured.out.count("┏") == 1
    assert captured.err.startswith(f"error: the bus: lost port {bus.port} during")


def _park_at(bus: EmulatedBus, calibration: Path, ticks: list[int]) -> None:
    """Drive the servos to raw positions over the wire, as a person would set the zero."""
    with DynamixelBus(load_platform_config(calibration).servos, bus.port) as driver:
        driver.set_torque(True)
        for servo_id, goal in zip(driver.ids, ticks, strict=True):
            driver.write(servo_id, "goal_position", goal)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and any(
                abs(p - g) > 1 for p, g in zip(driver.read_present().ticks, ticks, strict=True)):
            time.sleep(0.02)


def test_calibrate_zero_saves_present_positions(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    zero = [530, 3570, 520, 3560, 540, 3575]  # near the calibrated zero, as a person sets it
    _park_at(bus, calibration, zero)
    code, data = stewart(capsys, calibration, bus, "calibrate", "zero", "--yes")
    assert code == 0 and data["written"]
    assert data["torque_on"]  # parked by its servos: the next move needs torque off first
    text = (calibration / "platform.toml").read_text()
    saved = tomllib.loads(text)
    assert saved["servos"]["zero_offset_ticks"] == data["zero_offset_ticks"]
    assert all(abs(a - b) <= 1 for a, b in zip(data["zero_offset_ticks"], zero, strict=True))
    assert saved["meta"] == {**saved["meta"], "created": today(),
                             "produced_by": "stewart calibrate zero"}
    assert "# raw Present Position at joint 0 deg" in text  # comments kept


def test_calibrate_zero_with_torque_on_says_to_turn_it_off_before_the_next_move(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    """It said the position limits 'follow at the next connect (with torque off)' whatever the
    torque, and the next move was refused for torque being on; now it says so when it is."""
    _park_at(bus, calibration, [530, 3566, 530, 3566, 530, 3566])
    base = ["--calibration", str(calibration), "--port", bus.port, "calibrate", "zero", "--yes"]
    assert run(base) == 0
    assert capsys.readouterr().out.splitlines()[-1].endswith(
        "; torque is on, so the servos' position limits cannot follow yet: run 'stewart motors "
        "torque off' with the platform supported before the next move")
    assert run(["--calibration", str(calibration), "--port", bus.port, "motors", "torque",
                "off"]) == 0
    assert run(base) == 0
    assert capsys.readouterr().out.splitlines()[-1].endswith(
        "; the servos' position limits follow at the next torque-on or move")


def test_calibrate_zero_in_the_shell_shows_the_offsets_the_file_holds_when_it_writes(
        calibration: Path, bus: EmulatedBus) -> None:
    """"previous" was the session's offsets, loaded when the shell first used platform.toml:
    offsets another process wrote since were replaced without being shown."""
    from typer.testing import CliRunner

    from stewart_cli.cli.context import CliState
    from stewart_cli.cli.shell_cmd import run_line
    from stewart_cli.config import update_toml
    from stewart_cli.session import SessionOptions

    _park_at(bus, calibration, [530, 3570, 520, 3560, 540, 3575])
    cli = CliState(SessionOptions(calibration_dir=calibration, port=bus.port))
    edited = [520, 3580, 515, 3575, 530, 3580]
    with CliRunner().isolation() as (out, err, *_):
        assert run_line(cli, "config show --json") == 0  # the session loads platform.toml
        update_toml(calibration / "platform.toml", {("servos", "zero_offset_ticks"): edited},
                    "another process")
        assert run_line(cli, "calibrate zero --yes --json") == 0, err.getvalue().decode()
        data = json.loads(out.getvalue().decode().splitlines()[-1])
    assert data["written"] and data["previous"] == edited
    assert cli.session.config.servos.zero_offset_ticks == data["zero_offset_ticks"]
    cli.close()


def test_calibrate_zero_refuses_a_zero_that_wraps_the_encoder(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    before = (calibration / "platform.toml").read_text()
    code = run(["--calibration", str(calibration), "--port", bus.port, "calibrate", "zero",
                "--yes"])
    assert code == 2  # at home (mid-range), the 270 deg range would cross tick 4095
    err = capsys.readouterr().err
    assert "outside 0..4095" in err and "recalibrate the zero" not in err  # it is calibrating
    assert "is the platform at its mechanical zero" in err and "nothing was written" in err
    assert (calibration / "platform.toml").read_text() == before


def test_doctor_passes_on_a_healthy_bus(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    code, data = stewart(capsys, calibration, bus, "doctor")
    assert code == 0 and data["ok"]
    statuses = {c["name"]: c["status"] for c in data["checks"]}
    assert statuses == {"calibration": "ok", "e-stop": "ok", "port": "ok",
                        "usb latency timer": "skip", "baud rate": "ok", "servos": "ok",
                        "hardware errors": "ok"}


def test_doctor_says_the_estop_is_latched_though_the_rest_is_ready(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    """It said all was well, and the next move was refused."""
    base = ["--calibration", str(calibration), "--backend", "hardware", "--port", bus.port]
    assert run([*base, "estop"]) == 0
    capsys.readouterr()
    code, data = stewart(capsys, calibration, bus, "doctor")
    assert code == 4 and data["status"] == "error"
    (estop,) = [c for c in data["checks"] if c["name"] == "e-stop"]
    assert estop["status"] == "fail" and estop["detail"].startswith("latched: operator e-stop")
    assert f"--port {bus.port} estop --reset" in estop["detail"]  # the reset that clears it
    assert all(c["status"] != "fail" for c in data["checks"] if c["name"] != "e-stop")
    assert run([*base, "estop", "--reset"]) == 0
    capsys.readouterr()
    assert stewart(capsys, calibration, bus, "doctor")[0] == 0


def test_doctor_names_a_missing_servo_and_fails(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    bus.faults.missing.add(6)
    code, data = stewart(capsys, calibration, bus, "doctor")
    assert code == 5 and not data["ok"] and data["status"] == "error"
    assert "servo id 6 (joint 6) did not answer" in data["checks"][-1]["detail"]


def test_doctor_names_the_check_that_failed(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    """A port another process drives is the port's failure (exit 6), not the servos'."""
    from stewart_cli.platform.shared_state import PortLock

    owner = PortLock(bus.port)
    owner.acquire()
    try:
        code, data = stewart(capsys, calibration, bus, "doctor")
    finally:
        owner.release()
    assert code == 6 and data["checks"][-1]["name"] == "port"
    assert "is in use by pid" in data["checks"][-1]["detail"]


def test_doctor_without_a_port(capsys: pytest.CaptureFixture[str], calibration: Path) -> None:
    base = ["--calibration", str(calibration), "--port", "/dev/nope"]
    code = run([*base, "--backend", "hardware", "doctor", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 6
    assert data["checks"][-1] == {"name": "port", "status": "fail", "detail":
                                  "/dev/nope does not exist: plug in the U2D2, or for its "
                                  "device (ls /dev/serial/by-id/), pass --port PORT before the "
                                  "command"}
    assert run([*base, "--backend", "sim", "doctor", "--json"]) == 6  # on the twin: where to go
    assert "run `stewart sim bus`" in json.loads(capsys.readouterr().out)["checks"][-1]["detail"]


def test_motors_on_the_twin_backend_without_a_bus_say_where_to_find_one(
        capsys: pytest.CaptureFixture[str], calibration: Path) -> None:
    code = run(["--calibration", str(calibration), "--backend", "sim", "--port", "/dev/nope",
                "motors", "scan"])
    err = capsys.readouterr().err
    assert code == 6 and err.count("\n") == 1
    assert err.startswith("error: cannot open servo bus port /dev/nope (No such file or "
                          "directory); check the U2D2 cable or pass --port PORT before the "
                          "command (this command talks "
                          "to the real servos; to try it on the twin, run `stewart sim bus`")


def test_a_move_with_a_missing_servo_is_one_line_naming_it(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    bus.faults.missing.add(5)
    code = run(["--calibration", str(calibration), "--backend", "hardware", "--port", bus.port,
                "--no-record", "move", "--z", "290"])
    err = capsys.readouterr().err
    assert code == 5
    assert err.startswith("error: servo id 5 (joint 5) did not answer on ") and err.count("\n") == 1


def test_latency_timer_check_tells_how_to_set_1_ms(tmp_path: Path) -> None:
    (tmp_path / "ttyUSB0").mkdir()
    (tmp_path / "ttyUSB0" / "latency_timer").write_text("16\n")
    check = latency_timer_check("/dev/ttyUSB0", 1, tmp_path)
    assert check.status == "fail"
    assert f"echo 1 | sudo tee {tmp_path}/ttyUSB0/latency_timer" in check.detail
    (tmp_path / "ttyUSB0" / "latency_timer").write_text("1\n")
    assert latency_timer_check("/dev/ttyUSB0", 1, tmp_path).status == "ok"


def test_latency_timer_check_skips_a_pty_without_a_made_up_sysfs_path(tmp_path: Path) -> None:
    pty = tmp_path / "3"  # as /dev/pts/3 is named
    pty.touch()
    check = latency_timer_check(str(pty), 1, tmp_path / "sys")
    assert check.status == "skip" and str(tmp_path / "sys") not in check.detail
    assert check.detail.endswith("is not a ttyUSB device; the U2D2 appears as /dev/ttyUSB*)")
    missing = latency_timer_check("/dev/ttyUSB7", 1, tmp_path)
    assert missing.status == "skip" and f"{tmp_path}/ttyUSB7/latency_timer not found" in (
        missing.detail)


def test_sim_bus_serves_another_process(calibration: Path) -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "stewart_cli", "--calibration", str(calibration), "sim", "bus",
         "--json", "--missing", "6"], stdout=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline() if process.stdout else ""
        served = json.loads(line)
        port = served["port"]
        assert (served["ids"], served["missing"]) == ([1, 2, 3, 4, 5, 6], [6])  # says so
        done = subprocess.run(
            [sys.executable, "-m", "stewart_cli", "--calibration", str(calibration),
             "--backend", "hardware", "--port", port, "motors", "scan", "--json"],
            capture_output=True, text=True, timeout=30, check=False)
        assert done.returncode == 5, done.stderr
        assert [s["id"] for s in json.loads(done.stdout)["servos"]] == [1, 2, 3, 4, 5]
        assert process.poll() is None  # still serving
        watch = subprocess.Popen(
            [sys.executable, "-m", "stewart_cli", "--calibration", str(calibration),
             "--port", port, "motors", "status", "--watch"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out = watch.stdout.readline() if watch.stdout else ""  # its first table has begun
        watch.terminate()  # SIGTERM stops a watch as Ctrl-C does: its clean-up runs
        rest, err = watch.communicate(timeout=10)
        assert (watch.returncode, err) == (0, "") and "servo" in out + rest
    finally:
        process.terminate()
        assert process.wait(timeout=5) == 0  # SIGTERM: the emulated bus closed, not killed


def test_connecting_only_reads_so_status_works_with_torque_on_and_a_latch_writes_nothing(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus) -> None:
    """Connecting configured the servos (EEPROM and profiles) at once: `status` on servos with
    torque on and other EEPROM settings failed with "need changing but torque is on", and a
    command refused by a latched e-stop had written to the bus first. Settings are now written
    before the first torque-on or goal."""
    with DynamixelBus(load_platform_config(calibration).servos, bus.port) as driver:
        driver.write(3, "return_delay_time", 250)  # as shipped: 500 us
        driver.set_torque(True)
    hardware = ["--backend", "hardware"]
    code, status = stewart(capsys, calibration, bus, *hardware, "status")
    assert code == 0 and status["status"] == "ok"
    assert stewart(capsys, calibration, bus, *hardware, "estop")[0] == 0
    with DynamixelBus(load_platform_config(calibration).servos, bus.port) as driver:
        assert driver.read(3, "return_delay_time") == 250  # nothing written while latched
    code, refused = stewart(capsys, calibration, bus, *hardware, "move", "--x", "3")
    assert code == 4 and "estop --reset" in refused["error"]
    with DynamixelBus(load_platform_config(calibration).servos, bus.port) as driver:
        assert driver.read(3, "return_delay_time") == 250
    assert stewart(capsys, calibration, bus, *hardware, "estop", "--reset")[0] == 0
    code, moved = stewart(capsys, calibration, bus, *hardware, "--no-record", "move", "--x", "3")
    assert code == 0, moved
    with DynamixelBus(load_platform_config(calibration).servos, bus.port) as driver:
        assert driver.read(3, "return_delay_time") == 0  # configured before the first goal


def test_a_move_without_a_camera_says_so_not_that_the_camera_missed_the_plate(
        capsys: pytest.CaptureFixture[str], calibration: Path, bus: EmulatedBus,
        tmp_path: Path) -> None:
    """A hardware move with no --camera ended 'the camera did not see the plate: reached pose
    unknown', sending a new operator to look at a camera there is none of."""
    code = run(["--calibration", str(calibration), "--backend", "hardware", "--port", bus.port,
                "--no-record", "move", "--x", "3"])
    out = capsys.readouterr().out
    assert code == 0
    assert "no camera (--camera SOURCE): reached pose unknown" in out
    assert "did not see the plate" not in out
