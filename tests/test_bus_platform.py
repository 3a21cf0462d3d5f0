"""HardwarePlatform over the emulated bus: faults during motion stop safely; `stewart move` on
the hardware backend reaches what the sim backend reaches."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.cli.main import run
from stewart_cli.config import PlatformConfig, load_platform_config
from stewart_cli.dynamixel.control_table import HardwareError
from stewart_cli.dynamixel.emulator import EmulatedBus
from stewart_cli.errors import PlatformFault
from stewart_cli.experiments.move import move_joints, move_to_pose
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.platform.hardware import HardwarePlatform
from stewart_cli.recording import Recorder, read_recording
from stewart_cli.sim.params import SimConfig
from stewart_cli.sim.platform import SimPlatform

from conftest import sdk_latency_calibration


@pytest.fixture
def calibration(tmp_path: Path) -> Path:
    """The repository's calibration with the SDK's default 16 ms latency timer: the emulator
    shares two cores (and here the GIL) with the SDK's busy-poll."""
    return sdk_latency_calibration(tmp_path)


def _config(calibration: Path, on_fault: str = "hold") -> PlatformConfig:
    config = load_platform_config(calibration)
    return config.model_copy(update={"servos": config.servos.model_copy(
        update={"on_fault": on_fault})})


FAULTS: dict[str, tuple[Callable[[EmulatedBus], None], str]] = {
    "dropped replies": (lambda bus: _every_reply(bus, "drop"), "no reply"),
    "corrupt replies": (lambda bus: _every_reply(bus, "corrupt"), "corrupt reply"),
    "late replies": (lambda bus: _every_reply(bus, "late"), "no reply"),
    "missing servo": (lambda bus: bus.faults.missing.add(2), "no reply"),
    "overload": (lambda bus: bus.inject_hardware_error(2, HardwareError.OVERLOAD), "overload"),
    "overheating": (lambda bus: bus.inject_hardware_error(2, HardwareError.OVERHEATING),
                    "overheating"),
}


def _every_reply(bus: EmulatedBus, kind: str) -> None:
    bus.faults.target, bus.faults.late_s = 2, 0.05
    setattr(bus.faults, kind, 10**6)


def _inject_mid_move(bus: EmulatedBus, inject: Callable[[EmulatedBus], None],
                     injected: list[float], cycles: int = 10) -> threading.Thread:
    """Inject once the move has sent ``cycles`` goal cycles (six goal writes each)."""
    def watch() -> None:
        deadline = time.perf_counter() + 5.0
        while len(bus.goal_writes) < 6 * cycles and time.perf_counter() < deadline:
            time.sleep(0.001)
        injected.append(time.perf_counter())
        inject(bus)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def _move_with_fault(bus: EmulatedBus, config: PlatformConfig,
                     inject: Callable[[EmulatedBus], None], recording: Path
                     ) -> tuple[HardwarePlatform, PlatformFault, float, float]:
    """Start a long move, inject the fault ten cycles in; return the fault and its times."""
    platform = HardwarePlatform(config, port=bus.port)
    platform.connect()
    goal = platform.read_joints().angles + math.radians(60)
    injected: list[float] = []
    with Recorder(recording, "move", {}) as recorder:
        watcher = _inject_mid_move(bus, inject, injected)
        with pytest.raises(PlatformFault) as caught:
            move_joints(platform, goal, recorder, settle_s=0.2)
        stopped = time.perf_counter()
    watcher.join(timeout=5.0)
    return platform, caught.value, injected[0], stopped


@pytest.mark.parametrize("name", FAULTS)
def test_a_fault_during_motion_stops_and_holds(calibration: Path, tmp_path: Path,
                                               name: str) -> None:
    inject, kind = FAULTS[name]
    with EmulatedBus(_config(calibration)) as bus:
        platform, fault, injected, stopped = _move_with_fault(
            bus, _config(calibration), inject, tmp_path / "run.rrd")
        try:
            assert (fault.servo_id, fault.fault) == (2, kind)
            assert "servo id 2 (joint 2)" in str(fault) and "\n" not in str(fault)
            assert platform.estop_reason is not None and "fault" in platform.estop_reason
            if kind in ("overload", "overheating"):  # seen in the very next cycle
                # goal cycles (six writes each) after the injection: at most the cycle that
                # sees the error and the hold it sends
                assert len([t for t in bus.goal_writes if t > injected]) <= 2 * 6
            time.sleep(0.3)
            # at most the hold itself (one sync write of six goals) reaches the servos late
            assert len([t for t in bus.goal_writes if t > stopped]) <= 6
            held = bus.twin.present(0).position
            time.sleep(0.2)
            assert abs(bus.twin.present(0).position - held) < 40  # ticks: not still moving
            assert bus.servo(1).memory.torque_on  # hold keeps torque
        finally:
            platform.close()
    recording = read_recording(tmp_path / "run.rrd")
    assert len(recording.joint_commands()) and len(recording.joint_states().t)
    assert recording.result["stopped_by"] == "fault"


