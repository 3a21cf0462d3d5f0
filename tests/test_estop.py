"""The e-stop holds across processes, and one process at a time owns the servo bus."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stewart_cli.config import load_platform_config, update_toml
from stewart_cli.dynamixel.emulator import EmulatedBus
from stewart_cli.errors import BackendError
from stewart_cli.platform.shared_state import FileLatch, PortLock, port_key

from clirun import stewart, stewart_process
from conftest import REPO


def test_an_estop_on_the_twin_holds_for_every_later_process_until_reset(tmp_path: Path) -> None:
    def run(*args: str):  # noqa: ANN202
        return stewart_process(["--no-record", *args], cwd=REPO)

    stopped = run("estop", "--json")
    assert stopped.code == 0, stopped.stderr
    assert json.loads(stopped.stdout)["torque"] == "not sent"  # no U2D2 on this machine
    refused = run("move", "--x", "5")
    assert refused.code == 4
    assert refused.stderr.startswith("error: emergency stop latched: operator e-stop (pid ")
    assert "stewart estop --reset" in refused.stderr and refused.stderr.count("\n") == 1
    status = json.loads(run("status", "--json").stdout)
    assert status["estop"].startswith("operator e-stop")
    assert run("estop", "--reset").code == 0
    assert run("move", "--x", "5").code == 0


def test_a_latch_set_elsewhere_stops_an_open_session_and_a_reset_elsewhere_clears_it(
        calibration_copy: Path) -> None:
    from stewart_cli.errors import EStopError
    from stewart_cli.experiments.move import move_to_pose
    from stewart_cli.session import Session, SessionOptions

    options = SessionOptions(calibration_dir=calibration_copy)
    with Session(options) as operator, Session(options) as other_terminal:
        target = operator.kinematics.home
        move_to_pose(operator.platform, operator.kinematics, target)
        other_terminal.emergency_stop()
        with pytest.raises(EStopError, match="operator e-stop"):
            move_to_pose(operator.platform, operator.kinematics, target)
        other_terminal.reset_emergency_stop()
        assert operator.platform.estop_reason is None
        move_to_pose(operator.platform, operator.kinematics, target)


def test_an_estop_that_cannot_be_latched_is_one_line(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("STEWART_STATE_DIR", str(blocker / "state"))
    result = stewart(["estop"])
    assert result.code == 6 and result.stderr.count("\n") == 1
    assert "cannot write the e-stop latch" in result.stderr and "STEWART_STATE_DIR" in result.stderr


def test_an_estop_whose_port_cannot_be_opened_says_it_latched_but_sent_nothing(
        tmp_path: Path) -> None:
    """`--backend hardware estop` on a wrong port: exit 6, but the latches are written, and
    the one line says so as well as that no torque off reached the servos."""
    port = str(tmp_path / "ttyUSB9")
    base = ["--calibration", str(REPO / "calibration"), "--backend", "hardware", "--port", port]
    stopped = stewart([*base, "estop"])
    assert stopped.code == 6 and stopped.stderr.count("\n") == 1
    assert stopped.stderr.startswith(f"error: e-stop latched for the twin of calibration "
                                     f"folder {REPO / 'calibration'} and the servo bus on {port}"
                                     ", but torque off was not sent: cannot open servo bus port")
    assert FileLatch(port_key(port)).reason() is not None
    assert stewart([*base, "estop", "--reset"]).code == 0


def test_the_refusal_names_the_reset_that_clears_its_own_latch(tmp_path: Path) -> None:
    """A stop on another port than the calibration's said "run 'stewart estop --reset'",
    which cleared the calibration's port and left this one latched."""
    calibration = REPO / "calibration"
    port = str(tmp_path / "ttyUSB9")
    base = ["--calibration", str(calibration), "--port", port]
    stewart([*base, "--backend", "hardware", "estop"])
    try:
        refused = stewart([*base, "--no-record", "move", "--x", "5"])
        told = f"run 'stewart --calibration {calibration} --port {port} estop --reset'"
        assert refused.code == 4 and told in refused.stderr
        doctor = stewart([*base, "--backend", "hardware", "doctor", "--json"])
        assert told in doctor.stderr
        assert stewart(told.removeprefix("run '").removesuffix("'").split()[1:]).code == 0
        assert FileLatch(port_key(port)).reason() is None
    finally:
        stewart([*base, "estop", "--reset"])


