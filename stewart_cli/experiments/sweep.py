"""The paper's frequency sweep: fixed-amplitude sines of one rotation axis, one frequency at a time.

Protocol (paper, Frequency Analysis): 30 sinusoids log-spaced from 0.1 to 30 Hz, each at 10 % of
the axis's working range, about a centre raised 20 % of the z range above home, 60 s each with
3 s between frequencies "to allow the platform to reset". Here each block is commanded through
the session's IK model on the control runner's grid (100 Hz), so the recording holds the
commanded pose at every tick and the camera's measured pose at its own stamps: the Bode
analysis (``stewart bode``) reads them back from there. Between blocks the plate returns to the
centre under the speed limit and holds there for the gap; after the last one it goes home.

Every pose of every block is checked through the IK before anything moves
(:func:`check_sweep`): a sweep that leaves the workspace is refused with the frequency, the time
into its block and the joint. The check also reports the peak joint speed each block asks for:
above the servos' calibrated speed the response is the speed limit's, not the plate's dynamics
(at 10 % of the roll range, 16 Hz asks for about 1500 deg/s; an XM430-W350 turns about 276).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.analysis.speed_demand import JointSpeedDemand
from stewart_cli.analysis.workspace import PAPER_LIMITS
from stewart_cli.control.runner import DEFAULT_RATE_HZ, Command, Controller, Tick, run
from stewart_cli.control.sequence import Sequence
from stewart_cli.errors import UnreachablePoseError
from stewart_cli.experiments.move import SETTLE_S, Move, MoveResult, reachable_joints
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.base import Kinematics

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder

AXES = ("roll", "pitch", "yaw")
AXIS_INDEX = {"roll": 3, "pitch": 4, "yaw": 5}  # in (x, y, z, roll, pitch, yaw)
# Working range of each rotation axis (the paper's Table "Workspace Limits", its total column,
# degrees) and of z (m): the sweep's amplitude and z offset are percentages of these.
WORKING_RANGE_DEG = {axis: PAPER_LIMITS[f"{axis}_deg"][2] for axis in AXES}
Z_WORKING_RANGE_M = PAPER_LIMITS["z_mm"][2] / 1000.0
# The paper's protocol.
LOWEST_HZ = 0.1
HIGHEST_HZ = 30.0
FREQUENCIES = 30
AMPLITUDE_PCT = 10.0
Z_OFFSET_PCT = 20.0
BLOCK_S = 60.0
GAP_S = 3.0
PROGRESS_EVERY_S = 0.5  # platform seconds between progress reports
RECORDING_KIND = "sweep"  # meta/run "kind" of a sweep's recording
BLOCK_EVENT = "sweep_block"  # the recording's event at each block's first tick


def log_frequencies(lowest: float, highest: float, count: int) -> tuple[float, ...]:
    """``count`` frequencies with constant spacing in log space (the paper's spacing)."""
    if count == 1:
        return (float(lowest),)
    return tuple(float(f) for f in np.geomspace(lowest, highest, count))


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep commands: the axis, its frequencies, amplitude, centre and timing."""

    axis: str
    frequencies_hz: tuple[float, ...]
    amplitude: float  # rad, peak
    centre: Pose
    seconds: float  # each block's length
    gap_s: float  # hold at the centre before each block
    rate_hz: float = DEFAULT_RATE_HZ

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise ValueError(f"axis must be one of {', '.join(AXES)} (got {self.axis!r})")

    @property
    def ticks_per_block(self) -> int:
        return max(1, math.ceil(self.seconds * self.rate_hz - 1e-9))

    def block_times(self) -> np.ndarray:
        """s into a block, one per tick the block commands."""
        return np.arange(self.ticks_per_block) / self.rate_hz

    def block_poses(self, frequency: float) -> np.ndarray:
        """(n, 6) SI poses of one block, on the tick grid: the centre plus the sine."""
        poses = np.tile(self.centre.as_array(), (self.ticks_per_block, 1))
        poses[:, AXIS_INDEX[self.axis]] += self.amplitude * np.sin(
            2.0 * math.pi * frequency * self.block_times())
        return poses

    @property
    def duration_s(self) -> float:
        """Blocks and gaps (the ramps between them add a little)."""
        return len(self.frequencies_hz) * (self.ticks_per_block / self.rate_hz + self.gap_s)

    def summary(self) -> dict[str, Any]:
        return {"axis": self.axis, "frequencies_hz": list(self.frequencies_hz),
                "amplitude_deg": math.degrees(self.amplitude),
                "centre": self.centre.to_mm_deg(), "seconds": self.seconds,
                "gap_s": self.gap_s, "rate_hz": self.rate_hz}


def plan_sweep(axis: str, home: Pose, frequencies_hz: tuple[float, ...] | None = None,
               amplitude_pct: float = AMPLITUDE_PCT, z_offset_pct: float = Z_OFFSET_PCT,
               seconds: float = BLOCK_S, gap_s: float = GAP_S,
               rate_hz: float = DEFAULT_RATE_HZ) -> SweepPlan:
    """The paper's protocol for ``axis``, with any of its numbers changed."""
    if axis not in AXES:
        raise ValueError(f"axis must be one of {', '.join(AXES)} (got {axis!r})")
    frequencies = frequencies_hz or log_frequencies(LOWEST_HZ, HIGHEST_HZ, FREQUENCIES)
    amplitude = math.radians(WORKING_RANGE_DEG[axis] * amplitude_pct / 100.0)
    centre = Pose(home.x, home.y, home.z + Z_WORKING_RANGE_M * z_offset_pct / 100.0,
                  home.roll, home.pitch, home.yaw)
    return SweepPlan(axis, tuple(sorted(frequencies)), amplitude, centre, seconds, gap_s,
                     rate_hz)


@dataclass(frozen=True)
class SweepCheck:
    """The IK's verdict on a whole sweep: joints of the centre and what each block asks of the
    servos' speed."""

    centre_joints: np.ndarray  # rad
    demand: JointSpeedDemand

    def summary(self) -> dict[str, Any]:
        return self.demand.summary()


def check_sweep(plan: SweepPlan, kinematics: Kinematics, max_speed: float) -> SweepCheck:
    """Every pose of every block through the IK; UnreachablePoseError (nothing moved) naming
    the frequency, the time into its block and the reason (the joint) at the first one out.
    ``max_speed`` (rad/s, the calibration's) marks the blocks that ask for more."""
    try:
        centre_joints = reachable_joints(kinematics, plan.centre)
    except UnreachablePoseError as exc:
        raise UnreachablePoseError(f"the sweep's centre is out of reach: {exc}") from None
    times = plan.block_times()
    speeds = []
    for frequency in plan.frequencies_hz:
        poses = plan.block_poses(frequency)
        solution = kinematics.ik_batch(poses)
        bad = np.flatnonzero(~solution.ok)
        if bad.size:
            first = int(bad[0])
            reason = kinematics.ik(Pose.from_array(poses[first])).reason
            raise UnreachablePoseError(
                f"the sweep leaves the workspace: {plan.axis} {frequency:.4g} Hz at "
                f"t = {times[first]:.3f} s into its block "
                f"({plan.axis} {math.degrees(poses[first, AXIS_INDEX[plan.axis]]):.2f} deg): "
                f"{reason}; lower --amplitude-pct or --z-offset-pct; nothing moved")
        joints = np.vstack([centre_joints, solution.joints])
        speeds.append(float(np.abs(np.diff(joints, axis=0)).max() * plan.rate_hz))
    return SweepCheck(centre_joints, JointSpeedDemand(plan.frequencies_hz, tuple(speeds),
                                                      max_speed))


@dataclass(frozen=True)
class BlockResult:
    frequency_hz: float
    start_s: float  # platform clock, the block's first tick
    end_s: float  # platform clock, its last commanded tick
    ticks: int  # ticks it commanded (fewer than planned only after a stall)

    def summary(self) -> dict[str, Any]:
        return {"frequency_hz": self.frequency_hz, "start_s": self.start_s,
                "end_s": self.end_s, "ticks": self.ticks}


class SineBlock:
    """One frequency: the centre plus a sine on the axis, a pose per tick through the IK."""

    def __init__(self, plan: SweepPlan, index: int, kinematics: Kinematics):
        self.plan = plan
        self.index = index
        self.frequency = plan.frequencies_hz[index]
        self.kinematics = kinematics
        self._poses = np.zeros((0, 6))
        self._joints = np.zeros((0, 6))
        self._t0: float | None = None
        self._last = -1
        self._ticks = 0
        self._result: BlockResult | None = None

    @property
    def result(self) -> BlockResult | None:
        return self._result

    def start(self, platform: Platform, t: float) -> None:
        self._poses = self.plan.block_poses(self.frequency)
        solution = self.kinematics.ik_batch(self._poses)
        if not solution.ok.all():  # check_sweep ran first; a changed model is refused here
            raise UnreachablePoseError(f"the sweep's {self.frequency:.4g} Hz block left the "
                                       "workspace; nothing of it was commanded")
        self._joints = solution.joints
        platform.ensure_torque()

    def step(self, tick: Tick) -> Command:
        events: tuple[dict[str, Any], ...] = ()
        if self._t0 is None:
            self._t0 = tick.t
            plan = self.plan
            events = ({"event": BLOCK_EVENT, "index": self.index, "axis": plan.axis,
                       "frequency_hz": self.frequency,
                       "amplitude_deg": math.degrees(plan.amplitude),
                       "centre": plan.centre.to_mm_deg(), "start_s": tick.t,
                       "end_s": tick.t + (plan.ticks_per_block - 1) / plan.rate_hz},)
        k = round((tick.t - self._t0) * self.plan.rate_hz)
        if k >= len(self._poses):
            self._result = BlockResult(self.frequency, self._t0,
                                       self._t0 + self._last / self.plan.rate_hz, self._ticks)
            return Command(done=True)
        self._last = k
        self._ticks += 1
        return Command(joints=self._joints[k], pose=Pose.from_array(self._poses[k]),
                       events=events)


@dataclass
class SweepSamples:
    """What the sweep's analysis reads from its recording, kept in memory instead for a run
    that records nothing (``--no-record``), so it still has its Bode: the block events, the
    commanded axis at every tick, and the measured axis at every camera frame and every
    published observation that saw anything (deg; NaN where the plate was not seen). Kept by
    the same rules as the recorder keeps them, and read by the same rules
    (:func:`stewart_cli.analysis.sweep_recording.sweep_from_samples`)."""

    axis: str
    events: list[tuple[float, int, Mapping[str, Any]]] = field(default_factory=list)
    _command: list[tuple[float, float]] = field(default_factory=list, repr=False)
    _frames: list[tuple[float, float]] = field(default_factory=list, repr=False)
    _published: list[tuple[float, float]] = field(default_factory=list, repr=False)
    _last_stamp: float | None = field(default=None, repr=False)

    def add(self, tick: Tick, command: Command) -> None:
        """One tick: what the runner would have recorded of it."""
        axis, observation = self.axis, tick.observation
        if observation.stamp != self._last_stamp:
            self._last_stamp = observation.stamp
            if observation.saw_anything:
                self._frames += [(f.stamp, _axis_deg(f.pose, axis))
                                 for f in observation.plate_frames]
                self._published.append((observation.stamp,
                                        _axis_deg(observation.plate_pose, axis)))
        if command.pose is not None:
            self._command.append((tick.t, _axis_deg(command.pose, axis)))
        self.events += [(tick.t, tick.index, event) for event in command.events
                        if event.get("event") == BLOCK_EVENT]

    def commanded(self) -> tuple[np.ndarray, np.ndarray]:
        return _columns(self._command)

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        return _columns(self._frames)

    def published(self) -> tuple[np.ndarray, np.ndarray]:
        return _columns(self._published)


def _axis_deg(pose: Pose | None, axis: str) -> float:
    return math.nan if pose is None else math.degrees(getattr(pose, axis))


def _columns(rows: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """(t, value) rows as two arrays in time order, as the reader returns a timeline."""
    table = np.array(rows, dtype=float).reshape(-1, 2)
    table = table[np.argsort(table[:, 0], kind="stable")]
    return table[:, 0], table[:, 1]


@dataclass(frozen=True)
class SweepResult:
    plan: SweepPlan
    check: SweepCheck
    blocks: tuple[BlockResult, ...]
    moves: tuple[MoveResult, ...] = field(default=())
    samples: SweepSamples | None = field(default=None, repr=False)  # kept when not recorded

    def summary(self) -> dict[str, Any]:
        return {**self.plan.summary(), **self.check.summary(),
                "blocks": [b.summary() for b in self.blocks],
                "completed": len(self.blocks), "total": len(self.plan.frequencies_hz)}


Progress = Callable[[float, str], None]  # (platform seconds into the sweep, what runs now)


class SweepController:
    """The sweep as one run: to the centre, then each block after a hold, then home."""

    def __init__(self, plan: SweepPlan, check: SweepCheck, kinematics: Kinematics,
                 progress: Progress | None = None, keep_samples: bool = False):
        self.plan = plan
        self._samples = SweepSamples(plan.axis) if keep_samples else None
        self.check = check
        home = kinematics.home
        home_joints = reachable_joints(kinematics, home)
        parts: list[Controller] = []
        self._blocks: list[SineBlock] = []
        # A gap shorter than a move's settle leaves the servos still catching up with the ramp
        # when the block begins: that is the gap asked for, not a stalled servo, so those moves
        # do not judge the goals (the move home, with its settle, does).
        judge = plan.gap_s >= SETTLE_S
        for index in range(len(plan.frequencies_hz)):
            block = SineBlock(plan, index, kinematics)
            self._blocks.append(block)
            parts += [Move(check.centre_joints, plan.centre, settle_s=plan.gap_s,
                           fail_on_miss=judge), block]
        parts.append(Move(home_joints, home))
        self._sequence = Sequence(parts)
        self._progress = progress
        self._t0: float | None = None
        self._next_report = -math.inf

    @property
    def result(self) -> SweepResult:
        moves = tuple(p for p in self._sequence.result.parts if isinstance(p, MoveResult))
        blocks = tuple(b.result for b in self._blocks if b.result is not None)
        return SweepResult(self.plan, self.check, blocks, moves, self._samples)

    def start(self, platform: Platform, t: float) -> None:
        self._sequence.start(platform, t)

    def step(self, tick: Tick) -> Command:
        if self._t0 is None:
            self._t0 = tick.t
        command = self._sequence.step(tick)
        if self._samples is not None:
            self._samples.add(tick, command)
        if self._progress is not None and (tick.t >= self._next_report or command.done):
            self._next_report = tick.t + PROGRESS_EVERY_S
            self._progress(tick.t - self._t0, self._label())
        return command

    def _label(self) -> str:
        current = self._sequence.current
        done = sum(b.result is not None for b in self._blocks)
        total = len(self._blocks)
        if isinstance(current, SineBlock):
            return f"{self.plan.axis} {current.frequency:.3g} Hz ({current.index + 1}/{total})"
        return f"{self.plan.axis}: {'home' if done == total else 'to the centre'} " \
               f"({done}/{total} done)"


def run_sweep(platform: Platform, kinematics: Kinematics, plan: SweepPlan,
              check: SweepCheck | None = None, recorder: Recorder | None = None,
              progress: Progress | None = None,
              partial: list[SweepResult] | None = None) -> SweepResult:
    """Check the whole sweep (UnreachablePoseError, nothing moved) unless ``check`` says it
    was, then run it. Without a ``recorder`` the result keeps the samples the analysis needs
    (``samples``): a sweep not recorded still has its Bode. Whatever stops the run (Ctrl-C,
    SIGTERM, a fault, the e-stop), ``partial`` (if given) receives the result so far: the
    blocks it completed, before the exception goes on up."""
    if check is None:
        check = check_sweep(plan, kinematics, platform.config.max_speed)
    controller = SweepController(plan, check, kinematics, progress,
                                 keep_samples=recorder is None)
    try:
        run(platform, controller, rate_hz=plan.rate_hz, recorder=recorder)
    except BaseException:
        if partial is not None:
            partial.append(controller.result)
        raise
    return controller.result
