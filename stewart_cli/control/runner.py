"""The one fixed-rate control loop: every experiment is a Controller run by :func:`run`.

Each tick the runner reads the platform once (``read_joints()`` and ``observe()``), hands both to
``controller.step(tick)``, checks the e-stop, sends the command's joint goals, and records what
crossed the Platform boundary. It owns everything an experiment would otherwise copy: the loop
on the platform's Clock (wall time on hardware; on the twin, sleeping advances the physics),
deadline accounting, stopping on Ctrl-C, SIGTERM, e-stop, fault or the controller's ``done``,
halting the platform when interrupted, and a recording that always ends with why it stopped.

Deadline accounting. Tick ``k`` is due at ``start + k / rate_hz``. A tick that starts more than
:data:`OVERRUN_FRACTION` of a period after its deadline counts as an *overrun* (it still runs).
After a stall, ticks whose whole period has passed are *missed*: skipped and counted, never
run back to back to catch up; the loop resumes at the tick whose period contains the present.
A controller that has nothing to do until ``t`` says so with ``Command.wake_at``: the runner
sleeps to the first tick at or after ``t`` in one ``clock.sleep_until`` call, and those ticks
are *slept*, neither run nor missed (a 3 s hold costs one call, not 300 ticks).

E-stop. ``platform.estop_reason`` is checked every tick after ``step`` and before commanding,
so a stop latched by the controller, another thread or (through the platform) another process
ends the run within one tick with :class:`EStopError`. A ``wake_at`` sleep on a clock that takes
wall time (hardware, a realtime twin) is slept in slices of :data:`ESTOP_POLL_S`, the e-stop
checked between them, so a stop ends a long hold within a slice, not at its end; a free-running
twin sleeps it in one call (a 3 s hold costs it milliseconds, and slices would cut its physics
chunks). The platform itself has already halted (the e-stop acts on the platform, not here).

Expected faults. A run that provokes faults on purpose (a load test finds where the platform
buckles) passes ``tolerate``: a :class:`PlatformFault` it accepts is written to the recording
as a ``fault_tolerated`` event and the loop goes on with the next tick. Never while the e-stop
is latched (a hardware fault latches it: the operator decides, not the experiment). Only what
the platform reports is tolerated (from the clock's advance, or reading the joints or the
camera): a fault a controller raises from its own step always ends the run.

Stopping. Ctrl-C (SIGINT) and SIGTERM, which is handled the same way, halt the platform and
re-raise, so the CLI exits 130; an e-stop raises EStopError (exit 4), a platform fault
PlatformFault (exit 5). The recording's ``meta/result`` says ``stopped_by`` and why in every
case. Signals raise only while the loop runs: from the moment the controller is done, or the
run was stopped, they wait until the halt and the recording are finished (in a CLI command,
until the command has printed its result), see :mod:`stewart_cli.interrupts`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from stewart_cli import interrupts
from stewart_cli.errors import EStopError, PlatformFault, StewartError
from stewart_cli.geometry import Pose
from stewart_cli.interrupts import Terminated
from stewart_cli.platform.shared_state import require_clear
from stewart_cli.platform.types import JointState, Observation

if TYPE_CHECKING:
    from stewart_cli.platform.base import Platform
    from stewart_cli.recording.writer import Recorder

log = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 100.0  # the XM430 bus accepts commands at up to 100 Hz (paper)
OVERRUN_FRACTION = 0.2  # a tick starting later than this fraction of its period overran
_GRID_EPS = 1e-6  # in periods: float noise in clock arithmetic is not a missed tick
# On a clock that sleeps in wall time, the longest sleep between two e-stop checks: a hold
# (up to scan's 600 s) ends this soon after a stop latched by another process.
ESTOP_POLL_S = 0.1


@dataclass
class LoopStats:
    """Running totals of the loop (the runner updates them in place; copy to keep)."""

    ticks: int = 0  # ticks run (step called)
    overruns: int = 0  # ticks that started more than OVERRUN_FRACTION of a period late
    missed: int = 0  # ticks skipped because their whole period passed during a stall
    slept: int = 0  # ticks skipped on purpose: the controller asked to wake later
    worst_lateness_s: float = 0.0  # latest start after a deadline (a stall's full length)

    def copy(self) -> LoopStats:
        return LoopStats(**asdict(self))

    def since(self, earlier: LoopStats) -> LoopStats:
        """The counts between ``earlier`` (a copy) and now; the worst lateness is the run's."""
        return LoopStats(self.ticks - earlier.ticks, self.overruns - earlier.overruns,
                         self.missed - earlier.missed, self.slept - earlier.slept,
                         self.worst_lateness_s)

    def summary(self) -> dict[str, Any]:
        return {"ticks": self.ticks, "overruns": self.overruns, "missed": self.missed,
                "slept": self.slept, "worst_lateness_ms": round(self.worst_lateness_s * 1e3, 3)}


