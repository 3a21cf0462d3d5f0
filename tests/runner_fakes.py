"""A controllable clock and a platform without physics, for testing the control runner exactly.

The clock moves only when told: ``sleep_until`` jumps to its target and ``stall`` makes a step
take time, so a test can make a tick late by a chosen amount and check the loop's accounting.
"""

from __future__ import annotations

import math

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.control.runner import Command, Tick
from stewart_cli.geometry import Pose
from stewart_cli.platform.base import Platform
from stewart_cli.platform.types import JointState, Observation

STATE_RATE_HZ = 30.0  # like the XM430 read-back
CAMERA_RATE_HZ = 45.0


class FakeClock:
    realtime = False  # simulated time: sleeping costs no wall time

    def __init__(self) -> None:
        self.t = 0.0
        self.sleeps: list[float] = []  # every sleep_until target

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.sleeps.append(t)
        self.t = max(self.t, t)

    def stall(self, seconds: float) -> None:
        """Time passing inside a step (a slow controller, a slow bus)."""
        self.t += seconds


class FakePlatform(Platform):
    """Joint states on a 30 Hz grid, observations on a 45 Hz grid, commands kept."""

    name = "fake"

    def __init__(self, config: PlatformConfig):
        super().__init__(config, FakeClock())
        self.clock: FakeClock
        self.torque = [False] * 6
        self.commands: list[tuple[float, np.ndarray]] = []
        self.reads = 0
        self.observes = 0
        self.halts = 0
        self.angles = config.home_joints()

    def _connect(self) -> None: ...

    def _close(self) -> None: ...

    def _set_torque(self, enabled: bool) -> None:
        self.torque = [enabled] * 6

    def _torque_state(self) -> tuple[bool, ...]:
        return tuple(self.torque)

    def _write_goal(self, angles: np.ndarray) -> None:
        self.commands.append((self.clock.now(), angles.copy()))
        self.angles = angles.copy()

    def _read_joints(self) -> JointState:
        self.reads += 1
        stamp = math.floor(self.clock.now() * STATE_RATE_HZ + 1e-9) / STATE_RATE_HZ
        zeros = np.zeros(6)
        return JointState(stamp, self.angles, zeros, zeros, np.full(6, 30.0))

    def _observe(self) -> Observation:
        self.observes += 1
        stamp = math.floor(self.clock.now() * CAMERA_RATE_HZ + 1e-9) / CAMERA_RATE_HZ
        return Observation(stamp, Pose(z=0.2765), tags=(0, 1))

    def _halt(self) -> None:
        self.halts += 1


class Script:
    """A controller whose n-th step calls ``actions[n](tick)`` (if any) and returns its command;
    done after ``ticks`` ticks. Records the ticks it saw."""

    def __init__(self, ticks: int, actions: dict | None = None, joints: np.ndarray | None = None):
        self.ticks = ticks
        self.actions = actions or {}
        self.joints = joints
        self.seen: list[Tick] = []
        self.started_at: float | None = None

    @property
    def result(self) -> ScriptResult:
        return ScriptResult(len(self.seen))

    def start(self, platform: Platform, t: float) -> None:
        self.started_at = t

    def step(self, tick: Tick) -> Command:
        self.seen.append(tick)
        action = self.actions.get(len(self.seen) - 1)
        command = action(tick) if action else None
        if command is None:
            command = Command(joints=self.joints, done=len(self.seen) >= self.ticks)
        return command


class ScriptResult:
    def __init__(self, steps: int):
        self.steps = steps

    def summary(self) -> dict:
        return {"steps": self.steps}
