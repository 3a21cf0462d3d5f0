"""The driver (DynamixelBus over the real dynamixel-sdk) against the emulated servos."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stewart_cli.config import PlatformConfig, load_platform_config
from stewart_cli.dynamixel.control_table import HardwareError
from stewart_cli.dynamixel.driver import READ_BLOCK_S, DynamixelBus, position_limits
from stewart_cli.dynamixel.emulator import EmulatedBus
from stewart_cli.errors import BackendError, ConfigError, PlatformFault
from stewart_cli.platform.hardware import HardwarePlatform

_FILE_CONFIG = load_platform_config(Path(__file__).parents[1] / "calibration")
# The emulator runs in a thread of this process, sharing the GIL and two cores with the SDK's
# busy-poll: allow replies the SDK's default 16 ms latency (34 ms timeout) instead of 1 ms.
CONFIG: PlatformConfig = _FILE_CONFIG.model_copy(update={
    "servos": _FILE_CONFIG.servos.model_copy(update={"latency_timer_ms": 16})})
HOME_DEG = 134.6484375


@pytest.fixture
def emulated() -> Iterator[EmulatedBus]:
    with EmulatedBus(CONFIG) as bus:
        yield bus


@pytest.fixture
def driver(emulated: EmulatedBus) -> Iterator[DynamixelBus]:
    with DynamixelBus(CONFIG.servos, emulated.port) as bus:
        yield bus


@pytest.fixture
def configured(driver: DynamixelBus) -> DynamixelBus:
    """Return Delay Time 0, as after connecting: the SDK's sync-read timeout does not allow
    for the factory default of 500 us per servo."""
    driver.configure(CONFIG.joint_min, CONFIG.joint_max)
    return driver


def test_connect_pings_every_servo_and_checks_the_model(driver: DynamixelBus) -> None:
    infos = driver.connect()
    assert [(i.id, i.model_number, i.firmware) for i in infos] == [
        (i, 1020, 48) for i in CONFIG.servos.ids]


def test_a_missing_servo_is_named(emulated: EmulatedBus, driver: DynamixelBus) -> None:
    emulated.faults.missing.update({4, 6})
    with pytest.raises(PlatformFault, match=r"servo id 4 \(joint 4\), servo id 6 \(joint 6\) "
                       "did not answer") as caught:
        driver.connect()
    assert caught.value.servo_id == 4 and caught.value.fault == "no reply"


def test_a_wrong_model_is_named(emulated: EmulatedBus, driver: DynamixelBus) -> None:
    emulated.servo(2).memory.set("model_number", 1030)
    with pytest.raises(PlatformFault, match=r"servo id 2 \(joint 2\) is model 1030, expected 1020"):
        driver.connect()


def test_a_wrong_port_is_one_backend_error() -> None:
    with pytest.raises(BackendError, match=r"cannot open servo bus port /dev/nope") as caught:
        HardwarePlatform(CONFIG, port="/dev/nope").connect()
    assert "\n" not in str(caught.value)


def test_a_port_that_is_a_file_is_named_as_not_a_serial_port(tmp_path: Path) -> None:
    """Not pyserial's "Could not configure port: (25, 'Inappropriate ioctl for device')"."""
    (tmp_path / "ttyUSB0").write_text("")
    for port in (str(tmp_path / "ttyUSB0"), "/dev/null"):
        with pytest.raises(BackendError) as caught:
            HardwarePlatform(CONFIG, port=port).connect()
        assert str(caught.value) == (f"cannot open servo bus port {port}: it is not a serial "
                                     "port; for the U2D2's device (ls /dev/serial/"
                                     "by-id/), pass --port PORT before the command")


def test_connect_names_a_servo_shut_down_by_a_hardware_error(
        emulated: EmulatedBus, driver: DynamixelBus) -> None:
    emulated.inject_hardware_error(6, HardwareError.ELECTRICAL_SHOCK | HardwareError.OVERLOAD)
    with pytest.raises(PlatformFault, match=r"servo id 6 \(joint 6\): hardware error: "
                       "electrical shock, overload"):
        driver.connect()


