"""Six soft HSA struts: the wrench they put on the plate for a batch of poses and servo twists.

Each HSA is clamped at both ends (no ball joints). Its bottom end sits on the servo horn and
points along the strut's home direction; its top end is clamped to the plate and turns with it.
The strut is modelled as a quasi-static elastic element with four parts:

- axial: a spring on a twist-dependent rest length ``L0(phi)`` (about linear, slightly convex,
  saturating near full extension), stiffness rising with twist, Bouc-Wen hysteresis on the axial
  strain, and a buckling plateau past a critical compressive load;
- bending: a clamped-clamped Timoshenko beam between the two end tangents (stiffness falling
  with twist), which is what lets the platform reach every raster combination: a strut whose
  rest length disagrees with the rigid geometry bends and compresses instead of failing;
- torsion: the plate's rotation about a strut's axis twists its top end; through the HSA's
  handedness that twist also adds to (or takes from) the servo twist, changing the rest length;
- servo torque: what the servo must supply to hold its twist (intrinsic twisting stiffness plus
  the axial load through the extension law), from which the servo model draws current.

Moments are about the plate origin, in the base frame. The wrench is the gradient of the elastic
energy (leaving out the slow twist dependence of the stiffnesses; hysteresis and the buckling
plateau are not conservative anyway), so Newton on it behaves as on an energy minimum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from stewart_cli.config import PlatformConfig
from stewart_cli.sim.params import StrutParams

HYSTERESIS_STEP = 5e-4  # strain per explicit Bouc-Wen sub-step


@dataclass(frozen=True, slots=True)
class StrutState:
    """Everything the plant, the servos and the fault logic need from one strut evaluation."""

    wrench: np.ndarray  # (N, 6) force (N) and moment about the plate origin (N m) on the plate
    tension: np.ndarray  # (N, 6) N, axial force, positive pulling the plate down
    length: np.ndarray  # (N, 6) m, anchor-to-anchor chord
    rest_length: np.ndarray  # (N, 6) m
    strain: np.ndarray  # (N, 6) axial strain (L - L0) / L0
    buckled: np.ndarray  # (N, 6) bool, compressive load past the critical load
    critical_load: np.ndarray  # (N, 6) N, the critical compressive load at this twist
    servo_torque: np.ndarray  # (N, 6) N m the servo supplies to hold its twist
    units: np.ndarray  # (N, 6, 3) chord directions
    arms: np.ndarray  # (N, 6, 3) plate anchors relative to the plate origin, base frame


@dataclass(frozen=True, slots=True)
class StrutProperties:
    """Per-strut values after manufacturing scatter; wear is applied on top at evaluation."""

    rest_length_at_zero: np.ndarray  # (6,) m
    extension_per_rad: np.ndarray  # (6,) m/rad
    stiffness_scale: np.ndarray  # (6,) multiplies axial and bending stiffness

    @classmethod
    def sample(cls, params: StrutParams, rng: np.random.Generator) -> StrutProperties:
        return cls(
            params.rest_length_at_zero_m + params.scatter_length_m * rng.standard_normal(6),
            params.extension_per_rad_m * (1 + params.scatter_extension_fraction
                                          * rng.standard_normal(6)),
            1 + params.scatter_stiffness_fraction * rng.standard_normal(6),
        )


class StrutSet:
    """The six struts of one platform: geometry from the calibration, physics from sim.toml."""

    def __init__(self, config: PlatformConfig, params: StrutParams, properties: StrutProperties):
        anchors = config.geometry.anchors()
        self.params = params
        self.properties = properties
        self.base_anchors = anchors.base
        self.plate_anchors = anchors.plate
        home_vectors = anchors.strut_vectors(config.home.pose())
        # Clamp axes: the straight strut at home, fixed in the base (bottom) and plate (top).
        self.axes = home_vectors / np.linalg.norm(home_vectors, axis=1, keepdims=True)
        self.handedness = np.asarray(config.servos.directions, dtype=float)
        p = params
        phi = p.shear_flexibility
        self._bend_diag = (4.0 + phi) / (1.0 + phi)
        self._bend_off = (2.0 - phi) / (1.0 + phi)
        self._bw_total = p.hysteresis_beta + p.hysteresis_gamma
        self._law = np.array([  # the kernel's material constants, in its order (_evaluate)
            p.extension_convexity_m_per_rad2, p.extension_saturation_m,
            p.axial_stiffness_n_per_m, p.axial_stiffness_gain_per_rad, self._bw_total,
            p.hysteresis_alpha, p.buckling_load_n, p.buckling_load_drop_per_rad,
            p.buckling_smoothing_n, p.post_buckling_stiffness_fraction, p.bending_stiffness_nm2,
            p.bending_residual_fraction, p.bending_decay_rad, self._bend_diag, self._bend_off,
            p.twist_torque_nm_per_rad, p.torsion_stiffness_nm_per_rad])
        self._strut_rows: tuple[float, np.ndarray] = (math.nan, np.empty((4, 6)))

    # ------------------------------------------------------------------ material laws
    def wear_fraction(self, wear_hours: float) -> float:
        """0 for a new strut, approaching 1 as it wears in (exponential in operating hours)."""
        return 1.0 - math.exp(-wear_hours / self.params.wear_time_constant_h)

    def rest_length(self, twist: np.ndarray, wear_hours: float) -> tuple[np.ndarray, np.ndarray]:
        """Rest length L0 and dL0/dphi for twist ``phi`` (rad): tanh-saturated convex law."""
        p, props = self.params, self.properties
        raw = props.extension_per_rad * twist + p.extension_convexity_m_per_rad2 * twist**2
        draw = props.extension_per_rad + 2.0 * p.extension_convexity_m_per_rad2 * twist
        th = np.tanh(raw / p.extension_saturation_m)
        base = props.rest_length_at_zero + p.wear_lengthening_m * self.wear_fraction(wear_hours)
        return base + p.extension_saturation_m * th, (1.0 - th * th) * draw

    def monotonic_hysteresis(self, strain: np.ndarray) -> np.ndarray:
        """Bouc-Wen state after loading monotonically from rest to ``strain`` (n = 1)."""
        total = self._bw_total
        if total == 0.0:
            return strain
        return np.sign(strain) * -np.expm1(-total * np.abs(strain)) / total

    def hysteresis_step(self, z: np.ndarray, total: np.ndarray) -> np.ndarray:
        """Bouc-Wen (n = 1, A = 1) over a strain increment ``total``, in explicit sub-steps
        small enough for the update (beta * sub-step well below 1):
        dz = de - beta |de| z - gamma de |z| per sub-step (rate independent).

        Compiled, strut by strut (the twin calls it once per chunk on six struts): the same
        IEEE operations as on arrays, without five numpy calls per sub-step."""
        p = self.params
        return _bouc_wen(z, total, p.hysteresis_beta, p.hysteresis_gamma)

    # ------------------------------------------------------------------ evaluation
    def evaluate(
        self,
        poses: np.ndarray,
        joints: np.ndarray,
        wear_hours: float,
        hysteresis_offset: np.ndarray | None = None,
    ) -> StrutState:
        """Strut wrenches for (N, 6) poses and (N, 6) calibrated joint angles (rad).

        ``hysteresis_offset`` is the Bouc-Wen state minus the strain, per strut: held fixed, the
        strut is as stiff as for small motions (z follows the strain), and the offset carries the
        history. None means the state reached by loading monotonically from rest (the statics'
        definition of equilibrium).

        Compiled, pose by pose and strut by strut (``_evaluate``): a linearisation's 19 probes
        spent about 200 numpy calls on arrays of a hundred numbers, which is what a
        re-linearisation cost (docs/NOTES.md, "The struts compiled").
        """
        poses = _rows(poses, np.shape(poses))
        joints = _rows(joints, poses.shape)
        n = len(poses)
        offset = (np.zeros((n, 6)) if hysteresis_offset is None else
                  _rows(hysteresis_offset, poses.shape))
        out = StrutState(np.empty((n, 6)), *(np.empty((n, 6)) for _ in range(4)),
                         np.empty((n, 6), dtype=np.bool_), np.empty((n, 6)), np.empty((n, 6)),
                         np.empty((n, 6, 3)), np.empty((n, 6, 3)))
        _evaluate(poses, joints, offset, hysteresis_offset is not None, self.plate_anchors,
                  self.base_anchors, self.axes, self._per_strut(wear_hours), self._law,
                  out.wrench, out.tension, out.length, out.rest_length, out.strain, out.buckled,
                  out.critical_load, out.servo_torque, out.units, out.arms)
        return out

    def _per_strut(self, wear_hours: float) -> np.ndarray:
        """The kernel's per-strut rows (see ``_evaluate``) at ``wear_hours``, kept for the
        last wear asked (a twin's wear is fixed for its life)."""
        if self._strut_rows[0] != wear_hours:
            p, props = self.params, self.properties
            wear = self.wear_fraction(wear_hours)
            softness = (1.0 - p.wear_softening_fraction * wear) * props.stiffness_scale
            self._strut_rows = (wear_hours, np.stack([
                props.rest_length_at_zero + p.wear_lengthening_m * wear, props.extension_per_rad,
                softness, self.handedness * p.yaw_twist_coupling]))
        return self._strut_rows[1]


def _rows(values: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``values`` as a writable C-ordered float array of ``shape`` (the compiled kernel's
    types), copied only when it is not one already (a broadcast row, a read-only view)."""
    values = np.asarray(values, dtype=float)
    if values.shape != shape:
        values = np.broadcast_to(values, shape)
    return np.require(values, requirements=["C", "W"])


@njit("f8[:](f8[:], f8[:], f8, f8)", cache=True)
def _bouc_wen(z: np.ndarray, total: np.ndarray, beta: float, gamma: float) -> np.ndarray:
    """StrutSet.hysteresis_step's sub-stepped update (see there)."""
    substeps = 1 + int(np.abs(total).max() / HYSTERESIS_STEP)
    beta = beta / substeps
    out = np.empty(len(z))
    for i in range(len(z)):
        state, strain = z[i], total[i]
        increment = strain / substeps if substeps > 1 else strain
        decay, spread = 1.0 - beta * abs(strain), gamma * increment
        for _ in range(substeps):
            state = decay * state + increment - spread * abs(state)
        out[i] = state
    return out


@njit("void(f8, f8, f8, f8, f8, f8, f8[:])", cache=True, inline="always")
def _cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, out: np.ndarray
            ) -> None:
    out[0] = a1 * b2 - a2 * b1
    out[1] = a2 * b0 - a0 * b2
    out[2] = a0 * b1 - a1 * b0


@njit("void(f8[:, :], f8[:, :], f8[:, :], b1, f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:], "
      "f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:, :], b1[:, :], f8[:, :], f8[:, :], "
      "f8[:, :, :], f8[:, :, :])", cache=True)
def _evaluate(poses: np.ndarray, joints: np.ndarray, offset: np.ndarray, use_offset: bool,
              plate_anchors: np.ndarray, base_anchors: np.ndarray, axes: np.ndarray,
              per_strut: np.ndarray, law: np.ndarray, wrench: np.ndarray, tension: np.ndarray,
              length: np.ndarray, rest_length: np.ndarray, strain: np.ndarray,
              buckled: np.ndarray, critical_load: np.ndarray, servo_torque: np.ndarray,
              units: np.ndarray, arms: np.ndarray) -> None:
    """StrutSet.evaluate's physics for each pose and strut (see the module's docstring).

    ``use_offset`` False: the monotonic hysteresis, not ``offset``. ``per_strut`` rows: rest
    length at zero twist with wear, extension per rad, stiffness softness, yaw-twist coupling
    with handedness (StrutSet._per_strut). ``law``: StrutSet._law's constants, in order."""
    (convexity, saturation, axial, axial_gain, bw_total, alpha, buckling,
     buckling_drop, smoothing, post_buckling, bending, residual, decay, bend_diag, bend_off,
     twist_torque, torsion) = law
    rot = np.empty((3, 3))
    work = np.empty((9, 3))
    arm, top, u, th_b, th_t, m_b, m_t, g, grad_t = (work[0], work[1], work[2], work[3],
                                                     work[4], work[5], work[6], work[7], work[8])
    for n in range(len(poses)):
        roll, pitch, yaw = poses[n, 3], poses[n, 4], poses[n, 5]
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        rot[0, 0], rot[0, 1], rot[0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        rot[1, 0], rot[1, 1], rot[1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        rot[2, 0], rot[2, 1], rot[2, 2] = -sp, cp * sr, cp * cr
        # The plate rotation's quaternion (w, x, y, z): its part along a clamp axis is the
        # top clamp's twist (swing-twist split).
        hcr, hsr = math.cos(0.5 * roll), math.sin(0.5 * roll)
        hcp, hsp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
        hcy, hsy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        qw = hcr * hcp * hcy + hsr * hsp * hsy
        qx = hsr * hcp * hcy - hcr * hsp * hsy
        qy = hcr * hsp * hcy + hsr * hcp * hsy
        qz = hcr * hcp * hsy - hsr * hsp * hcy
        force_x = force_y = force_z = moment_x = moment_y = moment_z = 0.0
        for k in range(6):
            ax, ay, az = axes[k, 0], axes[k, 1], axes[k, 2]
            for i in range(3):
                arm[i] = (rot[i, 0] * plate_anchors[k, 0] + rot[i, 1] * plate_anchors[k, 1]
                          + rot[i, 2] * plate_anchors[k, 2])
                top[i] = rot[i, 0] * ax + rot[i, 1] * ay + rot[i, 2] * az
                u[i] = arm[i] + poses[n, i] - base_anchors[k, i]
            chord = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            for i in range(3):
                u[i] /= chord
            top_twist = 2.0 * math.atan2(qx * ax + qy * ay + qz * az, qw)
            coupling = per_strut[3, k]
            twist = joints[n, k] + coupling * top_twist
            loaded_twist = max(twist, 0.0)

            # Axial: the extension law, hysteresis and the buckling plateau.
            raw = per_strut[1, k] * twist + convexity * twist * twist
            th = math.tanh(raw / saturation)
            rest = per_strut[0, k] + saturation * th
            drest = (1.0 - th * th) * (per_strut[1, k] + 2.0 * convexity * twist)
            softness = per_strut[2, k]
            stretch = (chord - rest) / rest
            if use_offset:
                z = stretch + offset[n, k]
            elif bw_total == 0.0:
                z = stretch
            else:
                z = math.copysign(-math.expm1(-bw_total * abs(stretch)) / bw_total, stretch)
            k_axial = axial * (1.0 + axial_gain * loaded_twist) * softness
            elastic = k_axial * rest * (alpha * stretch + (1.0 - alpha) * z)
            critical = buckling * min(max(1.0 - buckling_drop * twist, 0.2), 1.0)
            compression = -elastic
            x = (compression - critical) / smoothing
            softplus = x + math.log1p(math.exp(-x)) if x > 0.0 else math.log1p(math.exp(x))
            pull = -(compression - (1.0 - post_buckling) * softplus * smoothing)

            # Bending: clamped-clamped beam between the end tangents.
            bend = bending * softness * (residual + (1.0 - residual)
                                         * math.exp(-loaded_twist / decay))
            _cross3(u[0], u[1], u[2], ax, ay, az, th_b)
            _cross3(u[0], u[1], u[2], top[0], top[1], top[2], th_t)
            scale = bend / chord
            energy = 0.0
            for i in range(3):
                m_b[i] = scale * (bend_diag * th_b[i] + bend_off * th_t[i])
                m_t[i] = scale * (bend_diag * th_t[i] + bend_off * th_b[i])
                energy += 0.5 * m_b[i] * th_b[i] + 0.5 * m_t[i] * th_t[i]
            _cross3(ax, ay, az, m_b[0], m_b[1], m_b[2], g)
            _cross3(top[0], top[1], top[2], m_t[0], m_t[1], m_t[2], grad_t)
            along = 0.0
            for i in range(3):
                g[i] += grad_t[i]
                along += u[i] * g[i]
            axial_part = pull - energy / chord
            for i in range(3):
                grad_t[i] = (g[i] - u[i] * along) / chord + axial_part * u[i]

            torque = twist_torque * twist - pull * drest
            grad_psi = torsion * top_twist + coupling * torque
            _cross3(m_t[0], m_t[1], m_t[2], u[0], u[1], u[2], g)
            _cross3(top[0], top[1], top[2], g[0], g[1], g[2], m_b)  # top x (m_t x u)
            _cross3(arm[0], arm[1], arm[2], grad_t[0], grad_t[1], grad_t[2], g)
            force_x += grad_t[0]
            force_y += grad_t[1]
            force_z += grad_t[2]
            moment_x += g[0] + m_b[0] + grad_psi * top[0]
            moment_y += g[1] + m_b[1] + grad_psi * top[1]
            moment_z += g[2] + m_b[2] + grad_psi * top[2]

            tension[n, k], length[n, k], rest_length[n, k] = pull, chord, rest
            strain[n, k], buckled[n, k], critical_load[n, k] = stretch, compression > critical, (
                critical)
            servo_torque[n, k] = torque
            for i in range(3):
                units[n, k, i], arms[n, k, i] = u[i], arm[i]
        wrench[n, 0], wrench[n, 1], wrench[n, 2] = -force_x, -force_y, -force_z
        wrench[n, 3], wrench[n, 4], wrench[n, 5] = -moment_x, -moment_y, -moment_z
