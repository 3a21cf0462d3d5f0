"""The twin behind the emulated bus: a real-time SimPlatform advanced by a background thread.

The emulated servos speak raw ticks; the twin works in calibrated joint angles. This adapter
converts between them with the calibration's zero offsets and directions (the same mapping the
real driver inverts), so a goal written on the wire moves the twin's joint exactly as it would
move the real strut, and present values read on the wire are the twin's joint state.

A fault of the twin reaches the wire as a real servo would report it: a strut that buckles
overloads the servo that drives it (its load jumps while the servo holds the goal), so the
twin's buckle sets that servo's Overload bit (Hardware Error Status), and the twin's overheated
servos their Overheating bit; the emulated servo then shuts down as a real one does, until it
is rebooted, and the driver raises the hardware error naming the servo.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.dynamixel.control_table import (
    CURRENT_UNIT,
    RAD_PER_TICK,
    VELOCITY_UNIT,
    HardwareError,
)
from stewart_cli.errors import PlatformFault
from stewart_cli.platform.types import JointState

if TYPE_CHECKING:
    from stewart_cli.sim.params import SimConfig

STEP_S = 0.01  # s, how often the background thread advances the twin (servos report at 30 Hz)


@dataclass(frozen=True, slots=True)
class PresentRaw:
    """One servo's present values in control-table units."""

    position: int  # tick
    velocity: int  # 0.229 rpm
    current: int  # 2.69 mA
    temperature: int  # C
    hardware_error: int  # Hardware Error Status bits the twin raised for this servo


class TwinServos:
    """Six servos of a real-time twin, addressed by joint index 0..5, in raw ticks."""

    def __init__(self, config: PlatformConfig, seed: int = 0, sim_config: SimConfig | None = None):
        from stewart_cli.sim.platform import SimPlatform

        self._offsets = np.asarray(config.servos.zero_offset_ticks, dtype=float)
        self._directions = np.asarray(config.servos.directions, dtype=float)
        self._limits = (config.joint_min, config.joint_max)
        self._sim = SimPlatform(config, sim_config, seed=seed, realtime=True)
        self._lock = threading.Lock()
        self._torque = [False] * 6
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sim.connect()
        self._goal = self._sim.read_joints().angles.copy()
        self._state: JointState = self._sim.read_joints()
        self._errors = [0] * 6  # bits per servo, latched until the emulator takes them

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="bus-twin", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._sim.close()

    def _run(self) -> None:
        # Our wall reference starts after the SimClock's, so sleep_until never waits inside the
        # lock: the thread paces itself here and the twin only catches up to wall time.
        wall_start = time.perf_counter() - self._sim.clock.now()
        while not self._stop.wait(STEP_S):
            with self._lock:
                try:
                    self._sim.clock.sleep_until(time.perf_counter() - wall_start)
                except PlatformFault as fault:
                    if fault.fault != "buckled":
                        raise
                    for index, buckled in enumerate(self._sim.buckled):
                        if buckled:
                            self._errors[index] |= HardwareError.OVERLOAD
                self._state = self._sim.read_joints()
                for index, bits in enumerate(self._state.hardware_errors):
                    self._errors[index] |= bits

    # ------------------------------------------------------------------ ticks <-> joints
    def angle_of(self, index: int, ticks: int) -> float:
        return (ticks - self._offsets[index]) * self._directions[index] * RAD_PER_TICK

    def ticks_of(self, index: int, angle: float) -> int:
        return round(self._offsets[index] + self._directions[index] * angle / RAD_PER_TICK)

    # ------------------------------------------------------------------ the servos' view
    def set_goal(self, index: int, ticks: int) -> None:
        with self._lock:
            self._goal[index] = float(np.clip(self.angle_of(index, ticks), *self._limits))
            self._command()

    def set_torque(self, index: int, enabled: bool) -> None:
        with self._lock:
            self._torque[index] = enabled
            self._sim.set_servo_torque(index, enabled)
            if enabled:
                self._goal[index] = float(np.clip(self._state.angles[index], *self._limits))
            self._command()

    def _command(self) -> None:
        """Send the goals; a servo without torque keeps its present angle (it does not drive)."""
        goal = self._goal.copy()
        for i, on in enumerate(self._torque):
            if not on:
                goal[i] = float(np.clip(self._state.angles[i], *self._limits))
        if any(self._torque):
            self._sim.command_joints(goal)

    def present(self, index: int) -> PresentRaw:
        state = self._state
        direction = self._directions[index]
        return PresentRaw(
            position=self.ticks_of(index, float(state.angles[index])),
            velocity=round(direction * state.velocities[index] / VELOCITY_UNIT),
            current=round(direction * state.currents[index] / CURRENT_UNIT),
            temperature=round(float(state.temperatures[index])),
            hardware_error=self._errors[index],
        )

    def take_errors(self, index: int) -> None:
        """The emulator has latched servo ``index``'s bits into its memory: forget them (a
        reboot clears the memory; a new buckle sets them again)."""
        with self._lock:
            self._errors[index] = 0
