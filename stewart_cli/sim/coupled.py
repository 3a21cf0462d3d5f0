"""The servo bank driving the plate, run as one linear system while both stay linear.

The servos' angles are the plate's inputs step by step (held over each 1 ms step), so the pair
is itself a linear discrete system: servo angles and velocities with the plate's pose and rate,
driven by the profile reference per step and by the hysteresis offset and the HSAs' load
torque on the servos held over a chunk (the linearisation point and its wrench enter as one
affine term). Over a chunk, the joints, the servo effort, the plate trajectory and its
accelerations, and at its end the strut strains, the next chunk's load torque and the tests for
leaving the trust region or crossing a critical load are one matrix product: the same
discretisation as running the two systems one after the other, without their dozens of small
numpy calls (which, not arithmetic, are what a 10 ms control tick costs).

The fused path runs only while the servos hold their goal (a raster hold, a settle, a pause):
the separate path runs whenever the goal moves, and whenever the pair is not linear: a servo
with torque off, a chunk in which the motor curve binds (and the chunks after it until one does
not), a payload or wear change, and the first FUSE_AFTER held chunks after each
re-linearisation of the plate (building the fused matrices costs about as much as 30 separate
chunks of a small move, so only a long-lived linearisation repays it).
"""

from __future__ import annotations

import numpy as np

from stewart_cli.sim.linear import MAX_CHUNK, DiscreteSystem
from stewart_cli.sim.plant import N_HELD, ONE, PlateDynamics, Trajectory
from stewart_cli.sim.servo import ServoBank

# Per-step outputs: joints, effort, velocity before the step, pose, rate, acceleration.
JOINTS, EFFORT_AND_VELOCITY, POSE, RATE, ACCEL = (
    slice(0, 6), slice(6, 18), slice(18, 24), slice(24, 30), slice(30, 36))
MOTION = slice(18, 36)
# Final outputs: servo velocity, strut strain, servo load torque, then the trust-region and
# buckling tests (> 0).
VELOCITY, STRAIN, TORQUE, TESTS = slice(0, 6), slice(6, 12), slice(12, 18), slice(18, None)
# Inputs held over a chunk: the plate's (Bouc-Wen state, strain, 1) and the servos' load torque.
N_FUSED_HELD = N_HELD + 6
# Held chunks a plate linearisation runs without binding the motor curve before the fused map
# is built for it: building costs about as much as 30 separate chunks of a small move (1.1 ms
# against 33 us, 2026-12-24), and a large motion re-linearises every 10 or so (measured:
# teleoperation 29x -> 36x real time, small tilts unchanged).
FUSE_AFTER = 20


