"""SimPlatform: the Platform contract on a simulated plant.

First version (foundation): servos with latency, a rate limit and a first-order lag; the plate
pose is the rigid FK of the strut lengths. The digital-twin work replaces the plant with soft
struts, plate dynamics and ball physics behind this same class.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.platform.base import JointState, Observation, Platform
from stewart_cli.sim.clock import SimClock

PHYSICS_DT = 1e-3  # s
SERVO_LATENCY = 4e-3  # s, half of the paper's ~8 ms command + measurement delay
SERVO_TIME_CONSTANT = 0.02  # s


class SimPlatform(Platform):
    name = "sim"

    def __init__(self, config: PlatformConfig, seed: int = 0, realtime: bool = False):
        super().__init__(config, SimClock(self._advance_to, realtime=realtime))
        self.seed = seed
        self._kinematics = RigidKinematics(config)
        home_joints = self._kinematics.ik(self._kinematics.home).joints
        self._angles = home_joints.copy()
        self._velocities = np.zeros(6)
        self._goal = home_joints.copy()
        self._pending: deque[tuple[float, np.ndarray]] = deque()
        self._torque = False
        self._pose = self._kinematics.home
        self._pose_stamp = 0.0

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        self._torque = False

    def _set_torque(self, enabled: bool) -> None:
        self._torque = enabled

    def _write_goal(self, angles: np.ndarray) -> None:
        self._pending.append((self.clock.now() + SERVO_LATENCY, angles.copy()))

    def _read_joints(self) -> JointState:
        return JointState(
            stamp=self.clock.now(),
            angles=self._angles.copy(),
            velocities=self._velocities.copy(),
            currents=np.zeros(6),
            temperatures=np.full(6, 30.0),
        )

    def _observe(self) -> Observation:
        return Observation(stamp=self._pose_stamp, plate_pose=self._pose)

    def _halt(self) -> None:
        self._pending.clear()
        self._goal = self._angles.copy()

    @property
    def true_pose(self) -> Pose:
        """Ground truth, for tests and benchmarks (the real platform has no such thing)."""
        return self._pose

    def _advance_to(self, t: float) -> None:
        now = self.clock.now()
        max_step = self.config.max_speed * PHYSICS_DT
        while now < t - 1e-12:
            dt = min(PHYSICS_DT, t - now)
            now += dt
            while self._pending and self._pending[0][0] <= now:
                self._goal = self._pending.popleft()[1]
            if self._torque:
                step = (self._goal - self._angles) * min(1.0, dt / SERVO_TIME_CONSTANT)
                step = np.clip(step, -max_step, max_step)
                self._angles = self._angles + step
                self._velocities = step / dt
            else:
                self._velocities = np.zeros(6)
        fk = self._kinematics.fk(self._angles, initial=self._pose)
        if fk.converged:
            self._pose = fk.pose
        self._pose_stamp = t
