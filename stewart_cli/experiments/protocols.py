"""The learned-IK experiments as protocols: what to command next, given what was measured.

A protocol is a generator. It yields a :class:`Visit` (joints to command, then hold and measure)
and is sent back the :class:`Measurement` of that visit; its return value is the experiment's
result. The protocols hold all the logic of the paper's experiments and none of the mechanics:

- :func:`collection`: visit each command once (the raster scan, random samples);
- :func:`ik_evaluation`: the paper's comparison: a random command's reached pose is a target
  every model must reach; the model under test and the rigid model each command it;
- :func:`closed_loop`: command a target, measure, and correct the joints through a forward
  model's Jacobian until the pose is within a tolerance.

A driver runs a protocol: on a platform through the control runner (moving under the speed
limit, holding, averaging the camera over the settle window, returning to neutral), or on the
twin's statics (:func:`stewart_cli.datasets.synthetic.run_on_statics`) for tests. The same
logic therefore runs, and is tested, whatever measures the poses.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np

from stewart_cli.analysis.ik_error import IKComparison, axis_errors, compare
from stewart_cli.errors import UnreachablePoseError
from stewart_cli.geometry import POSE_FIELDS_MM_DEG, Pose
from stewart_cli.kinematics.base import Kinematics

TO_DISPLAY = np.array([1000.0] * 3 + [180.0 / math.pi] * 3)
EVALUATION_STREAM = 0x1E7A1  # keeps evaluation commands apart from collections' at one seed
DAMPING = 1e-2  # the closed loop's damping, relative to the mean eigenvalue of J'J


@dataclass(frozen=True)
class Visit:
    """Command ``joints`` (rad), hold, measure; from neutral (the paper's protocol: every pose
    is approached from the neutral state) unless told otherwise."""

    joints: np.ndarray
    source: str  # how the sample was obtained: "raster", "random", "target", a model's name
    from_neutral: bool = True


@dataclass(frozen=True)
class Measurement:
    """What a visit measured: the camera's pose averaged over the settle window."""

    commanded: np.ndarray  # (6,) rad
    measured_joints: np.ndarray  # (6,) rad, the servos at the end of the hold
    pose: np.ndarray | None  # (6,) SI, mean over the window; None: the plate was not seen
    pose_std: np.ndarray  # (6,) SI, spread over the window (zeros when not seen)
    pose_count: int  # observations averaged
    time_s: float  # platform clock at the end of the window
    unix_time_s: float
    drift: np.ndarray | None = None  # (6,) SI, window's second half minus its first (None: <4)
    hardware_errors: int = 0  # Hardware Error Status bits seen during the visit, ORed
    goal_miss: str | None = None  # servos held farther than the goal tolerance: which, how far
    fault: str | None = None  # a platform fault the driver tolerated during the visit (buckle)


R = TypeVar("R")


# ---------------------------------------------------------------------------- collection
def collection(commands: np.ndarray, source: str) -> Generator[Visit, Measurement,
                                                               list[Measurement]]:
    """Visit every row of ``commands`` once; returns the measurements in order."""
    measured = []
    for joints in commands:
        measured.append((yield Visit(np.asarray(joints, dtype=float), source)))
    return measured


# ---------------------------------------------------------------------------- closed loop
@dataclass(frozen=True)
class Iteration:
    joints: np.ndarray  # rad, commanded this iteration
    reached: Pose | None  # what the camera measured
    error: dict[str, float] | None  # reached - target, mm and deg (None: not seen)


@dataclass(frozen=True)
class ClosedLoopResult:
    target: Pose
    iterations: tuple[Iteration, ...]
    converged: bool  # the last error is within the tolerance
    stopped: str  # why it stopped: "converged", "iterations" or "not_seen"
    # joints (1-based) the corrections held at a calibrated limit when they ran out: the
    # target is at or past the edge of the workspace, which more iterations will not fix
    at_limits: tuple[int, ...] = ()

    @property
    def final_index(self) -> int | None:
        """The last iteration the camera measured (0: the IK's own command; None: none was),
        the one whose pose and error the move ends with."""
        seen = [n for n, i in enumerate(self.iterations) if i.error is not None]
        return seen[-1] if seen else None

    @property
    def final_error(self) -> dict[str, float] | None:
        index = self.final_index
        return None if index is None else self.iterations[index].error

    @property
    def joints(self) -> np.ndarray:
        return self.iterations[-1].joints

    def summary(self) -> dict[str, object]:
        return {
            "target": self.target.to_mm_deg(), "converged": self.converged,
            "stopped": self.stopped,
            "iterations": [{"joints_deg": [round(math.degrees(q), 4) for q in i.joints],
                            "reached": i.reached.to_mm_deg() if i.reached else None,
                            "error": i.error} for i in self.iterations],
            "error": self.final_error, "joints_at_limits": list(self.at_limits),
        }


