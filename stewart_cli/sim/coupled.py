"""The servo bank driving the plate, run as one linear system while both stay linear.

The servos' angles are the plate's inputs step by step (held over each 1 ms step), so the pair
is itself a linear discrete system: servo angles and velocities with the plate's pose and rate,
driven by the profile reference per step and by the hysteresis offset held over a chunk; the
linearisation point, its wrench and the HSAs' load torque on the servos are constant until the
next re-linearisation and enter as one affine term. Over a chunk, the joints, the servo effort,
the plate trajectory and its accelerations, and at its end the strut strains and the tests for
leaving the trust region or crossing a critical load are one matrix product: the same
discretisation as running the two systems one after the other, without their dozens of small
numpy calls (which, not arithmetic, are what a 10 ms control tick costs).

The separate path still runs whenever the pair is not linear: a servo with torque off, a chunk
in which the motor curve binds (and the chunks after it until one does not), a payload or wear
change, and the first FUSE_AFTER chunks after each re-linearisation of the plate (building the
fused matrices costs about as much as 30 separate chunks of a small move, so only a
long-lived linearisation, a small or slow motion, repays it).
"""

from __future__ import annotations

import numpy as np

from stewart_cli.sim.linear import MAX_CHUNK, DiscreteSystem
from stewart_cli.sim.plant import PlateDynamics, Trajectory
from stewart_cli.sim.servo import ServoBank

# Per-step outputs: joints, effort, velocity before the step, pose, rate, acceleration.
JOINTS, EFFORT_AND_VELOCITY, POSE, RATE, ACCEL = (
    slice(0, 6), slice(6, 18), slice(18, 24), slice(24, 30), slice(30, 36))
MOTION = slice(18, 36)
# Final outputs: servo velocity, strut strain, then the trust-region and buckling tests (> 0).
VELOCITY, STRAIN, TESTS = slice(0, 6), slice(6, 12), slice(12, None)
# Inputs held over a chunk: Bouc-Wen state, strain (their difference is the hysteresis offset
# the linear plate holds) and a 1 for the affine terms of the linearisation.
N_CONST = 13
ONE = np.ones(1)
# Chunks a plate linearisation runs without binding the motor curve before the fused map is
# built for it: building costs about as much as 30 separate chunks of a small move (1.1 ms
# against 33 us, 2026-12-24), and a large motion re-linearises every 10 or so (measured:
# teleoperation 29x -> 36x real time, small tilts unchanged).
FUSE_AFTER = 20


