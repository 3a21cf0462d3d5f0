"""The plate on its six soft struts: statics (batched equilibrium) and linearised dynamics.

Statics: the equilibrium pose for given servo twists, payload and wear is the zero of the 6-DoF
wrench residual (struts plus gravity). It is found by a damped Newton iteration with a
finite-difference Jacobian, batched over poses, so the paper's 4096-pose raster is a few dozen
array operations per iteration. Because the struts bend and compress instead of having to meet
a rigid length, an equilibrium exists for every servo combination, including the many that
have no rigid forward kinematics.

Dynamics: the plate is a rigid body (1 kg with its fence, plus payload) on the strut wrenches.
Around a linearisation point the equations are linear, so they are discretised exactly
(zero-order hold on the joint angles) and a whole step of the simulation is one matrix
product; the point is refreshed whenever the state leaves a small trust region, so the
nonlinear statics still decide where the plate settles and which struts buckle. Damping is
modal (the same ratio for every mode); the resonances come out of the stiffness and inertia.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from stewart_cli.config import PlatformConfig
from stewart_cli.geometry import rotation_matrix, skew
from stewart_cli.sim.params import PlateParams, SimConfig
from stewart_cli.sim.strut import StrutProperties, StrutSet, StrutState

GRAVITY = 9.81  # m/s^2
FD_STEP = 1e-6  # m and rad: forward-difference step of the Newton and linearisation Jacobians
# Residual weights: a moment of 1 N m counts like a force of 10 N (lever arms of ~0.1 m).
RESIDUAL_WEIGHTS = np.array([1.0, 1.0, 1.0, 10.0, 10.0, 10.0])
MAX_STEP = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])  # m and rad per Newton iteration


@dataclass(frozen=True, slots=True)
class EquilibriumResult:
    """Static equilibria of a batch of servo commands."""

    poses: np.ndarray  # (N, 6) x, y, z (m), roll, pitch, yaw (rad)
    converged: np.ndarray  # (N,) bool
    buckled: np.ndarray  # (N, 6) bool, per strut
    residual: np.ndarray  # (N,) max weighted |wrench| (N) at the returned pose
    iterations: int
    tension: np.ndarray  # (N, 6) N, strut axial forces at equilibrium


class Plant:
    """Struts, plate mass and payload: the wrench on the plate for any pose and joint angles."""

    def __init__(self, config: PlatformConfig, sim: SimConfig, seed: int = 0):
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        self.config = config
        self.sim = sim
        self.struts = StrutSet(config, sim.strut, StrutProperties.sample(sim.strut, rng))
        self.payload_kg = sim.plate.payload_kg
        self.wear_hours = sim.plate.wear_hours

    @property
    def plate(self) -> PlateParams:
        return self.sim.plate

    @property
    def mass(self) -> float:
        return self.plate.mass_kg + self.payload_kg

    @property
    def com_height(self) -> float:
        """Centre of mass above the plate frame origin, along the plate normal (m)."""
        p = self.plate
        return (p.mass_kg * p.com_height_m + self.payload_kg * p.payload_com_height_m) / self.mass

    def wrench(
        self, poses: np.ndarray, joints: np.ndarray, hysteresis: np.ndarray | None = None
    ) -> tuple[np.ndarray, StrutState]:
        """(N, 6) net wrench on the plate (struts plus gravity) and the strut state."""
        state = self.struts.evaluate(poses, joints, self.wear_hours, hysteresis)
        weight = self.mass * GRAVITY
        total = state.wrench.copy()
        total[:, 2] -= weight
        # Gravity moment: r_com x (0, 0, -W) with r_com = R e_z h, i.e. h * (-W R21, W R20, 0).
        roll, pitch = poses[:, 3], poses[:, 4]
        h = self.com_height
        r20 = np.cos(poses[:, 5]) * np.sin(pitch) * np.cos(roll) + np.sin(poses[:, 5]) * np.sin(
            roll)
        r21 = np.sin(poses[:, 5]) * np.sin(pitch) * np.cos(roll) - np.cos(poses[:, 5]) * np.sin(
            roll)
        total[:, 3] -= h * weight * r21
        total[:, 4] += h * weight * r20
        return total, state

    def mass_matrix(self, pose: np.ndarray) -> np.ndarray:
        """6x6 inertia in pose coordinates (x, y, z, roll, pitch, yaw rates) at ``pose``.

        The rotational block maps Euler-angle accelerations to moments through the angular
        velocity map of the project's convention; the off-diagonal blocks carry the offset of
        the centre of mass above the plate frame.
        """
        p = self.plate
        roll, pitch, yaw = pose[3:]
        rot = rotation_matrix(roll, pitch, yaw)
        inertia_body = np.diag([p.inertia_xx_kg_m2, p.inertia_yy_kg_m2, p.inertia_zz_kg_m2])
        r_com = rot @ np.array([0.0, 0.0, self.com_height])
        inertia = rot @ inertia_body @ rot.T + self.mass * (r_com @ r_com * np.eye(3)
                                                            - np.outer(r_com, r_com))
        # omega = E @ (roll_dot, pitch_dot, yaw_dot) for R = Rz(yaw) Ry(pitch) Rx(roll).
        cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
        rate_map = np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])
        mass = np.zeros((6, 6))
        mass[:3, :3] = self.mass * np.eye(3)
        mass[:3, 3:] = -self.mass * skew(r_com) @ rate_map
        mass[3:, :3] = self.mass * skew(r_com)
        mass[3:, 3:] = inertia @ rate_map
        return mass

    def initial_guess(self, joints: np.ndarray) -> np.ndarray:
        """Level plate at the height the mean rest length would give a straight strut."""
        rest, _ = self.struts.rest_length(joints, self.wear_hours)
        home = self.struts.plate_anchors - self.struts.base_anchors
        horizontal_sq = float(np.mean(np.sum(home[:, :2] ** 2, axis=1)))
        poses = np.zeros((len(joints), 6))
        poses[:, 2] = np.sqrt(np.maximum(rest.mean(axis=1) ** 2 - horizontal_sq, 1e-4))
        return poses


def equilibrium(
    joints: np.ndarray,
    plant: Plant,
    initial: np.ndarray | None = None,
    hysteresis: np.ndarray | None = None,
    tolerance_n: float = 1e-7,
    max_iterations: int = 60,
) -> EquilibriumResult:
    """Static equilibrium poses for (N, 6) joint angles (rad): damped batched Newton.

    ``tolerance_n`` bounds the weighted residual (forces in N, moments in N m times 10).
    ``hysteresis`` is the Bouc-Wen state per strut (N, 6); None loads each strut monotonically
    from rest. Rows that converge stop iterating, so the cost follows the hard cases.
    """
    joints = np.atleast_2d(np.asarray(joints, dtype=float))
    n = len(joints)
    poses = plant.initial_guess(joints) if initial is None else np.array(initial, dtype=float)
    hyst_all = None if hysteresis is None else np.atleast_2d(hysteresis)
    residual, _ = plant.wrench(poses, joints, hyst_all)
    merit = np.max(np.abs(residual) * RESIDUAL_WEIGHTS, axis=1)
    active = merit > tolerance_n
    iterations = 0
    eye = np.eye(6) * FD_STEP
    while active.any() and iterations < max_iterations:
        iterations += 1
        idx = np.flatnonzero(active)
        x, q, r0 = poses[idx], joints[idx], residual[idx]
        h = None if hyst_all is None else hyst_all[idx]
        m = len(idx)
        probes = (x[:, None, :] + eye[None, :, :]).reshape(-1, 6)
        rep = lambda a: None if a is None else np.repeat(a, 6, axis=0)  # noqa: E731
        perturbed, _ = plant.wrench(probes, np.repeat(q, 6, axis=0), rep(h))
        jac = (perturbed.reshape(m, 6, 6) - r0[:, None, :]) / FD_STEP  # [row, column j, wrench]
        jac = np.swapaxes(jac, 1, 2)
        try:
            step = np.linalg.solve(jac, -r0[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.linalg.lstsq(jac.reshape(-1, 6), -r0.reshape(-1), rcond=None)[0]
        step = np.nan_to_num(step)
        step *= np.min(MAX_STEP / np.maximum(np.abs(step), 1e-30), axis=1, keepdims=True).clip(
            max=1.0)
        # Backtracking: halve the step where the weighted residual grew.
        alpha = np.ones(m)
        old_merit = merit[idx]
        for _ in range(5):
            trial = x + alpha[:, None] * step
            r_trial, _ = plant.wrench(trial, q, h)
            new_merit = np.max(np.abs(r_trial) * RESIDUAL_WEIGHTS, axis=1)
            worse = new_merit > old_merit
            if not worse.any():
                break
            alpha = np.where(worse, alpha * 0.5, alpha)
        poses[idx] = trial
        residual[idx] = r_trial
        merit[idx] = new_merit
        active = merit > tolerance_n
    _, state = plant.wrench(poses, joints, hyst_all)
    return EquilibriumResult(poses, ~active, state.buckled, merit, iterations, state.tension)
