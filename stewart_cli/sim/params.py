"""The digital twin's parameters: ``calibration/sim.toml`` as pydantic models.

Every default here equals the value in the shipped ``calibration/sim.toml`` (a test checks it),
so the twin runs without the file; the file is where each value's source is written down. Keys
carry their SI unit in the name; the models hold plain SI floats, so the physics code reads them
directly.

Each value has the range a physical twin of this platform can have, not only a sign: a 1e6 kg
plate, a 1e-300 s physics step or a 1e308 Hz camera pass a sign check and then stall or blow up
the physics on the first move, so they are refused as the file is read (``file:line: field``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import Field

from stewart_cli.config import _Model, load_toml_model

SIM_FILE = "sim.toml"


class _Section(_Model):
    """A section of sim.toml: validated like every calibration file (strict, finite)."""


class StrutParams(_Section):
    """One HSA strut: extension law, stiffnesses, hysteresis, buckling, scatter, wear."""

    rest_length_at_zero_m: float = Field(0.2408, ge=0.05, le=1.0)
    extension_per_rad_m: float = Field(0.0005, gt=0, le=0.1)
    extension_convexity_m_per_rad2: float = Field(0.00375, ge=0, le=0.1)
    extension_saturation_m: float = Field(0.150, ge=0.001, le=1.0)
    axial_stiffness_n_per_m: float = Field(2600.0, ge=10.0, le=1e6)
    axial_stiffness_gain_per_rad: float = Field(0.24, ge=0, le=10.0)
    bending_stiffness_nm2: float = Field(5.5, ge=0.01, le=1e4)
    bending_residual_fraction: float = Field(0.3, ge=0.01, le=1)
    bending_decay_rad: float = Field(2.0, ge=0.01, le=100.0)
    shear_flexibility: float = Field(6.0, ge=0, le=1e3)
    torsion_stiffness_nm_per_rad: float = Field(5.5, ge=0, le=1e4)
    yaw_twist_coupling: float = Field(0.5, ge=0, le=1)
    twist_torque_nm_per_rad: float = Field(0.15, ge=0, le=100.0)
    hysteresis_alpha: float = Field(0.6, gt=0, le=1)
    hysteresis_beta: float = Field(30.0, ge=0, le=1e3)
    hysteresis_gamma: float = Field(1.0, ge=0, le=1e3)
    buckling_load_n: float = Field(340.0, ge=0.1, le=1e5)
    buckling_load_drop_per_rad: float = Field(0.1, ge=0, lt=0.2)
    post_buckling_stiffness_fraction: float = Field(0.05, ge=0.001, le=1)
    buckling_smoothing_n: float = Field(2.0, ge=0.01, le=1e4)
    scatter_length_m: float = Field(0.002, ge=0, le=0.05)
    scatter_extension_fraction: float = Field(0.05, ge=0, lt=0.5)
    scatter_stiffness_fraction: float = Field(0.08, ge=0, lt=0.5)
    wear_time_constant_h: float = Field(40.0, ge=0.01, le=1e5)
    wear_lengthening_m: float = Field(0.002, ge=0, le=0.05)
    wear_softening_fraction: float = Field(0.15, ge=0, lt=1)
    damping_ratio: float = Field(0.40, ge=0.001, lt=1)
    # Per kind of motion, each overriding damping_ratio when set (None: unset, and left out of
    # the twin's identity, so a twin that sets none has the hash of one without these keys).
    sway_damping_ratio: float | None = Field(0.22, ge=0.001, lt=1)
    heave_damping_ratio: float | None = Field(0.30, ge=0.001, lt=1)
    tilt_damping_ratio: float | None = Field(0.15, ge=0.001, lt=1)
    yaw_damping_ratio: float | None = Field(0.44, ge=0.001, lt=1)

    @property
    def motion_damping_ratios(self) -> np.ndarray:
        """Damping ratio per pose coordinate (x, y, z, roll, pitch, yaw), for the modes."""
        def ratio(kind: float | None) -> float:
            return self.damping_ratio if kind is None else kind

        return np.array([ratio(self.sway_damping_ratio)] * 2 + [ratio(self.heave_damping_ratio)]
                        + [ratio(self.tilt_damping_ratio)] * 2 + [ratio(self.yaw_damping_ratio)])


class PlateParams(_Section):
    mass_kg: float = Field(1.0, ge=0.05, le=20.0)
    inertia_xx_kg_m2: float = Field(0.0095, ge=1e-5, le=1.0)
    inertia_yy_kg_m2: float = Field(0.016, ge=1e-5, le=1.0)
    inertia_zz_kg_m2: float = Field(0.020, ge=1e-5, le=1.0)
    com_height_m: float = Field(0.01, ge=-0.5, le=0.5)
    payload_com_height_m: float = Field(0.03, ge=-0.5, le=0.5)
    payload_kg: float = Field(0.0, ge=0, le=20.0)
    wear_hours: float = Field(3.0, ge=0, le=1e5)
    physics_dt_s: float = Field(0.001, ge=1e-5, le=0.001)


class ServoParams(_Section):
    position_bandwidth_hz: float = Field(18.0, ge=0.1, le=200.0)
    position_damping_ratio: float = Field(0.75, ge=0.01, le=10.0)
    output_inertia_kg_m2: float = Field(0.008, ge=1e-5, le=1.0)
    stall_torque_nm: float = Field(4.1, ge=0.01, le=100.0)
    no_load_speed_rad_s: float = Field(4.82, ge=0.01, le=100.0)
    torque_per_amp_nm: float = Field(1.78, ge=0.01, le=100.0)
    idle_current_a: float = Field(0.052, ge=0, le=10.0)
    winding_resistance_ohm: float = Field(5.2, ge=0.01, le=1e3)
    thermal_resistance_k_per_w: float = Field(12.0, ge=0.01, le=1e3)
    thermal_time_constant_s: float = Field(600.0, ge=1.0, le=1e6)
    ambient_c: float = Field(25.0, ge=-40.0, le=80.0)
    ticks_per_rev: int = Field(4096, ge=256, le=1 << 20)
    command_latency_s: float = Field(0.004, ge=0, le=1.0)
    measurement_latency_s: float = Field(0.004, ge=0, le=1.0)
    max_command_rate_hz: float = Field(100.0, ge=1.0, le=1000.0)
    state_rate_hz: float = Field(30.0, ge=1.0, le=1000.0)


class ObjectParams(_Section):
    ball_radius_m: float = Field(0.01905, ge=0.001, le=0.1)
    ball_mass_kg: float = Field(0.041, ge=0.001, le=5.0)
    rolling_resistance: float = Field(0.002, ge=0, le=1.0)
    puck_mass_kg: float = Field(0.05, ge=0.001, le=5.0)
    puck_static_friction: float = Field(0.12, ge=0, le=2.0)
    puck_kinetic_friction: float = Field(0.08, ge=0, le=2.0)
    fence_circumradius_m: float = Field(0.203, ge=0.05, le=1.0)
    fence_sides: int = Field(6, ge=0, le=64)
    fence_restitution: float = Field(0.5, ge=0, le=1)
    object_dt_s: float = Field(0.005, ge=1e-5, le=0.005)


class CameraParams(_Section):
    frame_rate_hz: float = Field(90.0, ge=1.0, le=1000.0)
    publish_every: int = Field(2, ge=1, le=100)
    moving_average: int = Field(4, ge=1, le=100)
    latency_frames: int = Field(2, ge=0, le=100)
    pose_noise_m: float = Field(0.0001, ge=0, le=0.01)
    pose_noise_rad: float = Field(0.00037, ge=0, le=0.1)
    ball_noise_m: float = Field(0.00004, ge=0, le=0.01)


class SimConfig(_Section):
    """``calibration/sim.toml``: every parameter of the digital twin."""

    strut: StrutParams = StrutParams()
    plate: PlateParams = PlateParams()
    servo: ServoParams = ServoParams()
    objects: ObjectParams = ObjectParams()
    camera: CameraParams = CameraParams()


def load_sim_config(path: Path) -> SimConfig:
    return load_toml_model(path, SimConfig, "digital-twin parameters")
