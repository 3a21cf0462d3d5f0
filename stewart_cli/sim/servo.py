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

from stewart_cli.sim.linear import MAX_CHUNK, DiscreteSystem, zero_order_hold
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
        self._efforts: list[np.ndarray] = []  # (steps, 6) loop effort of each chunk since then
        omega = 2.0 * math.pi * params.position_bandwidth_hz
        self.kp = params.output_inertia_kg_m2 * omega**2
        self.kd = 2.0 * params.position_damping_ratio * omega * params.output_inertia_kg_m2
        self._build_discrete(omega)
        self._reach = max_speed * dt * np.arange(1, MAX_CHUNK + 1)[:, None]
        self._reach_back = -self._reach
        self._saturation_check = 0.5 * np.repeat([params.stall_torque_nm,
                                                  params.no_load_speed_rad_s], 6)
        self._fade_per_speed = params.stall_torque_nm / params.no_load_speed_rad_s
        self.all_on = False
        self.clipped = False  # the last chunk run by ``advance`` bound the motor curve

    def _build_discrete(self, omega: float) -> None:
        """(angle, velocity) driven by (reference, load torque), the same for all six.

        Observed per step: angle and velocity after it, the loop's effort during it and the
        velocity before it (what the motor curve is checked against)."""
        zeta, inertia = self.params.position_damping_ratio, self.params.output_inertia_kg_m2
        cont_a = np.array([[0.0, 1.0], [-(omega**2), -2.0 * zeta * omega]])
        cont_b = np.array([[0.0, 0.0], [omega**2, -1.0 / inertia]])
        c_after = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
        c_before = np.array([[0.0, 0.0], [0.0, 0.0], [-self.kp, -self.kd], [0.0, 1.0]])
        d = np.array([[0.0, 0.0], [0.0, 0.0], [self.kp, 0.0], [0.0, 0.0]])
        self.discrete = zero_order_hold(cont_a, cont_b, self.dt)
        self._system = DiscreteSystem(*self.discrete, MAX_CHUNK, (c_after, c_before, d),
                                      n_const=1)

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
        self.all_on = bool(self.torque_on.all())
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

        ``switch`` = (k, goal): the goal register takes ``goal`` (quantised) at the start of
        step k.
        """
        # The linear run's columns in one array: x0 (angles, velocities), the held load, then
        # the reference track in place (no concatenation).
        columns = np.empty((steps + 4, 6))
        columns[0], columns[1], columns[2] = self.angles, self.velocities, load_torque
        track = columns[3:]
        self._fill_track(track, switch)
        held = track[:-1]
        out, _ = self._system.apply(columns[:-1], steps)
        angles, effort = out[:, 0], out[:, 2]
        velocity = out[-1, 1]
        bound = self.saturated(out[:, 2:].reshape(steps, 12), precheck=not self.clipped)
        self.clipped = bound is not None
        if bound is not None:
            self._replace_bound(bound, held, load_torque, angles, velocity, effort)
        if not self.all_on:
            off = ~self.torque_on
            angles[:, off] = self.angles[off]
            velocity[off] = 0.0
            effort[:, off] = 0.0
        self.finish(track, angles, velocity, effort)
        return angles

    def track(self, steps: int, switch: tuple[int, np.ndarray] | None) -> np.ndarray:
        """Profile reference for a chunk, row k during step k (row ``steps``: after it); takes
        the switched goal, a register value (quantised)."""
        track = np.empty((steps + 1, 6))
        self._fill_track(track, switch)
        return track

    def _fill_track(self, track: np.ndarray, switch: tuple[int, np.ndarray] | None) -> None:
        """``track`` for a chunk of len(track) - 1 steps, filled in place."""
        steps = len(track) - 1
        track[0] = self.reference
        if switch is None or switch[0] >= steps:
            self._profile(track, 0, steps)
        else:
            k, goal = switch
            if k:
                self._profile(track, 0, k)
            self.goal = goal
            self._profile(track, k, steps)

    def holding(self) -> bool:
        """Whether the profile reference has reached the goal (exactly: the profile's last
        step lands on it), so that the reference stays constant until the goal changes."""
        return bool((self.reference == self.goal).all())

    def run_explicit(self, track: np.ndarray, load_torque: np.ndarray, bound: np.ndarray,
                     angles: np.ndarray, velocity: np.ndarray, effort: np.ndarray) -> np.ndarray:
        """A chunk whose linear run (``angles``, final ``velocity`` and ``effort``, all torque
        on) bound the motor curve for the ``bound`` servos: those are re-run with the torque
        clipped at every step; the others keep the linear run, which is theirs alone (a servo
        sees only its own reference and its held load)."""
        velocity = velocity.copy()
        self._replace_bound(bound, track[:-1], load_torque, angles, velocity, effort)
        self.finish(track, angles, velocity, effort)
        return angles

    def _replace_bound(self, bound: np.ndarray, held: np.ndarray, load: np.ndarray,
                       angles: np.ndarray, velocity: np.ndarray, effort: np.ndarray) -> None:
        """Overwrite the ``bound`` servos' columns of ``angles`` and ``effort`` (and their final
        ``velocity``) with explicit 1 ms steps whose torque is clipped to the motor curve (see
        ``saturated``). The servos are independent here (the load torque is held over the
        chunk), so each runs as a loop over Python floats: the same IEEE arithmetic as an
        array version at a fraction of its per-call cost, which is what a large,
        torque-limited move spends its time on (a traced letter: 2.3 servos in 93 % of its
        chunks). Only the final velocity is kept: nothing reads the others."""
        p = self.params
        inertia, dt, kp, kd = p.output_inertia_kg_m2, self.dt, self.kp, self.kd
        stall, no_load = p.stall_torque_nm, p.no_load_speed_rad_s
        start_angles, start_velocities, loads = (self.angles.tolist(),
                                                 self.velocities.tolist(), load.tolist())
        for i in bound.nonzero()[0].tolist():
            angle, speed, torque = start_angles[i], start_velocities[i], loads[i]
            angle_out, effort_out = [], []
            keep_angle, keep_effort = angle_out.append, effort_out.append
            for reference in held[:, i].tolist():
                push = kp * (reference - angle) - kd * speed
                limit = stall
                if push * speed > 0.0:  # driving: the torque fades with speed
                    fade = 1.0 - (speed if speed > 0.0 else -speed) / no_load
                    limit = stall * fade if fade > 0.0 else 0.0
                if push > limit:
                    push = limit
                elif push < -limit:
                    push = -limit
                speed = speed + (push - torque) / inertia * dt
                angle = angle + speed * dt
                keep_angle(angle)
                keep_effort(push)
            angles[:, i], effort[:, i], velocity[i] = angle_out, effort_out, speed

    def saturates(self, effort_and_velocity: np.ndarray) -> bool:
        """Whether the linear loop's effort exceeds the motor curve anywhere in a chunk."""
        return self.saturated(effort_and_velocity) is not None

    def saturated(self, effort_and_velocity: np.ndarray, precheck: bool = True
                  ) -> np.ndarray | None:
        """Which servos' linear loop effort exceeds the motor curve somewhere in a chunk (a
        (6,) mask; None: none does), from (steps, 12) effort and velocity before each step. A
        cheap pre-check first, unless the last chunk bound the curve (a large move binds it
        for many chunks in a row): the curve can only bind at high effort or high speed.

        The curve binds where |e| > stall (1 - |v| / no_load) while driving (e v > 0: the
        torque fades with speed) and where |e| > stall while braking (against the motion):
        both are |e| + (stall / no_load) |v| [e v > 0] > stall, in 9 numpy calls."""
        magnitude = np.abs(effort_and_velocity)
        if precheck and not (magnitude > self._saturation_check).any():
            return None
        fade = magnitude[:, 6:] * self._fade_per_speed
        fade *= effort_and_velocity[:, :6] * effort_and_velocity[:, 6:] > 0.0
        fade += magnitude[:, :6]
        bound = (fade > self.params.stall_torque_nm).any(axis=0)
        return bound if bound.any() else None

    def finish(self, track: np.ndarray, angles: np.ndarray, velocity: np.ndarray,
               effort: np.ndarray) -> None:
        """Take the state at the end of a chunk and account for its copper losses."""
        self.reference = track[-1] if self.all_on else np.where(self.torque_on, track[-1],
                                                                angles[-1])
        self.angles, self.velocities = angles[-1], velocity  # views of this chunk's outputs
        self.motor_torque = effort[-1]
        self._heat(len(angles) * self.dt, effort)

    def _profile(self, track: np.ndarray, start: int, stop: int) -> None:
        """Velocity-limited profile toward the goal from row ``start`` of ``track``: fills rows
        start + 1 .. stop in place."""
        origin, rows, n = track[start], track[start + 1 : stop + 1], stop - start
        np.subtract(self.goal, origin, out=rows)
        np.maximum(rows, self._reach_back[:n], out=rows)
        np.minimum(rows, self._reach[:n], out=rows)
        rows += origin

    def _heat(self, duration: float, effort: np.ndarray) -> None:
        """Keep the chunk's effort: the copper losses are summed, and the thermal state
        updated, when the temperature is read (30 Hz), not every chunk."""
        self._heat_time += duration
        self._efforts.append(effort)

    @property
    def temperature(self) -> np.ndarray:
        """Winding temperature (C): first order, heated by the mean I^2 R since the last read."""
        p = self.params
        if self._heat_time > 0.0:
            effort = np.concatenate(self._efforts)
            current_sq = (effort * effort).sum(axis=0) / (len(effort) * p.torque_per_amp_nm**2) + (
                p.idle_current_a**2)
            rise = p.thermal_resistance_k_per_w * current_sq * p.winding_resistance_ohm
            decay = math.exp(-self._heat_time / p.thermal_time_constant_s)
            self._temperature = p.ambient_c + rise + (self._temperature - p.ambient_c - rise) * (
                decay)
            self._heat_time = 0.0
            self._efforts = []
        return self._temperature

    def currents(self, motor_torque: np.ndarray | None = None) -> np.ndarray:
        """Present current (A), signed like the XM430's, standby current included: of the
        present motor torque, or of ``motor_torque`` (the torque when a sample was taken)."""
        p = self.params
        torque = self.motor_torque if motor_torque is None else motor_torque
        return torque / p.torque_per_amp_nm + np.sign(torque) * p.idle_current_a