def test_a_port_has_one_owner_and_the_refusal_names_it(tmp_path: Path) -> None:
    port = str(tmp_path / "ttyUSB9")
    first = PortLock(port)
    first.acquire()
    try:
        with pytest.raises(BackendError, match=rf"in use by pid {os.getpid()} \(stewart"):
            PortLock(port).acquire()
    finally:
        first.release()
    second = PortLock(port)
    second.acquire()  # free again once released
    second.release()


@pytest.mark.parametrize("command", [["motors", "status"], ["doctor"]])
def test_a_port_another_stewart_drives_is_not_said_to_lack_a_bus(command: list[str]) -> None:
    """On the twin backend, `motors status` or `doctor` on a port another `stewart` owns
    (the README's "in use by pid ..." refusal) went on to advise starting `stewart sim bus` and
    passing --port, the advice for a port with no bus behind it: this one has a busy bus."""
    master, slave = os.openpty()  # a serial device doctor's checks pass, up to the lock
    port = os.ttyname(slave)
    owner = PortLock(port)
    owner.acquire()
    try:
        result = stewart(["--port", port, *command])
    finally:
        owner.release()
        os.close(master)
        os.close(slave)
    assert result.code == 6 and f"is in use by pid {os.getpid()}" in result.stderr
    assert "stewart sim bus" not in result.stderr, result.stderr

def test_a_dead_owner_leaves_the_port_free(tmp_path: Path) -> None:
    port = str(tmp_path / "ttyUSB9")
    holder = subprocess.run(
        [sys.executable, "-c", "from stewart_cli.platform.shared_state import PortLock; "
         f"PortLock({port!r}).acquire(); import os; os._exit(0)"], check=True)
    assert holder.returncode == 0
    lock = PortLock(port)
    lock.acquire()  # the kernel dropped the dead process's flock
    lock.release()


@pytest.fixture
def bus_calibration(calibration_copy: Path) -> Path:
    """The SDK's default 16 ms latency timer: the emulator shares two cores with the SDK."""
    update_toml(calibration_copy / "platform.toml", {("servos", "latency_timer_ms"): 16}, "tests")
    return calibration_copy


