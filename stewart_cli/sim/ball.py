"""A ball or a puck on the moving, tilting plate, integrated in the plate frame.

Ball: a solid sphere rolling without slip. In the plate frame the contact constraint and the
sphere's spin equation give ``a = 5/7 G_t - 2/7 [(w x (n x v)) x n + r alpha x n]``, where ``G``
is gravity minus the plate frame's acceleration at the ball centre (linear, angular and
centripetal terms and Coriolis ``2 w x v``), ``w``/``alpha`` the plate's angular velocity and
acceleration and ``n`` the plate normal; rolling resistance decelerates at ``5/7 c_rr N/m``. On a
plate tilted by theta at rest that is the textbook 5/7 g sin(theta).

Puck: a ring over the ball, sliding with Coulomb friction: it sticks while the driving force
stays below the static limit and slides with kinetic friction otherwise; a sliding puck whose
velocity would reverse within a step sticks (stick-slip).

The fence is the plate's edge (a regular polygon, or a circle), with a restitution coefficient.
The steps through a chunk are one compiled loop: per step they are a few dozen multiplications,
which on Python floats cost more than the rest of a traced letter's chunk (14-19 us).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit

from stewart_cli.sim.params import ObjectParams
from stewart_cli.sim.plant import GRAVITY

ObjectKind = Literal["ball", "puck"]
REST_SPEED = 1e-5  # m/s: below this an object counts as at rest


@dataclass(frozen=True, slots=True)
class ObjectState:
    """Position and velocity of the object's centre in the plate frame (x, y)."""

    kind: ObjectKind
    position: np.ndarray  # (2,) m
    velocity: np.ndarray  # (2,) m/s


class PlateObject:
    """One ball or puck on the plate; ``advance`` moves it through a chunk of plate motion."""

    def __init__(self, kind: ObjectKind, xy: np.ndarray, params: ObjectParams):
        if kind not in ("ball", "puck"):
            raise ValueError(f"object kind must be 'ball' or 'puck' (got {kind!r})")
        self.kind: ObjectKind = kind
        self.params = params
        self.radius = params.ball_radius_m
        self.mass = params.ball_mass_kg if kind == "ball" else params.puck_mass_kg
        self.x, self.y = float(xy[0]), float(xy[1])
        self.vx = self.vy = 0.0
        sides = params.fence_sides
        limit = params.fence_circumradius_m * (math.cos(math.pi / sides) if sides else 1.0)
        self._fence_limit = limit - self.radius
        angles = math.pi / sides * (2 * np.arange(sides) + 1) if sides else np.zeros(0)
        self._normals = np.column_stack([np.cos(angles), np.sin(angles)])
        self._fence(0.0)

    @property
    def state(self) -> ObjectState:
        return ObjectState(self.kind, np.array([self.x, self.y]), np.array([self.vx, self.vy]))

    def apply_impulse(self, impulse: np.ndarray) -> None:
        """A horizontal hit at the centre's height; a rolling ball takes 5/7 of it as speed."""
        share = 5.0 / 7.0 if self.kind == "ball" else 1.0
        self.vx += share * float(impulse[0]) / self.mass
        self.vy += share * float(impulse[1]) / self.mass

    def advance(self, motion: np.ndarray, first: int, stride: int, dt: float
                ) -> list[tuple[float, float]]:
        """Step on rows ``first``, ``first + stride``, .. of a chunk's plate ``motion`` (n, 18:
        pose, rate and acceleration per physics step), ``dt`` apart; the positions after each
        step."""
        p = self.params
        out = np.empty((len(range(first, len(motion), stride)), 2))
        state = np.array([self.x, self.y, self.vx, self.vy])
        friction = ((5.0 / 7.0 * p.rolling_resistance,) * 2 if self.kind == "ball"
                    else (p.puck_kinetic_friction, p.puck_static_friction))
        _roll(motion, first, stride, dt, state, self.kind == "ball", self.radius, *friction,
              self._fence_limit, self._normals, p.fence_restitution, out)
        self.x, self.y, self.vx, self.vy = state.tolist()
        return list(map(tuple, out.tolist()))

    def _fence(self, restitution: float) -> None:
        """Keep the centre inside the fence; reflect the normal velocity with restitution."""
        state = np.array([self.x, self.y, self.vx, self.vy])
        _contain(state, self._fence_limit, self._normals, restitution)
        self.x, self.y, self.vx, self.vy = state.tolist()


@njit("void(f8[:], f8, f8, f8, f8)", cache=True)
def _push_back(state: np.ndarray, nx: float, ny: float, limit: float,
               restitution: float) -> None:
    depth = state[0] * nx + state[1] * ny - limit
    if depth > 0.0:
        state[0] -= depth * nx
        state[1] -= depth * ny
        vn = state[2] * nx + state[3] * ny
        if vn > 0.0:
            state[2] -= (1.0 + restitution) * vn * nx
            state[3] -= (1.0 + restitution) * vn * ny