@pytest.mark.parametrize("name", ["dropped replies", "overload"])
def test_a_fault_while_only_reading_latches_nothing(calibration: Path, name: str) -> None:
    """`status` on a bus that drops a reply: nothing of this process moves the platform, so
    the fault is raised (exit 5 in the CLI) but no e-stop refuses the next operator's move;
    once the process has sent a goal, the same fault latches."""
    inject, kind = FAULTS[name]
    config = _config(calibration)
    with EmulatedBus(config) as bus, HardwarePlatform(config, port=bus.port) as platform:
        present = platform.read_joints().angles
        inject(bus)
        with pytest.raises(PlatformFault) as caught:
            platform.read_joints()
        assert caught.value.fault == kind and "latched" not in str(caught.value)
        assert platform.estop_reason is None
        bus.faults.drop = 0
        bus.servo(2).memory.set("hardware_error_status", 0)
        platform.command_joints(present)
        inject(bus)
        with pytest.raises(PlatformFault):
            platform.read_joints()
        assert platform.estop_reason is not None and kind in platform.estop_reason


def test_a_fault_with_on_fault_torque_off_drops_torque(calibration: Path, tmp_path: Path) -> None:
    config = _config(calibration, "torque_off")
    with EmulatedBus(config) as bus:
        platform, fault, _, _ = _move_with_fault(bus, config, FAULTS["overload"][0],
                                                 tmp_path / "run.rrd")
        platform.close()
        assert fault.fault == "overload"
        assert not any(servo.memory.torque_on for servo in bus.servos)


def test_a_fault_on_the_first_read_after_torque_on_is_said_once(calibration: Path) -> None:
    """A servo silent from the run's first read: the hold, which needs the present positions,
    failed on the same read, and the message said the fault twice ('X; stopping also
    failed: X')."""
    config = _config(calibration)
    with EmulatedBus(config) as bus, HardwarePlatform(config, port=bus.port) as platform:
        platform.ensure_torque()
        bus.faults.missing.add(3)
        with pytest.raises(PlatformFault) as caught:
            platform.read_joints()
    message = str(caught.value)
    assert message.count("no reply to sync read") == 1, message
    assert "stopping also failed (the same fault): the servos keep their last goal" in message
    assert platform.estop_reason is not None  # torque was switched: the fault latches


@pytest.mark.parametrize("on_fault", ["hold", "torque_off"])
def test_the_bus_going_away_mid_move_is_a_fault_that_latches(
        calibration: Path, tmp_path: Path, on_fault: str) -> None:
    """The U2D2 unplugged mid-move: the run stops with a fault naming the port (not an
    internal error), the e-stop latches although no stop packet can be sent, and the recording
    is closed with the fault."""
    config = _config(calibration, on_fault)
    with EmulatedBus(config) as bus:
        platform, fault, _, _ = _move_with_fault(bus, config, EmulatedBus.stop,
                                                 tmp_path / "run.rrd")
        platform.close()
    assert fault.fault == "port lost" and "\n" not in str(fault)
    assert f"lost port {bus.port}" in str(fault)
    assert "no stop could be sent" in str(fault)
    assert f"the e-stop is latched: '{platform.latch.reset_command}'" in str(fault)
    assert platform.estop_reason is not None and "lost port" in platform.estop_reason
    assert read_recording(tmp_path / "run.rrd").result["stopped_by"] == "fault"


