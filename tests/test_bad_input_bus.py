"""Bad input and missing hardware on the servo bus (the emulated one), as a new user meets them."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from stewart_cli.config import load_platform_config
from stewart_cli.dynamixel.emulator import EmulatedBus

from clirun import assert_contract, stewart
from conftest import CALIBRATION, REPO, sdk_latency_calibration


@pytest.fixture
def calibration(tmp_path: Path) -> Path:
    """The calibration with the SDK's default 16 ms latency (the emulator shares the GIL)."""
    return sdk_latency_calibration(tmp_path)


@pytest.fixture
def bus(calibration: Path) -> Iterator[EmulatedBus]:
    with EmulatedBus(load_platform_config(calibration)) as emulated:
        yield emulated


def on_bus(calibration: Path, bus: EmulatedBus, *args: str):  # noqa: ANN201 - clirun.Result
    line = ["--calibration", str(calibration), "--port", bus.port, *args]
    result = stewart(line)
    assert_contract(result, line)
    return result


def test_motors_status_shows_the_servos_that_answer_and_exits_5(calibration: Path,
                                                                 bus: EmulatedBus) -> None:
    bus.faults.missing.add(3)
    result = on_bus(calibration, bus, "motors", "status", "--json")
    data = json.loads(result.stdout)
    assert result.code == 5 and data["missing"] == [3]
    assert data["joints_deg"][2] is None and data["torque"][2] is None
    assert all(v == pytest.approx(134.6, abs=0.3) for i, v in enumerate(data["joints_deg"])
               if i != 2)
    assert result.stderr.startswith("error: servo id 3 (joint 3) did not answer on ")
    assert "stewart motors scan" not in result.stderr  # it is `motors status` itself
    human = on_bus(calibration, bus, "motors", "status")
    assert human.code == 5 and "missing" in human.stdout


def test_torque_on_one_configured_servo(calibration: Path, bus: EmulatedBus) -> None:
    result = on_bus(calibration, bus, "motors", "torque", "on", "--id", "4", "--json")
    assert result.code == 0 and json.loads(result.stdout)["ids"] == [4]
    assert [servo.memory.torque_on for servo in bus.servos] == [False] * 3 + [True] + [False] * 2


def test_broadcast_id_reboots_nothing(calibration: Path, bus: EmulatedBus) -> None:
    result = on_bus(calibration, bus, "motors", "reboot", "254")
    assert result.code == 2 and "servos are ids 1, 2, 3, 4, 5, 6" in result.stderr


def test_doctor_calls_a_directory_no_port(calibration: Path, tmp_path: Path) -> None:
    args = ["--calibration", str(calibration), "--port", str(tmp_path), "doctor", "--json"]
    result = stewart(args)
    data = assert_contract(result, args)
    assert result.code == 6 and data["status"] == "error"
    assert data["checks"][-1]["name"] == "port" and data["checks"][-1]["status"] == "fail"
    assert "is a directory, not a serial port" in result.stderr


def test_calibrate_zero_without_a_terminal_asks_for_yes(calibration: Path,
                                                        bus: EmulatedBus) -> None:
    path = calibration / "platform.toml"
    path.write_text(path.read_text().replace("joint_max_deg = 270.0", "joint_max_deg = 170.0"))
    before = path.read_text()
    result = on_bus(calibration, bus, "calibrate", "zero")
    assert result.code == 2 and "pass --yes" in result.stderr
    assert result.stdout == ""  # refused before the servos were read
    assert path.read_text() == before
    no_port = stewart(["--calibration", str(calibration), "--port", "/nonexistent/tty",
                       "calibrate", "zero"])
    assert no_port.code == 2 and "pass --yes" in no_port.stderr  # the bus was never opened


@pytest.mark.parametrize("command", [
    ["move", "--x", "5", "--closed-loop"],
    ["sweep", "roll", "--freqs", "1:2:2", "--seconds", "2", "--gap", "0"],
    ["scan", "--limit", "2"],
    ["collect", "--random", "2"],
    ["speed-test", "--payload", "0", "--yes"],
    ["load-test", "--payloads", "0", "--poses", "1", "--hold", "0.5", "--yes"],
    ["trace", str(REPO / "trajectories" / "square.toml"), "--yes"],
    ["balance", "--yes"],
    ["disturb", "--yes"],
])
def test_a_measuring_command_without_a_camera_is_refused_before_it_moves(
        calibration: Path, bus: EmulatedBus, tmp_path: Path, command: list[str]) -> None:
    """On hardware started without --camera every observation is "not seen": these ran the
    robot through their whole motion and measured nothing (the sweep then ended in an internal
    error); now a usage error naming --camera, and the servos untouched."""
    for name in ("learned_ik.npz", "control.toml"):  # the closed loop's model, the gains
        shutil.copy(CALIBRATION / name, calibration)
    runs = tmp_path / "runs"
    result = on_bus(calibration, bus, "--backend", "hardware", "--runs", str(runs), *command,
                    "--json")
    assert result.code == 2, result.stderr
    assert "needs the camera" in result.stderr
    assert "--camera SOURCE" in result.stderr and "nothing moved" in result.stderr
    assert "--help" not in result.stderr  # the fix is a global option, not the command's
    assert not any(servo.memory.torque_on for servo in bus.servos)
    assert not list(runs.glob("*.rrd"))