@dataclass(frozen=True, slots=True)
class Tick:
    """What a controller sees each tick: read once, each value with its own stamp."""

    index: int  # position on the loop grid: t = start + index / rate_hz (skips jump ahead)
    t: float  # s, platform clock: this tick's deadline
    joints: JointState  # the latest joint state (``joints.stamp``: when it was sampled)
    observation: Observation  # the latest observation (``observation.stamp``: capture time)
    loop: LoopStats  # the runner's running totals, live (copy to keep)
    recording: bool = True  # whether Command.terms is recorded (a controller may skip them)


@dataclass(frozen=True, slots=True)
class Command:
    """A controller's answer to one tick."""

    joints: np.ndarray | None = None  # rad, goal joint angles; None: send nothing this tick
    done: bool = False  # the controller has finished (joints, if any, are still sent)
    terms: Mapping[str, float] | None = None  # recorded as controller/<name> (PID terms...)
    wake_at: float | None = None  # s, platform clock: nothing to do before this time
    pose: Pose | None = None  # the plate pose the joints aim at (recorded as plate/commanded)
    events: tuple[Mapping[str, Any], ...] = ()  # JSON objects for the recording's events


class Result(Protocol):
    """A controller's result: a dataclass with a JSON summary (what --json and meta/result
    show)."""

    def summary(self) -> dict[str, Any]: ...


class Controller(Protocol):
    """One experiment's logic, run by :func:`run` (or as a part of a Sequence)."""

    def start(self, platform: Platform, t: float) -> None:
        """Called once before the first tick: check inputs and refuse (raise) before anything
        moves, and prepare (``platform.ensure_torque()``)."""

    def step(self, tick: Tick) -> Command: ...

    @property
    def result(self) -> Result | None:
        """The result so far (None until there is one)."""


@dataclass(frozen=True)
class RunOutcome:
    stopped_by: str  # "done" (only value returned; the others are raised, see STOPPED_BY)
    result: Result | None
    loop: LoopStats
    started_s: float  # s, platform clock, first tick's deadline
    ended_s: float  # s, platform clock, when the loop ended

    @property
    def duration_s(self) -> float:
        return self.ended_s - self.started_s


STOPPED_BY = ("done", "interrupted", "terminated", "estop", "fault", "error")


def stopped_by(exc: BaseException | None) -> str:
    """The ``stopped_by`` word of a run that ended with ``exc`` (None: the controller's done)."""
    if exc is None:
        return "done"
    if isinstance(exc, Terminated):
        return "terminated"
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted"
    if isinstance(exc, EStopError):
        return "estop"
    if isinstance(exc, PlatformFault):
        return "fault"
    return "error"


def run(platform: Platform, controller: Controller, *, rate_hz: float = DEFAULT_RATE_HZ,
        recorder: Recorder | None = None, overrun_fraction: float = OVERRUN_FRACTION,
        tolerate: Callable[[PlatformFault], bool] | None = None) -> RunOutcome:
    """Run ``controller`` at ``rate_hz`` on the platform's clock until it is done.

    Returns when the controller says done; otherwise raises what stopped the run (EStopError,
    PlatformFault, KeyboardInterrupt or :class:`Terminated`, the controller's own errors) after
    halting the platform. ``recorder`` (one run per Recorder) is begun once the controller's
    ``start`` has passed its checks, so a refused run leaves no file; it is closed, with
    ``meta/result``, however the run ends. ``tolerate`` is asked about each platform fault
    (the experiment's own note of it, True to go on); see the module's "Expected faults".
    Outside a CLI command, a signal that arrives after the controller is done is raised once
    the recording is closed (KeyboardInterrupt instead of the outcome: it was asked for).
    """
    scope = interrupts.RunScope()
    loop = _Loop(platform, controller, rate_hz, recorder, overrun_fraction, tolerate,
                 finished=scope.finishing)
    with scope:
        try:
            scope.moving()
            return loop.run()
        except BaseException as exc:
            scope.finishing()  # an exception of our own: a signal must not cut the halt short
            loop.stop(exc)
            raise
        finally:
            scope.finishing()
            loop.close()