class ServoPlate:
    def __init__(self, servos: ServoBank, dynamics: PlateDynamics):
        self.servos = servos
        self.dynamics = dynamics
        self._for_system: DiscreteSystem | None = None  # plate system the fused one is for
        self._chunks = 0  # chunks on that plate system that did not follow a clipped one
        self._fused: DiscreteSystem | None = None
        self._clipped = False  # the last chunk bound the motor curve

    def advance(self, steps: int, switch: tuple[int, np.ndarray] | None
                ) -> tuple[np.ndarray, Trajectory]:
        """Run a chunk: (steps, 6) joint angles after each step and the plate trajectory.

        A chunk after one that bound the motor curve goes the separate way at once (a large
        move binds it for many chunks in a row: the fused product would be thrown away), and
        so do the first FUSE_AFTER chunks of each plate linearisation."""
        servos, dynamics = self.servos, self.dynamics
        fused = None if self._clipped or not servos.all_on else self._current()
        if fused is None:
            joints = servos.advance(steps, dynamics.servo_torque, switch)
            self._clipped = servos.clipped
            return joints, dynamics.advance(joints)
        track = servos.track(steps, switch)
        out, final = fused.apply(np.concatenate([
            servos.angles, servos.velocities, dynamics.pose, dynamics.rate,
            dynamics.hysteresis, dynamics.strain, ONE, track[:-1].ravel()]), steps)
        joints = out[:, JOINTS]
        bound = servos.saturated(out[:, EFFORT_AND_VELOCITY])
        if bound is not None:
            self._clipped = True
            joints = servos.run_explicit(track, dynamics.servo_torque, bound, joints.copy(),
                                         final[VELOCITY], out[:, EFFORT_AND_VELOCITY][:, :6].copy())
            return joints, dynamics.advance(joints)
        servos.finish(track, joints, final[VELOCITY], out[:, EFFORT_AND_VELOCITY][:, :6])
        dynamics.settle(out[-1, POSE], out[-1, RATE], final[STRAIN],
                        bool((final[TESTS] > 0.0).any()), joints[-1])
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
        step; Bouc-Wen state, strain and 1 held over the chunk."""
        servos, dyn = self.servos, self.dynamics
        a_s, b_s = (np.kron(m, np.eye(6)) for m in servos.discrete)  # [angle, velocity]
        a_p, b_p = dyn.discrete
        acc_s, acc_u = dyn.acceleration_map
        eye, zero = np.eye(6), np.zeros((6, 6))
        pick = np.hstack([eye, zero])  # servo state -> angles
        b_joint, b_offset, b_wrench = b_p[:, :6], b_p[:, 6:12], b_p[:, 12:]
        offset = self._offset_map()
        plate_point = np.concatenate([dyn.x0, np.zeros(6)])
        # Servo: x' = a_s x + b_ref ref + c_servo; plate (absolute): z' = a_p z + b_joint q' + ...
        b_ref, c_servo = b_s[:, :6], b_s[:, 6:] @ dyn.servo_torque
        c_plate = (plate_point - a_p @ plate_point - b_joint @ dyn.q0 + b_wrench @ dyn.w0)
        coupling = b_joint @ pick
        a = np.block([[a_s, np.zeros((12, 12))], [coupling @ a_s, a_p]])
        b = np.zeros((24, 6 + N_CONST))
        b[:12, :6], b[12:, :6] = b_ref, coupling @ b_ref
        b[12:, 6:] = b_offset @ offset
        b[:12, -1] += c_servo
        b[12:, -1] += coupling @ c_servo + c_plate
        acc_joint = acc_u[:, :6]
        c_after = np.zeros((36, 24))
        c_after[JOINTS, :12] = pick
        c_after[18:30, 12:] = np.eye(12)
        c_after[ACCEL] = np.hstack([acc_joint @ pick, acc_s])
        c_before = np.zeros((36, 24))
        c_before[6:12, :12] = np.hstack([-servos.kp * eye, -servos.kd * eye])
        c_before[12:18, 6:12] = eye
        d = np.zeros((36, 6 + N_CONST))
        d[6:12, :6] = servos.kp * eye
        d[ACCEL, 6:] = acc_u[:, 6:12] @ offset
        d[ACCEL, -1] += acc_u[:, 12:] @ dyn.w0 - acc_s[:, :6] @ dyn.x0 - acc_joint @ dyn.q0
        return DiscreteSystem(a, b, MAX_CHUNK, (c_after, c_before, d), n_const=N_CONST,
                              final=self._final_outputs(offset))

    def _offset_map(self) -> np.ndarray:
        """(6, 13): held inputs -> hysteresis offset deviation, Bouc-Wen - strain - offset0."""
        offset = np.zeros((6, N_CONST))
        offset[:, :6], offset[:, 6:12] = np.eye(6), -np.eye(6)
        offset[:, -1] = -self.dynamics.offset0
        return offset

    def _final_outputs(self, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Maps of the end state (24) and the held inputs to: servo velocity, strut strain,
        and tests that are positive when the chunk left the trust region or a strut's load
        crossed its critical load."""
        dyn = self.dynamics
        # Deviation from the linearisation point: (pose, joints, offset) - (x0, q0, offset0).
        dev_state, dev_const = np.zeros((18, 24)), np.zeros((18, N_CONST))
        dev_state[:6, 12:18] = np.eye(6)
        dev_state[6:12, :6] = np.eye(6)
        dev_const[12:] = offset
        dev_const[:6, -1], dev_const[6:12, -1] = -dyn.x0, -dyn.q0
        strain_map, load_map = dyn.response[:6], dyn.response[6:]
        inverse_trust = dyn.inverse_trust[:, None]
        side = np.where(dyn.buckled, -1.0, 1.0)[:, None]  # a crossing makes side*(load-crit) > 0
        f_state = np.vstack([
            np.hstack([np.zeros((6, 6)), np.eye(6), np.zeros((6, 12))]),
            strain_map @ dev_state,
            inverse_trust * dev_state,
            -inverse_trust * dev_state,
            side * (load_map @ dev_state),
        ])
        f_const = np.vstack([
            np.zeros((6, N_CONST)),
            strain_map @ dev_const,
            inverse_trust * dev_const,
            -inverse_trust * dev_const,
            side * (load_map @ dev_const),
        ])
        # Constant parts: the strain at the point, the trust bound of 1, the load margin.
        f_const[6:12, -1] += dyn.response0[:6]
        f_const[12:48, -1] -= 1.0
        f_const[48:, -1] += side[:, 0] * (dyn.response0[6:] - dyn.critical_load)
        return f_state, f_const
