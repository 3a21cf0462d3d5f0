"""Where an IK model says the plate rests at given joints: the level pose the ball controllers
tilt about.

The rigid model's home is by definition where its IK puts the home joints. A learned model
maps that same pose elsewhere: its data knows the soft plate sits below the rigid home at the
home joints (on the twin, 18 mm: the shipped length map is not calibrated), so it answers the
rigid home with every joint about 50 deg higher, near the top of their range, and a controller
tilting about that pose runs out of joint range at a few degrees. Tilting about the pose the
model itself maps to the home joints keeps the servos where they rest.
"""

from __future__ import annotations

import weakref

import numpy as np

from stewart_cli.errors import UnreachablePoseError
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.base import Kinematics
from stewart_cli.wording import pass_global

NEWTON_STEPS = 20
# Largest joint residual of a converged pose: 0.0006 deg, above the learned models' float32
# floor (about 5e-7 rad).
TOLERANCE_RAD = 1e-5
FD_STEP = 1e-4  # m and rad: forward-difference step of the Jacobian (float32 models: not finer)
PROBES = np.vstack([np.zeros(6), np.eye(6) * FD_STEP])


def resting_pose(kinematics: Kinematics, joints: np.ndarray, start: Pose) -> Pose:
    """The pose ``kinematics`` maps to ``joints`` (rad), by Newton on its own IK from ``start``
    (the rigid model at its home: no step). Raises UnreachablePoseError when the model's data
    holds no such pose near ``start``."""
    pose = start.as_array()
    worst = np.inf
    for _ in range(NEWTON_STEPS):
        batch = kinematics.ik_batch(pose + PROBES)
        if not batch.ok.all():
            break
        answers = batch.joints
        residual = answers[0] - joints
        worst = float(np.abs(residual).max())
        if worst < TOLERANCE_RAD:
            return Pose.from_array(pose)
        jacobian = (answers[1:] - answers[0]).T / FD_STEP
        try:
            pose = pose - np.linalg.solve(jacobian, residual)
        except np.linalg.LinAlgError:  # joints that do not move with the pose
            break
    raise UnreachablePoseError(
        f"the {kinematics.name} IK model maps no pose near home to the home joints "
        f"({np.degrees(worst):.2f} deg off where its data ends); retrain it on data that "
        f"covers home (stewart collect, stewart ik train), or {pass_global('--ik', 'rigid')}; "
        "nothing moved")


_LEVEL: weakref.WeakKeyDictionary[Kinematics, Pose] = weakref.WeakKeyDictionary()


def level_pose(kinematics: Kinematics) -> Pose:
    """The level pose at the calibrated home joints, through ``kinematics`` itself; found once
    per model (a run's controllers, its levelling and the command's check all ask)."""
    level = _LEVEL.get(kinematics)
    if level is None:
        level = _LEVEL[kinematics] = resting_pose(kinematics, kinematics.config.home_joints(),
                                                  kinematics.home)
    return level
