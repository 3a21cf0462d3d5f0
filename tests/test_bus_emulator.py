"""The real dynamixel-sdk against the emulated servos, instruction by instruction."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import dynamixel_sdk as sdk
import pytest

from stewart_cli.config import PlatformConfig, load_platform_config
from stewart_cli.dynamixel.control_table import BY_NAME, MODEL_NUMBER_XM430_W350
from stewart_cli.dynamixel.emulator import EmulatedBus
from stewart_cli.dynamixel.protocol import ALERT, Instruction, StatusError, encode

CONFIG: PlatformConfig = load_platform_config(Path(__file__).parents[1] / "calibration")
OK = sdk.COMM_SUCCESS
TORQUE, GOAL, PRESENT = 64, 116, 132


def until(condition: Callable[[], object], last: Callable[[], object] | None = None,
          timeout_s: float = 5.0) -> object:
    """Poll ``condition`` until it is truthy (its value is returned) or the deadline passes;
    then return ``last()`` (for the assertion's message) or fail."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := condition():
            return value
        time.sleep(0.001)
    if last is None:
        pytest.fail(f"condition not met within {timeout_s} s")
    return last()


@pytest.fixture
def bus() -> Iterator[EmulatedBus]:
    with EmulatedBus(CONFIG) as emulated:
        yield emulated


@pytest.fixture
def port(bus: EmulatedBus, monkeypatch: pytest.MonkeyPatch) -> Iterator[sdk.PortHandler]:
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", 16)  # the SDK's default
    handler = sdk.PortHandler(bus.port)
    handler.openPort()
    handler.setBaudRate(4_000_000)
    yield handler
    handler.closePort()


PH = sdk.PacketHandler(2.0)


def test_ping_answers_model_and_firmware_and_nothing_for_absent_ids(port: sdk.PortHandler) -> None:
    for servo_id in CONFIG.servos.ids:
        assert PH.ping(port, servo_id) == (MODEL_NUMBER_XM430_W350, OK, 0)
    assert PH.ping(port, 42)[1] == sdk.COMM_RX_TIMEOUT


def test_broadcast_ping_finds_all_six(port: sdk.PortHandler) -> None:
    found, result = PH.broadcastPing(port)
    assert result == OK
    assert found == {i: [MODEL_NUMBER_XM430_W350, 48] for i in CONFIG.servos.ids}


def test_read_and_write(port: sdk.PortHandler) -> None:
    assert PH.read1ByteTxRx(port, 2, 11) == (3, OK, 0)  # operating mode: position
    assert PH.write1ByteTxRx(port, 2, 65, 1) == (OK, 0)  # LED on
    assert PH.read1ByteTxRx(port, 2, 65) == (1, OK, 0)


def test_write_errors_are_status_bits(port: sdk.PortHandler) -> None:
    assert PH.write1ByteTxRx(port, 1, 65, 2) == (OK, StatusError.DATA_RANGE)
    assert PH.write4ByteTxRx(port, 1, PRESENT, 7) == (OK, StatusError.ACCESS)  # read-only
    assert PH.write2ByteTxRx(port, 1, GOAL, 7) == (OK, StatusError.DATA_LENGTH)  # half a field
    assert PH.write4ByteTxRx(port, 1, 52, 1000) == (OK, 0)  # min position limit
    assert PH.write1ByteTxRx(port, 1, TORQUE, 1) == (OK, 0)
    assert PH.write4ByteTxRx(port, 1, GOAL, 500) == (OK, StatusError.DATA_LIMIT)
    assert PH.readTxRx(port, 1, 140, 100)[1:] == (OK, StatusError.ACCESS)  # past the table


def test_eeprom_is_refused_while_torque_is_on(port: sdk.PortHandler) -> None:
    assert PH.write1ByteTxRx(port, 3, TORQUE, 1) == (OK, 0)
    assert PH.write1ByteTxRx(port, 3, 11, 4) == (OK, StatusError.ACCESS)
    assert PH.write1ByteTxRx(port, 3, 9, 0) == (OK, StatusError.ACCESS)
    assert PH.read1ByteTxRx(port, 3, 11)[0] == 3
    assert PH.write1ByteTxRx(port, 3, TORQUE, 0) == (OK, 0)
    assert PH.write1ByteTxRx(port, 3, 11, 4) == (OK, 0)
    assert PH.read1ByteTxRx(port, 3, 11)[0] == 4


def test_reg_write_waits_for_action(bus: EmulatedBus, port: sdk.PortHandler) -> None:
    assert PH.regWriteTxRx(port, 4, 65, 1, [1]) == (OK, 0)
    assert PH.read1ByteTxRx(port, 4, 65)[0] == 0
    assert PH.read1ByteTxRx(port, 4, 69)[0] == 1  # registered instruction
    PH.action(port, sdk.BROADCAST_ID)
    assert PH.read1ByteTxRx(port, 4, 65)[0] == 1
    assert PH.read1ByteTxRx(port, 4, 69)[0] == 0


def test_goal_positions_move_the_twin_and_present_follows(port: sdk.PortHandler) -> None:
    writer = sdk.GroupSyncWrite(port, PH, TORQUE, 1)
    for servo_id in CONFIG.servos.ids:
        writer.addParam(servo_id, [1])
    assert writer.txPacket() == OK
    goals = [1500, 2700, 1600, 2600, 1700, 2500]
    writer = sdk.GroupSyncWrite(port, PH, GOAL, 4)
    for servo_id, goal in zip(CONFIG.servos.ids, goals, strict=True):
        writer.addParam(servo_id, list(goal.to_bytes(4, "little")))
    assert writer.txPacket() == OK
    reader = sdk.GroupSyncRead(port, PH, PRESENT, 4)
    for servo_id in CONFIG.servos.ids:
        reader.addParam(servo_id)

    def read() -> list[int] | None:
        """Present positions, or None when a reply was lost (the emulator shares this
        process's GIL with the SDK's busy-poll: under load a reply can miss its timeout)."""
        if reader.txRxPacket() != OK:
            return None
        return [reader.getData(i, PRESENT, 4) for i in CONFIG.servos.ids]

    def settled() -> list[int] | None:
        values = read()
        if values and all(abs(p - g) <= 8 for p, g in zip(values, goals, strict=True)):
            return values
        return None

    present = until(settled, read)
    assert present is not None, "no sync read answered"
    # an XM430's proportional position loop settles a few ticks short under the HSA's load
    assert all(abs(p - g) <= 8 for p, g in zip(present, goals, strict=True)), present


def test_sync_read_and_fast_sync_read_agree(port: sdk.PortHandler) -> None:
    reader = sdk.GroupSyncRead(port, PH, 0, 8)  # model number .. baud rate
    for servo_id in CONFIG.servos.ids:
        reader.addParam(servo_id)
    assert reader.txRxPacket() == OK
    slow = [bytes(reader.data_dict[i]) for i in CONFIG.servos.ids]
    assert reader.fastSyncRead() == OK
    fast = [bytes(reader.data_dict[i]) for i in CONFIG.servos.ids]
    assert slow == fast
    assert all(block[7] == i for block, i in zip(slow, CONFIG.servos.ids, strict=True))


def test_bulk_write_and_bulk_read(port: sdk.PortHandler) -> None:
    writer = sdk.GroupBulkWrite(port, PH)
    writer.addParam(1, 65, 1, [1])
    writer.addParam(2, 112, 4, list((300).to_bytes(4, "little")))
    assert writer.txPacket() == OK
    reader = sdk.GroupBulkRead(port, PH)
    reader.addParam(1, 65, 1)
    reader.addParam(2, 112, 4)
    assert reader.txRxPacket() == OK
    assert reader.getData(1, 65, 1) == 1
    assert reader.getData(2, 112, 4) == 300


def test_reboot_clears_a_hardware_error_and_drops_torque(
        bus: EmulatedBus, port: sdk.PortHandler) -> None:
    assert PH.write1ByteTxRx(port, 5, TORQUE, 1) == (OK, 0)
    bus.inject_hardware_error(5, 0x20)
    _, result, error = PH.read1ByteTxRx(port, 5, 70)
    assert (result, error & ALERT) == (OK, ALERT)
    assert PH.read1ByteTxRx(port, 5, 70)[0] == 0x20
    assert PH.read1ByteTxRx(port, 5, TORQUE)[0] == 0  # shut down
    assert PH.write1ByteTxRx(port, 5, TORQUE, 1)[1] & ~ALERT == StatusError.RESULT_FAIL
    assert PH.reboot(port, 5)[0] == OK
    assert PH.read1ByteTxRx(port, 5, 70) == (0, OK, 0)
    assert PH.write1ByteTxRx(port, 5, TORQUE, 1) == (OK, 0)


def test_factory_reset_keeps_id_and_restores_defaults(port: sdk.PortHandler) -> None:
    assert PH.write1ByteTxRx(port, 6, 9, 0) == (OK, 0)  # return delay
    assert PH.factoryReset(port, 6, 0x02) == (OK, 0)
    assert PH.read1ByteTxRx(port, 6, 9) == (250, OK, 0)
    assert PH.write1ByteTxRx(port, 6, TORQUE, 1) == (OK, 0)
    assert PH.factoryReset(port, 6, 0x02) == (OK, StatusError.ACCESS)


def test_status_return_level_and_return_delay(bus: EmulatedBus, port: sdk.PortHandler) -> None:
    assert PH.write1ByteTxOnly(port, 1, 68, 1) == OK  # replies to reads and pings only
    until(lambda: bus.servo(1).memory.get("status_return_level") == 1)
    assert PH.write1ByteTxRx(port, 1, 65, 1)[0] == sdk.COMM_RX_TIMEOUT
    assert PH.read1ByteTxRx(port, 1, 65) == (1, OK, 0)
    assert PH.write1ByteTxOnly(port, 2, 68, 0) == OK  # replies to pings only
    until(lambda: bus.servo(2).memory.get("status_return_level") == 0)
    assert PH.read1ByteTxRx(port, 2, 65)[1] == sdk.COMM_RX_TIMEOUT
    assert PH.ping(port, 2)[1] == OK
    assert PH.write1ByteTxRx(port, 3, 9, 0) == (OK, 0)
    assert PH.write1ByteTxRx(port, 4, 9, 254) == (OK, 0)  # 508 us
    bus.reply_delays.clear()
    assert PH.ping(port, 3)[1] == OK and PH.ping(port, 4)[1] == OK  # both answered in time
    # the delay each reply was held back (the round-trip times are in benchmarks/bus.py)
    assert list(bus.reply_delays) == [(3, 0.0), (4, pytest.approx(254 * 2e-6))]


def test_unknown_instruction_and_bad_crc_get_error_replies(bus: EmulatedBus) -> None:
    master = os.open(bus.port, os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(master, encode(1, Instruction.CLEAR, b"\x01DXL\x22"))
        frame = bytearray(encode(2, Instruction.PING))
        frame[-1] ^= 0xFF
        os.write(master, bytes(frame))
        deadline, data = time.monotonic() + 1.0, b""
        while time.monotonic() < deadline and data.count(b"\xff\xff\xfd\x00") < 2:
            data += os.read(master, 256)
        assert bytes([1]) + b"\x04\x00\x55" + bytes([StatusError.INSTRUCTION]) in data
        assert bytes([2]) + b"\x04\x00\x55" + bytes([StatusError.CRC]) in data
    finally:
        os.close(master)


def test_replies_are_stuffed_and_the_sdk_unstuffs_them(
        bus: EmulatedBus, port: sdk.PortHandler) -> None:
    bus.servo(1).memory.set("homing_offset", -131073)  # bytes FF FF FD FF
    value, result, _ = PH.read4ByteTxRx(port, 1, 20)
    assert (result, value) == (OK, 0xFFFDFFFF)


def test_an_unstuffed_request_is_lost_like_on_a_real_servo(
        bus: EmulatedBus, port: sdk.PortHandler) -> None:
    """The SDK's own write of -131073 goes out unstuffed: the servo never takes it."""
    assert PH.write4ByteTxRx(port, 1, 20, 0xFFFDFFFF)[0] == sdk.COMM_RX_TIMEOUT
    assert bus.servo(1).memory.get("homing_offset") == 0
    port.writePort(encode(1, Instruction.WRITE, bytes.fromhex("14 00 FF FF FD FF")))
    until(lambda: bus.servo(1).memory.get("homing_offset") == -131073)


def test_dropped_corrupt_and_late_replies_and_a_missing_servo(
        bus: EmulatedBus, port: sdk.PortHandler) -> None:
    bus.faults.drop = 1
    assert PH.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    assert PH.ping(port, 1)[1] == OK
    bus.faults.corrupt = 1
    assert PH.ping(port, 1)[1] == sdk.COMM_RX_CORRUPT
    bus.faults.late, bus.faults.late_s = 1, 0.1
    sent = bus.replies_sent
    assert PH.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    until(lambda: bus.replies_sent > sent)  # the late reply went out ...
    # ... and a pty hands written bytes to its other end a moment later (the kernel's flip
    # buffer): flush only once the whole status packet (14 bytes for a ping) has arrived
    until(lambda: port.getBytesAvailable() >= 14)
    port.clearPort()
    bus.faults.missing.add(3)
    assert PH.ping(port, 3)[1] == sdk.COMM_RX_TIMEOUT
    reader = sdk.GroupSyncRead(port, PH, BY_NAME["present_position"].address, 4)
    for servo_id in CONFIG.servos.ids:
        reader.addParam(servo_id)
    assert reader.txRxPacket() == sdk.COMM_RX_TIMEOUT
    assert reader.data_dict[3] == [] and reader.data_dict[2]
    assert reader.fastSyncRead() != OK
    bus.faults.missing.clear()
    bus.faults.drop_probability = 1.0  # a noisy bus, at its worst
    assert PH.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