@njit("void(f8[:], f8, f8[:, :], f8)", cache=True)
def _contain(state: np.ndarray, limit: float, normals: np.ndarray, restitution: float) -> None:
    """Push (x, y, vx, vy) back inside the fence (a polygon by its edges' outward normals, a
    circle if there are none) and reflect the outward velocity with restitution."""
    if len(normals) == 0:
        r = math.hypot(state[0], state[1])
        if r > 0.0:
            _push_back(state, state[0] / r, state[1] / r, limit, restitution)
    for k in range(len(normals)):
        _push_back(state, normals[k, 0], normals[k, 1], limit, restitution)


@njit("void(f8[:, :], i8, i8, f8, f8[:], b1, f8, f8, f8, f8, f8[:, :], f8, f8[:, :])", cache=True)
def _roll(motion: np.ndarray, first: int, stride: int, dt: float, state: np.ndarray,
          ball: bool, h: float, resist_per_g: float, static_per_g: float, fence_limit: float,
          normals: np.ndarray, restitution: float, out: np.ndarray) -> None:
    """The object's steps through a chunk, compiled (see the module docstring): per step the
    plate frame's gravity, origin acceleration, angular velocity and acceleration (body rates
    of R = Rz Ry Rx; the rate map's derivative neglected), then the contact and friction law.
    ``state`` (x, y, vx, vy) is updated in place; ``out`` gets the positions."""
    x, y, vx, vy = state[0], state[1], state[2], state[3]
    for j, row in enumerate(range(first, len(motion), stride)):
        m = motion[row]
        roll, pitch, yaw, dr, dp, dy = m[3], m[4], m[5], m[9], m[10], m[11]
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        r00, r01, r02 = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        r10, r11, r12 = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        r20, r21, r22 = -sp, cp * sr, cp * cr
        gx, gy, gz = GRAVITY * sp, -GRAVITY * r21, -GRAVITY * r22
        ax = r00 * m[12] + r10 * m[13] + r20 * m[14]
        ay = r01 * m[12] + r11 * m[13] + r21 * m[14]
        az = r02 * m[12] + r12 * m[13] + r22 * m[14]
        wx, wy, wz = dr - sp * dy, cr * dp + sr * cp * dy, -sr * dp + cr * cp * dy
        bx = m[15] - sp * m[17]
        by = cr * m[16] + sr * cp * m[17]
        bz = -sr * m[16] + cr * cp * m[17]
        # Plate-frame acceleration of the point at (x, y, h) moving with (vx, vy, 0).
        cx, cy_, cz = wy * h - wz * y, wz * x - wx * h, wx * y - wy * x
        fx = gx - ax - (by * h - bz * y) - (wy * cz - wz * cy_) + 2.0 * wz * vy
        fy = gy - ay - (bz * x - bx * h) - (wz * cx - wx * cz) - 2.0 * wz * vx
        fz = gz - az - (bx * y - by * x) - (wx * cy_ - wy * cx) - 2.0 * (wx * vy - wy * vx)
        normal = max(-fz, 0.0)  # contact force per unit mass
        if ball:
            dx = 5.0 / 7.0 * fx - 2.0 / 7.0 * (-wz * vy + h * by)
            dy_ = 5.0 / 7.0 * fy - 2.0 / 7.0 * (wz * vx - h * bx)
        else:
            dx, dy_ = fx, fy
        resist, static = resist_per_g * normal, static_per_g * normal
        speed = math.hypot(vx, vy)
        if speed > REST_SPEED:
            ax_, ay_ = dx - resist * vx / speed, dy_ - resist * vy / speed
            nvx, nvy = vx + ax_ * dt, vy + ay_ * dt
            if nvx * vx + nvy * vy < 0.0 and math.hypot(dx, dy_) <= static:
                ax_, ay_, nvx, nvy = -vx / dt, -vy / dt, 0.0, 0.0  # friction stops it
        elif math.hypot(dx, dy_) <= static:
            ax_ = ay_ = nvx = nvy = 0.0  # stuck
        else:
            scale = 1.0 - resist / math.hypot(dx, dy_)
            ax_, ay_ = dx * scale, dy_ * scale
            nvx, nvy = vx + ax_ * dt, vy + ay_ * dt
        x += vx * dt + 0.5 * ax_ * dt * dt
        y += vy * dt + 0.5 * ay_ * dt * dt
        vx, vy = nvx, nvy
        if x * x + y * y > fence_limit * fence_limit:
            state[0], state[1], state[2], state[3] = x, y, vx, vy
            _contain(state, fence_limit, normals, restitution)
            x, y, vx, vy = state[0], state[1], state[2], state[3]
        out[j, 0], out[j, 1] = x, y
    state[0], state[1], state[2], state[3] = x, y, vx, vy