def test_the_cli_reports_a_fault_in_one_line_and_keeps_the_recording(
        calibration: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with EmulatedBus(load_platform_config(calibration)) as bus:
        _inject_mid_move(bus, lambda b: b.inject_hardware_error(4, HardwareError.OVERLOAD), [])
        code = run(["--calibration", str(calibration), "--backend", "hardware", "--port",
                    bus.port, "--runs", str(tmp_path / "runs"), "move", "--z", "300",
                    "--roll", "8"])
    err = capsys.readouterr().err
    assert code == 5
    assert err.startswith("error: servo id 4 (joint 4): hardware error: overload")
    assert err.count("\n") == 1 and "Traceback" not in err
    # the reset that clears it from any folder: it said only '--port', and run where there is
    # no calibration/ it was refused ("no calibration folder"), leaving the latch set
    told = f"the e-stop is latched: 'stewart --calibration {calibration} --port {bus.port} estop"
    assert f"{told} --reset'" in err
    (recording,) = (tmp_path / "runs").glob("*.rrd")
    assert len(read_recording(recording).joint_states().t)


def test_a_strut_that_buckles_on_the_twin_is_an_overload_on_the_bus(calibration: Path) -> None:
    """Struts whose critical load falls below the plate's weight as they extend: the move up
    buckles them, the bus reports an overload of a buckled strut's servo (shut down as a real
    XM430 would be), and the move stops with that fault instead of the twin's thread dying."""
    config = _config(calibration)
    sim = SimConfig()
    sim = sim.model_copy(update={"strut": sim.strut.model_copy(update={
        "buckling_load_n": 5.0, "buckling_load_drop_per_rad": 0.19})})
    kinematics = RigidKinematics(config)
    with EmulatedBus(config, sim_config=sim) as bus:
        assert not any(bus.servo(i).memory.get("hardware_error_status") for i in range(1, 7))
        platform = HardwarePlatform(config, port=bus.port)
        platform.connect()
        try:
            with pytest.raises(PlatformFault) as caught:
                move_joints(platform, kinematics.ik(Pose(z=0.30)).joints, None, settle_s=0.5)
            assert caught.value.fault == "overload"
            assert caught.value.servo_id is not None
            assert bus.servo(caught.value.servo_id).memory.get("hardware_error_status") & (
                HardwareError.OVERLOAD)
            assert not bus.servo(caught.value.servo_id).memory.torque_on
        finally:
            platform.close()


@pytest.fixture
def emulator_process(calibration: Path) -> Iterator[str]:
    """`stewart sim bus` in its own process; yields its port."""
    process = subprocess.Popen(
        [sys.executable, "-m", "stewart_cli", "--calibration", str(calibration), "sim", "bus",
         "--json"], stdout=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline() if process.stdout else ""
        yield json.loads(line)["port"]
    finally:
        process.terminate()
        process.wait(timeout=5)


def _stewart(*args: str, timeout: float = 30) -> dict:
    done = subprocess.run([sys.executable, "-m", "stewart_cli", *args, "--json"],
                          capture_output=True, text=True, timeout=timeout, check=False)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 1
    return json.loads(lines[0])


def test_move_on_the_emulated_hardware_reaches_what_the_sim_reaches(
        calibration: Path, tmp_path: Path, emulator_process: str) -> None:
    target = {"z": 300.0, "roll": 5.0, "x": 8.0}
    flags = [f"--{k}={v}" for k, v in target.items()]
    hardware = ["--calibration", str(calibration), "--backend", "hardware", "--port",
                emulator_process, "--runs", str(tmp_path / "runs")]
    moved = _stewart(*hardware, "move", *flags)
    assert moved["reached"] is None  # no camera on the hardware backend yet: not seen
    read_back = np.radians(_stewart(*hardware, "status")["joints_deg"])

    config = load_platform_config(calibration)
    kinematics = RigidKinematics(config)
    pose = Pose.from_mm_deg(target["x"], 0.0, target["z"], target["roll"], 0.0, 0.0)
    with SimPlatform(config) as sim:
        simulated = move_to_pose(sim, kinematics, pose).move.final.angles
    assert np.allclose(np.radians(moved["joints_deg"]), kinematics.ik(pose).joints, atol=1e-6)
    assert np.max(np.abs(read_back - simulated)) < math.radians(0.2)
    hw_pose = kinematics.fk(read_back).pose.as_array()
    sim_pose = kinematics.fk(simulated).pose.as_array()
    assert np.all(np.abs(hw_pose[:3] - sim_pose[:3]) < 0.5e-3)  # m
    assert np.all(np.abs(hw_pose[3:] - sim_pose[3:]) < math.radians(0.1))
    assert np.all(np.abs(hw_pose[:3] - pose.as_array()[:3]) < 1e-3)


def test_estop_from_another_process_stops_a_running_demo_and_holds(calibration: Path) -> None:
    """A second terminal's `stewart estop` stops a demo another process is driving: torque off
    at once, the demo exits 4 (its next command is refused), and every later command in any
    process is refused until `estop --reset`; the next move then says it re-enabled torque."""
    with EmulatedBus(load_platform_config(calibration)) as bus:
        def command(*args: str) -> list[str]:
            return [sys.executable, "-m", "stewart_cli", "--calibration", str(calibration),
                    "--backend", "hardware", "--port", bus.port, "--no-record", *args]

        def stewart(*args: str) -> subprocess.CompletedProcess[str]:
            return subprocess.run(command(*args), capture_output=True, text=True, timeout=60)

        demo = subprocess.Popen(command("demo"), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 30.0
            while len(bus.goal_writes) < 6 * 20 and time.monotonic() < deadline:
                time.sleep(0.005)  # polling for the demo to be well into its first move
            assert len(bus.goal_writes) >= 6 * 20, "the demo never started moving"
            result = stewart("estop", "--json")
            assert result.returncode == 0, result.stderr
            data = json.loads(result.stdout)
            assert data["torque"] == "off" and data["estop"].startswith("operator e-stop (pid ")
            assert not any(servo.memory.torque_on for servo in bus.servos)
            _, err = demo.communicate(timeout=30)
        finally:
            demo.kill()
        assert demo.returncode == 4, err
        assert "emergency stop latched: operator e-stop" in err and err.count("\n") == 1
        assert not any(servo.memory.torque_on for servo in bus.servos)  # nothing re-enabled it

        refused = stewart("move", "--z", "285")
        assert refused.returncode == 4 and "estop --reset" in refused.stderr
        assert not any(servo.memory.torque_on for servo in bus.servos)
        assert stewart("estop", "--reset").returncode == 0
        moved = stewart("move", "--z", "285", "--json")
        assert moved.returncode == 0, moved.stderr
        assert json.loads(moved.stdout)["turned_torque_on"] is True  # and it says so
        assert all(servo.memory.torque_on for servo in bus.servos)