def test_configure_writes_eeprom_and_profiles(emulated: EmulatedBus, driver: DynamixelBus) -> None:
    driver.configure(CONFIG.joint_min, CONFIG.joint_max)
    memory = emulated.servo(1).memory
    assert memory.get("return_delay_time") == 0
    assert memory.get("operating_mode") == 3
    assert (memory.get("min_position_limit"), memory.get("max_position_limit")) == (512, 3584)
    assert emulated.servo(2).memory.get("max_position_limit") == 3584  # direction -1: swapped


def test_configure_refuses_eeprom_changes_while_torque_is_on(driver: DynamixelBus) -> None:
    driver.set_torque(True, [3])
    with pytest.raises(PlatformFault, match=r"servo id 3 \(joint 3\): EEPROM .* torque is on"):
        driver.configure(CONFIG.joint_min, CONFIG.joint_max)
    driver.set_torque(False, [3])
    driver.configure(CONFIG.joint_min, CONFIG.joint_max)
    driver.set_torque(True)
    driver.configure(CONFIG.joint_min, CONFIG.joint_max)  # nothing to change: fine with torque


def test_a_joint_range_across_the_encoder_wrap_is_a_config_error() -> None:
    servos = CONFIG.servos.model_copy(update={"zero_offset_ticks": [3000] * 6})
    with pytest.raises(ConfigError, match="joint 1: the joint range maps to ticks 3000..6072"):
        position_limits(servos, CONFIG.joint_min, CONFIG.joint_max)


@given(st.lists(st.floats(0, 4.7), min_size=6, max_size=6))
def test_ticks_and_angles_round_trip_within_one_tick(angles: list[float]) -> None:
    bus = DynamixelBus(CONFIG.servos, "/dev/unused")
    back = bus.to_angles(bus.to_ticks(np.array(angles)))
    assert np.all(np.abs(back - angles) <= math.pi / 4096 + 1e-12)


def test_goals_move_the_servos_and_present_reads_back_calibrated(configured: DynamixelBus) -> None:
    present = configured.read_present()
    assert np.allclose(np.degrees(present.angles), HOME_DEG)
    assert present.ticks.tolist() == [2044, 2052] * 3  # offsets and directions applied
    configured.set_torque(True)
    goal = np.radians([100.0, 110.0, 120.0, 130.0, 140.0, 150.0])
    configured.write_goals(goal)
    # a few ticks short under the HSA load, as an XM430's proportional position loop settles
    deadline = time.monotonic() + 5.0
    while not np.allclose(configured.read_present().angles, goal, atol=math.radians(0.7)):
        assert time.monotonic() < deadline, configured.read_present().angles
        time.sleep(0.01)
    # settled (the twin behind the emulator runs in real time: under load it is still creeping
    # a tick or two when it first comes within tolerance), then both ways read the same ticks
    before = configured.read_present().ticks.tolist()
    while (now := configured.read_present().ticks.tolist()) != before:
        assert time.monotonic() < deadline + 5.0, (before, now)
        before = now
        time.sleep(0.05)
    assert configured.read_present(sequential=True).ticks.tolist() == configured.read_present(
        ).ticks.tolist()


def test_values_the_sdk_would_send_unstuffed_are_refused(
        emulated: EmulatedBus, driver: DynamixelBus) -> None:
    with pytest.raises(PlatformFault, match="FF FF FD") as caught:
        driver.write(1, "homing_offset", -131073)
    assert caught.value.fault == "unsendable value"
    assert emulated.servo(1).memory.get("homing_offset") == 0
    driver.write(1, "homing_offset", -131072)  # bytes 00 00 FE FF: sent, stored
    assert emulated.servo(1).memory.get("homing_offset") == -131072


def test_a_refused_write_names_the_servo_and_the_error(driver: DynamixelBus) -> None:
    with pytest.raises(PlatformFault, match=r"servo id 5 \(joint 5\) refused write led = 3: "
                       "data range error"):
        driver.write(5, "led", 3)


def test_a_dropped_reply_is_retried(emulated: EmulatedBus, configured: DynamixelBus) -> None:
    before = configured.retried
    emulated.faults.drop, emulated.faults.target = 1, 4
    assert np.allclose(np.degrees(configured.read_present().angles), HOME_DEG)
    assert configured.retried == before + 1


