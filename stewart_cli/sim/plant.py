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
modal, each mode damped by the kind of motion it is made of (sway, heave, tilt, yaw); the
resonances come out of the stiffness and inertia.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from stewart_cli.config import PlatformConfig
from stewart_cli.geometry import GRAVITY, rotation_matrix, skew
from stewart_cli.sim.linear import rate_scale, zero_order_hold
from stewart_cli.sim.params import PlateParams, SimConfig
from stewart_cli.sim.strut import StrutProperties, StrutSet, StrutState

FD_STEP = 1e-6  # m and rad: forward-difference step of the Newton and linearisation Jacobians
# Residual weights: a moment of 1 N m counts like a force of 10 N (lever arms of ~0.1 m).
RESIDUAL_WEIGHTS = np.array([1.0, 1.0, 1.0, 10.0, 10.0, 10.0])
MAX_STEP = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])  # m and rad per Newton iteration
PROBES = np.eye(18) * FD_STEP  # the linearisation's perturbations of (pose, joints, offset)


@dataclass(frozen=True, slots=True)
class EquilibriumResult:
    """Static equilibria of a batch of servo commands."""

    poses: np.ndarray  # (N, 6) x, y, z (m), roll, pitch, yaw (rad)
    converged: np.ndarray  # (N,) bool
    buckled: np.ndarray  # (N, 6) bool, per strut
    residual: np.ndarray  # (N,) max weighted |wrench| (N) at the returned pose
    iterations: int
    tension: np.ndarray  # (N, 6) N, strut axial forces at equilibrium
    # (N,) bool: the tangent stiffness there is positive definite, so the equilibrium is an
    # energy minimum the plate returns to (Lagrange-Dirichlet). It includes the geometric
    # stiffness of compressed struts and the payload's weight above the plate (an inverted
    # pendulum): an unstable equilibrium is one the platform cannot hold, it tips away.
    stable: np.ndarray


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
        self, poses: np.ndarray, joints: np.ndarray, hysteresis_offset: np.ndarray | None = None
    ) -> tuple[np.ndarray, StrutState]:
        """(N, 6) net wrench on the plate (struts plus gravity) and the strut state."""
        state = self.struts.evaluate(poses, joints, self.wear_hours, hysteresis_offset)
        weight = self.mass * GRAVITY
        total = state.wrench.copy()
        total[:, 2] -= weight
        # Gravity moment: r_com x (0, 0, -W) with r_com = R e_z h, i.e. h * (-W R21, W R20, 0).
        # The angles' cosines and sines in one call each (the same values as column by column).
        cos, sin = np.cos(poses[:, 3:]), np.sin(poses[:, 3:])
        h = self.com_height
        r20 = cos[:, 2] * sin[:, 1] * cos[:, 0] + sin[:, 2] * sin[:, 0]
        r21 = sin[:, 2] * sin[:, 1] * cos[:, 0] - cos[:, 2] * sin[:, 0]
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
        roll, pitch, yaw = pose[3:].tolist()
        rot = rotation_matrix(roll, pitch, yaw)
        # rot @ diag(I) @ rot.T and rot @ (0, 0, h), without the diagonal matrix and the
        # vector: the same products (a linearisation's mass matrix was 30 us of small calls).
        body = np.array([p.inertia_xx_kg_m2, p.inertia_yy_kg_m2, p.inertia_zz_kg_m2])
        r_com = rot[:, 2] * self.com_height
        mass_kg = self.mass
        inertia = (rot * body) @ rot.T + mass_kg * (r_com @ r_com * np.eye(3)
                                                    - np.outer(r_com, r_com))
        # omega = E @ (roll_dot, pitch_dot, yaw_dot) for R = Rz(yaw) Ry(pitch) Rx(roll).
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        rate_map = np.array([[cy * cp, -sy, 0.0], [sy * cp, cy, 0.0], [-sp, 0.0, 1.0]])
        arm = skew(r_com)
        mass = np.zeros((6, 6))
        mass[:3, :3] = mass_kg * np.eye(3)
        mass[:3, 3:] = -mass_kg * arm @ rate_map
        mass[3:, :3] = mass_kg * arm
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
    hysteresis_offset: np.ndarray | None = None,
    tolerance_n: float = 1e-7,
    max_iterations: int = 60,
) -> EquilibriumResult:
    """Static equilibrium poses for (N, 6) joint angles (rad): damped batched Newton.

    ``tolerance_n`` bounds the weighted residual (forces in N, moments in N m times 10).
    ``hysteresis_offset`` is the Bouc-Wen state minus the strain per strut (N, 6); None loads
    each strut monotonically from rest. Rows that converge stop iterating, so the cost follows the
    hard cases.
    """
    joints = np.atleast_2d(np.asarray(joints, dtype=float))
    poses = plant.initial_guess(joints) if initial is None else np.array(initial, dtype=float)
    hyst_all = None if hysteresis_offset is None else np.atleast_2d(hysteresis_offset)
    residual, _ = plant.wrench(poses, joints, hyst_all)
    merit = np.max(np.abs(residual) * RESIDUAL_WEIGHTS, axis=1)
    active = merit > tolerance_n
    iterations = 0
    while active.any() and iterations < max_iterations:
        iterations += 1
        idx = np.flatnonzero(active)
        x, q, r0 = poses[idx], joints[idx], residual[idx]
        h = None if hyst_all is None else hyst_all[idx]
        m = len(idx)
        jac = _jacobian(plant, x, q, h, r0)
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
    final, state = plant.wrench(poses, joints, hyst_all)
    stiffness = -_jacobian(plant, poses, joints, hyst_all, final)
    lowest = np.linalg.eigvalsh(0.5 * (stiffness + np.swapaxes(stiffness, 1, 2)))[:, 0]
    return EquilibriumResult(poses, ~active, state.buckled, merit, iterations, state.tension,
                             lowest > 0.0)


