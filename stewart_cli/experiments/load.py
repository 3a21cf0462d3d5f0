"""The load test: per payload, the sag at home, the top speed and the usable share of the raster.

Paper, System Characterization: loaded with progressively larger weights until parts of the
workspace buckled, the platform keeps its full control space with 2 kg (its working load) and
half of it with 3.5 kg (its maximum load), on top of its own 1 kg of plate and fence; its top
speed falls from 0.1 m/s unloaded to 0.09 m/s with 2 kg.

One run, and one recording, per payload (:class:`PayloadTrial`): home from just above and a
settle (the camera's pose there gives the sag against the unloaded run), the speed moves
(:mod:`~stewart_cli.experiments.speed`), the raster visits
(:mod:`~stewart_cli.experiments.raster`: the whole raster, or a shuffled sample of it for a
quicker estimate with its 95 % interval), home again. The payload is changed between runs by
``change_payload``: :class:`TwinPayload` sets the twin's, and the CLI asks an operator on
hardware. The unloaded platform is always measured first: it is the sag's reference.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from stewart_cli.control.runner import Command, Controller, Tick, run
from stewart_cli.control.sequence import Sequence
from stewart_cli.errors import PlatformFault
from stewart_cli.experiments.move import Move, reachable_joints
from stewart_cli.experiments.raster import HOLD_S, RasterScan, ScanResult
from stewart_cli.experiments.speed import AXES, SpeedParts, SpeedResult
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.base import Kinematics

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder
    from stewart_cli.sim.platform import SimPlatform

SAG_SETTLE_S = 2.0  # at home before the pose is read (the last 0.2 s are averaged)
# Home is approached from this far above in every trial: the struts' hysteresis then has the
# same recent history whatever the trial before did, so the sag is the payload's alone.
APPROACH_DZ_M = 0.010
TWIN_SETTLE_S = 1.0  # the twin at rest once the test's payload is off: a fault shows now
PROGRESS_EVERY_S = 1.0  # platform seconds between progress reports

ChangePayload = Callable[[float], None]  # put this payload (kg) on the plate
Progress = Callable[[int, str], None]  # (units of work done in this trial, what runs now)
Recorders = Callable[[float], contextlib.AbstractContextManager]  # payload -> Recorder | None


@dataclass(frozen=True)
class PayloadResult:
    payload_kg: float
    home: Pose | None  # the camera's pose at home after settling; None if not seen
    speed: SpeedResult | None
    scan: ScanResult | None  # None when the trial visits no raster (the speed test)
    sag_mm: float | None = None  # unloaded home z minus this one's (:func:`sag_mm`)
    recording: str | None = None

    def summary(self) -> dict[str, Any]:
        return {"payload_kg": self.payload_kg, "sag_mm": self.sag_mm,
                "home": self.home.to_mm_deg() if self.home else None,
                **(self.speed.summary() if self.speed else {}),
                **(self.scan.summary() if self.scan else {}), "recording": self.recording}


def sag_mm(unloaded_z_mm: float | None, z_mm: float | None) -> float | None:
    """How far below the unloaded platform's the plate sits at home (mm), from the two home
    z's (mm); None when either was not seen. The one definition of the sag: a trial's result
    and the report of recordings made before trials recorded it both use it."""
    if unloaded_z_mm is None or z_mm is None:
        return None
    return unloaded_z_mm - z_mm


def trial_units(raster: np.ndarray | None) -> int:
    """A trial's units of work for progress: the moves to, at and from home, the speed moves
    (a start and two measured moves per axis) and each raster visit."""
    return 3 + 3 * len(AXES) + (0 if raster is None else len(raster))


class PayloadTrial:
    """One payload's run: speed moves, home (from above: the sag), raster visits (if any),
    home. The speed moves come first because they are the same in every trial and wash out
    the struts' memory of what came before: measured after them, the 2 kg sag is 1.34-1.39 mm
    whatever the raster before it (after 1, 4 or 16 poses of the unloaded trial's raster; read
    first it was 1.15, 0.94 or 0.44 mm)."""

    def __init__(self, payload_kg: float, kinematics: Kinematics,
                 raster: np.ndarray | None = None, hold_s: float = HOLD_S,
                 progress: Progress | None = None):
        self.payload_kg = payload_kg
        # The sag's reference, the unloaded trial's home, set before this trial runs (the
        # unloaded trial is its own), so the trial's result, and its recording, holds its sag.
        self.unloaded_home: Pose | None = None
        home = kinematics.home
        home_joints = reachable_joints(kinematics, home)
        above = Pose(home.x, home.y, home.z + APPROACH_DZ_M, home.roll, home.pitch, home.yaw)
        above_joints = reachable_joints(kinematics, above)
        self.speed = SpeedParts(kinematics)  # UnreachablePoseError before anything moves
        self.scan = None if raster is None else RasterScan(raster, home_joints, hold_s)
        self._home = Move(home_joints, home, settle_s=SAG_SETTLE_S)
        speed_parts = self.speed.controllers()
        parts: list[Controller] = [*speed_parts, Move(above_joints, above), self._home]
        if self.scan is not None:
            parts.append(self.scan)
        parts.append(Move(home_joints, kinematics.home))
        self.units = trial_units(raster)
        self._sequence = Sequence(parts)
        self._progress = progress
        self._next_report = -math.inf

    @property
    def result(self) -> PayloadResult:
        home = self._home.result
        reached = home.reached if home else None
        reference = reached if self.payload_kg == 0.0 else self.unloaded_home
        sag = sag_mm(None if reference is None else reference.z * 1000.0,
                     None if reached is None else reached.z * 1000.0)
        return PayloadResult(self.payload_kg, reached, self.speed.result(),
                             self.scan.result if self.scan is not None else None, sag)

    def note_fault(self, fault: PlatformFault) -> bool:
        """The runner's ``tolerate``: buckles during the raster visits are what the test
        measures; anywhere else a fault ends the run."""
        return self.scan is not None and self._sequence.current is self.scan \
            and self.scan.note_fault(fault)

    def start(self, platform: Platform, t: float) -> None:
        self._sequence.start(platform, t)

    def step(self, tick: Tick) -> Command:
        command = self._sequence.step(tick)
        if self._progress is not None and (tick.t >= self._next_report or command.done):
            self._next_report = tick.t + PROGRESS_EVERY_S
            self._report(command.done)
        return command

    def _report(self, done: bool) -> None:
        """Units of work: each move, and each raster visit rather than the scan as one part."""
        assert self._progress is not None
        units = self._sequence.result.completed
        label = f"{self.payload_kg:g} kg"
        if self.scan is not None:
            visited = self.scan.visited
            units += visited - (visited == self.scan.result.planned)
            if self._sequence.current is self.scan:
                label += f": raster {visited}/{self.scan.result.planned}"
        self._progress(self.units if done else units, label)


def run_trial(platform: Platform, trial: PayloadTrial,
              recorder: Recorder | None = None) -> PayloadResult:
    run(platform, trial, recorder=recorder, tolerate=trial.note_fault)
    return replace(trial.result, recording=str(recorder.path) if recorder is not None else None)


class TwinPayload:
    """Changes the payload of the digital twin (its twin-only ``payload_kg``)."""

    def __init__(self, sim: SimPlatform):
        self.sim = sim
        self.original_kg = sim.payload_kg

    def __call__(self, payload_kg: float) -> None:
        self.sim.payload_kg = payload_kg

    def check(self, payloads: list[float]) -> None:
        """Before anything is commanded: could the twin stand at rest under each payload? One
        it cannot hold (a strut buckles, the plate tips) is a PlatformFault naming it. Asked of
        the statics, so the question leaves the twin as it was: the unloaded trial after it
        starts where it would have without it (and a replay of it reproduces it)."""
        for payload in payloads:
            if (fault := self.sim.rest_fault(payload)) is not None:
                raise PlatformFault(f"the twin cannot hold a {payload:g} kg payload at rest: "
                                    f"{fault}; nothing was commanded; test lighter payloads",
                                    fault.servo_id, fault.fault)

    def restore(self) -> None:
        self.sim.payload_kg = self.original_kg
        with contextlib.suppress(PlatformFault):  # standing again: the fault was reported
            self.sim.clock.sleep_until(self.sim.clock.now() + TWIN_SETTLE_S)


def with_unloaded_first(payloads: list[float]) -> list[float]:
    """The payloads in the order given, the unloaded platform (the sag's reference) first."""
    return [0.0, *[p for p in payloads if p != 0.0]]


@dataclass(frozen=True)
class LoadTestResult:
    trials: tuple[PayloadResult, ...]

    def summary(self) -> dict[str, Any]:
        return {"payloads": [t.summary() for t in self.trials]}


def run_load_test(platform: Platform, kinematics: Kinematics, payloads: list[float],
                  change_payload: ChangePayload, recorders: Recorders,
                  raster: np.ndarray | None = None, hold_s: float = HOLD_S,
                  progress: Callable[[int, int, str], None] | None = None,
                  partial: list[LoadTestResult] | None = None) -> LoadTestResult:
    """Every payload's trial (the unloaded one first), each its own run and recording;
    ``progress(done, total, label)`` in units of moves and raster visits. Whatever stops it
    (Ctrl-C, SIGTERM, a fault, the e-stop), ``partial`` (if given) receives the trials
    finished before, and the exception goes on up."""
    order = with_unloaded_first(payloads)
    trials: list[PayloadTrial] = []
    for payload in order:  # every pose checked before the first payload is put on
        offset = sum(t.units for t in trials)
        report = None if progress is None else (
            lambda units, label, offset=offset: progress(offset + units, total, label))
        trials.append(PayloadTrial(payload, kinematics, raster, hold_s, report))
    total = sum(t.units for t in trials)
    results: list[PayloadResult] = []
    try:
        for trial in trials:
            if results:  # the unloaded trial ran first: the sag's reference
                trial.unloaded_home = results[0].home
            change_payload(trial.payload_kg)
            with recorders(trial.payload_kg) as recorder:
                try:
                    results.append(run_trial(platform, trial, recorder))
                except PlatformFault as fault:  # outside the raster: the test cannot go on
                    raise PlatformFault(f"with {trial.payload_kg:g} kg: {fault}",
                                        fault.servo_id, fault.fault) from None
    except BaseException:
        if partial is not None:
            partial.append(LoadTestResult(tuple(results)))
        raise
    return LoadTestResult(tuple(results))
