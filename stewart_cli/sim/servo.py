"""Six XM430-W350 servos in position mode: profile, position loop, limits, current, heat.

The servo follows a velocity-limited profile toward its held goal (Profile Velocity), and its
position loop is a PD controller on the output inertia: a second-order response. The torque is
limited by the motor curve (stall torque falling linearly to zero at the no-load speed). Goals
and present positions are quantised to 4096 ticks per revolution. Present current follows the
motor torque (loop effort plus the HSA's load torque); the temperature is a first-order thermal
model heated by the copper losses.

While a servo's effort stays inside its torque curve, its loop is linear and runs on the exact
(zero-order-hold) per-step maps; a servo that would exceed the curve somewhere in a chunk (a
large step) re-runs that chunk with explicit 1 ms steps that clip the torque. The two agree
wherever the clip is inactive. A chunk of the six is one compiled call (``_run_chunk``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stewart_cli.sim.linear import zero_order_hold
from stewart_cli.sim.params import ServoParams


class ServoBank:
    def __init__(self, params: ServoParams, angles: np.ndarray, max_speed: float, dt: float):
        self.params = params
        self.dt = dt
        self._ticks_per_rad = params.ticks_per_rev / (2.0 * math.pi)
        self.max_speed = max_speed  # rad/s, the profile velocity
        self.angles = np.array(angles, dtype=float)
        self.velocities = np.zeros(6)
        self.reference = self.angles.copy()
        self.goal = self.angles.copy()
        self.torque_on = np.zeros(6, dtype=bool)
        self.motor_torque = np.zeros(6)
        self._temperature = np.full(6, params.ambient_c)
        self._heat_time = 0.0  # s of effort accumulated since the temperature was updated
        self._heat_steps = 0  # steps since then
        self._effort_sq = np.zeros(6)  # sum of the loop effort squared over those steps
        omega = 2.0 * math.pi * params.position_bandwidth_hz
        self.kp = params.output_inertia_kg_m2 * omega**2
        self.kd = 2.0 * params.position_damping_ratio * omega * params.output_inertia_kg_m2
        self._build_discrete(omega)
        self.clipped = False  # the last chunk run by ``advance`` bound the motor curve

    def _build_discrete(self, omega: float) -> None:
        """(angle, velocity) driven by (reference, load torque), the same for all six: the
        exact per-step maps ``_run_chunk`` steps with."""
        zeta, inertia = self.params.position_damping_ratio, self.params.output_inertia_kg_m2
        cont_a = np.array([[0.0, 1.0], [-(omega**2), -2.0 * zeta * omega]])
        cont_b = np.array([[0.0, 0.0], [omega**2, -1.0 / inertia]])
        self.discrete = zero_order_hold(cont_a, cont_b, self.dt)

    # ------------------------------------------------------------------ commands
    def quantise(self, angles: np.ndarray) -> np.ndarray:
        return np.rint(np.asarray(angles, dtype=float) * self._ticks_per_rad) / self._ticks_per_rad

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
        """Run ``steps`` (<= REST_CHUNK) steps; (steps, 6) angles after each step.

        ``switch`` = (k, goal): the goal register takes ``goal`` (quantised) at the start of
        step k.
        """
        goal, switch_step = self.goal, steps
        if switch is not None and switch[0] < steps:
            switch_step, self.goal = switch
        angles, effort = np.empty((steps, 6)), np.empty((steps, 6))
        velocity, reference = np.empty(6), np.empty(6)
        p = self.params
        (phi, gamma), kp, kd = self.discrete, self.kp, self.kd
        self.clipped = _run_chunk(phi, gamma, kp, kd, p.stall_torque_nm, p.no_load_speed_rad_s,
                                  p.output_inertia_kg_m2, self.dt, self.max_speed * self.dt,
                                  self.angles, self.velocities, load_torque, self.reference,
                                  goal, self.goal, switch_step, self.torque_on, angles, effort,
                                  velocity, reference, self._effort_sq)
        self.reference = reference
        self.angles, self.velocities = angles[-1], velocity  # views of this chunk's outputs
        self.motor_torque = effort[-1]
        self._heat_time += steps * self.dt  # the kernel summed the effort squared
        self._heat_steps += steps
        return angles

    @property
    def temperature(self) -> np.ndarray:
        """Winding temperature (C): first order, heated by the mean I^2 R since the last read
        (updated when read, at 30 Hz, not every chunk)."""
        p = self.params
        if self._heat_time > 0.0:
            current_sq = self._effort_sq / (self._heat_steps * p.torque_per_amp_nm**2) + (
                p.idle_current_a**2)
            rise = p.thermal_resistance_k_per_w * current_sq * p.winding_resistance_ohm
            decay = math.exp(-self._heat_time / p.thermal_time_constant_s)
            self._temperature = p.ambient_c + rise + (self._temperature - p.ambient_c - rise) * (
                decay)
            self._heat_time, self._heat_steps = 0.0, 0
            self._effort_sq = np.zeros(6)
        return self._temperature

    def currents(self, motor_torque: np.ndarray | None = None) -> np.ndarray:
        """Present current (A), signed like the XM430's, standby current included: of the
        present motor torque, or of ``motor_torque`` (the torque when a sample was taken)."""
        p = self.params
        torque = self.motor_torque if motor_torque is None else motor_torque
        return torque / p.torque_per_amp_nm + np.sign(torque) * p.idle_current_a


@njit("b1(f8[:, :], f8[:, :], f8, f8, f8, f8, f8, f8, f8, f8[:], f8[:], f8[:], f8[:], f8[:], "
       "f8[:], i8, b1[:], f8[:, :], f8[:, :], f8[:], f8[:], f8[:])", cache=True)
def _run_chunk(phi: np.ndarray, gamma: np.ndarray, kp: float, kd: float, stall: float,
               no_load: float, inertia: float, dt: float, reach: float, angles0: np.ndarray,
               velocities0: np.ndarray, load: np.ndarray, reference0: np.ndarray,
               goal: np.ndarray, switched_goal: np.ndarray, switch_step: int,
               torque_on: np.ndarray, angles: np.ndarray, effort: np.ndarray,
               velocity: np.ndarray, reference: np.ndarray, effort_sq: np.ndarray) -> bool:
    """One chunk of the six servos, compiled: fills ``angles`` and ``effort`` (steps, 6), the
    final ``velocity`` and the profile ``reference`` after the chunk, and adds each servo's
    effort squared over the chunk to ``effort_sq`` (the copper losses); True if any servo
    bound the motor curve.

    The profile moves the reference toward ``goal`` by at most ``reach`` per step, from step
    ``switch_step`` on toward ``switched_goal``. Each servo runs its exact (zero-order-hold)
    linear loop (``phi``, ``gamma`` on (angle, velocity) and (reference, load)); one whose
    effort would exceed the motor curve anywhere (|e| > stall (1 - |v| / no_load) while
    driving, |e| > stall while braking) is re-run from the chunk's start with explicit 1 ms
    steps and the torque clipped. A servo with torque off keeps its angle, and its reference
    follows it. Compiled because these are a few dozen multiplications per step, which numpy
    spent in call overhead (docs/NOTES.md, "Compiled chunks")."""
    steps = angles.shape[0]
    fade_per_speed = stall / no_load
    clipped = False
    track = np.empty(steps)
    for i in range(6):
        if not torque_on[i]:
            angles[:, i] = angles0[i]
            effort[:, i] = 0.0
            velocity[i] = 0.0
            reference[i] = angles0[i]
            continue
        origin, target, start = reference0[i], goal[i], 0
        row = origin  # the reference during step k
        for k in range(steps):
            if k == switch_step:
                origin, target, start = row, switched_goal[i], k
            track[k] = row
            moved = (k + 1 - start) * reach
            row = origin + min(max(target - origin, -moved), moved)
        reference[i] = row
        angle, speed, torque = angles0[i], velocities0[i], load[i]
        bound = False
        for k in range(steps):
            push = kp * (track[k] - angle) - kd * speed
            fade = fade_per_speed * abs(speed) if push * speed > 0.0 else 0.0
            bound = bound or abs(push) + fade > stall
            angle, speed = (phi[0, 0] * angle + phi[0, 1] * speed + gamma[0, 0] * track[k]
                            + gamma[0, 1] * torque,
                            phi[1, 0] * angle + phi[1, 1] * speed + gamma[1, 0] * track[k]
                            + gamma[1, 1] * torque)
            angles[k, i] = angle
            effort[k, i] = push
        if bound:
            clipped = True
            angle, speed = angles0[i], velocities0[i]
            for k in range(steps):
                push = kp * (track[k] - angle) - kd * speed
                limit = stall
                if push * speed > 0.0:  # driving: the torque fades with speed
                    limit = max(stall * (1.0 - abs(speed) / no_load), 0.0)
                push = min(max(push, -limit), limit)
                speed = speed + (push - torque) / inertia * dt
                angle = angle + speed * dt
                angles[k, i] = angle
                effort[k, i] = push
        velocity[i] = speed
        for k in range(steps):
            effort_sq[i] += effort[k, i] * effort[k, i]
    return clipped
