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
The inner loops run on Python floats: per step they are a few dozen multiplications, cheaper
than numpy's per-call overhead on arrays this small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stewart_cli.sim.params import ObjectParams
from stewart_cli.sim.plant import GRAVITY, Trajectory

ObjectKind = Literal["ball", "puck"]
REST_SPEED = 1e-5  # m/s: below this an object counts as at rest


@dataclass(frozen=True, slots=True)
class ObjectState:
    """Position and velocity of the object's centre in the plate frame (x, y)."""

    kind: ObjectKind
    position: np.ndarray  # (2,) m
    velocity: np.ndarray  # (2,) m/s


def plate_frame_kinematics(
    trajectory: Trajectory, rows: range | None = None
) -> list[tuple[float, ...]]:
    """Per step (or per selected row): gravity, origin acceleration, angular velocity and
    angular acceleration, all in the plate frame (12 floats). Body rates of R = Rz Ry Rx; the
    derivative of the rate map is neglected in the angular acceleration. Pure floats: cheaper
    than numpy at n <= 20."""
    out = []
    picked = slice(None) if rows is None else slice(rows.start, rows.stop, rows.step)
    cos, sin = math.cos, math.sin
    for row in trajectory.rows(picked):
        roll, pitch, yaw = row[3:6]
        dr, dp, dy = row[9:12]
        ax, ay, az, er, ep, ey = row[12:]
        cr, sr, cp, sp, cy, sy = cos(roll), sin(roll), cos(pitch), sin(pitch), cos(yaw), sin(yaw)
        r00, r01, r02 = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        r10, r11, r12 = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        r20, r21, r22 = -sp, cp * sr, cp * cr
        out.append((
            GRAVITY * sp, -GRAVITY * r21, -GRAVITY * r22,
            r00 * ax + r10 * ay + r20 * az, r01 * ax + r11 * ay + r21 * az,
            r02 * ax + r12 * ay + r22 * az,
            dr - sp * dy, cr * dp + sr * cp * dy, -sr * dp + cr * cp * dy,
            er - sp * ey, cr * ep + sr * cp * ey, -sr * ep + cr * cp * ey,
        ))
    return out


class PlateObject:
    """One ball or puck on the plate; ``step`` advances it through a chunk of plate motion."""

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
        self._normals = [(math.cos(math.pi / sides * (2 * k + 1)),
                          math.sin(math.pi / sides * (2 * k + 1))) for k in range(sides)]
        self._fence(0.0)

    @property
    def state(self) -> ObjectState:
        return ObjectState(self.kind, np.array([self.x, self.y]), np.array([self.vx, self.vy]))

    def apply_impulse(self, impulse: np.ndarray) -> None:
        """A horizontal hit at the centre's height; a rolling ball takes 5/7 of it as speed."""
        share = 5.0 / 7.0 if self.kind == "ball" else 1.0
        self.vx += share * float(impulse[0]) / self.mass
        self.vy += share * float(impulse[1]) / self.mass

    def step(self, kinematics: list[tuple[float, ...]], dt: float) -> list[tuple[float, float]]:
        """Advance through rows of ``plate_frame_kinematics``; returns positions after each."""
        h = self.radius
        p = self.params
        ball = self.kind == "ball"
        out = []
        x, y, vx, vy = self.x, self.y, self.vx, self.vy
        for gx, gy, gz, ax, ay, az, wx, wy, wz, bx, by, bz in kinematics:
            # Plate-frame acceleration of the point at (x, y, h) moving with (vx, vy, 0).
            cx, cy, cz = wy * h - wz * y, wz * x - wx * h, wx * y - wy * x
            fx = gx - ax - (by * h - bz * y) - (wy * cz - wz * cy) + 2.0 * wz * vy
            fy = gy - ay - (bz * x - bx * h) - (wz * cx - wx * cz) - 2.0 * wz * vx
            fz = gz - az - (bx * y - by * x) - (wx * cy - wy * cx) - 2.0 * (wx * vy - wy * vx)
            normal = max(-fz, 0.0)  # contact force per unit mass
            if ball:
                dx = 5.0 / 7.0 * fx - 2.0 / 7.0 * (-wz * vy + h * by)
                dy = 5.0 / 7.0 * fy - 2.0 / 7.0 * (wz * vx - h * bx)
                resist = 5.0 / 7.0 * p.rolling_resistance * normal
                static = resist
            else:
                dx, dy = fx, fy
                resist = p.puck_kinetic_friction * normal
                static = p.puck_static_friction * normal
            speed = math.hypot(vx, vy)
            if speed > REST_SPEED:
                ax_, ay_ = dx - resist * vx / speed, dy - resist * vy / speed
                nvx, nvy = vx + ax_ * dt, vy + ay_ * dt
                if nvx * vx + nvy * vy < 0.0 and math.hypot(dx, dy) <= static:
                    ax_, ay_, nvx, nvy = -vx / dt, -vy / dt, 0.0, 0.0  # friction stops it
            elif math.hypot(dx, dy) <= static:
                ax_ = ay_ = nvx = nvy = 0.0  # stuck
            else:
                drive = math.hypot(dx, dy)
                scale = 1.0 - resist / drive
                ax_, ay_ = dx * scale, dy * scale
                nvx, nvy = vx + ax_ * dt, vy + ay_ * dt
            x += vx * dt + 0.5 * ax_ * dt * dt
            y += vy * dt + 0.5 * ay_ * dt * dt
            vx, vy = nvx, nvy
            if x * x + y * y > self._fence_limit * self._fence_limit:
                self.x, self.y, self.vx, self.vy = x, y, vx, vy
                self._fence(p.fence_restitution)
                x, y, vx, vy = self.x, self.y, self.vx, self.vy
            out.append((x, y))
        self.x, self.y, self.vx, self.vy = x, y, vx, vy
        return out

    def _fence(self, restitution: float) -> None:
        """Keep the centre inside the fence; reflect the normal velocity with restitution."""
        limit = self._fence_limit
        normals = self._normals or [(self.x / r, self.y / r)
                                    for r in [math.hypot(self.x, self.y)] if r > 0]
        for nx, ny in normals:
            depth = self.x * nx + self.y * ny - limit
            if depth > 0.0:
                self.x -= depth * nx
                self.y -= depth * ny
                vn = self.vx * nx + self.vy * ny
                if vn > 0.0:
                    self.vx -= (1.0 + restitution) * vn * nx
                    self.vy -= (1.0 + restitution) * vn * ny