def _jacobian(plant: Plant, poses: np.ndarray, joints: np.ndarray,
              hysteresis_offset: np.ndarray | None, wrench: np.ndarray) -> np.ndarray:
    """(N, 6, 6) d wrench / d pose by forward differences, batched over rows."""
    m = len(poses)
    probes = (poses[:, None, :] + np.eye(6)[None, :, :] * FD_STEP).reshape(-1, 6)
    offset = None if hysteresis_offset is None else np.repeat(hysteresis_offset, 6, axis=0)
    perturbed, _ = plant.wrench(probes, np.repeat(joints, 6, axis=0), offset)
    jac = (perturbed.reshape(m, 6, 6) - wrench[:, None, :]) / FD_STEP  # [row, column j, wrench]
    return np.swapaxes(jac, 1, 2)


# Inputs a plate linearisation holds over a chunk: the Bouc-Wen state and the strain (their
# difference is the hysteresis offset the linear plate holds) and a 1 for the affine terms.
N_HELD = 13


# (pose, joints, held inputs) -> (pose, joints, hysteresis offset = Bouc-Wen - strain), the
# point's deviation to be put in the last column (PlateDynamics._deviation).
DEVIATION = np.zeros((18, 12 + N_HELD))
DEVIATION[:12, :12] = np.eye(12)
DEVIATION[12:, 12:18], DEVIATION[12:, 18:24] = np.eye(6), -np.eye(6)


