"""SimPlatform: the Platform contract on the digital twin.

One simulated clock drives everything on a 1 ms grid: goal commands pass a latency and a
100 Hz rate limit into the servo bank, the servos' angles drive the plate on its soft struts,
the plate carries the ball or puck, the camera model sees a frame every 1/90 s and the servo
state is sampled at 30 Hz and delivered after the measurement latency. Physics runs in chunks
of up to 20 steps (one goal change may fall inside a chunk), each chunk one compiled loop for
the servos and one for the plate; the ball or puck moves every ``object_dt_s`` on the same
grid.

Twin-only API (tests, benchmarks, the emulated servo bus, experiments): ``true_pose``,
``set_servo_torque``, ``place_object``/``remove_object``/``apply_impulse``/``object_state``,
``payload_kg``, ``wear_hours``, ``buckled`` and ``faults``. A strut that buckles during motion
raises :class:`~stewart_cli.errors.PlatformFault` from the clock's advance (and, if that was
not seen, from the next ``read_joints``).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from stewart_cli.config import PlatformConfig
from stewart_cli.errors import PlatformFault
from stewart_cli.geometry import Pose
from stewart_cli.platform.base import Platform
from stewart_cli.platform.shared_state import EStopLatch
from stewart_cli.platform.types import JointState, Observation
from stewart_cli.sim.ball import ObjectKind, ObjectState, PlateObject
from stewart_cli.sim.clock import SimClock
from stewart_cli.sim.fast_observation import FastObservation
from stewart_cli.sim.linear import MAX_CHUNK, REST_CHUNK
from stewart_cli.sim.observation import ObservationModel, Truth
from stewart_cli.sim.params import SimConfig
from stewart_cli.sim.plant import Plant, PlateDynamics, Trajectory, equilibrium
from stewart_cli.sim.servo import ServoBank

VELOCITY_UNIT = 0.229 * 2.0 * math.pi / 60.0  # rad/s per Present Velocity unit (0.229 rpm)
CURRENT_UNIT = 0.00269  # A per Present Current unit
OVERHEAT_C = 80.0  # XM430 default Temperature Limit
OVERHEAT_BIT = 1 << 2
CAMERA_PREROLL_FRAMES = 8  # frames before t = 0 (latency, averaging and publication rate)
REST_SPEED_RAD_S = 0.01  # servos slower than this stand still (0.6 deg/s)
REST_PLATE_RATE = 0.01  # m/s and rad/s: a plate slower than this has stopped ringing


@dataclass(frozen=True, slots=True)
class RawSample:
    """A servo sample as the physics left it (views of one chunk's outputs, which no later
    chunk writes): quantising it into a JointState costs more than a chunk of a held goal, and
    a run that never reads the joints needs none of them."""

    stamp: float
    angles: np.ndarray
    previous: np.ndarray  # the angles one step earlier: the present velocity
    dt: float
    motor_torque: np.ndarray
    temperature: np.ndarray  # rounded, C


class SimPlatform(Platform):
    name = "sim"

    def __init__(
        self,
        config: PlatformConfig,
        sim_config: SimConfig | None = None,
        seed: int = 0,
        realtime: bool = False,
        observation: ObservationModel | None = None,
        latch: EStopLatch | None = None,
    ):
        super().__init__(config, SimClock(self._advance_to, realtime=realtime,
                                          reached=self._reached), latch)
        self._lock = threading.RLock()  # the physics state: advance, goals, halt
        self._halt_requested = threading.Event()
        self.sim_config = sim = sim_config or SimConfig()
        self.seed = seed
        self.plant = Plant(config, sim, seed)
        home = config.home_joints()
        self._dt = sim.plate.physics_dt_s
        self._object_stride = max(1, round(sim.objects.object_dt_s / self._dt))
        self._servos = ServoBank(sim.servo, home, config.max_speed, self._dt)
        self._servos.set_goal(home)
        self._dynamics = PlateDynamics(self.plant, self._servos.angles, self._dt)
        self._observation = observation or FastObservation(sim.camera, seed)
        self._object: PlateObject | None = None
        self._step = 0
        self._pending: deque[tuple[int, np.ndarray]] = deque()
        self._last_slot = -(10**9)
        # Servo samples not yet read, as (time it is delivered, raw sample); built into a
        # JointState only when read_joints returns it.
        self._samples: deque[tuple[float, RawSample]] = deque()
        self._joint_state = self._joint_state_of(self._sample(0.0, self._servos.angles,
                                                              self._servos.angles, 1.0))
        self._sample_index = 1
        self._next_sample_step = self._step_at(1.0 / sim.servo.state_rate_hz)
        # The platform stood at rest with its camera running before it connected: the camera
        # model has seen the rest pose, so observe() has a published pose from the start.
        self._frame_index = -CAMERA_PREROLL_FRAMES
        while self._frame_index <= 0:
            self._emit_frame(self._dynamics.pose, None)
        self._next_frame_step = self._step_at(1.0 / sim.camera.frame_rate_hz)
        self._buckled = self._dynamics.buckled.copy()
        self._buckled_seen = self._dynamics.buckled
        self._faults: list[str] = []
        self._unreported: PlatformFault | None = None

    # ------------------------------------------------------------------ Platform hooks
    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        self._set_torque(False)

    def _set_torque(self, enabled: bool) -> None:
        for index in range(6):
            self._servos.set_torque(index, enabled)

    def _torque_state(self) -> tuple[bool, ...]:
        return tuple(bool(on) for on in self._servos.torque_on)

    def _write_goal(self, angles: np.ndarray) -> None:
        """Latency, then at most one goal per 1/max_command_rate; a newer command replaces a
        queued one that has not taken effect yet (the goal register holds the latest)."""
        servo = self.sim_config.servo
        register = self._servos.quantise(angles)  # what the Goal Position register holds
        with self._lock:
            earliest = self._step_at(self.clock.now() + servo.command_latency_s)
            if self._pending and self._pending[-1][0] >= earliest:
                self._pending[-1] = (self._pending[-1][0], register)
                return
            period = self._step_at(1.0 / servo.max_command_rate_hz)
            slot = max(earliest, self._last_slot + period, self._step + 1)
            self._last_slot = slot
            self._pending.append((slot, register))

    def _read_joints(self) -> JointState:
        self._raise_unreported()
        with self._lock:
            now = self.clock.now()
            latest = None
            while self._samples and self._samples[0][0] <= now + 1e-12:
                latest = self._samples.popleft()[1]
            if latest is not None:
                self._joint_state = self._joint_state_of(latest)
            return self._joint_state

    def _observe(self) -> Observation:
        return self._observation.latest()

    def _halt(self) -> None:
        """Safe from any thread (the e-stop): flagged first, so the advance takes it up before
        its next chunk even if this thread waits longer for the lock than one chunk lasts."""
        self._halt_requested.set()
        with self._lock:
            self._take_up_halt()

    def _take_up_halt(self) -> None:
        """Under the lock: a requested halt drops the queued goals and holds where they are."""
        if self._halt_requested.is_set():
            self._halt_requested.clear()
            self._pending.clear()
            self._servos.hold()

    # ------------------------------------------------------------------ twin-only API
    @property
    def true_pose(self) -> Pose:
        """Ground truth, for tests and benchmarks (the real platform has no such thing)."""
        return Pose.from_array(self._dynamics.pose)

    def rest_fault(self, payload_kg: float) -> PlatformFault | None:
        """The fault the twin would have standing at rest under ``payload_kg`` where it stands
        now (None if it holds it): the statics at the present joints and strut memory, so
        asking changes nothing (no time passes, no hysteresis is cycled, no noise is drawn) and
        a run after the question is the run it would have been without it."""
        with self._lock:
            saved = self.plant.payload_kg
            self.plant.payload_kg = float(payload_kg)
            try:
                now = self._dynamics
                rest = equilibrium(self._servos.angles[None, :], self.plant,
                                   initial=now.pose[None, :],
                                   hysteresis_offset=(now.hysteresis - now.strain)[None, :])
            finally:
                self.plant.payload_kg = saved
        if rest.buckled[0].any():
            return PlatformFault(", ".join(
                f"strut {i + 1} ({-rest.tension[0, i]:.0f} N)"
                for i in np.flatnonzero(rest.buckled[0])) + " buckled", fault="buckled")
        if not rest.converged[0]:
            return PlatformFault("the plate finds no equilibrium", fault="no equilibrium")
        if not rest.stable[0]:
            return PlatformFault("the plate tips over (its equilibrium is unstable)",
                                 fault="unstable")
        return None

    def set_servo_torque(self, index: int, enabled: bool) -> None:
        """Torque of one servo (the emulated Dynamixel bus writes Torque Enable per id)."""
        if enabled:
            self._require_not_stopped()
        self._servos.set_torque(index, enabled)

    def place_object(self, kind: ObjectKind, xy: np.ndarray | tuple[float, float]) -> None:
        """Put a ball or a puck at rest at ``xy`` (m, plate frame); replaces any object."""
        self._object = PlateObject(kind, np.asarray(xy, dtype=float), self.sim_config.objects)

    def remove_object(self) -> None:
        self._object = None

    def apply_impulse(self, impulse_xy: np.ndarray | tuple[float, float]) -> None:
        """Hit the object horizontally (N s, plate frame): the disturbance experiments."""
        if self._object is None:
            raise ValueError("no object on the plate: place_object() first")
        self._object.apply_impulse(np.asarray(impulse_xy, dtype=float))

    @property
    def object_state(self) -> ObjectState | None:
        return None if self._object is None else self._object.state

    @property
    def payload_kg(self) -> float:
        return self.plant.payload_kg

    @payload_kg.setter
    def payload_kg(self, value: float) -> None:
        if not value >= 0.0:
            raise ValueError(f"payload must be >= 0 kg (got {value})")
        self.plant.payload_kg = float(value)

    @property
    def wear_hours(self) -> float:
        return self.plant.wear_hours

    @wear_hours.setter
    def wear_hours(self, value: float) -> None:
        if not value >= 0.0:
            raise ValueError(f"wear must be >= 0 h (got {value})")
        self.plant.wear_hours = float(value)

    @property
    def buckled(self) -> tuple[bool, ...]:
        return tuple(bool(b) for b in self._buckled)

    @property
    def faults(self) -> list[str]:
        """Every fault raised so far, oldest first."""
        return list(self._faults)

    # ------------------------------------------------------------------ simulation
    def _step_at(self, t: float) -> int:
        return math.ceil(t / self._dt - 1e-9)

    def _advance_to(self, t: float) -> None:
        """Integrate up to time ``t``, one chunk at a time under the lock: a halt from another
        thread lands between two chunks, never inside one (a halt that waited for the lock
        while the last chunk ran takes itself up once it has the lock)."""
        target = self._last_step(t)
        while self._step < target and self._advance_chunk(target):
            pass
        self._raise_unreported()

    def _reached(self, t: float) -> float:
        """Time ``t`` if the physics got there, else the time of the step it got to (an
        advance interrupted between two chunks)."""
        step = self._step
        return t if step >= self._last_step(t) else step * self._dt

    def _last_step(self, t: float) -> int:
        """The step an advance to time ``t`` integrates up to."""
        return math.floor(t / self._dt + 1e-9)

    def _advance_chunk(self, target: int) -> bool:
        """One chunk toward step ``target``; False once there."""
        with self._lock:
            self._take_up_halt()
            if self._step >= target:
                return False
            while self._pending and self._pending[0][0] <= self._step:
                self._servos.set_goal(self._pending.popleft()[1])
            n = min(REST_CHUNK if self._at_rest() else MAX_CHUNK, target - self._step)
            switch = None
            if self._pending and self._pending[0][0] < self._step + n:
                # One goal change may fall inside a chunk; a second one ends the chunk.
                if len(self._pending) > 1:
                    n = min(n, self._pending[1][0] - self._step)
                switch_step, goal = self._pending.popleft()
                switch = (switch_step - self._step, goal)
            self._chunk(n, switch)
            return True

    def _at_rest(self) -> bool:
        """Whether no goal is on its way, the servos have finished their profiles and stand
        still, and the plate has stopped moving: then a chunk may be REST_CHUNK long."""
        servos = self._servos  # on Python floats: six numbers, a tenth of numpy's call cost
        return (not self._pending and not servos.clipped
                and servos.reference.tolist() == servos.goal.tolist()
                and max(map(abs, servos.velocities.tolist())) < REST_SPEED_RAD_S
                and max(map(abs, self._dynamics.rate.tolist())) < REST_PLATE_RATE)

    def _chunk(self, n: int, switch: tuple[int, np.ndarray] | None) -> None:
        start = self._step
        before = self._servos.angles  # replaced, never written in place, by the chunk
        joints = self._servos.advance(n, self._dynamics.servo_torque, switch)
        trajectory = self._dynamics.advance(joints, self._servos.goal)
        positions = self._step_object(start, trajectory)
        self._step = start + n
        self._check_buckling()
        frame_period = 1.0 / self.sim_config.camera.frame_rate_hz
        while self._next_frame_step <= self._step:
            row = max(self._next_frame_step - start - 1, 0)
            ball = positions[self._object_entry(start, row)] if positions else None
            self._emit_frame(trajectory.poses[row], ball)
            self._next_frame_step = self._step_at(self._frame_index * frame_period)
        servo = self.sim_config.servo
        while self._next_sample_step <= self._step:
            row = max(self._next_sample_step - start - 1, 0)
            stamp = self._sample_index / servo.state_rate_hz
            self._deliver(stamp + servo.measurement_latency_s,
                          self._sample(stamp, joints[row], joints[row - 1] if row else before,
                                       self._dt))
            self._sample_index += 1
            self._next_sample_step = self._step_at(self._sample_index / servo.state_rate_hz)

    def _deliver(self, due: float, sample: RawSample) -> None:
        """Queue a sample for read_joints, dropping the one before it once this one is due at
        the physics' present time: every later read would return this one or a newer one, so
        a run that never reads (a raster hold) keeps two samples, not every one."""
        samples = self._samples
        samples.append((due, sample))
        if len(samples) > 1 and samples[1][0] <= self._step * self._dt + 1e-12:
            samples.popleft()

    def _step_object(self, start: int, trajectory: Trajectory) -> list[tuple[float, float]]:
        """Move the object every ``object_dt_s`` on the global step grid. Returns its position
        before the chunk followed by its position after each of its own steps; row r of the
        chunk sees entry ``_object_entry(start, r)`` (held between its steps)."""
        if self._object is None:
            return []
        stride = self._object_stride
        rows = range(self._first_object_row(start), len(trajectory.poses), stride)
        held = [(self._object.x, self._object.y)]
        if rows:
            held += self._object.advance(trajectory.motion, rows.start, stride, stride * self._dt)
        return held

    def _first_object_row(self, start: int) -> int:
        stride = self._object_stride
        return (stride - (start + 1) % stride) % stride

    def _object_entry(self, start: int, row: int) -> int:
        first = self._first_object_row(start)
        return 0 if row < first else (row - first) // self._object_stride + 1

    def _emit_frame(self, pose: np.ndarray, ball: tuple[float, float] | None) -> None:
        """Feed the camera model one frame's true state."""
        period = 1.0 / self.sim_config.camera.frame_rate_hz
        self._observation.update(Truth(
            stamp=self._frame_index * period,
            plate_pose=Pose(*pose.tolist()),
            ball=None if ball is None else np.array(ball),
            ball_radius=self.sim_config.objects.ball_radius_m,
            object_kind=None if self._object is None else self._object.kind,
        ))
        self._frame_index += 1

    def _sample(self, stamp: float, angles: np.ndarray, previous: np.ndarray, dt: float
                ) -> RawSample:
        """One Present-state read at ``stamp`` (``angles``, the step before them ``previous``,
        ``dt`` apart): the winding temperature is state and is read now; the rest of the
        JointState is built only if the sample is read."""
        return RawSample(stamp, angles, previous, dt, self._servos.motor_torque,
                         np.rint(self._servos.temperature))

    def _joint_state_of(self, sample: RawSample) -> JointState:
        """The sample quantised like the XM430's registers."""
        servos, temperature = self._servos, sample.temperature
        errors = tuple(OVERHEAT_BIT if c >= OVERHEAT_C else 0 for c in temperature.tolist())
        velocities = (sample.angles - sample.previous) / sample.dt
        return JointState(
            stamp=sample.stamp,
            angles=servos.quantise(sample.angles),
            velocities=np.rint(velocities / VELOCITY_UNIT) * VELOCITY_UNIT,
            currents=np.rint(servos.currents(sample.motor_torque) / CURRENT_UNIT) * CURRENT_UNIT,
            temperatures=temperature,
            hardware_errors=errors,
        )

    def _check_buckling(self) -> None:
        buckled = self._dynamics.buckled
        if buckled is self._buckled_seen:  # only a re-linearisation changes the flags
            return
        self._buckled_seen = buckled
        if not (buckled != self._buckled).any():
            return
        new = np.flatnonzero(buckled & ~self._buckled)
        self._buckled = buckled.copy()
        if len(new):
            load = -self._dynamics.tension
            names = ", ".join(f"strut {i + 1} ({load[i]:.0f} N)" for i in new)
            message = (f"{names} buckled: compressive load past the critical load; "
                       "reduce the payload or move out of this part of the workspace")
            self._faults.append(message)
            self._unreported = PlatformFault(message, fault="buckled")

    def _raise_unreported(self) -> None:
        if self._unreported is not None:
            fault, self._unreported = self._unreported, None
            raise fault
