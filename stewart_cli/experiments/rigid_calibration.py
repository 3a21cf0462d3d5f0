"""The rigid model's calibration by an IK-consistent protocol: command poses, not joint angles.

Fitting the strut length map (:func:`~stewart_cli.kinematics.fit.fit_strut_map`) to the paper's
raster or to random joint commands is biased: most of those commands ask the six struts for
lengths no plate pose can meet, so the plate settles where the struts fight, bent and compressed
by tens of millimetres, and the measured lengths lie on a line about a third as steep as the
struts' own (docs/NOTES.md). Commands that come from the rigid IK of reachable target poses ask
for lengths that agree with one pose, so the struts do not fight and the measured lengths follow
their map. The protocol therefore commands targets spread over the working range through the
present rigid model, measures where the plate went, fits the map to those (joints, pose) pairs,
and repeats with the refitted model (each round's commands agree better with the struts). A line
over the whole range still misses any one pose by millimetres (the struts bend, and through the
near-vertical struts a fraction of a millimetre of length is tenths of a degree of yaw), so the
map is then anchored at home: the model's home joints are visited and the offsets shifted until
the map passes through where the plate went (each step closes most of the error: the struts bend,
so the plate follows a change of length only in part), until the error is within what the
camera resolves or eight steps are done; the last visit measures how far from the model's home
the plate sits.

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
ANCHOR_STEPS = 8  # home visits that anchor the map at most (each a Newton step of its offsets)
# Anchoring stops once the home error is within what the camera resolves (m, rad).
ANCHOR_TOLERANCE = np.array([1e-4, 1e-4, 1e-4, math.radians(0.02), math.radians(0.02),
                             math.radians(0.02)])
HOME_SOURCE = "home"
# After anchoring, home is reached this many more times, each straight after a different target:
# the struts' memory moves the plate there by tenths of a millimetre and of a degree, so the
# anchored visit alone would promise more than `stewart home` gives after a move.
HOME_CHECKS = 4


@dataclass(frozen=True)
class RigidCalibration:
    """The map fitted in each round, the last round's map anchored at home (the result), the
    home error before each anchoring, and the result's home error (measured pose at its home
    joints minus its home pose, SI; None: the plate not seen)."""

    rounds: tuple[RigidFit, ...]
    fit: RigidFit
    anchor_errors: tuple[np.ndarray, ...]  # (6,) SI each
    home_error: np.ndarray | None
    home_checks: tuple[np.ndarray, ...] = ()  # (6,) SI: home errors straight after targets

    def home_error_mm_deg(self) -> tuple[float, float] | None:
        """Largest position (mm) and rotation (deg) component of the home error."""
        return _worst(() if self.home_error is None else (self.home_error,))

    def home_after_moves_mm_deg(self) -> tuple[float, float] | None:
        """Largest position (mm) and rotation (deg) component of the home errors reached
        straight after a move (None: no check seen)."""
        return _worst(self.home_checks)

    def summary(self) -> dict[str, Any]:
        home = self.home_error_mm_deg()
        after = self.home_after_moves_mm_deg()
        return {"rounds": [{"length_at_zero_mm": list(f.length_at_zero_mm),
                            "mm_per_deg": list(f.mm_per_deg), "samples": f.samples,
                            "residual_rms_mm": list(f.residual_rms_mm)} for f in self.rounds],
                "home_error_before_anchoring": [Pose.from_array(e).to_mm_deg()
                                                for e in self.anchor_errors],
                "home_error": None if self.home_error is None
                else Pose.from_array(self.home_error).to_mm_deg(),
                "home_error_mm": None if home is None else home[0],
                "home_error_deg": None if home is None else home[1],
                "home_after_moves": [Pose.from_array(e).to_mm_deg() for e in self.home_checks],
                "home_after_moves_mm": None if after is None else after[0],
                "home_after_moves_deg": None if after is None else after[1]}


def _worst(errors: tuple[np.ndarray, ...]) -> tuple[float, float] | None:
    if not errors:
        return None
    shown = np.abs(np.array(errors)) * TO_DISPLAY
    return float(shown[:, :3].max()), float(shown[:, 3:].max())


def calibration_targets(home: Pose, count: int = TARGETS, seed: int = 0) -> np.ndarray:
    """(count, 6) SI target poses about ``home``, uniform in :data:`TARGET_SPAN` (seeded)."""
    rng = np.random.default_rng(seed)
    return home.as_array() + rng.uniform(-1.0, 1.0, (count, 6)) * TARGET_SPAN


def rigid_calibration(config: PlatformConfig, targets: np.ndarray, rounds: int = ROUNDS,
                      anchor_steps: int = ANCHOR_STEPS
                      ) -> Generator[Visit, Measurement, RigidCalibration]:
    """Each round: the targets through the present rigid model (those it cannot reach are left
    out), measured, the map fitted to them. Then the model's home joints are visited and the map
    anchored where the plate went (:meth:`RigidFit.anchored`), up to ``anchor_steps`` times or
    until the home error is within :data:`ANCHOR_TOLERANCE`; the last visit measures the final
    model's home error."""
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
    anchored, home_errors = fits[-1], []
    while True:
        kinematics = RigidKinematics(config)
        home_joints = kinematics.ik(kinematics.home).joints
        # Straight from the last pose, not from neutral (the home joints of the calibration
        # being replaced, far from the new ones): home is reached as `stewart home` reaches
        # it after a move, so the struts' memory is the one operators will see there.
        home = yield Visit(home_joints, HOME_SOURCE, from_neutral=False)
        if home.pose is None:
            return RigidCalibration(tuple(fits), anchored, tuple(home_errors), None)
        error = home.pose - kinematics.home.as_array()
        if len(home_errors) == anchor_steps or (np.abs(error) <= ANCHOR_TOLERANCE).all():
            break
        home_errors.append(error)
        anchored = anchored.anchored(config, home.commanded, home.pose)
        config = anchored.apply(config)
    checks = []
    solution = kinematics.ik_batch(np.atleast_2d(targets))
    for command in solution.joints[solution.ok][:HOME_CHECKS]:
        yield Visit(command, "home check", from_neutral=False)
        seen = yield Visit(home_joints, HOME_SOURCE, from_neutral=False)
        if seen.pose is not None:
            checks.append(seen.pose - kinematics.home.as_array())
    return RigidCalibration(tuple(fits), anchored, tuple(home_errors), error, tuple(checks))


