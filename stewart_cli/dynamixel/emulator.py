"""An emulated Dynamixel bus: six virtual XM430 servos on a pseudo-terminal.

The real driver (dynamixel-sdk) opens the pty's slave path as if it were the U2D2, so the whole
hardware stack runs in tests and demos without hardware. The servos answer Protocol 2.0 like the
real ones: CRC-16, byte stuffing (replies stuffed, requests un-stuffed), status error bits and the
alert flag, Status Return Level and Return Delay Time, one control-table memory per servo with
access rules and EEPROM locking. Goal positions drive a real-time twin; present values come from
it. :class:`FaultPlan` injects the failures a real bus has: dropped, corrupted and late replies,
a missing servo, hardware errors (overload, overheating) that shut a servo down until reboot.
"""

from __future__ import annotations

import os
import random
import select
import sys
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Self

from stewart_cli.config import PlatformConfig
from stewart_cli.dynamixel.control_table import BY_NAME, RETURN_DELAY_UNIT
from stewart_cli.dynamixel.protocol import (
    ALERT,
    BROADCAST_ID,
    HEADER,
    STATUS,
    Instruction,
    Packet,
    PacketReader,
    StatusError,
    crc16,
    status,
)
from stewart_cli.dynamixel.servo_memory import Refused, ServoMemory
from stewart_cli.dynamixel.twin_servos import TwinServos

if TYPE_CHECKING:
    from stewart_cli.sim.params import SimConfig

SRL_PING_ONLY, SRL_READ, SRL_ALL = 0, 1, 2
SWITCH_INTERVAL_S = 1e-4
GOAL_LOG_LENGTH = 6000
MOVING_THRESHOLD_UNITS = 1  # |present velocity| above this (0.229 rpm units) counts as moving
_GOAL = BY_NAME["goal_position"]


@dataclass
class FaultPlan:
    """Failures to inject; counts are consumed one status packet at a time."""

    drop: int = 0  # replies to swallow
    drop_probability: float = 0.0
    corrupt: int = 0  # replies whose CRC is wrong
    late: int = 0  # replies sent late ...
    late_s: float = 0.0  # ... by this much
    missing: set[int] = field(default_factory=set)  # ids that do not answer at all
    target: int | None = None  # drop, corrupt and late hit only this id's replies (None: all)
    rng: random.Random = field(default_factory=lambda: random.Random(0))

    def take(self, attribute: str) -> bool:
        count = getattr(self, attribute)
        if count > 0:
            setattr(self, attribute, count - 1)
            return True
        return False


@dataclass
class Servo:
    memory: ServoMemory
    index: int  # joint index on the twin
    registered: tuple[int, bytes] | None = None  # reg write waiting for action

    @property
    def id(self) -> int:
        return self.memory.get("id")


