"""Six XM430-W350 servos in position mode: profile, position loop, limits, current, heat.

The servo follows a velocity-limited profile toward its held goal (Profile Velocity), and its
position loop is a PD controller on the output inertia: a second-order response. The torque is
limited by the motor curve (stall torque falling linearly to zero at the no-load speed). Goals
and present positions are quantised to 4096 ticks per revolution. Present current follows the
motor torque (loop effort plus the HSA's load torque); the temperature is a first-order thermal
model heated by the copper losses.

While no servo saturates, the loop is linear and identical for all six, so a whole chunk of
1 ms steps is one small matrix product (exact zero-order-hold discretisation). A chunk in which
any servo would exceed its torque curve (large steps) is re-run with explicit 1 ms steps that
clip the torque; the two agree wherever the clip is inactive.
"""

from __future__ import annotations

import math

import numpy as np

from stewart_cli.sim.linear import MAX_CHUNK, DiscreteSystem
from stewart_cli.sim.params import ServoParams


class ServoBank:
    def __init__(self, params: ServoParams, angles: np.ndarray, max_speed: float, dt: float):
        self.params = params
        self.dt = dt
        self.max_speed = max_speed  # rad/s, the profile velocity
        self.angles = np.array(angles, dtype=float)
        self.velocities = np.zeros(6)
        self.reference = self.angles.copy()
        self.goal = self.angles.copy()
        self.torque_on = np.zeros(6, dtype=bool)
        self.motor_torque = np.zeros(6)
        self._temperature = np.full(6, params.ambient_c)
        self._heat_time = 0.0  # s of effort accumulated since the temperature was updated
        self._heat_effort_sq = np.zeros(6)  # sum of effort^2 over those steps
        omega = 2.0 * math.pi * params.position_bandwidth_hz
        self.kp = params.output_inertia_kg_m2 * omega**2
        self.kd = 2.0 * params.position_damping_ratio * omega * params.output_inertia_kg_m2
        self._build_discrete(omega)
        self._reach = max_speed * dt * np.arange(1, MAX_CHUNK + 1)[:, None]

    def _build_discrete(self, omega: float) -> None:
        """(angle, velocity) driven by (reference, load torque), the same for all six."""
        cont_a = np.array([[0.0, 1.0], [-(omega**2), -2.0 * self.params.position_damping_ratio
                                        * omega]])
        cont_b = np.array([[0.0, 0.0], [omega**2, -1.0 / self.params.output_inertia_kg_m2]])
        self._system = DiscreteSystem(cont_a, cont_b, self.dt, MAX_CHUNK)

    # ------------------------------------------------------------------ commands
    def quantise(self, angles: np.ndarray) -> np.ndarray:
        step = 2.0 * math.pi / self.params.ticks_per_rev
        return np.round(np.asarray(angles, dtype=float) / step) * step

    def set_goal(self, goal: np.ndarray) -> None:
        self.goal = self.quantise(goal)

    def set_torque(self, index: int, enabled: bool) -> None:
        """Torque on takes the present position as the goal (no jump), as the XM430 does."""
        if enabled and not self.torque_on[index]:
            self.goal[index] = self.quantise(self.angles[index : index + 1])[0]
            self.reference[index] = self.angles[index]
        self.torque_on[index] = enabled
        if not enabled:
            self.velocities[index] = 0.0

    def hold(self) -> None:
        """Goal := present position (the platform's halt)."""
        self.goal = self.quantise(self.angles)
        self.reference = self.angles.copy()

    # ------------------------------------------------------------------ simulation
    def advance(
        self, steps: int, load_torque: np.ndarray, switch: tuple[int, np.ndarray] | None = None
    ) -> np.ndarray:
        """Run ``steps`` (<= MAX_CHUNK) steps; (steps, 6) angles after each step.

        ``switch`` = (k, goal): the goal register takes ``goal`` at the start of step k.
        """
        track = np.empty((steps + 1, 6))  # profile reference: row k during step k
        track[0] = self.reference
        if switch is None or switch[0] >= steps:
            track[1:] = self._profile(self.reference, self.goal, steps)
        else:
            k, goal = switch
            track[1 : k + 1] = self._profile(self.reference, self.goal, k)
            self.set_goal(goal)
            track[k + 1 :] = self._profile(track[k], self.goal, steps - k)
        held = track[:-1]
        inputs = np.empty((steps, 2, 6))
        inputs[:, 0] = held
        inputs[:, 1] = load_torque
        states = np.empty((steps + 1, 2, 6))
        states[0] = self.angles, self.velocities
        states[1:] = self._system.run(states[0], inputs)
        before = states[:-1]
        effort = self.kp * (held - before[:, 0]) - self.kd * before[:, 1]
        if self._may_saturate(effort, before[:, 1]) and np.any(
                np.abs(effort) > self._available(before[:, 1], effort)):
            states[1:, 0], states[1:, 1], effort = self._explicit(held, load_torque)
        angles = states[1:, 0]
        if not self.torque_on.all():
            off = ~self.torque_on
            angles[:, off] = self.angles[off]
            states[1:, 1][:, off] = 0.0
            effort[:, off] = 0.0
        self.angles, self.velocities = angles[-1].copy(), states[-1, 1].copy()
        self.reference = np.where(self.torque_on, track[-1], self.angles)
        self.motor_torque = effort[-1]
        self._heat(steps * self.dt, effort)
        return angles

    def _profile(self, start: np.ndarray, goal: np.ndarray, steps: int) -> np.ndarray:
        """Velocity-limited profile from ``start`` toward ``goal``: (steps, 6) after each step."""
        reach = self._reach[:steps]
        return start + np.minimum(np.maximum(goal - start, -reach), reach)

    def _may_saturate(self, effort: np.ndarray, velocity: np.ndarray) -> bool:
        """Cheap pre-check: the motor curve can only bind at high effort or high speed."""
        p = self.params
        return (float(np.abs(effort).max()) > 0.5 * p.stall_torque_nm
                or float(np.abs(velocity).max()) > 0.5 * p.no_load_speed_rad_s)

    def _explicit(
        self, held: np.ndarray, load: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        inertia, dt = self.params.output_inertia_kg_m2, self.dt
        angle, velocity = self.angles.copy(), self.velocities.copy()
        out = np.empty((3, *held.shape))
        for k in range(len(held)):
            effort = self.kp * (held[k] - angle) - self.kd * velocity
            limit = self._available(velocity, effort)
            effort = np.clip(effort, -limit, limit)
            velocity = velocity + (effort - load) / inertia * dt
            angle = angle + velocity * dt
            out[:, k] = angle, velocity, effort
        return out[0], out[1], out[2]

    def _available(self, velocity: np.ndarray, effort: np.ndarray) -> np.ndarray:
        """Motor curve: driving torque falls from stall at rest to zero at the no-load speed;
        braking torque (against the motion) is available in full."""
        p = self.params
        driving = effort * velocity > 0.0
        fade = np.clip(1.0 - np.abs(velocity) / p.no_load_speed_rad_s, 0.0, 1.0)
        return p.stall_torque_nm * np.where(driving, fade, 1.0)

    def _heat(self, duration: float, effort: np.ndarray) -> None:
        """Accumulate the copper losses; the thermal state is updated when it is read."""
        self._heat_time += duration
        self._heat_effort_sq += np.einsum("ij,ij->j", effort, effort)

    @property
    def temperature(self) -> np.ndarray:
        """Winding temperature (C): first order, heated by the mean I^2 R since the last read."""
        p = self.params
        if self._heat_time > 0.0:
            steps = self._heat_time / self.dt
            current_sq = self._heat_effort_sq / (steps * p.torque_per_amp_nm**2) + (
                p.idle_current_a**2)
            rise = p.thermal_resistance_k_per_w * current_sq * p.winding_resistance_ohm
            decay = math.exp(-self._heat_time / p.thermal_time_constant_s)
            self._temperature = p.ambient_c + rise + (self._temperature - p.ambient_c - rise) * (
                decay)
            self._heat_time = 0.0
            self._heat_effort_sq = np.zeros(6)
        return self._temperature

    def currents(self) -> np.ndarray:
        """Present current (A), signed like the XM430's, standby current included."""
        p = self.params
        return self.motor_torque / p.torque_per_amp_nm + np.sign(self.motor_torque) * (
            p.idle_current_a)

    def present_angles(self) -> np.ndarray:
        return self.quantise(self.angles)
