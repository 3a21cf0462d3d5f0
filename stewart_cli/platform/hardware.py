"""HardwarePlatform: the Platform contract over the real servo bus and, if given, the camera.

Faults stop motion here, inside the cycle that sees them, whatever loop is running: once this
connection has switched torque or sent a goal, a bus fault or a servo's hardware error applies
the calibration's ``on_fault`` policy at once (hold the last present position, or drop torque,
each one broadcast packet that needs no reply), latches the emergency stop, and raises
:class:`PlatformFault` naming the servo and the fault. Before that (a `status` that only reads)
nothing of this process moves the platform, so the fault is raised and nothing is latched: a
reply lost to a read must not refuse the next operator's move.

Observations come from the :class:`~stewart_cli.platform.types.ObservationSource` it is given
(the session passes a camera stream; the platform never imports perception); without one,
observations report the plate as not seen. A source that stops delivering frames stops the run
with its one-line error.

Closing leaves torque as it is: each CLI command is its own process, and a platform that went
limp after every `stewart move` would drop its payload. `stewart motors torque off` drops it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.dynamixel.driver import DynamixelBus, PortLost, PresentState
from stewart_cli.errors import PlatformFault
from stewart_cli.platform.base import Platform
from stewart_cli.platform.shared_state import EStopLatch
from stewart_cli.platform.types import JointState, Observation, ObservationSource, WallClock

T = TypeVar("T")


class HardwarePlatform(Platform):
    name = "hardware"

    def __init__(self, config: PlatformConfig, port: str | None = None,
                 observation: ObservationSource | None = None,
                 clock: WallClock | None = None, latch: EStopLatch | None = None):
        """``clock`` is the one ``observation`` stamps its frames on (a new one by default)."""
        super().__init__(config, clock or WallClock(), latch)
        self.bus = DynamixelBus(config.servos, port)
        self._last: PresentState | None = None
        self.camera = observation
        self._configured = False  # the servos' settings written for this connection
        self._commanded = False  # this connection sent a torque change or a goal

    def _connect(self) -> None:
        """Open the bus and check every servo answers: reads only. The settings (EEPROM and
        profiles) are written before the first torque-on or goal (:meth:`_configure`), so a
        command that only reads (`status`) writes nothing, and a latched e-stop, which refuses
        those, keeps every write off the bus."""
        self.bus.open()
        self._configured = self._commanded = False
        try:
            self.bus.connect()
            if self.camera is not None:
                self.camera.start()
        except BaseException:
            self.bus.close()
            raise

    def forget_settings(self) -> None:
        """A servo was rebooted under this open platform (`motors reboot` in `stewart shell`):
        its RAM settings (the speed and acceleration profiles) are back to their defaults, so
        they are written again before the next torque-on or goal."""
        self._configured = False

    def _configure(self) -> None:
        """The settings, before the first torque-on or goal and so before this connection has
        commanded anything: their refusal (EEPROM to change with torque on, as after
        `calibrate zero`) latches nothing, since nothing moved and the remedy is `motors torque
        off`, not an e-stop reset."""
        if not self._configured:
            self._guarded(lambda: self.bus.configure(self.config.joint_min,
                                                     self.config.joint_max))
            self._configured = True

    def _close(self) -> None:
        if self.camera is not None:
            self.camera.stop()
        self.bus.close()

    def _set_torque(self, enabled: bool) -> None:
        if enabled:
            self._configure()
        self._commanded = True
        self._guarded(lambda: self.bus.set_torque(enabled))

    def _torque_state(self) -> tuple[bool, ...]:
        return tuple(bool(self._guarded(lambda i=i: self.bus.read(i, "torque_enable")))
                     for i in self.bus.ids)

    def _write_goal(self, angles: np.ndarray) -> None:
        self._configure()
        self._commanded = True
        self._guarded(lambda: self.bus.write_goals(angles))

    def _read_joints(self) -> JointState:
        stamp = self.clock.now()
        present = self._guarded(self.bus.read_present)
        self._last = present
        self._guarded(lambda: self.bus.raise_hardware_errors(present))
        return JointState(stamp, present.angles, present.velocities, present.currents,
                          present.temperatures, present.hardware_errors)

    def _observe(self) -> Observation:
        if self.camera is None:
            return Observation(stamp=self.clock.now(), plate_pose=None)  # no camera: not seen
        return self.camera.latest()

    def _halt(self) -> None:
        """Hold where the servos are: goals become the present positions."""
        present = self._last if self._last is not None else self.bus.read_present()
        self.bus.write_goals(present.angles)

    def _guarded(self, action: Callable[[], T]) -> T:
        try:
            return action()
        except PlatformFault as fault:
            if self._commanded:
                self._stop_on_fault(fault)
            raise

    def _stop_on_fault(self, fault: PlatformFault) -> None:
        """Apply ``on_fault`` with packets that need no reply and latch the e-stop (which
        holds). The latch is written even when the bus is too broken for the packets, since
        the next command must be refused either way; the fault's message says what happened."""
        failed: PlatformFault | None = None
        if self.config.servos.on_fault == "torque_off":
            try:
                self.bus.torque_off_now()
            except PlatformFault as secondary:
                failed = secondary
        try:
            self.emergency_stop(f"fault: {fault}")
        except PlatformFault as secondary:
            failed = failed or secondary
        notes = [str(fault)]
        if isinstance(failed, PortLost) and isinstance(fault, PortLost):
            notes.append("no stop could be sent: the servos keep their last goal while powered")
        elif failed is not None and str(failed) == str(fault):  # a hold that could not read
            notes.append("stopping also failed (the same fault): the servos keep their last "
                         "goal while powered")
        elif failed is not None:
            notes.append(f"stopping also failed: {failed}")
        if self.latch.reason() is not None:  # the next command is refused: say how to clear it
            notes.append(f"the e-stop is latched: '{self.latch.reset_command}' once the "
                         "platform is safe")
        fault.args = ("; ".join(notes),)


E_STOP_REPEATS = 3  # another process may be talking on the port: repeat the idempotent packet


def drop_torque_on_port(config: PlatformConfig, port: str | None = None) -> None:
    """The emergency stop from outside a running process: torque off on every servo.

    Needs nothing but the port: no ping, no model check, no configuration (which refuses to
    run when EEPROM settings differ while torque is on), so it works whatever state the bus is
    in. The broadcast needs no reply; it is sent a few times because another process (the one
    driving the platform) may garble one packet on the shared line.
    """
    import time

    with DynamixelBus(config.servos, port, exclusive=False) as bus:
        for _ in range(E_STOP_REPEATS):
            bus.torque_off_now()
            time.sleep(0.002)