@dataclass(frozen=True, slots=True)
class AbsoluteMaps:
    """A plate linearisation on absolute pose, rate and joints: z' = a z + b_joint q +
    b_held h, acceleration = acc_state z + acc_joint q + acc_held h, with z = (pose, rate),
    q the joints during the step and h the N_HELD held inputs (Bouc-Wen, strain, 1)."""

    a: np.ndarray  # (12, 12)
    b_joint: np.ndarray  # (12, 6)
    b_held: np.ndarray  # (12, N_HELD)
    acc_state: np.ndarray  # (6, 12)
    acc_joint: np.ndarray  # (6, 6)
    acc_held: np.ndarray  # (6, N_HELD)


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Plate motion over one chunk of physics steps (row k: after step k + 1)."""

    motion: np.ndarray  # (n, 18) pose, pose-coordinate rate and acceleration side by side

    @property
    def poses(self) -> np.ndarray:
        return self.motion[:, :6]


# PlateDynamics.final_map's rows: strut strain, servo load torque, trust and buckling tests.
FINAL_STRAIN, FINAL_TORQUE, FINAL_TESTS = slice(0, 6), slice(6, 12), slice(12, None)

# A linearisation's trust region: pose (m, rad), joints (rad) and hysteresis offset (strain).
# The wrench is linear in the offset but for the buckling plateau and the offset's coefficient
# moving with pose and joints, so its bound is loose: 2e-2 (was 2e-3, 95 % of a raster hold's
# re-linearisations) keeps a raster hold's rest pose within 0.44 mm of a twin with every bound 20
# times tighter, now that the servos' load torque follows the linearisation (docs/NOTES.md,
# "Third speed round"; 3e-2: 0.78 mm for no fewer); the joints' bound is what the extension
# law's curvature needs (twice as wide: 0.6 mm).
TRUST = np.array([5e-3] * 3 + [0.05] * 3 + [0.25] * 6 + [2e-2] * 6)
# rad: how far toward their goal the joints of a new linearisation point lie (PlateDynamics.settle)
LOOK_AHEAD = 0.8 * TRUST[6]
# Deviation (18) -> the trust-region tests before their bound of 1: above and below.
TRUST_TESTS = np.vstack([np.diag(1.0 / TRUST), -np.diag(1.0 / TRUST)])


class PlateDynamics:
    """Rigid plate on the strut wrenches: exact discretisation around a moving linearisation.

    The state is the pose, its rate and the struts' Bouc-Wen states; within a chunk each strut
    responds with its small-motion stiffness and the chunk's Bouc-Wen update carries the
    history (the offset of the state from the strain) into the next chunk. ``advance`` takes
    the joint angles of each 1 ms step and returns the plate trajectory (one compiled loop over
    the chunk's steps, ``_run_plate``).
    The model is re-linearised (a full nonlinear strut evaluation) whenever the pose, the joints
    or the hysteresis leave the trust region, when a strut's estimated load crosses its
    critical load, and when the payload or wear changes, so the nonlinear statics decide the
    resting pose and the buckling flags. Within the trust region the neglected second-order
    terms stay near 1 N (of ~10 N weight) during fast motion, and vanish at rest.
    """

    def __init__(self, plant: Plant, joints: np.ndarray, dt: float):
        self.plant = plant
        self.dt = dt
        eq = equilibrium(joints[None, :], plant)
        self.pose = eq.poses[0].copy()
        self.rate = np.zeros(6)
        state = plant.struts.evaluate(eq.poses, joints[None, :], plant.wear_hours)
        self.strain = state.strain[0]
        self.hysteresis = plant.struts.monotonic_hysteresis(self.strain)
        self.linearise(joints)

    # ------------------------------------------------------------------ linearisation
    def linearise(self, joints: np.ndarray, ahead: np.ndarray | None = None) -> None:
        """Linearise at the present pose and hysteresis offset and at joints ``ahead`` (the
        present ``joints`` if None); the present strain and load torque are the linearisation's
        at the present joints."""
        plant, x0 = self.plant, self.pose.copy()
        offset = self.hysteresis - self.strain  # held fixed by the linear model
        q0 = np.asarray(joints if ahead is None else ahead, dtype=float).copy()
        # Row 0 the point, rows 1-6, 7-12, 13-18 one pose, joint, offset coordinate perturbed.
        probes = np.empty((19, 18))
        probes[:] = np.concatenate([x0, q0, offset])
        probes[1:] += PROBES
        wrench, state = plant.wrench(probes[:, :6], probes[:, 6:12], probes[:, 12:])
        w0 = wrench[0]
        jac = (wrench[1:] - w0).T / FD_STEP  # (6, 18): d wrench / d (pose, joints, offset)
        mass = plant.mass_matrix(x0)
        inv_mass = np.linalg.inv(mass)
        stiffness = -jac[:, :6]
        damping = _modal_damping(mass, stiffness, plant.sim.strut.motion_damping_ratios)
        # s = (pose - x0, rate); u = (joints - q0, offset - offset0, wrench at (x0, q0, offset0)).
        cont_a = np.zeros((12, 12))
        cont_a[:6, 6:] = np.eye(6)
        cont_a[6:, :6] = -inv_mass @ stiffness
        cont_a[6:, 6:] = -inv_mass @ damping
        cont_b = np.zeros((12, 18))
        cont_b[6:, :12] = inv_mass @ jac[:, 6:]
        cont_b[6:, 12:] = inv_mass
        self.discrete = zero_order_hold(cont_a, cont_b, self.dt, rate_scale(cont_a[6:, :6]))
        self.acceleration_map = cont_a[6:], cont_b[6:]
        # The linearisation point.
        self.x0, self.q0, self.offset0, self.w0 = x0, q0, offset, w0
        self.strain = state.strain[0]
        self.tension = state.tension[0]
        # Strain, the servos' load torque and the compressive load, linear in (pose, joints,
        # offset) deviations: one product.
        self.response = np.zeros((18, 18))
        self.response[:6, :12] = (state.strain[1:13] - state.strain[0]).T / FD_STEP
        self.response[6:12] = (state.servo_torque[1:] - state.servo_torque[0]).T / FD_STEP
        self.response[12:] = -(state.tension[1:] - state.tension[0]).T / FD_STEP
        self.response0 = np.concatenate([self.strain, state.servo_torque[0], -self.tension])
        self.critical_load = state.critical_load[0]
        self.servo_torque = state.servo_torque[0]
        self.buckled = state.buckled[0]
        if ahead is not None:
            behind = np.asarray(joints, dtype=float) - q0
            self.strain = self.strain + self.response[:6, 6:12].dot(behind)
            self.servo_torque = self.servo_torque + self.response[6:12, 6:12].dot(behind)
        self._modes = inv_mass @ stiffness
        self._linearised_for = (plant.payload_kg, plant.wear_hours)
        deviation = self._deviation()
        self.absolute = self._absolute(deviation[12:, 12:])
        self.final_map = self._final_map(deviation)

    def _absolute(self, offset: np.ndarray) -> AbsoluteMaps:
        """The linearisation in absolute coordinates (see AbsoluteMaps): the point's affine
        terms folded into the held input 1; ``offset`` maps the held inputs to the hysteresis
        offset's deviation."""
        a, b = self.discrete
        acc_state, acc_input = self.acceleration_map
        b_joint, acc_joint = b[:, :6], acc_input[:, :6]
        b_held, acc_held = b[:, 6:12] @ offset, acc_input[:, 6:12] @ offset
        affine = b[:, 12:].dot(self.w0) - a[:, :6].dot(self.x0) - b_joint.dot(self.q0)
        affine[:6] += self.x0
        b_held[:, -1] += affine
        acc_held[:, -1] += (acc_input[:, 12:].dot(self.w0) - acc_state[:, :6].dot(self.x0)
                            - acc_joint.dot(self.q0))
        return AbsoluteMaps(a, b_joint, b_held, acc_state, acc_joint, acc_held)

    def _deviation(self) -> np.ndarray:
        """(18, 12 + N_HELD): (pose, joints, held inputs) -> deviation from the point, (pose,
        joints, hysteresis offset) - (x0, q0, offset0); its last column is the point's."""
        deviation = DEVIATION.copy()
        deviation[:, -1] = np.concatenate([self.x0, self.q0, self.offset0])
        deviation[:, -1] *= -1.0
        return deviation

    def _final_map(self, deviation: np.ndarray) -> np.ndarray:
        """(54, 12 + N_HELD): (end pose, last joints, held inputs) -> the strut strain and the
        servos' load torque (FINAL_STRAIN, FINAL_TORQUE), then tests that are positive when a
        chunk left the trust region or a strut's load crossed its critical load
        (FINAL_TESTS)."""
        side = np.where(self.buckled, -1.0, 1.0)  # a crossing makes side*(load-crit) > 0
        on_deviation = np.concatenate([self.response[:12], TRUST_TESTS,
                                       side[:, None] * self.response[12:]])
        final = on_deviation @ deviation
        # Constant parts: strain and torque at the point, the trust bound of 1, the load margin.
        final[:12, -1] += self.response0[:12]
        final[12:48, -1] -= 1.0
        final[48:, -1] += side * (self.response0[12:] - self.critical_load)
        return final

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies at the linearisation point, ascending."""
        return np.sort(np.sqrt(np.abs(np.linalg.eigvals(self._modes))) / (2 * np.pi))

    # ------------------------------------------------------------------ simulation
    def advance(self, joints: np.ndarray, goal: np.ndarray | None = None) -> Trajectory:
        """Integrate over (n, 6) joint angles (one row per step, n <= REST_CHUNK): the
        trajectory, then the strain and load torque at its end and the trust-region and
        buckling tests. ``goal``: where the joints are heading (see ``settle``)."""
        if not self.is_current():
            self.linearise(joints[0])
        m = self.absolute
        motion, final = np.empty((len(joints), 18)), np.empty(len(self.final_map))
        _run_plate(m.a, m.b_joint, m.b_held, m.acc_state, m.acc_joint, m.acc_held,
                   self.final_map, self.pose, self.rate, self.hysteresis, self.strain, joints,
                   motion, final)
        self.settle(motion[-1, :6], motion[-1, 6:12], final[FINAL_STRAIN], final[FINAL_TORQUE],
                    bool((final[FINAL_TESTS] > 0.0).any()), joints[-1], goal)
        return Trajectory(motion)

    def is_current(self) -> bool:
        """Whether the linearisation was made for the present payload and wear."""
        payload, wear = self._linearised_for
        return payload == self.plant.payload_kg and wear == self.plant.wear_hours

    def settle(self, pose: np.ndarray, rate: np.ndarray, strain: np.ndarray,
               servo_torque: np.ndarray, left: bool, joints: np.ndarray,
               goal: np.ndarray | None = None) -> None:
        """Take the state at the end of a chunk: pose, rate, strut strain and the load torque
        the servos hold over the next chunk; update the hysteresis; re-linearise if the chunk
        ``left`` the trust region or a strut crossed its critical load.

        The new point's joints are ``joints`` moved up to LOOK_AHEAD toward ``goal``: a slewing
        servo then crosses the whole trust region instead of half of it, and a servo near its
        goal is linearised where it will rest (a quarter fewer re-linearisations in a raster
        hold; docs/NOTES.md, "Third speed round").

        The load torque follows the linearisation chunk by chunk: held from one
        re-linearisation to the next, it set the servos' resting angles by where the last one
        happened to fall (up to 1.8 mm of rest pose after a raster hold), which is what kept
        the trust region tight."""
        self.pose, self.rate, self.servo_torque = pose, rate, servo_torque
        self._update_hysteresis(strain)
        if left:
            self.linearise(joints, None if goal is None else
                           joints + np.clip(goal - joints, -LOOK_AHEAD, LOOK_AHEAD))

    def _update_hysteresis(self, strain: np.ndarray) -> None:
        """Bouc-Wen over the chunk's strain increment (rate independent)."""
        self.hysteresis = self.plant.struts.hysteresis_step(self.hysteresis, strain - self.strain)
        self.strain = strain


def _modal_damping(mass: np.ndarray, stiffness: np.ndarray, ratios: np.ndarray) -> np.ndarray:
    """Damping matrix giving each mode of (mass, stiffness) the damping of the motion it is.

    ``ratios`` are damping ratios per pose coordinate (x, y, z, roll, pitch, yaw); a mode's
    ratio is their mean weighted by the mode's kinetic energy in each coordinate. The struts
    dissipate differently in each kind of motion (sway bends the HSAs, heave and tilt stretch
    them, yaw twists them), so a sway mode can ring while a tilt mode of the same plate is
    well damped: the paper's sweeps show resonant peaks where uniform damping shows none.
    """
    values, vectors = np.linalg.eig(np.linalg.solve(mass, stiffness))
    omega = np.sqrt(np.abs(values.real))
    shape = vectors.real
    energy = shape * (mass @ shape)  # (coordinate, mode): the kinetic energy's split
    share = np.clip(energy, 0.0, None)
    share /= np.maximum(share.sum(axis=0), 1e-300)
    zeta = ratios @ share
    # V diag(d) V^-1 with the diagonal as a column scaling: the same products, two calls fewer.
    modal = (vectors * (2.0 * zeta * omega)) @ np.linalg.inv(vectors)
    return (mass @ modal).real


@njit("void(f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:], f8[:], "
       "f8[:], f8[:], f8[:, :], f8[:, :], f8[:])", cache=True)
def _run_plate(a: np.ndarray, b_joint: np.ndarray, b_held: np.ndarray, acc_state: np.ndarray,
               acc_joint: np.ndarray, acc_held: np.ndarray, final_map: np.ndarray,
               pose: np.ndarray, rate: np.ndarray, hysteresis: np.ndarray, strain: np.ndarray,
               joints: np.ndarray, motion: np.ndarray, final: np.ndarray) -> None:
    """One chunk of the linearised plate (AbsoluteMaps), compiled: fills ``motion`` (n, 18:
    pose and rate after each step, acceleration during it) and ``final`` (the final map on the
    end pose, the last joints and the held inputs). Step by step: twenty steps of a 12-state
    recursion are a tenth of the arithmetic of the stacked n-step map, and compiled they cost
    less than the numpy calls that would assemble its input."""
    steps, states, n_held = len(joints), len(a), len(b_held[0])
    held = np.empty(n_held)
    held[:6], held[6:12], held[12] = hysteresis, strain, 1.0
    drive, drive_acc = np.zeros(states), np.zeros(6)  # the held inputs' part of each step
    for c in range(n_held):
        for r in range(states):
            drive[r] += b_held[r, c] * held[c]
        for r in range(6):
            drive_acc[r] += acc_held[r, c] * held[c]
    state = np.empty(states)
    state[:6], state[6:] = pose, rate
    for k in range(steps):
        after = drive.copy()
        for r in range(states):
            total = after[r]
            for c in range(states):
                total += a[r, c] * state[c]
            for c in range(6):
                total += b_joint[r, c] * joints[k, c]
            after[r] = total
        for r in range(6):
            total = drive_acc[r]
            for c in range(states):
                total += acc_state[r, c] * after[c]
            for c in range(6):
                total += acc_joint[r, c] * joints[k, c]
            motion[k, states + r] = total
        motion[k, :states] = after
        state = after
    for r in range(len(final)):
        total = 0.0
        for c in range(6):
            total += final_map[r, c] * state[c] + final_map[r, 6 + c] * joints[steps - 1, c]
        for c in range(n_held):
            total += final_map[r, 12 + c] * held[c]
        final[r] = total
