"""The XM430 servo bus over dynamixel-sdk: connect, configure, one sync write and one sync read
per control cycle, and every failure turned into an error that names the servo and the fault.

Raw ticks live only here: the rest of the code sees calibrated joint angles in radians. Two SDK
habits are handled on purpose:
- its packet timeout uses the module constant ``port_handler.LATENCY_TIMER`` (16 ms by default,
  34 ms per lost reply); it is set from the calibration's latency timer before the port opens;
- it busy-polls the port while it waits for a reply: reads are made to block briefly instead;
- it never byte-stuffs what it sends (``txPacket`` drops ``addStuffing``'s result), so any packet
  whose bytes contain ``FF FF FD`` would be misread by the servos: such writes are refused here.
``port.is_using`` is a flag, not a lock, so every transaction holds :attr:`DynamixelBus.lock`.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import termios
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from stewart_cli.config import ServoConfig
from stewart_cli.dynamixel.control_table import (
    ACCELERATION_UNIT,
    BY_NAME,
    CURRENT_UNIT,
    POSITION_MODE,
    PRESENT_BLOCK_SIZE,
    PRESENT_BLOCK_START,
    RAD_PER_TICK,
    VELOCITY_UNIT,
    field_value,
    hardware_error_names,
)
from stewart_cli.dynamixel.protocol import ALERT, STUFF_PATTERN, status_error_name
from stewart_cli.errors import BackendError, ConfigError, PlatformFault
from stewart_cli.platform.shared_state import PortLock
from stewart_cli.wording import pass_global

log = logging.getLogger(__name__)

READ_BLOCK_S = 0.0005  # longest a single serial read blocks inside the SDK's wait loop
DRAIN_MARGIN_MS = 5  # after a lost reply, how much longer than the latency a late one may take
# What pyserial raises when the port itself goes away mid-run (the U2D2 unplugged or unpowered,
# `sim bus` ended): SerialException (an OSError) from read and write, termios.error from a flush.
PORT_GONE = (OSError, termios.error)
PORT_LOST = "port lost"  # the fault's name then
# a servo that does not answer or whose replies arrive corrupt: the remedy every such fault names
CHECK_WIRING = "check power, cabling and ids (stewart motors scan)"


class PortLost(PlatformFault):
    """The port itself went away (not a servo's silence): no servo is to blame, so code that
    carries on past a silent servo lets this one through."""

    def __init__(self, message: str):
        super().__init__(message, fault=PORT_LOST)


@dataclass(frozen=True, slots=True)
class ServoInfo:
    """What a ping says about one servo."""

    id: int
    model_number: int
    firmware: int
    baud_rate: int  # bps the bus answered at
    alert: bool = False  # the status packet's alert bit: a hardware error is latched


@dataclass(frozen=True, slots=True)
class PresentState:
    """One sync read of the present block, converted to calibrated SI units."""

    ticks: np.ndarray  # raw Present Position, for calibration
    angles: np.ndarray  # rad
    velocities: np.ndarray  # rad/s
    currents: np.ndarray  # A
    temperatures: np.ndarray  # C
    hardware_errors: tuple[int, ...]


def joint_ticks(servos: ServoConfig, angles: np.ndarray) -> np.ndarray:
    """Raw ticks of calibrated joint angles (rad): offset + direction * angle."""
    offsets = np.asarray(servos.zero_offset_ticks, dtype=float)
    return np.rint(offsets + np.asarray(servos.directions) * np.asarray(angles) / RAD_PER_TICK
                   ).astype(int)


RECALIBRATE = "recalibrate the zero (stewart calibrate zero) or use servos.operating_mode = 4"


def position_limits(servos: ServoConfig, joint_min: float, joint_max: float,
                    remedy: str = RECALIBRATE) -> tuple[np.ndarray, np.ndarray]:
    """Min and max Position Limit ticks of the joint range; ConfigError if position mode's
    0..4095 cannot hold it (the zero offsets put the range across the encoder's wrap), ending
    with ``remedy``: what to do depends on who asks (connecting, or `calibrate zero` itself)."""
    ends = joint_ticks(servos, np.full(6, joint_min)), joint_ticks(servos, np.full(6, joint_max))
    low, high = np.minimum(*ends), np.maximum(*ends)
    bad = (low < 0) | (high > 4095)
    if bad.any():
        i = int(np.argmax(bad))
        raise ConfigError(
            f"joint {i + 1}: the joint range maps to ticks {low[i]}..{high[i]} with zero offset "
            f"{servos.zero_offset_ticks[i]}, outside 0..4095 of position mode; {remedy}")
    return low, high


def _comm_result(out: Any) -> int:
    """The COMM result of an SDK call: txPacket-style calls return it alone, writes return
    (result, error), pings and reads (value, result, error)."""
    if isinstance(out, int):
        return out
    return out[1] if len(out) == 3 else out[0]


class DynamixelBus:
    """Six XM430 servos on one port. Use as a context manager (opens and closes the port)."""

    def __init__(self, servos: ServoConfig, port: str | None = None, exclusive: bool = True):
        """``exclusive``: own the port among `stewart` processes while open (a second one is
        refused, naming this one); only the e-stop's torque-off broadcast opens it shared."""
        import dynamixel_sdk

        self.config = servos
        self.port_name = port or servos.port
        self._owner = PortLock(self.port_name) if exclusive else None
        self.ids = list(servos.ids)
        self._sdk = dynamixel_sdk
        self._offsets = np.asarray(servos.zero_offset_ticks, dtype=float)
        self._directions = np.asarray(servos.directions, dtype=float)
        self.lock = threading.RLock()
        self._port: Any = None
        self._packets = dynamixel_sdk.PacketHandler(2.0)
        self._goal_writer: Any = None
        self._present_reader: Any = None
        self._last_failure = 0  # COMM result of the last transaction that gave up
        self.retried = 0  # tries repeated after a lost or corrupt reply (diagnostics)
        self.lost = False  # the port went away under this open (only reopening can help)

    # ------------------------------------------------------------------ port
    def open(self) -> None:
        """Open the port at the configured baud; a missing or busy port is a BackendError."""
        import serial

        sdk = self._sdk
        if self._owner is not None:
            self._owner.acquire()
        sdk.port_handler.LATENCY_TIMER = self.config.latency_timer_ms  # module constant
        self.lost = False
        port = sdk.PortHandler(self.port_name)
        try:
            port.openPort()
        except (serial.SerialException, OSError) as exc:
            self._release()
            # pyserial nests the OSError, or (configuring a non-tty) a termios.error it words
            # as "Could not configure port: (25, 'Inappropriate ioctl for device')"
            cause = exc.__context__
            number = exc.errno or (cause.args[0] if isinstance(cause, termios.error)
                                   and cause.args else None)
            if number == errno.ENOTTY:
                raise BackendError(
                    f"cannot open servo bus port {self.port_name}: it is not a serial port; "
                    "for the U2D2's device (ls /dev/serial/by-id/), "
                    f"{pass_global('--port', 'PORT')}") from None
            why = os.strerror(number) if isinstance(number, int) else str(exc)
            raise BackendError(f"cannot open servo bus port {self.port_name} ({why}); check the "
                               f"U2D2 cable or {pass_global('--port', 'PORT')}") from None
        if not port.setBaudRate(self.config.baud_rate):
            port.closePort()
            self._release()
            raise BackendError(f"baud rate {self.config.baud_rate} is not supported by "
                               "dynamixel-sdk (4000000 is the highest)")
        # pyserial's read then waits in select() for the reply instead of returning at once,
        # so the SDK's wait loop sleeps on the port rather than spinning a core; it still
        # returns the moment bytes arrive, and the SDK's own packet timeout still bounds it.
        port.ser.timeout = READ_BLOCK_S
        self._port = port
        goal = BY_NAME["goal_position"]
        self._goal_writer = sdk.GroupSyncWrite(port, self._packets, goal.address, goal.size)
        self._present_reader = sdk.GroupSyncRead(port, self._packets, PRESENT_BLOCK_START,
                                                 PRESENT_BLOCK_SIZE)
        for servo_id in self.ids:
            self._present_reader.addParam(servo_id)

    def close(self) -> None:
        with self.lock:
            if self._port is not None:
                with contextlib.suppress(*PORT_GONE):  # a port that went away closes as well
                    self._port.closePort()
                self._port = None
            self._release()

    def _release(self) -> None:
        if self._owner is not None:
            self._owner.release()

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ units
    def to_ticks(self, angles: np.ndarray) -> np.ndarray:
        return joint_ticks(self.config, angles)

    def to_angles(self, ticks: np.ndarray) -> np.ndarray:
        return (np.asarray(ticks, dtype=float) - self._offsets) * self._directions * RAD_PER_TICK

    def joint_of(self, servo_id: int) -> int:
        """1-based joint number of a servo id (for messages)."""
        return self.ids.index(servo_id) + 1

    def _who(self, servo_id: int) -> str:
        if servo_id in self.ids:
            return f"servo id {servo_id} (joint {self.joint_of(servo_id)})"
        return f"servo id {servo_id}"

    # ------------------------------------------------------------------ transactions
    def _transact(self, what: str, servo_id: int | None, call: Callable[[], Any]) -> Any:
        """Run one SDK call under the lock, retrying lost or corrupt replies; raise on failure.

        The status error byte, when there is one, is left to the caller.
        """
        with self.lock, self._port_lost(what):
            if self._port is None:
                raise BackendError("the servo bus is not open")
            for attempt in range(self.config.retries + 1):
                if attempt:
                    self.retried += 1
                    self._drain()
                out = call()
                result = _comm_result(out)
                if result == self._sdk.COMM_SUCCESS:
                    return out
                if attempt < self.config.retries:
                    log.info("bus: %s to %s; retry %d of %d", self._failure_name(result), what,
                             attempt + 1, self.config.retries)
            self._drain()
            self._last_failure = result
            raise self._comm_fault(what, servo_id, result)

    @contextlib.contextmanager
    def _port_lost(self, what: str) -> Iterator[None]:
        """The port failing under the SDK (not a servo's silence: the device itself is gone) as
        a bus fault naming the port, so a run stops and latches as on any fault; pyserial's own
        words ("device reports readiness to read but returned no data") say neither."""
        if self.lost:  # the SDK, interrupted mid-packet, would say "Port is in use!"
            raise self._lost(what, "it went away earlier")
        try:
            yield
        except PORT_GONE as exc:
            self.lost = True
            number = getattr(exc, "errno", None) or (exc.args[0] if exc.args else None)
            why = os.strerror(number) if isinstance(number, int) else "the device went away"
            raise self._lost(what, why) from None

    def _lost(self, what: str, why: str) -> PortLost:
        return PortLost(f"the bus: lost port {self.port_name} during {what} ({why}): the U2D2 "
                        "was unplugged or lost power; check its USB cable, then 'stewart "
                        "doctor'")

    def _answers(self, servo_id: int) -> ServoInfo | None:
        """A ping with its retries; None for a servo that does not answer (the port's own loss
        is raised)."""
        try:
            return self.ping(servo_id)
        except PortLost:
            raise
        except PlatformFault:
            return None

    def _drain(self) -> None:
        """Wait out a reply that may still be on its way, then flush it.

        The SDK matches replies by id only: a late reply read as the answer to the retry would
        shift every later answer of that servo by one request (a read of Torque Enable getting
        the previous read's Position Limit) with nothing to tell them apart.
        """
        time.sleep((2 * self.config.latency_timer_ms + DRAIN_MARGIN_MS) / 1000)
        late = self._port.getBytesAvailable()
        if late:
            log.info("bus: discarded %d byte(s) of a late reply", late)
        self._port.clearPort()

    def _failure_name(self, result: int) -> str:
        return "no reply" if result == self._sdk.COMM_RX_TIMEOUT else "corrupt reply"

    def _comm_fault(self, what: str, servo_id: int | None, result: int) -> PlatformFault:
        reason = self._packets.getTxRxResult(result).removeprefix("[TxRxResult] ")
        fault = self._failure_name(result)
        where = self._who(servo_id) if servo_id is not None else "the bus"
        return PlatformFault(
            f"{where}: {fault} to {what} on {self.port_name} after {self.config.retries + 1} "
            f"tries ({reason.rstrip('!').lower()}); {CHECK_WIRING}", servo_id, fault)

    def _check_status(self, servo_id: int, what: str, error: int) -> None:
        if error & ~ALERT:
            name = status_error_name(error)
            raise PlatformFault(f"{self._who(servo_id)} refused {what}: {name}", servo_id, name)

    @staticmethod
    def _guard_stuffing(what: str, params: bytes) -> None:
        """Refuse a packet the SDK would send unstuffed (its stuffing bug; see the module doc)."""
        if STUFF_PATTERN in params:
            raise PlatformFault(f"refused to send {what}: its bytes contain FF FF FD, which "
                                "dynamixel-sdk sends without byte stuffing and a servo would "
                                "misread", fault="unsendable value")

    # ------------------------------------------------------------------ single servo
    def ping(self, servo_id: int) -> ServoInfo:
        model, _, error = self._transact(
            "ping", servo_id, lambda: self._packets.ping(self._port, servo_id))
        firmware = self.read(servo_id, "firmware_version")
        return ServoInfo(servo_id, model, firmware, self.config.baud_rate, bool(error & ALERT))

    def read(self, servo_id: int, name: str) -> int:
        """Read one control-table field (raw units)."""
        field = BY_NAME[name]
        data, _, error = self._transact(
            f"read {name}", servo_id,
            lambda: self._packets.readTxRx(self._port, servo_id, field.address, field.size))
        self._check_status(servo_id, f"read {name}", error)
        return field.decode(bytes(data))

    def write(self, servo_id: int, name: str, value: int) -> None:
        """Write one control-table field (raw units); a refusal names the servo and the error."""
        field = BY_NAME[name]
        data = field.encode(value)
        self._guard_stuffing(f"{name} = {value}",
                             field.address.to_bytes(2, "little") + data)
        _, error = self._transact(
            f"write {name}", servo_id,
            lambda: self._packets.writeTxRx(self._port, servo_id, field.address, field.size,
                                            list(data)))
        self._check_status(servo_id, f"write {name} = {value}", error)

    def reboot(self, servo_id: int) -> None:
        """Reboot one servo: clears a hardware-error shutdown; torque comes back off."""
        _, error = self._transact(
            "reboot", servo_id, lambda: self._packets.reboot(self._port, servo_id))
        self._check_status(servo_id, "reboot", error)

    # ------------------------------------------------------------------ the bus
    def scan(self) -> list[ServoInfo]:
        """Every servo that answers a broadcast ping (any id), with model and firmware.

        A configured servo missing from the broadcast is pinged on its own (with the retries),
        since the broadcast has none: one lost reply on a noisy bus must not show a servo as
        not answering."""
        with self.lock:
            if self._port is None:
                raise BackendError("the servo bus is not open")
            with self._port_lost("broadcast ping"):
                found, result = self._packets.broadcastPing(self._port)
        if result not in (self._sdk.COMM_SUCCESS, self._sdk.COMM_RX_TIMEOUT):
            raise PlatformFault(f"broadcast ping on {self.port_name} failed: "
                                f"{self._packets.getTxRxResult(result)}", fault="bus error")
        infos = {i: ServoInfo(i, model, firmware, self.config.baud_rate)
                 for i, (model, firmware) in found.items()}
        for servo_id in self.ids:
            if servo_id not in infos and (info := self._answers(servo_id)) is not None:
                infos[servo_id] = info
        return [infos[i] for i in sorted(infos)]

    def connect(self) -> list[ServoInfo]:
        """Ping every configured id and check its model; name every servo that fails."""
        answers = {servo_id: self._answers(servo_id) for servo_id in self.ids}
        infos = [info for info in answers.values() if info is not None]
        missing = [servo_id for servo_id, info in answers.items() if info is None]
        if missing:
            names = ", ".join(self._who(i) for i in missing)
            raise PlatformFault(
                f"{names} did not answer on {self.port_name} at {self.config.baud_rate} bps; "
                + CHECK_WIRING, missing[0], "no reply")
        for info in infos:
            if info.model_number != self.config.model_number:
                raise PlatformFault(
                    f"{self._who(info.id)} is model {info.model_number}, expected "
                    f"{self.config.model_number} (XM430-W350)", info.id, "wrong model")
            if info.alert:
                raise self.hardware_fault(info.id, self.read(info.id, "hardware_error_status"))
        return infos

    def configure(self, joint_min: float, joint_max: float) -> None:
        """Return Delay Time 0, operating mode and position limits (EEPROM, only written when
        they differ, and only with torque off), then the speed and acceleration profiles."""
        cfg = self.config
        eeprom: dict[str, list[int]] = {
            "return_delay_time": [0] * 6,
            "operating_mode": [cfg.operating_mode] * 6,
        }
        if cfg.operating_mode == POSITION_MODE:
            low, high = position_limits(cfg, joint_min, joint_max)
            eeprom["min_position_limit"] = low.tolist()
            eeprom["max_position_limit"] = high.tolist()
        for index, servo_id in enumerate(self.ids):
            differing = {name: values[index] for name, values in eeprom.items()
                         if self.read(servo_id, name) != values[index]}
            if differing and self.read(servo_id, "torque_enable"):
                raise PlatformFault(
                    f"{self._who(servo_id)}: EEPROM settings {', '.join(differing)} need "
                    "changing but torque is on; run 'stewart motors torque off' with the "
                    "platform supported, then retry", servo_id, "torque on")
            for name, value in differing.items():
                self.write(servo_id, name, value)
            self.write(servo_id, "profile_acceleration",
                       round(math.radians(cfg.profile_acceleration_deg_s2) / ACCELERATION_UNIT))
            self.write(servo_id, "profile_velocity",
                       round(math.radians(cfg.profile_velocity_deg_s) / VELOCITY_UNIT))

    def set_torque(self, enabled: bool, ids: list[int] | None = None) -> None:
        """Torque on or off, servo by servo, so a refusal (a shut-down servo) is named.

        On: every servo is pinged first and none is enabled unless all answer, since some
        struts stiff and others limp tilt the plate. Off: every servo is tried even when one
        fails, so one silent servo does not leave the ones after it holding; the fault names
        the servos that failed and those now off.
        """
        chosen = list(ids or self.ids)
        if enabled:
            silent = [servo_id for servo_id in chosen if self._answers(servo_id) is None]
            if silent:
                raise PlatformFault(
                    f"{', '.join(self._who(i) for i in silent)} did not answer on "
                    f"{self.port_name}; torque left as it was on every servo; {CHECK_WIRING}",
                    silent[0], "no reply")
        failures: list[PlatformFault] = []
        for servo_id in chosen:
            try:
                self.write(servo_id, "torque_enable", int(enabled))
            except PortLost:
                raise
            except PlatformFault as fault:
                if enabled:
                    raise
                failures.append(fault)
        if failures:
            off = [i for i in chosen if i not in {f.servo_id for f in failures}]
            raise PlatformFault(
                f"{'; '.join(str(f) for f in failures)}; torque is off on "
                f"{'ids ' + ', '.join(map(str, off)) if off else 'no servo'}; support the "
                "platform before powering it down", failures[0].servo_id, failures[0].fault)

    def torque_off_now(self) -> None:
        """Drop torque on every servo with one broadcast packet (no reply to wait for)."""
        field = BY_NAME["torque_enable"]
        self._sync_write(field.address, field.size, {i: b"\x00" for i in self.ids},
                         "torque off")

    def write_goals(self, angles: np.ndarray) -> None:
        """One sync write of the six goal positions (rad, calibrated)."""
        field = BY_NAME["goal_position"]
        ticks = self.to_ticks(angles)
        self._sync_write(field.address, field.size,
                         {i: field.encode(t) for i, t in zip(self.ids, ticks, strict=True)},
                         "goal positions")

    def _sync_write(self, address: int, size: int, data: dict[int, bytes], what: str) -> None:
        writer = (self._goal_writer if address == BY_NAME["goal_position"].address
                  else self._sdk.GroupSyncWrite(self._port, self._packets, address, size))
        with self.lock:
            writer.clearParam()
            for servo_id, value in data.items():
                writer.addParam(servo_id, list(value))
            writer.makeParam()
            header = address.to_bytes(2, "little") + size.to_bytes(2, "little")
            self._guard_stuffing(what, header + bytes(writer.param))
            self._transact(f"sync write of {what}", None, writer.txPacket)

    def read_present(self, sequential: bool = False) -> PresentState:
        """One sync read of the present block of all six servos (``sequential``: one read per
        servo instead, the slow way sync read replaces; kept as the benchmark's baseline)."""
        if sequential:
            return self.decode_present([self.read_present_block(i) for i in self.ids])
        reader = self._present_reader
        with self.lock:
            try:
                self._transact("sync read of the present state", None, reader.txRxPacket)
            except PortLost:
                raise  # no servo to blame: the port itself went away
            except PlatformFault:
                # The SDK stops at the first servo that fails and leaves its data empty.
                culprit = next((i for i in self.ids if not reader.data_dict.get(i)), None)
                raise self._comm_fault("sync read of the present state", culprit,
                                       self._last_failure) from None
            blocks = [bytes(reader.data_dict[i]) for i in self.ids]
        return self.decode_present(blocks)

    def read_present_block(self, servo_id: int) -> bytes:
        """One servo's raw present block (for decode_present): what shows the servos that do
        answer when one does not."""
        data, _, error = self._transact(
            "read of the present state", servo_id, lambda: self._packets.readTxRx(
                self._port, servo_id, PRESENT_BLOCK_START, PRESENT_BLOCK_SIZE))
        self._check_status(servo_id, "read of the present state", error)
        return bytes(data)

    def decode_present(self, blocks: list[bytes]) -> PresentState:
        """Present blocks (one per servo, in id order) to calibrated SI units."""
        def column(name: str) -> np.ndarray:
            return np.array([field_value(b, BY_NAME[name]) for b in blocks], dtype=float)

        ticks = column("present_position")
        return PresentState(
            ticks=ticks.astype(int),
            angles=self.to_angles(ticks),
            velocities=column("present_velocity") * VELOCITY_UNIT * self._directions,
            currents=column("present_current") * CURRENT_UNIT * self._directions,
            temperatures=column("present_temperature"),
            hardware_errors=tuple(int(v) for v in column("hardware_error_status")),
        )

    def raise_hardware_errors(self, present: PresentState) -> None:
        """Raise the first servo's set Hardware Error Status bits as a fault."""
        for servo_id, bits in zip(self.ids, present.hardware_errors, strict=True):
            if bits:
                raise self.hardware_fault(servo_id, bits)

    def hardware_fault(self, servo_id: int, bits: int) -> PlatformFault:
        """Hardware Error Status bits as a fault naming the servo and the error."""
        names = hardware_error_names(bits)
        return PlatformFault(f"{self._who(servo_id)}: hardware error: {', '.join(names)} "
                             f"(reboot it with 'stewart motors reboot {servo_id}')",
                             servo_id, names[0])