class Sensitivity(Protocol):
    """How the platform's pose answers its joints: what a forward model offers."""

    def jacobian(self, point: np.ndarray) -> np.ndarray:
        """(6, 6) d pose / d joints (SI) at joints ``point``."""
        ...


def pose_error(reached: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(6,) reached - target in SI, angle differences wrapped to (-pi, pi]."""
    diff = np.asarray(reached, dtype=float) - np.asarray(target, dtype=float)
    diff[3:] = (diff[3:] + math.pi) % (2 * math.pi) - math.pi
    return diff


def closed_loop(kinematics: Kinematics, forward: Sensitivity, target: Pose,
                tolerance_mm: float, tolerance_deg: float, iterations: int, joint_min: float,
                joint_max: float, from_neutral: bool = False
                ) -> Generator[Visit, Measurement, ClosedLoopResult]:
    """Command ``target`` through ``kinematics``, measure, and correct the joints until every
    axis is within its tolerance (or after ``iterations`` corrections, or when the camera
    misses the plate).

    The correction is a damped Gauss-Newton step in joint space through the forward model's
    Jacobian at the present joints: ``dq = -(J'J + l I)^-1 J' e`` with the error ``e`` and ``J``
    in mm and degrees alike and ``l`` a small fraction of ``J'J``'s mean eigenvalue, so joint
    directions the pose barely depends on (soft struts: several joint combinations reach nearly
    one pose) get small steps instead of wild ones. The pose's own map is smooth where an IK
    network's is not, so this converges in a few iterations where correcting the commanded pose
    does not. Joints stay within their limits; the corrections start where the last iteration
    ended (no return to neutral), so each is a small move; the first starts from neutral if
    ``from_neutral``. The target itself must be one the model accepts (UnreachablePoseError,
    nothing moved).
    """
    solution = kinematics.ik(target)
    if not solution.ok or solution.joints is None:
        raise UnreachablePoseError(f"pose unreachable: {solution.reason}; nothing moved")
    tolerance = np.array([tolerance_mm] * 3 + [tolerance_deg] * 3)
    goal = target.as_array()
    joints = solution.joints
    history: list[Iteration] = []
    for step in range(iterations + 1):
        reached = (yield Visit(joints, f"closed_loop_{kinematics.name}",
                               from_neutral=from_neutral and step == 0)).pose
        if reached is None:
            history.append(Iteration(joints, None, None))
            return ClosedLoopResult(target, tuple(history), False, "not_seen")
        error = pose_error(reached, goal) * TO_DISPLAY
        shown = {key: round(float(v), 4) for key, v in zip(POSE_FIELDS_MM_DEG, error,
                                                           strict=True)}
        history.append(Iteration(joints, Pose.from_array(reached), shown))
        if (np.abs(error) <= tolerance).all():
            return ClosedLoopResult(target, tuple(history), True, "converged")
        if step < iterations:
            joints = np.clip(joints + _correction(forward.jacobian(joints), error),
                             joint_min, joint_max)
    at_limits = np.flatnonzero((joints <= joint_min) | (joints >= joint_max)) + 1
    return ClosedLoopResult(target, tuple(history), False, "iterations",
                            tuple(int(j) for j in at_limits))


def _correction(jacobian: np.ndarray, error: np.ndarray) -> np.ndarray:
    """The damped Gauss-Newton joint step (rad) for a pose error in mm and degrees."""
    scaled = jacobian * TO_DISPLAY[:, None]  # rows: mm and deg per rad of joint
    normal = scaled.T @ scaled
    damping = DAMPING * np.trace(normal) / 6.0
    return -np.linalg.solve(normal + damping * np.eye(6), scaled.T @ error)


# ---------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class ClosedLoopSpec:
    """Run the closed loop on every evaluation target too (beyond the paper)."""

    forward: Sensitivity
    tolerance_mm: float
    tolerance_deg: float
    iterations: int


@dataclass(frozen=True)
class EvaluationResult:
    comparison: IKComparison
    targets: np.ndarray  # (N, 6) SI, the poses reached from random commands
    model_reached: np.ndarray  # (N, 6)
    rigid_reached: np.ndarray  # (N, 6)
    refused: int  # targets the model refused (outside its data or the limits): drawn again
    refusals: tuple[str, ...]  # their reasons, first few
    unseen: int  # targets dropped because the camera missed a pose
    rigid_clipped: int  # targets whose rigid joints were clipped to the limits
    closed_loop: tuple[ClosedLoopResult, ...] = ()  # per target, when asked for

    @property
    def closed_loop_errors(self) -> dict[str, float] | None:
        """Per-axis mean |final error| of the closed loop (mm, deg), None if not run."""
        if not self.closed_loop:
            return None
        errors = np.abs([list(r.final_error.values()) for r in self.closed_loop])
        return {key: round(float(v), 4)
                for key, v in zip(POSE_FIELDS_MM_DEG, errors.mean(axis=0), strict=True)}

    def summary(self) -> dict[str, object]:
        data: dict[str, object] = {**self.comparison.as_json(), "refused": self.refused,
                                   "refusals": list(self.refusals), "unseen": self.unseen,
                                   "rigid_clipped": self.rigid_clipped}
        if self.closed_loop:
            data["closed_loop"] = self.closed_loop_errors
            data["closed_loop_iterations"] = round(float(np.mean(
                [len(r.iterations) - 1 for r in self.closed_loop])), 2)
            data["closed_loop_converged"] = sum(r.converged for r in self.closed_loop)
        return data


def ik_evaluation(model: Kinematics, rigid: Kinematics, commands: Iterator[np.ndarray],
                  poses: int, joint_min: float, joint_max: float, max_draws: int | None = None,
                  closed: ClosedLoopSpec | None = None
                  ) -> Generator[Visit, Measurement, EvaluationResult]:
    """The paper's protocol (its "IK Model Comparison"): targets are poses the platform reached
    from random joint commands, so each is reachable; each is commanded through ``model`` and
    through ``rigid``, and the reached poses are compared with the target. With ``closed``,
    the closed loop (with ``model``) is run on each target too, from neutral.

    A target the model refuses (outside the region its data covered) is counted and replaced
    by a new one; the rigid model's joints are clipped to the limits (it has no region, and the
    paper commands it everywhere). UnreachablePoseError if ``max_draws`` commands (default
    three per pose) do not give ``poses`` targets.
    """
    limit = max_draws or 3 * poses
    targets: list[np.ndarray] = []
    model_reached: list[np.ndarray] = []
    rigid_reached: list[np.ndarray] = []
    loops: list[ClosedLoopResult] = []
    refusals: list[str] = []
    refused = unseen = clipped = draws = 0
    while len(targets) < poses:
        if draws == limit:
            raise UnreachablePoseError(
                f"{model.name} IK: only {len(targets)} of {poses} targets in {draws} random "
                f"commands ({refused} refused by the model, {unseen} not seen by the camera)"
                + (f"; e.g. {refusals[0]}" if refusals else ""))
        draws += 1
        target = (yield Visit(next(commands), "target")).pose
        if target is None:
            unseen += 1
            continue
        solution = model.ik(Pose.from_array(target))
        if not solution.ok or solution.joints is None:
            refused += 1
            if len(refusals) < 5:
                refusals.append(str(solution.reason))
            continue
        by_model = (yield Visit(solution.joints, model.name)).pose
        rigid_joints = rigid.ik_batch(target[None, :]).joints[0]
        within = np.clip(rigid_joints, joint_min, joint_max)
        clipped += int(not np.array_equal(within, rigid_joints))
        by_rigid = (yield Visit(within, rigid.name)).pose
        loop = None
        if closed is not None:
            loop = yield from closed_loop(model, closed.forward, Pose.from_array(target),
                                          closed.tolerance_mm, closed.tolerance_deg,
                                          closed.iterations, joint_min, joint_max,
                                          from_neutral=True)
        if by_model is None or by_rigid is None or (loop is not None and
                                                    loop.final_error is None):
            unseen += 1
            continue
        targets.append(target)
        model_reached.append(by_model)
        rigid_reached.append(by_rigid)
        if loop is not None:
            loops.append(loop)
    goal, reached_model, reached_rigid = map(np.array, (targets, model_reached, rigid_reached))
    comparison = compare(model.name, axis_errors(reached_model, goal),
                         axis_errors(reached_rigid, goal))
    return EvaluationResult(comparison, goal, reached_model, reached_rigid, refused,
                            tuple(refusals), unseen, clipped, tuple(loops))


def random_commands(joint_min: float, joint_max: float, seed: int) -> Iterator[np.ndarray]:
    """Endless uniform joint commands for evaluations: a stream of their own (seed 0 here is
    not seed 0 of `stewart collect`), so the targets are held out from collected data."""
    rng = np.random.default_rng([seed, EVALUATION_STREAM])
    while True:
        yield rng.uniform(joint_min, joint_max, 6)


def drive(protocol: Generator[Visit, Measurement, R], measure: Callable[[Visit], Measurement]
          ) -> R:
    """Run a protocol with a plain function measuring each visit; returns its result."""
    try:
        visit = next(protocol)
        while True:
            visit = protocol.send(measure(visit))
    except StopIteration as done:
        return done.value