def test_a_second_process_on_a_driven_port_is_refused_but_estop_gets_through(
        bus_calibration: Path) -> None:
    calibration_copy = bus_calibration
    # Moves planned at a sixth of the servos' speed: the demo outlasts two more Python start-ups
    # even on a loaded machine (at full speed it ends in a few seconds).
    update_toml(calibration_copy / "platform.toml", {("limits", "max_speed_deg_s"): 40.0}, "tests")
    config = load_platform_config(calibration_copy)
    with EmulatedBus(config) as bus:
        def command(*args: str) -> list[str]:
            return [sys.executable, "-m", "stewart_cli", "--calibration", str(calibration_copy),
                    "--backend", "hardware", "--port", bus.port, "--no-record", *args]

        demo = subprocess.Popen(command("demo"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        try:
            deadline = time.monotonic() + 30.0
            while not bus.goal_writes and time.monotonic() < deadline:
                time.sleep(0.005)  # polling until the demo drives the bus
            second = subprocess.run(command("status"), capture_output=True, text=True,
                                    timeout=60)
            assert second.returncode == 6, (demo.poll(), second.stdout)
            assert f"is in use by pid {demo.pid} (stewart " in second.stderr
            assert "demo" in second.stderr and second.stderr.count("\n") == 1
            stop = subprocess.run(command("estop"), capture_output=True, text=True, timeout=60)
            assert stop.returncode == 0, stop.stderr
            demo.communicate(timeout=30)
        finally:
            demo.kill()
        assert demo.returncode == 4


def test_motors_torque_on_is_refused_while_latched(bus_calibration: Path) -> None:
    calibration_copy = bus_calibration
    config = load_platform_config(calibration_copy)
    with EmulatedBus(config) as bus:
        base = ["--calibration", str(calibration_copy), "--backend", "hardware", "--port",
                bus.port]
        assert stewart([*base, "estop"]).code == 0
        refused = stewart([*base, "motors", "torque", "on"])
        assert refused.code == 4 and "estop --reset" in refused.stderr
        assert not any(servo.memory.torque_on for servo in bus.servos)
        assert stewart([*base, "motors", "torque", "off"]).code == 0  # off is always allowed
        assert stewart([*base, "estop", "--reset"]).code == 0
        assert stewart([*base, "motors", "torque", "on"]).code == 0
        assert all(servo.memory.torque_on for servo in bus.servos)


def test_an_estop_on_the_twin_backend_latches_and_stops_the_bus_on_its_port(
        bus_calibration: Path) -> None:
    """An operator whose calibration says sim types `stewart --port P estop` (no --backend):
    the robot on P must stop and stay stopped, and `motors` on the bus must obey the bus's
    latch whichever backend they are given."""
    config = load_platform_config(bus_calibration)
    with EmulatedBus(config) as bus:
        sim = ["--calibration", str(bus_calibration), "--port", bus.port]
        hardware = [*sim, "--backend", "hardware"]
        assert stewart([*hardware, "motors", "torque", "on"]).code == 0
        stopped = stewart([*sim, "estop", "--json"])
        assert stopped.code == 0, stopped.stderr
        assert json.loads(stopped.stdout)["torque"] == "off"
        assert json.loads(stopped.stdout)["platforms"] == [
            f"the twin of calibration folder {bus_calibration}",
            f"the servo bus on {bus.port}"]
        assert not any(servo.memory.torque_on for servo in bus.servos)  # the broadcast got there
        for base in (sim, hardware):
            refused = stewart([*base, "motors", "torque", "on"])
            assert refused.code == 4 and "estop --reset" in refused.stderr
        assert stewart([*hardware, "--no-record", "move", "--x", "3"]).code == 4
        assert not any(servo.memory.torque_on for servo in bus.servos)
        assert stewart([*sim, "estop", "--reset"]).code == 0
        assert stewart([*sim, "motors", "torque", "on"]).code == 0


def test_the_latch_file_is_the_shared_truth(tmp_path: Path) -> None:
    latch = FileLatch("x", tmp_path)
    assert latch.reason() is None
    latch.set("first")
    latch.set("second is ignored")
    assert latch.reason().startswith("first (pid ")
    (tmp_path / "estop-x.json").write_text("garbage")  # a damaged file still latches
    assert latch.reason() is not None
    latch.clear()
    assert latch.reason() is None


def test_the_latch_check_sees_another_process_set_replace_and_clear_the_latch(
        tmp_path: Path) -> None:
    """The per-tick check is one stat while clear and re-reads the file only when it changed:
    it must still see every change another process makes (a second FileLatch on the same
    folder stands in for that process)."""
    mine, theirs = FileLatch("sim_x", tmp_path), FileLatch("sim_x", tmp_path)
    assert mine.reason() is None
    theirs.set("operator e-stop")
    assert mine.reason().startswith("operator e-stop (pid ")
    assert mine.reason().startswith("operator e-stop (pid ")  # unchanged: from the cache
    theirs.clear()
    assert mine.reason() is None
    theirs.set("servo 3 overheated")
    assert mine.reason().startswith("servo 3 overheated (pid ")
    mine.path.write_text("{half", encoding="utf-8")  # half-written or edited: still latched
    assert mine.reason() == f"latch file {mine.path} present"