@pytest.mark.parametrize(("fault", "kind"), [("drop", "no reply"), ("corrupt", "corrupt reply"),
                                             ("late", "no reply")])
def test_persistent_reply_faults_name_the_servo_and_what_to_check(
        emulated: EmulatedBus, configured: DynamixelBus, fault: str, kind: str) -> None:
    """The fault ended with the SDK's "(there is no status packet)": named the servo but not
    what to do about it, as a servo missing at connect does."""
    emulated.faults.late_s, emulated.faults.target = 0.05, 1  # past the 34 ms timeout
    setattr(emulated.faults, fault, 3)  # every try: retries + 1
    with pytest.raises(PlatformFault, match=rf"servo id 1 \(joint 1\): {kind} to sync read") as c:
        configured.read_present()
    assert (c.value.servo_id, c.value.fault) == (1, kind)
    assert str(c.value).endswith("; check power, cabling and ids (stewart motors scan)")


def test_a_servo_missing_from_the_sync_read_is_named(
        emulated: EmulatedBus, configured: DynamixelBus) -> None:
    emulated.faults.missing.add(5)
    with pytest.raises(PlatformFault, match=r"servo id 5 \(joint 5\): no reply to sync read"):
        configured.read_present()


def test_a_port_that_goes_away_is_a_bus_fault_naming_it(
        emulated: EmulatedBus, configured: DynamixelBus) -> None:
    """The U2D2 unplugged (here: the emulator's pty closed) makes pyserial raise from read,
    write and flush; each is a PlatformFault naming the port, not an internal error."""
    emulated.stop()
    for action in (configured.read_present, lambda: configured.write_goals(np.zeros(6)),
                   lambda: configured.read(1, "torque_enable"), configured.connect,
                   configured.scan):
        with pytest.raises(PlatformFault, match=rf"the bus: lost port {emulated.port} during "
                           r".*the U2D2 was unplugged or lost power") as caught:
            action()
        assert (caught.value.servo_id, caught.value.fault) == (None, "port lost")
    configured.close()  # closing a port that went away is not an error either


@pytest.mark.parametrize(("bits", "name"), [(HardwareError.OVERLOAD, "overload"),
                                            (HardwareError.OVERHEATING, "overheating")])
def test_hardware_errors_become_named_faults(
        emulated: EmulatedBus, configured: DynamixelBus, bits: int, name: str) -> None:
    emulated.inject_hardware_error(3, bits)
    present = configured.read_present()
    assert present.hardware_errors[2] == bits
    with pytest.raises(PlatformFault, match=rf"servo id 3 \(joint 3\): hardware error: {name}"):
        configured.raise_hardware_errors(present)
    configured.reboot(3)
    configured.raise_hardware_errors(configured.read_present())  # the reboot cleared it


def test_latency_constant_comes_from_the_calibration(driver: DynamixelBus) -> None:
    import dynamixel_sdk

    assert dynamixel_sdk.port_handler.LATENCY_TIMER == CONFIG.servos.latency_timer_ms


def test_waiting_for_a_reply_does_not_spin_a_core(
        emulated: EmulatedBus, driver: DynamixelBus, monkeypatch: pytest.MonkeyPatch) -> None:
    """The SDK polls the port in a loop; the driver makes each poll wait on the port (up to
    READ_BLOCK_S) instead of returning at once. A busy poll reads thousands of times while a
    reply is 25 ms late; a waiting one about 50 times (a loaded machine only reads less).
    The CPU share is in benchmarks/bus.py."""
    serial_port = driver._port.ser
    reads = 0
    read = serial_port.read

    def counted(size: int = 1) -> bytes:
        nonlocal reads
        reads += 1
        return read(size)

    monkeypatch.setattr(serial_port, "read", counted)
    emulated.faults.late, emulated.faults.late_s, emulated.faults.target = 1, 0.025, 1
    driver.ping(1)  # answered 25 ms late, inside the 34 ms timeout
    assert 0 < reads < 4 * 0.025 / READ_BLOCK_S
