"""The rigid model's calibration by an IK-consistent protocol: command poses, not joint angles.

Fitting the strut length map (:func:`~stewart_cli.kinematics.fit.fit_strut_map`) to the paper's
raster or to random joint commands is biased: most of those commands ask the six struts for
lengths no plate pose can meet, so the plate settles where the struts fight, bent and compressed
by tens of millimetres, and the measured lengths lie on a line about a third as steep as the
struts' own (docs/NOTES.md). Commands that come from the rigid IK of reachable target poses ask
for lengths that agree with one pose, so the struts do not fight and the measured lengths follow
their map. The protocol therefore commands targets spread over the working range through the
present rigid model, measures where the plate went, fits the map to those (joints, pose) pairs,
and repeats with the refitted model (each round's commands agree better with the struts); then
it visits the final model's home and measures how far from the model's home the plate sits.

A protocol (:mod:`~stewart_cli.experiments.protocols`): the same logic runs on a platform (the
control runner: ramp, hold, camera over the settle window, back to neutral) and on the twin's
statics in tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.control.runner import run
from stewart_cli.datasets.sampling import neutral_joints
from stewart_cli.errors import ConfigError
from stewart_cli.experiments.protocols import TO_DISPLAY, Measurement, Visit
from stewart_cli.experiments.visits import VisitRunner, VisitTiming
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.fit import RigidFit, fit_strut_map
from stewart_cli.kinematics.rigid import RigidKinematics

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder

# Targets about home, uniform in this box (m, m, m, rad, rad, rad): most of the paper's working
# range (x, y +-60 mm, z 79 mm, tilts and yaw about +-15 deg), inside what the rigid IK reaches.
TARGET_SPAN = np.array([0.03, 0.03, 0.025, math.radians(8.0), math.radians(8.0),
                        math.radians(8.0)])
ROUNDS = 3
TARGETS = 60
HOME_SOURCE = "home"


@dataclass(frozen=True)
class RigidCalibration:
    """The fitted map of each round (the last one is the result) and the final model's home
    error (measured pose at its home joints minus its home pose; None: the plate not seen)."""

    rounds: tuple[RigidFit, ...]
    home_error: np.ndarray | None  # (6,) SI

    @property
    def fit(self) -> RigidFit:
        return self.rounds[-1]

    def home_error_mm_deg(self) -> tuple[float, float] | None:
        """Largest position (mm) and rotation (deg) component of the home error."""
        if self.home_error is None:
            return None
        shown = np.abs(self.home_error) * TO_DISPLAY
        return float(shown[:3].max()), float(shown[3:].max())

    def summary(self) -> dict[str, Any]:
        home = self.home_error_mm_deg()
        return {"rounds": [{"length_at_zero_mm": list(f.length_at_zero_mm),
                            "mm_per_deg": list(f.mm_per_deg), "samples": f.samples,
                            "residual_rms_mm": list(f.residual_rms_mm)} for f in self.rounds],
                "home_error": None if self.home_error is None
                else Pose.from_array(self.home_error).to_mm_deg(),
                "home_error_mm": None if home is None else home[0],
                "home_error_deg": None if home is None else home[1]}


def calibration_targets(home: Pose, count: int = TARGETS, seed: int = 0) -> np.ndarray:
    """(count, 6) SI target poses about ``home``, uniform in :data:`TARGET_SPAN` (seeded)."""
    rng = np.random.default_rng(seed)
    return home.as_array() + rng.uniform(-1.0, 1.0, (count, 6)) * TARGET_SPAN


def rigid_calibration(config: PlatformConfig, targets: np.ndarray, rounds: int = ROUNDS
                      ) -> Generator[Visit, Measurement, RigidCalibration]:
    """Each round: the targets through the present rigid model (those it cannot reach are left
    out), measured, the map fitted to them; then the final model's home, measured."""
    if rounds < 1:
        raise ConfigError(f"--rounds must be at least 1 (got {rounds})")
    fits: list[RigidFit] = []
    for index in range(rounds):
        kinematics = RigidKinematics(config)
        solution = kinematics.ik_batch(np.atleast_2d(targets))
        commands = solution.joints[solution.ok]
        joints, poses = [], []
        for command in commands:
            measurement = yield Visit(command, f"rigid round {index + 1}")
            if measurement.pose is not None:
                joints.append(measurement.commanded)
                poses.append(measurement.pose)
        try:
            fit = fit_strut_map(config, np.array(joints).reshape(-1, 6),
                                np.array(poses).reshape(-1, 6))
        except ValueError as exc:
            raise ConfigError(f"round {index + 1} of the rigid calibration ({len(poses)} poses "
                              f"seen of {len(commands)} commanded): {exc}") from None
        fits.append(fit)
        config = fit.apply(config)
    kinematics = RigidKinematics(config)
    home = yield Visit(kinematics.ik(kinematics.home).joints, HOME_SOURCE)
    error = None if home.pose is None else home.pose - kinematics.home.as_array()
    return RigidCalibration(tuple(fits), error)


def calibrate_rigid(platform: Platform, targets: np.ndarray, rounds: int = ROUNDS,
                    timing: VisitTiming | None = None, recorder: Recorder | None = None,
                    progress: Callable[[int, int], None] | None = None) -> RigidCalibration:
    """Run :func:`rigid_calibration` on ``platform`` (nothing is written: the caller decides);
    ``progress(done, total)`` after each visit (``total`` counts every target in each round)."""
    config = platform.config
    total = rounds * len(targets) + 1
    done = iter(range(1, total + 1))

    def on_measurement(visit: Visit, measurement: Measurement) -> None:
        if progress is not None:
            progress(next(done, total), total)

    controller = VisitRunner(rigid_calibration(config, targets, rounds), neutral_joints(config),
                             timing or VisitTiming(), on_measurement)
    run(platform, controller, recorder=recorder)
    outcome = controller.result.outcome
    assert isinstance(outcome, RigidCalibration)
    return outcome