def visit_count(rounds: int, targets: int) -> int:
    """Visits the protocol makes at most: each target each round, then the home visits (it
    stops anchoring early once the home is within tolerance), then the home checks."""
    return rounds * targets + ANCHOR_STEPS + 1 + 2 * HOME_CHECKS


def calibrate_rigid(platform: Platform, targets: np.ndarray, rounds: int = ROUNDS,
                    timing: VisitTiming | None = None, recorder: Recorder | None = None,
                    progress: Callable[[int, int], None] | None = None) -> RigidCalibration:
    """Run :func:`rigid_calibration` on ``platform`` (nothing is written: the caller decides);
    ``progress(done, total)`` after each visit (``total`` counts every target in each round)."""
    config = platform.config
    total = visit_count(rounds, len(targets))
    done = iter(range(1, total + 1))

    def on_measurement(visit: Visit, measurement: Measurement) -> None:
        if progress is not None:
            progress(next(done, total), total)

    controller = VisitRunner(rigid_calibration(config, targets, rounds), neutral_joints(config),
                             timing or VisitTiming(), on_measurement)
    run(platform, controller, recorder=recorder)
    outcome = controller.result.outcome
    assert isinstance(outcome, RigidCalibration)
    if progress is not None:
        progress(total, total)  # anchoring may have stopped before its last step
    return outcome
