"""The driver on a stub port: dynamixel-sdk and the driver unchanged, the emulated servos in the
same thread (tests/stub_port.py). Fast, and decided by bytes rather than by timing."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from stub_port import stub_bus

from stewart_cli.config import PlatformConfig
from stewart_cli.dynamixel.control_table import BY_NAME, HardwareError
from stewart_cli.dynamixel.driver import DynamixelBus
from stewart_cli.dynamixel.emulator import EmulatedBus
from stewart_cli.dynamixel.protocol import Instruction, PacketReader
from stewart_cli.errors import PlatformFault


@pytest.fixture
def config(config: PlatformConfig) -> PlatformConfig:
    """The SDK's default 16 ms latency timer (34 ms timeouts): the SDK's timeouts run on the
    wall clock, and a machine loaded enough can pause this process for several milliseconds
    between a reply's arrival and the SDK's look at it."""
    return config.model_copy(update={"servos": config.servos.model_copy(
        update={"latency_timer_ms": 16})})


@pytest.fixture
def emulated(config: PlatformConfig, monkeypatch: pytest.MonkeyPatch) -> Iterator[EmulatedBus]:
    with stub_bus(config, monkeypatch) as bus:
        yield bus


@pytest.fixture
def driver(config: PlatformConfig, emulated: EmulatedBus) -> Iterator[DynamixelBus]:
    with DynamixelBus(config.servos, "/dev/ttyStub0") as bus:
        bus.connect()
        bus.configure(config.joint_min, config.joint_max)
        yield bus


def sent(driver: DynamixelBus) -> list[int]:
    """Instructions of every packet the driver put on the wire, in order."""
    reader = PacketReader()
    return [p.instruction for data in driver._port.written for p in reader.feed(data)]


def test_configure_sets_return_delay_zero_and_writes_eeprom_only_where_it_differs(
        config: PlatformConfig, emulated: EmulatedBus, driver: DynamixelBus) -> None:
    assert [s.memory.get("return_delay_time") for s in emulated.servos] == [0] * 6
    driver._port.written.clear()
    driver.configure(config.joint_min, config.joint_max)  # everything already as configured
    writes = [i for i in sent(driver) if i == Instruction.WRITE]
    assert len(writes) == 2 * 6  # the two RAM profiles per servo; no EEPROM write


def test_one_control_cycle_is_one_sync_write_and_one_sync_read(
        config: PlatformConfig, driver: DynamixelBus) -> None:
    driver.set_torque(True)
    driver._port.written.clear()
    driver.write_goals(np.radians([100.0, 110.0, 120.0, 130.0, 140.0, 150.0]))
    driver.read_present()
    assert sent(driver) == [Instruction.SYNC_WRITE, Instruction.SYNC_READ]


def test_goals_go_out_in_calibrated_ticks(config: PlatformConfig, emulated: EmulatedBus,
                                          driver: DynamixelBus) -> None:
    driver.set_torque(True)
    goal = np.radians([100.0, 110.0, 120.0, 130.0, 140.0, 150.0])
    driver.write_goals(goal)
    registers = [s.memory.get("goal_position") for s in emulated.servos]
    offsets, directions = config.servos.zero_offset_ticks, config.servos.directions
    expected = [round(o + d * q / (2 * math.pi / 4096))
                for o, d, q in zip(offsets, directions, goal, strict=True)]
    assert registers == expected


def test_a_dropped_reply_is_retried_once_and_the_answer_is_right(
        emulated: EmulatedBus, driver: DynamixelBus) -> None:
    emulated.servo(4).memory.set("led", 1)
    emulated.faults.drop, emulated.faults.target = 1, 4
    before = driver.retried
    assert driver.read(4, "led") == 1
    assert driver.retried == before + 1


def test_a_reply_after_the_timeout_is_retried_and_never_answers_a_later_request(
        emulated: EmulatedBus, driver: DynamixelBus) -> None:
    """With a 16 ms latency timer the SDK gives up after about 34 ms; this reply comes at
    40 ms. The read is retried, and the stale reply (same id, another length) must not be
    read as the answer to the requests after it."""
    emulated.servo(2).memory.set("led", 1)
    emulated.faults.late, emulated.faults.late_s, emulated.faults.target = 1, 0.040, 2
    assert driver.read(2, "max_position_limit") == emulated.servo(2).memory.get(
        "max_position_limit")
    assert driver.read(2, "led") == 1
    assert driver.read(2, "torque_enable") == 0


def test_persistent_silence_is_a_fault_naming_the_servo(
        emulated: EmulatedBus, driver: DynamixelBus) -> None:
    emulated.faults.missing.add(5)
    with pytest.raises(PlatformFault, match=r"servo id 5 \(joint 5\): no reply to sync read"):
        driver.read_present()


def test_a_hardware_error_is_named(emulated: EmulatedBus, driver: DynamixelBus) -> None:
    emulated.inject_hardware_error(6, HardwareError.OVERLOAD)
    with pytest.raises(PlatformFault, match=r"servo id 6 \(joint 6\): hardware error: overload"):
        driver.raise_hardware_errors(driver.read_present())


def test_an_unsendable_value_never_reaches_the_wire(
        emulated: EmulatedBus, driver: DynamixelBus) -> None:
    driver._port.written.clear()
    with pytest.raises(PlatformFault, match="FF FF FD"):
        driver.write(1, "homing_offset", -131073)
    assert driver._port.written == []


def test_the_estop_broadcast_is_one_packet_to_every_servo(
        emulated: EmulatedBus, driver: DynamixelBus) -> None:
    driver.set_torque(True)
    driver._port.written.clear()
    driver.torque_off_now()
    assert sent(driver) == [Instruction.SYNC_WRITE] and len(driver._port.written) == 1
    assert not any(s.memory.torque_on for s in emulated.servos)
    assert BY_NAME["torque_enable"].address == 64


def test_a_session_reopens_a_port_that_went_away(
        tmp_path: Path, emulated: EmulatedBus, monkeypatch: pytest.MonkeyPatch) -> None:
    """`stewart shell` after the U2D2 was unplugged and plugged back in: the open platform's
    port is dead for good, so the next command opens the port afresh instead of failing on it
    again with 'lost port'."""
    import serial
    from stub_port import StubPort

    from stewart_cli.errors import EStopError
    from stewart_cli.session import Session, SessionOptions

    from conftest import sdk_latency_calibration

    unplugged = [False]
    read_port = StubPort.readPort

    def read_or_fail(port: StubPort, length: int) -> list[int]:
        if unplugged[0]:
            raise serial.SerialException("device reports readiness to read but returned no data")
        return read_port(port, length)

    monkeypatch.setattr(StubPort, "readPort", read_or_fail)
    options = SessionOptions(calibration_dir=sdk_latency_calibration(tmp_path),
                             backend="hardware", port="/dev/ttyStub0")
    with Session(options) as session:
        first = session.platform
        first.command_joints(first.read_joints().angles)  # driving: a fault latches
        unplugged[0] = True
        with pytest.raises(PlatformFault, match="lost port /dev/ttyStub0") as caught:
            first.read_joints()
        assert caught.value.fault == "port lost"
        unplugged[0] = False  # plugged back in
        with session.servo_bus() as bus:
            assert bus is not first.bus  # not the dead one
            assert len(bus.read_present().ticks) == 6
        again = session.platform
        assert again is not first and again.connected
        assert len(again.read_joints().angles) == 6
        with pytest.raises(EStopError):  # the fault latched: moving waits for a reset
            again.enable_torque()


def test_a_reboot_in_the_shell_has_the_platform_write_its_settings_again(
        tmp_path: Path, emulated: EmulatedBus) -> None:
    """`motors reboot 3` in `stewart shell` with the platform open: the reboot puts the servo's
    RAM profiles back to 0, and the next move must write them again, not drive without them."""
    from stewart_cli.config import update_toml
    from stewart_cli.session import Session, SessionOptions

    from conftest import sdk_latency_calibration

    calibration = sdk_latency_calibration(tmp_path)
    update_toml(calibration / "platform.toml",
                {("servos", "profile_velocity_deg_s"): 200.0}, "tests")
    options = SessionOptions(calibration_dir=calibration, backend="hardware",
                             port="/dev/ttyStub0")
    with Session(options) as session:
        platform = session.platform
        platform.ensure_torque()  # writes the settings
        configured = emulated.servo(3).memory.get("profile_velocity")
        assert configured > 0
        session.reboot_servo(3)
        assert emulated.servo(3).memory.get("profile_velocity") == 0  # RAM defaults
        assert platform.ensure_torque()  # the reboot dropped its torque: turned on again
        assert emulated.servo(3).memory.get("profile_velocity") == configured