class _Loop:
    def __init__(self, platform: Platform, controller: Controller, rate_hz: float,
                 recorder: Recorder | None, overrun_fraction: float,
                 tolerate: Callable[[PlatformFault], bool] | None = None,
                 finished: Callable[[], None] = lambda: None):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0 (got {rate_hz})")
        self.platform = platform
        self.controller = controller
        self.rate_hz = rate_hz
        self.period = 1.0 / rate_hz
        self.recorder = recorder
        self.overrun_s = overrun_fraction * self.period
        self.overrun_fraction = overrun_fraction
        self.tolerate = tolerate
        self.finished = finished  # called the moment the controller is done: signals wait
        self.stats = LoopStats()
        self._sleeping_from: int | None = None  # the tick a sleep began at, until slept
        self.start_s = math.nan
        self.index = 0
        self.ended_s = math.nan
        self.ticking = False  # the controller passed its checks and the loop began
        self.outcome: dict[str, Any] = {}

    def run(self) -> RunOutcome:
        platform, controller, recorder = self.platform, self.controller, self.recorder
        clock = platform.clock
        controller.start(platform, clock.now())  # may refuse: nothing has moved, no file
        if recorder is not None:
            recorder.begin(rate_hz=self.rate_hz, overrun_fraction=self.overrun_fraction,
                           controller=type(controller).__name__)
        self.ticking = True
        self.start_s = clock.now()
        k = 0
        while True:
            try:  # what the platform reports while the clock runs or when it is read
                k, deadline, lateness = self._wait_for(k)
                joints, observation = platform.read_joints(), platform.observe()
            except PlatformFault as fault:
                if not self._tolerated(fault, k):
                    raise
                k += 1
                continue
            command = self._tick(k, deadline, lateness, joints, observation)
            if command.done:
                self.finished()  # from here a signal must not throw the finished run away
                self.ended_s = clock.now()
                self.outcome = {"stopped_by": "done", "stop_reason": None}
                return RunOutcome("done", controller.result, self.stats, self.start_s,
                                  self.ended_s)
            k += 1
            if command.wake_at is not None:
                wake = math.ceil((command.wake_at - self.start_s) * self.rate_hz - _GRID_EPS)
                if wake > k:
                    self._sleeping_from = k  # counted as slept once slept (_wait_for)
                    k = wake

    def _tolerated(self, fault: PlatformFault, k: int) -> bool:
        """Whether the run goes on after ``fault`` (raised while waiting for or running tick
        ``k``): the experiment expects it and the e-stop is not latched. Recorded if so."""
        if self.tolerate is None or self.platform.estop_reason is not None:
            return False
        if not self.tolerate(fault):
            return False
        log.info("tolerated fault at tick %d: %s", k, fault)
        if self.recorder is not None:
            self.recorder.event(self.platform.clock.now(), k, {
                "event": "fault_tolerated", "fault": fault.fault, "servo_id": fault.servo_id,
                "message": str(fault)})
        return True

    def _wait_for(self, k: int) -> tuple[int, float, float]:
        """Sleep to tick ``k``'s deadline and account for lateness; returns the tick to run
        (later than ``k`` after a stall), its deadline and how late it starts."""
        stats, clock, period = self.stats, self.platform.clock, self.period
        deadline = self.start_s + k * period
        try:
            self._sleep_until(deadline)
        finally:  # a sleep cut short (an e-stop, Ctrl-C) counts the ticks it did sleep
            if self._sleeping_from is not None:
                reached = min(k, math.floor((clock.now() - self.start_s) * self.rate_hz
                                            + _GRID_EPS))
                stats.slept += max(0, reached - self._sleeping_from)
                self._sleeping_from = None
        now = clock.now()
        lateness = now - deadline
        if lateness > stats.worst_lateness_s:
            stats.worst_lateness_s = lateness
        if lateness >= period:  # stalled past whole periods: skip them, never catch up
            due = math.floor((now - self.start_s) * self.rate_hz + _GRID_EPS)
            if due > k:
                stats.missed += due - k
                log.info("stall: %d tick(s) missed (%.1f ms late at tick %d)", due - k,
                         lateness * 1e3, k)
                k = due
                deadline = self.start_s + k * period
                lateness = now - deadline
        if lateness > self.overrun_s:
            stats.overruns += 1
            log.info("overrun: tick %d started %.2f ms late (period %.1f ms)", k,
                     lateness * 1e3, period * 1e3)
        return k, deadline, lateness

    def _sleep_until(self, deadline: float) -> None:
        """Sleep to ``deadline``; in wall time, in slices with the e-stop checked after each
        (the module's "E-stop"): a hold of hundreds of seconds is no longer deaf to it."""
        clock = self.platform.clock
        if clock.realtime:
            while clock.now() < deadline - ESTOP_POLL_S:
                clock.sleep_until(clock.now() + ESTOP_POLL_S)
                require_clear(self.platform.latch)
        clock.sleep_until(deadline)

    def _tick(self, k: int, deadline: float, lateness: float, joints: JointState,
              observation: Observation) -> Command:
        """With the tick's one read: step the controller, check the e-stop, command, record."""
        platform, recorder = self.platform, self.recorder
        self.index = k
        self.stats.ticks += 1
        if recorder is not None:
            recorder.joint_state(joints)
            recorder.observation(observation)
            recorder.lateness(deadline, k, lateness)
        command = self.controller.step(Tick(k, deadline, joints, observation, self.stats,
                                            recorder is not None))
        require_clear(platform.latch)  # one stat of the shared latch: any process's e-stop
        if command.joints is not None:
            sent = platform.clock.now()
            platform.command_joints(command.joints)
            if recorder is not None:
                recorder.joint_command(sent, k, command.joints)
        if recorder is not None:
            if command.pose is not None:
                recorder.commanded_pose(deadline, k, command.pose)
            if command.terms:
                recorder.terms(deadline, k, command.terms)
            for event in command.events:
                recorder.event(deadline, k, event)
            recorder.flush_if_due()
        return command

    def stop(self, exc: BaseException) -> None:
        """Halt after an abnormal end and note why (the exception is re-raised by run)."""
        self.ended_s = self.platform.clock.now()
        why = stopped_by(exc)
        reason = {"interrupted": "Ctrl-C (SIGINT)",
                  "terminated": str(exc) or "SIGTERM"}.get(why, str(exc))
        self.outcome = {"stopped_by": why, "stop_reason": reason}
        log.info("run stopped by %s: %s", why, reason)
        # A run refused by its checks commanded nothing; a latched e-stop (and a hardware
        # fault, which latches it) has halted the platform already.
        if self.ticking and self.platform.estop_reason is None:
            try:
                self.platform.halt()
            except Exception as secondary:  # noqa: BLE001 - the first error is the one to report
                log.info("halting after the stop failed too: %s", secondary)
                self.outcome["halt_failed"] = str(secondary)
        if not isinstance(exc, StewartError | KeyboardInterrupt):
            self.outcome["stop_reason"] = f"{type(exc).__name__}: {exc}"

    def close(self) -> None:
        """End the recording with the outcome and the controller's result (if it began)."""
        recorder = self.recorder
        if recorder is None:
            return
        try:
            if recorder.began:
                result = self.controller.result
                t = self.ended_s if math.isfinite(self.ended_s) else self.platform.clock.now()
                recorder.event(t, self.index, {"event": "stopped", **self.outcome})
                recorder.set_result(**self.outcome, loop=self.stats.summary(),
                                    started_s=self.start_s, ended_s=t,
                                    result=result.summary() if result is not None else None)
        finally:
            recorder.close()