class EmulatedBus:
    """Six virtual servos answering on a pty; use as a context manager (starts and stops).

    With ``pty=False`` there is no pty and no serving thread: a caller hands request bytes to
    :meth:`feed` and takes the replies from :meth:`receive` once their Return Delay Time (and
    any injected lateness) has passed. Tests plug that into a stub port, so the driver runs
    against exactly these servos in one thread, with no scheduler between them.
    """

    def __init__(self, config: PlatformConfig, seed: int = 0, faults: FaultPlan | None = None,
                 pty: bool = True, sim_config: SimConfig | None = None):
        self.config = config
        self.faults = faults or FaultPlan()
        self.twin = TwinServos(config, seed, sim_config)
        self.servos = [Servo(ServoMemory(servo_id), i)
                       for i, servo_id in enumerate(config.servos.ids)]
        for servo in self.servos:
            servo.memory.set("present_position", self.twin.present(servo.index).position)
        # perf_counter stamps of the latest goal-position writes (bounded: `sim bus` runs for hours)
        self.goal_writes: deque[float] = deque(maxlen=GOAL_LOG_LENGTH)
        # (servo id, seconds) each status packet was held back before sending: Return Delay
        # Time plus injected lateness, as decided from the servo's memory
        self.reply_delays: deque[tuple[int, float]] = deque(maxlen=GOAL_LOG_LENGTH)
        self.replies_sent = 0  # status packets written (pty) or queued (direct mode)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._switch_interval = sys.getswitchinterval()
        self._direct_reader = PacketReader()
        self._outbox: list[tuple[float, bytes]] = []  # (release time, frame), direct mode
        self._pty = pty
        if pty:
            self._master, self._slave = os.openpty()
            tty.setraw(self._master)
            tty.setraw(self._slave)
            self.port = os.ttyname(self._slave)
            self._thread = threading.Thread(target=self._serve, name="bus-emulator",
                                            daemon=True)
        else:
            self.port = "emulated"

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> Self:
        """Serve; while serving, the interpreter switches threads every 0.1 ms: a controller in
        the same process busy-polls, and the twin's thread computes, each of which would
        otherwise hold the GIL for the default 5 ms at a time, longer than the SDK may wait
        between looking for a reply and deciding it timed out."""
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self.twin.start()
        if self._pty:
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the pty (the driver's port then fails as an unplugged U2D2's
        does); a second call does nothing, so a test may pull the bus mid-run."""
        if self._stop.is_set():
            return
        self._stop.set()
        self.twin.stop()
        sys.setswitchinterval(self._switch_interval)
        if self._pty:
            self._thread.join(timeout=2.0)
            os.close(self._master)
            os.close(self._slave)

    # ------------------------------------------------------------------ direct mode
    def feed(self, data: bytes) -> None:
        """Requests as they would arrive on the wire (direct mode)."""
        for packet in self._direct_reader.feed(data):
            with self._lock:
                self._handle(packet)

    def receive(self) -> bytes:
        """Reply bytes whose time has come (direct mode); later ones stay queued."""
        now = time.perf_counter()
        ready = [frame for when, frame in self._outbox if when <= now]
        self._outbox = [(when, frame) for when, frame in self._outbox if when > now]
        return b"".join(ready)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ fault injection
    def servo(self, servo_id: int) -> Servo:
        for servo in self.servos:
            if servo.id == servo_id:
                return servo
        raise KeyError(f"no emulated servo with id {servo_id}")

    def inject_hardware_error(self, servo_id: int, bits: int) -> None:
        """Set Hardware Error Status bits; like a real shutdown, the servo drops its torque."""
        with self._lock:
            servo = self.servo(servo_id)
            servo.memory.set("hardware_error_status", servo.memory.get("hardware_error_status")
                             | bits)
            self._set_torque(servo, False)

    # ------------------------------------------------------------------ serving
    def _serve(self) -> None:
        reader = PacketReader()
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                continue
            for packet in reader.feed(data):
                with self._lock:
                    self._handle(packet)

    def _handle(self, packet: Packet) -> None:
        if packet.malformed:
            return  # an unstuffed FF FF FD: a servo's receiver loses the packet
        targets = self._addressed(packet.id)
        if not packet.crc_ok:
            for servo in targets if packet.id != BROADCAST_ID else []:
                self._reply(servo, StatusError.CRC)
            return
        handler = _HANDLERS.get(packet.instruction)
        if handler is None:
            for servo in targets if packet.id != BROADCAST_ID else []:
                self._reply(servo, StatusError.INSTRUCTION)
            return
        handler(self, packet, targets)

    def _addressed(self, packet_id: int) -> list[Servo]:
        return [s for s in self.servos if packet_id in (s.id, BROADCAST_ID)
                and s.id not in self.faults.missing]

    def _listed(self, servo_id: int) -> Servo | None:
        """The servo a sync/bulk parameter list names, if it is there to answer."""
        return next(iter(self._addressed(servo_id)), None)

    # ------------------------------------------------------------------ replies
    def _error_byte(self, servo: Servo, error: StatusError) -> int:
        alert = ALERT if servo.memory.get("hardware_error_status") else 0
        return int(error) | alert

    def _reply(self, servo: Servo, error: StatusError, params: bytes = b"",
               level: int = SRL_ALL) -> None:
        """Send one status packet, honouring Status Return Level, Return Delay Time, faults."""
        if level > SRL_PING_ONLY and servo.memory.get("status_return_level") < level:
            return
        self._send(status(servo.id, self._error_byte(servo, error), params), servo)

    def _send(self, frame: bytes, servo: Servo) -> None:
        faults = self.faults
        delay = servo.memory.get("return_delay_time") * RETURN_DELAY_UNIT
        if faults.target in (None, servo.id):
            if faults.take("drop") or faults.rng.random() < faults.drop_probability:
                return
            if faults.take("corrupt"):
                frame = frame[:-2] + bytes([frame[-2] ^ 0xFF, frame[-1]])
            if faults.take("late"):
                delay += faults.late_s
        self.reply_delays.append((servo.id, delay))
        if not self._pty:
            self._outbox.append((time.perf_counter() + delay, frame))
        else:
            if delay > 0:
                time.sleep(delay)
            os.write(self._master, frame)
        self.replies_sent += 1

    def _refresh_present(self) -> None:
        for servo in self.servos:
            raw = self.twin.present(servo.index)
            memory = servo.memory
            if raw.hardware_error:  # the twin's buckle or overheating: a real shutdown
                self.twin.take_errors(servo.index)
                self.inject_hardware_error(servo.id, raw.hardware_error)
            memory.set("present_position", raw.position + memory.get("homing_offset"))
            memory.set("present_velocity", raw.velocity)
            memory.set("present_current", raw.current)
            memory.set("present_temperature", raw.temperature)
            memory.set("moving", int(abs(raw.velocity) > MOVING_THRESHOLD_UNITS))
            memory.set("realtime_tick", int(time.perf_counter() * 1000) % 32768)

    # ------------------------------------------------------------------ memory access
    def _write(self, servo: Servo, address: int, data: bytes) -> None:
        """Write through the access rules, then let the twin see goals and torque."""
        was_on = servo.memory.torque_on
        old_id = servo.id
        servo.memory.write(address, data)
        if servo.id != old_id and servo.id in {s.id for s in self.servos if s is not servo}:
            servo.memory.set("id", old_id)  # two servos on one id would collide on the wire
            raise Refused(StatusError.DATA_RANGE)
        if servo.memory.torque_on != was_on:
            self._set_torque(servo, servo.memory.torque_on)
        if address < _GOAL.end and address + len(data) > _GOAL.address:
            self.goal_writes.append(time.perf_counter())
            goal = servo.memory.get("goal_position") - servo.memory.get("homing_offset")
            self.twin.set_goal(servo.index, goal)

    def _set_torque(self, servo: Servo, enabled: bool) -> None:
        servo.memory.set("torque_enable", int(enabled))
        if enabled:  # like the real servo: the goal becomes the present position
            servo.memory.set("goal_position", servo.memory.get("present_position"))
        self.twin.set_torque(servo.index, enabled)

    # ------------------------------------------------------------------ instructions
    def _ping(self, packet: Packet, targets: list[Servo]) -> None:
        for servo in targets:
            info = (servo.memory.read(0, 2) + servo.memory.read(BY_NAME["firmware_version"]
                                                                .address, 1))
            self._reply(servo, StatusError.NONE, info, SRL_PING_ONLY)

    def _read(self, packet: Packet, targets: list[Servo]) -> None:
        if packet.id == BROADCAST_ID:
            return
        for servo in targets:
            if len(packet.params) != 4:
                self._reply(servo, StatusError.DATA_LENGTH, level=SRL_READ)
                continue
            address, length = _u16(packet.params, 0), _u16(packet.params, 2)
            self._refresh_present()
            try:
                data = servo.memory.read(address, length)
            except Refused as refused:
                self._reply(servo, refused.error, level=SRL_READ)
                continue
            self._reply(servo, StatusError.NONE, data, SRL_READ)

    def _write_instruction(self, packet: Packet, targets: list[Servo]) -> None:
        if len(packet.params) < 3:
            error, address, data = StatusError.DATA_LENGTH, 0, b""
        else:
            error, address, data = StatusError.NONE, _u16(packet.params, 0), packet.params[2:]
        for servo in targets:
            result = error
            if result == StatusError.NONE:
                try:
                    if packet.instruction == Instruction.REG_WRITE:
                        servo.registered = (address, data)
                        servo.memory.set("registered_instruction", 1)
                    else:
                        self._write(servo, address, data)
                except Refused as refused:
                    result = refused.error
            if packet.id != BROADCAST_ID:
                self._reply(servo, result)

    def _action(self, packet: Packet, targets: list[Servo]) -> None:
        for servo in targets:
            result = StatusError.NONE
            if servo.registered is None:
                result = StatusError.RESULT_FAIL
            else:
                address, data = servo.registered
                servo.registered = None
                servo.memory.set("registered_instruction", 0)
                try:
                    self._write(servo, address, data)
                except Refused as refused:
                    result = refused.error
            if packet.id != BROADCAST_ID:
                self._reply(servo, result)

    def _factory_reset(self, packet: Packet, targets: list[Servo]) -> None:
        if packet.id == BROADCAST_ID:
            return  # the e-manual: factory reset is refused on the broadcast id
        for servo in targets:
            try:
                if len(packet.params) != 1:
                    raise Refused(StatusError.DATA_LENGTH)
                before = servo.id
                servo.memory.factory_reset(packet.params[0])
                after = servo.id
                servo.memory.set("id", before)
                self._reply(servo, StatusError.NONE)  # the reply still comes from the old id
                servo.memory.set("id", after)
                self.twin.set_torque(servo.index, False)
            except Refused as refused:
                self._reply(servo, refused.error)

    def _reboot(self, packet: Packet, targets: list[Servo]) -> None:
        for servo in targets:
            if packet.id != BROADCAST_ID:
                self._reply(servo, StatusError.NONE)
            self._refresh_present()
            servo.memory.reboot()
            servo.registered = None
            self.twin.set_torque(servo.index, False)

    def _sync_read(self, packet: Packet, targets: list[Servo]) -> None:
        if packet.id != BROADCAST_ID or len(packet.params) < 5:
            return
        address, length = _u16(packet.params, 0), _u16(packet.params, 2)
        self._refresh_present()
        listed = [self._listed(i) for i in packet.params[4:]]
        if packet.instruction == Instruction.FAST_SYNC_READ:
            self._fast_sync_read(address, length, listed)
            return
        for servo in listed:
            if servo is not None:
                self._read_reply(servo, address, length)

    def _read_reply(self, servo: Servo, address: int, length: int) -> None:
        try:
            self._reply(servo, StatusError.NONE, servo.memory.read(address, length), SRL_READ)
        except Refused as refused:
            self._reply(servo, refused.error, level=SRL_READ)

    def _fast_sync_read(self, address: int, length: int, listed: list[Servo | None]) -> None:
        """One status packet for all: ERR ID DATA CRC per servo; the last CRC is the packet's.

        Each servo appends its part to what the previous ones sent, so a missing servo breaks
        the chain: the packet stops where it would have started and the controller times out.
        Not stuffed: the SDK reads fast replies by their length and never un-stuffs them.
        """
        present = [s for s in listed if s is not None]
        if not present or present[0].memory.get("status_return_level") < SRL_READ:
            return
        declared = 1 + (length + 4) * len(listed)
        frame = bytearray(HEADER + bytes([BROADCAST_ID]) + declared.to_bytes(2, "little")
                          + bytes([STATUS]))
        for servo in listed:
            if servo is None:
                break
            try:
                error, data = StatusError.NONE, servo.memory.read(address, length)
            except Refused as refused:
                error, data = refused.error, bytes(length)
            frame += bytes([self._error_byte(servo, error), servo.id]) + data
            frame += crc16(bytes(frame)).to_bytes(2, "little")
        self._send(bytes(frame), present[0])

    def _sync_write(self, packet: Packet, targets: list[Servo]) -> None:
        if packet.id != BROADCAST_ID or len(packet.params) < 4:
            return
        address, length = _u16(packet.params, 0), _u16(packet.params, 2)
        body = packet.params[4:]
        for start in range(0, len(body) - length, length + 1):
            servo = self._listed(body[start])
            if servo is not None:
                try:
                    self._write(servo, address, body[start + 1:start + 1 + length])
                except Refused:
                    pass  # sync write has no status packet: the servo ignores a bad value

    def _bulk_read(self, packet: Packet, targets: list[Servo]) -> None:
        if packet.id != BROADCAST_ID:
            return
        self._refresh_present()
        params = packet.params
        for start in range(0, len(params) - 4, 5):
            servo = self._listed(params[start])
            if servo is not None:
                self._read_reply(servo, _u16(params, start + 1), _u16(params, start + 3))

    def _bulk_write(self, packet: Packet, targets: list[Servo]) -> None:
        if packet.id != BROADCAST_ID:
            return
        params, start = packet.params, 0
        while start + 5 <= len(params):
            servo_id, address, length = params[start], _u16(params, start + 1), _u16(params,
                                                                                     start + 3)
            data = params[start + 5:start + 5 + length]
            start += 5 + length
            servo = self._listed(servo_id)
            if servo is not None and len(data) == length:
                try:
                    self._write(servo, address, data)
                except Refused:
                    pass  # bulk write has no status packet either


def _u16(data: bytes, offset: int) -> int:
    return int.from_bytes(data[offset:offset + 2], "little")


_HANDLERS = {
    Instruction.PING: EmulatedBus._ping,
    Instruction.READ: EmulatedBus._read,
    Instruction.WRITE: EmulatedBus._write_instruction,
    Instruction.REG_WRITE: EmulatedBus._write_instruction,
    Instruction.ACTION: EmulatedBus._action,
    Instruction.FACTORY_RESET: EmulatedBus._factory_reset,
    Instruction.REBOOT: EmulatedBus._reboot,
    Instruction.SYNC_READ: EmulatedBus._sync_read,
    Instruction.FAST_SYNC_READ: EmulatedBus._sync_read,
    Instruction.SYNC_WRITE: EmulatedBus._sync_write,
    Instruction.BULK_READ: EmulatedBus._bulk_read,
    Instruction.BULK_WRITE: EmulatedBus._bulk_write,
}
