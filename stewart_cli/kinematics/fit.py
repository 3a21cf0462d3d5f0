"""Fit the rigid model's strut length map to measured poses: the rigid calibration.

The rigid model says strut ``i`` is ``l_i = length_at_zero_i + mm_per_deg_i * q_i`` long (anchor
to anchor) at joint angle ``q_i``. Given commanded joint angles and the plate poses the camera
measured for them, each measured pose gives the six anchor-to-anchor lengths through the
calibration's anchors, so the map is six independent straight-line fits of length on angle.

The fit is linear on purpose: the paper finds the extension of an unloaded HSA approximately
linear in its rotation, and the rigid IK inverts only a linear map. It is robust on purpose too:
commands whose strut lengths no plate pose can meet (most of the paper's raster) leave some
struts bent and compressed by tens of millimetres; ordinary least squares would read that
compression as a shorter strut map. A soft-L1 loss (quadratic within ``scale_mm`` of the line,
linear beyond) keeps those points from pulling the line while every point still counts.

A pure function of arrays and the calibration, so ``stewart calibrate rigid DATASET`` (or a
script) can call it on any recorded data and write the result with :meth:`RigidFit.write`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stewart_cli.config import PlatformConfig, StrutConfig, update_toml
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics

DEFAULT_SCALE_MM = 1.0  # residuals beyond this count linearly (a camera sees ~0.1 mm)
MIN_JOINT_SPREAD_DEG = 10.0  # a strut's angles must span this much for its slope to be fitted


@dataclass(frozen=True)
class RigidFit:
    """A fitted strut length map and how well each strut follows it (mm, degrees)."""

    length_at_zero_mm: tuple[float, ...]  # (6,) strut length at joint angle 0
    mm_per_deg: tuple[float, ...]  # (6,)
    residual_rms_mm: tuple[float, ...]  # (6,) root-mean-square |measured - fitted length|
    residual_median_mm: tuple[float, ...]  # (6,) median |measured - fitted length|
    samples: int

    def toml_updates(self) -> dict[tuple[str, ...], list[float]]:
        """The ``platform.toml`` keys this fit sets, for :func:`~stewart_cli.config.update_toml`."""
        return {("struts", "length_at_zero_mm"): [round(v, 3) for v in self.length_at_zero_mm],
                ("struts", "mm_per_deg"): [round(v, 5) for v in self.mm_per_deg]}

    def apply(self, config: PlatformConfig) -> PlatformConfig:
        """``config`` with this strut map (values rounded as :meth:`toml_updates` writes them)."""
        updates = self.toml_updates()
        struts = StrutConfig(length_at_zero_mm=updates[("struts", "length_at_zero_mm")],
                             mm_per_deg=updates[("struts", "mm_per_deg")])
        return config.model_copy(update={"struts": struts})

    def anchored(self, config: PlatformConfig, joints: np.ndarray, pose: np.ndarray
                 ) -> RigidFit:
        """This map shifted so that ``joints`` (6,) rad map to the strut lengths of the measured
        ``pose`` (6,) SI: the model made exact at one point (home), slopes kept.

        A straight line fitted over the working range leaves millimetres at any one pose (the
        struts bend, and a fraction of a millimetre of strut length is tenths of a degree of
        yaw through the near-vertical struts); anchoring at the pose the platform spends its
        time in removes that there and shifts the rest of the range by the same offsets."""
        mapped = self.apply(config)
        short = measured_lengths(config, pose)[0] - (
            mapped.length_at_zero + mapped.length_per_rad * np.asarray(joints, dtype=float))
        shifted = np.array(self.length_at_zero_mm) + short * 1e3
        return RigidFit(tuple(float(v) for v in shifted), self.mm_per_deg, self.residual_rms_mm,
                        self.residual_median_mm, self.samples)

    def write(self, path: Path, produced_by: str) -> None:
        """Write the map into ``platform.toml`` in place, keeping its comments."""
        update_toml(path, self.toml_updates(), produced_by)


def measured_lengths(config: PlatformConfig, poses: np.ndarray) -> np.ndarray:
    """(N, 6) m: anchor-to-anchor strut lengths of (N, 6) plate poses through the anchors."""
    anchors = config.geometry.anchors()
    return np.array([np.linalg.norm(anchors.strut_vectors(Pose.from_array(p)), axis=1)
                     for p in np.atleast_2d(poses)])


def fit_strut_map(config: PlatformConfig, joints: np.ndarray, poses: np.ndarray,
                  scale_mm: float = DEFAULT_SCALE_MM) -> RigidFit:
    """Fit ``length_at_zero_mm`` and ``mm_per_deg`` of every strut by robust least squares.

    ``joints``: (N, 6) commanded joint angles (rad); ``poses``: (N, 6) measured plate poses
    (x, y, z m; roll, pitch, yaw rad), row for row. Raises ValueError when the arrays disagree,
    hold non-finite values, or a strut's angles do not span enough to fix its slope; and when
    the map, as it would be written, is not a calibration the session could load (a slope not
    above zero at the written digits, a home the model cannot command): poses that do not
    follow the joints (a plate that barely moved, poses of another platform) fit such maps.
    """
    from scipy.optimize import least_squares

    joints = np.atleast_2d(np.asarray(joints, dtype=float))
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if joints.shape[1:] != (6,) or poses.shape != joints.shape:
        raise ValueError(f"need (N, 6) joints and poses, row for row (got {joints.shape} and "
                         f"{poses.shape})")
    if not (np.isfinite(joints).all() and np.isfinite(poses).all()):
        raise ValueError("joints and poses must be finite")
    degrees = np.degrees(joints)
    lengths_mm = measured_lengths(config, poses) * 1e3
    offsets, slopes, rms, median = [], [], [], []
    for i in range(6):
        q, length = degrees[:, i], lengths_mm[:, i]
        if np.ptp(q) < MIN_JOINT_SPREAD_DEG:
            raise ValueError(f"joint {i + 1} spans {np.ptp(q):.1f} deg; the fit needs at least "
                             f"{MIN_JOINT_SPREAD_DEG:g} deg of spread per joint")
        start = np.polyfit(q, length, 1)[::-1]  # ordinary least squares as the starting line
        result = least_squares(lambda p, q=q, length=length: p[0] + p[1] * q - length, start,
                               loss="soft_l1", f_scale=scale_mm)
        residual = np.abs(result.x[0] + result.x[1] * q - length)
        offsets.append(float(result.x[0]))
        slopes.append(float(result.x[1]))
        rms.append(math.sqrt(float(np.mean(residual**2))))
        median.append(float(np.median(residual)))
    fit = RigidFit(tuple(offsets), tuple(slopes), tuple(rms), tuple(median), len(joints))
    written = fit.toml_updates()
    if min(written[("struts", "mm_per_deg")]) <= 0.0:
        strut = int(np.argmin(slopes))
        raise ValueError(f"fitted strut {strut + 1} does not lengthen as its joint turns "
                         f"({slopes[strut]:.2g} mm/deg): check the joint directions, and that "
                         "the poses are this platform's plate")
    if min(written[("struts", "length_at_zero_mm")]) <= 0.0:
        raise ValueError("a fitted strut has no length at joint 0: the poses do not follow the "
                         "joints (are they this platform's plate?)")
    if (why := RigidKinematics(fit.apply(config)).home_unreachable()) is not None:
        raise ValueError(f"the fitted map cannot command [home] ({why}), so the session would "
                         "refuse the calibration: the poses do not follow the joints as free "
                         "struts do (struts bent against each other by random or raster "
                         "commands fit too flat a map)")
    return fit