class ServoPlate:
    def __init__(self, servos: ServoBank, dynamics: PlateDynamics):
        self.servos = servos
        self.dynamics = dynamics
        self._for_system: DiscreteSystem | None = None  # plate system the fused one is for
        self._chunks = 0  # held chunks on that plate system that did not follow a clipped one
        self._fused: DiscreteSystem | None = None
        self._clipped = False  # the last chunk bound the motor curve

    def advance(self, steps: int, switch: tuple[int, np.ndarray] | None
                ) -> tuple[np.ndarray, Trajectory]:
        """Run a chunk: (steps, 6) joint angles after each step and the plate trajectory.

        Only a held goal goes the fused way (its map is the constant-input one, a seventh of
        the full map: with a reference that moves, the fused product costs about what the two
        systems do, and building it does not pay: teleoperation 8 % fewer instructions
        without it, tracing the same). A chunk after one that bound the motor curve goes the
        separate way at once (a large move binds it for many chunks in a row: the fused
        product would be thrown away), and so do the first FUSE_AFTER held chunks of each
        plate linearisation."""
        servos, dynamics = self.servos, self.dynamics
        held = switch is None and servos.holding()
        fused = self._current() if held and servos.all_on and not self._clipped else None
        if fused is None:
            joints = servos.advance(steps, dynamics.servo_torque, switch)
            self._clipped = servos.clipped
            return joints, dynamics.advance(joints, servos.goal)
        state = [servos.angles, servos.velocities, dynamics.pose, dynamics.rate,
                 dynamics.hysteresis, dynamics.strain, ONE, dynamics.servo_torque]
        # The profile reached the goal: the reference is held all chunk.
        track = np.repeat(servos.reference[None, :], steps + 1, axis=0)
        out, final = fused.apply_constant(np.concatenate([*state, servos.goal]), steps)
        joints = out[:, JOINTS]
        bound = servos.saturated(out[:, EFFORT_AND_VELOCITY])
        if bound is not None:
            self._clipped = True
            joints = servos.run_explicit(track, dynamics.servo_torque, bound, joints.copy(),
                                         final[VELOCITY], out[:, EFFORT_AND_VELOCITY][:, :6].copy())
            return joints, dynamics.advance(joints, servos.goal)
        servos.finish(track, joints, final[VELOCITY], out[:, EFFORT_AND_VELOCITY][:, :6])
        dynamics.settle(out[-1, POSE], out[-1, RATE], final[STRAIN], final[TORQUE],
                        bool((final[TESTS] > 0.0).any()), joints[-1], servos.goal)
        return joints, Trajectory(out[:, POSE], out[:, RATE], out[:, ACCEL], out[:, MOTION])

    def _current(self) -> DiscreteSystem | None:
        """The fused system for the plate's present linearisation, once that has lived long
        enough to be worth building; None before."""
        dynamics = self.dynamics
        if dynamics.system is self._for_system and self._fused is not None:
            return self._fused if dynamics.is_current() else None
        if dynamics.system is not self._for_system:
            self._for_system, self._chunks, self._fused = dynamics.system, 0, None
        self._chunks += 1
        if self._chunks > FUSE_AFTER and dynamics.is_current():
            self._fused = self._build()
        return self._fused

    def _build(self) -> DiscreteSystem:
        """State (servo angles, servo velocities, plate pose, plate rate); inputs: reference per
        step; Bouc-Wen state, strain, 1 and the servos' load torque held over the chunk."""
        servos, plate = self.servos, self.dynamics.absolute
        a_s, b_s = (np.kron(m, np.eye(6)) for m in servos.discrete)  # [angle, velocity]
        eye, zero = np.eye(6), np.zeros((6, 6))
        pick = np.hstack([eye, zero])  # servo state -> angles
        # Servo: x' = a_s x + b_ref ref + b_load load; plate: z' = a z + b_joint q' + b_held h.
        b_ref, b_load = b_s[:, :6], b_s[:, 6:]
        coupling = plate.b_joint @ pick
        a = np.block([[a_s, np.zeros((12, 12))], [coupling @ a_s, plate.a]])
        b = np.zeros((24, 6 + N_FUSED_HELD))
        b[:12, :6], b[12:, :6] = b_ref, coupling @ b_ref
        b[12:, 6 : 6 + N_HELD] = plate.b_held
        b[:12, 6 + N_HELD :], b[12:, 6 + N_HELD :] = b_load, coupling @ b_load
        c_after = np.zeros((36, 24))
        c_after[JOINTS, :12] = pick
        c_after[18:30, 12:] = np.eye(12)
        c_after[ACCEL] = np.hstack([plate.acc_joint @ pick, plate.acc_state])
        c_before = np.zeros((36, 24))
        c_before[6:12, :12] = np.hstack([-servos.kp * eye, -servos.kd * eye])
        c_before[12:18, 6:12] = eye
        d = np.zeros((36, 6 + N_FUSED_HELD))
        d[6:12, :6] = servos.kp * eye
        d[ACCEL, 6 : 6 + N_HELD] = plate.acc_held
        return DiscreteSystem(a, b, MAX_CHUNK, (c_after, c_before, d), n_const=N_FUSED_HELD,
                              final=self._final_outputs())

    def _final_outputs(self) -> tuple[np.ndarray, np.ndarray]:
        """Maps of the end state (24) and the held inputs to: servo velocity, then the plate's
        strut strain, load torque and tests (``PlateDynamics.final_map``, the joints being
        servo angles)."""
        final = self.dynamics.final_map
        f_state = np.zeros((6 + len(final), 24))
        f_state[:6, 6:12] = np.eye(6)
        f_state[6:, :6], f_state[6:, 12:18] = final[:, 6:12], final[:, :6]
        f_const = np.zeros((len(f_state), N_FUSED_HELD))
        f_const[6:, :N_HELD] = final[:, 12:]
        return f_state, f_const
