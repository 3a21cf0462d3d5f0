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
from stewart_cli.geometry import rotation_matrices
from stewart_cli.sim.params import StrutParams

HYSTERESIS_STEP = 5e-4  # strain per explicit Bouc-Wen sub-step
SMALL_CROSS = 2000  # elements up to which _cross gathers (faster below, slower above)
_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])  # component i -> i + 1, i + 2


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
        """
        p, props = self.params, self.properties
        poses = np.asarray(poses, dtype=float)
        rot = rotation_matrices(poses[:, 3:])
        arms = np.einsum("nij,kj->nki", rot, self.plate_anchors)
        chord = arms + poses[:, None, :3] - self.base_anchors
        length = np.sqrt(np.einsum("nki,nki->nk", chord, chord))
        u = chord / length[..., None]
        top_axes = np.einsum("nij,kj->nki", rot, self.axes)

        # Twist of the top clamp about its axis (swing-twist split of the plate rotation).
        quat = _quaternions(poses[:, 3:])
        along = np.einsum("ni,ki->nk", quat[:, 1:], self.axes)
        top_twist = 2.0 * np.arctan2(along, quat[:, :1])
        coupling = self.handedness * p.yaw_twist_coupling
        twist = joints + coupling * top_twist

        wear = self.wear_fraction(wear_hours)
        rest, drest = self.rest_length(twist, wear_hours)
        softness = (1.0 - p.wear_softening_fraction * wear) * props.stiffness_scale
        k_axial = p.axial_stiffness_n_per_m * (1.0 + p.axial_stiffness_gain_per_rad
                                               * np.maximum(twist, 0.0)) * softness
        strain = (length - rest) / rest
        if hysteresis_offset is None:
            z = self.monotonic_hysteresis(strain)
        else:
            z = strain + hysteresis_offset
        alpha = p.hysteresis_alpha
        elastic = k_axial * rest * (alpha * strain + (1.0 - alpha) * z)

        # Buckling: the compressive load saturates at the critical load (smooth plateau).
        critical = p.buckling_load_n * np.clip(1.0 - p.buckling_load_drop_per_rad * twist,
                                               0.2, 1.0)
        compression = -elastic
        w = p.buckling_smoothing_n
        excess = _softplus((compression - critical) / w) * w
        tension = -(compression - (1.0 - p.post_buckling_stiffness_fraction) * excess)
        buckled = compression > critical

        # Bending: clamped-clamped beam between the end tangents (angles relative to the chord).
        bend = p.bending_stiffness_nm2 * softness * (
            p.bending_residual_fraction + (1.0 - p.bending_residual_fraction)
            * np.exp(-np.maximum(twist, 0.0) / p.bending_decay_rad))
        th_b = _cross(u, self.axes)
        th_t = _cross(u, top_axes)
        scale = (bend / length)[..., None]
        m_b = scale * (self._bend_diag * th_b + self._bend_off * th_t)
        m_t = scale * (self._bend_diag * th_t + self._bend_off * th_b)
        energy = 0.5 * np.einsum("nki,nki->nk", m_b, th_b) + 0.5 * np.einsum(
            "nki,nki->nk", m_t, th_t)
        g = _cross(self.axes, m_b) + _cross(top_axes, m_t)
        g_perp = g - u * np.einsum("nki,nki->nk", u, g)[..., None]
        grad_t = g_perp / length[..., None] + ((tension - energy / length)[..., None]) * u

        torsion_torque = p.twist_torque_nm_per_rad * twist
        servo_torque = torsion_torque - tension * drest
        grad_psi = p.torsion_stiffness_nm_per_rad * top_twist + coupling * servo_torque
        grad_w = (_cross(arms, grad_t) + _cross(top_axes, _cross(m_t, u))
                  + grad_psi[..., None] * top_axes)
        wrench = -np.concatenate([grad_t.sum(axis=1), grad_w.sum(axis=1)], axis=1)
        return StrutState(wrench, tension, length, rest, strain, buckled, critical, servo_torque,
                          u, arms)


def _quaternions(euler: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (w, x, y, z) of Rz(yaw) Ry(pitch) Rx(roll). The half-angle
    cosines and sines in one call each and the roll-pitch products shared: 20 numpy calls
    instead of 28, the same products."""
    half = 0.5 * euler
    cos, sin = np.cos(half), np.sin(half)
    cr, cp, cy = cos[:, 0], cos[:, 1], cos[:, 2]
    sr, sp, sy = sin[:, 0], sin[:, 1], sin[:, 2]
    crcp, srsp, srcp, crsp = cr * cp, sr * sp, sr * cp, cr * sp
    quat = np.empty((len(euler), 4))
    np.add(crcp * cy, srsp * sy, out=quat[:, 0])
    np.subtract(srcp * cy, crsp * sy, out=quat[:, 1])
    np.add(crsp * cy, srcp * sy, out=quat[:, 2])
    np.subtract(crcp * sy, srsp * cy, out=quat[:, 3])
    return quat


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (np.cross is several times slower on small arrays).

    A small batch (a linearisation's 19 probes) gathers the rotated components with ``take``:
    7 numpy calls instead of about 25, which is what the cost is at that size (6 us against
    16, bit for bit the same products); a large one (the raster's statics) writes the
    components through views, which copies less (gathering is 5x slower on 4096 poses)."""
    out = np.empty(np.broadcast(a, b).shape)  # np.broadcast_shapes is Python, 3 us a call
    if out.size <= SMALL_CROSS:
        return np.subtract(a.take(_NEXT, -1) * b.take(_AFTER, -1),
                           a.take(_AFTER, -1) * b.take(_NEXT, -1), out=out)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _softplus(x: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, x)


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
