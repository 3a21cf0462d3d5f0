"""Session: calibration, kinematics and the backend connection, opened once.

The CLI opens a Session per command; the REPL keeps one alive across commands, so the backend
connection (a serial port, the twin's state) and loaded models survive between lines. Everything
is opened lazily: `stewart ik` never touches a backend, `stewart --help` loads nothing.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

from stewart_cli.config import (
    DEFAULT_CALIBRATION_DIR,
    PLATFORM_FILE,
    PlatformConfig,
    load_platform_config,
)
from stewart_cli.errors import BackendError, ConfigError, PortInUseError
from stewart_cli.kinematics.base import Kinematics
from stewart_cli.platform.base import Platform
from stewart_cli.platform.shared_state import EStopLatch
from stewart_cli.wording import pass_global

if TYPE_CHECKING:
    from stewart_cli.control.gains import ControlConfig
    from stewart_cli.dynamixel.driver import DynamixelBus
    from stewart_cli.kinematics.rigid import RigidKinematics
    from stewart_cli.platform.shared_state import FileLatch
    from stewart_cli.sim.params import SimConfig

BACKENDS = ("sim", "hardware")
SIM_CAMERAS = ("fast", "render")


def twin_bus_hint() -> str:
    """Said when a command that talks to the real servos finds no bus while the backend is the
    twin."""
    return ("(this command talks to the real servos; to try it on the twin, run `stewart sim "
            "bus` in another terminal, then for the port it prints, "
            f"{pass_global('--port', 'PORT')})")


@dataclass(frozen=True)
class EStopped:
    """What an e-stop did: the latched reason, and whether torque went off (the open platform
    dropped it, or the broadcast reached the bus on the port)."""

    reason: str
    torque_off: bool


@dataclass(frozen=True)
class SessionOptions:
    calibration_dir: Path = DEFAULT_CALIBRATION_DIR
    backend: str | None = None  # None: the calibration's `backend`
    port: str | None = None  # None: the calibration's `servos.port`
    seed: int = 0
    realtime: bool = False
    sim_camera: str = "fast"  # "fast": measurement model; "render": frames through the pipeline
    camera: str | None = None  # hardware: camera device index or path, a video or frame folder
    ik: str = "rigid"  # the IK model move, home and the controllers use (kinematics.registry)
    wear_hours: float | None = None  # twin: operating hours of its HSA set (None: sim.toml's)


class Session:
    def __init__(self, options: SessionOptions | None = None):
        self.options = options or SessionOptions()
        self._platform: Platform | None = None
        self._control: ControlConfig | None = None
        self._gains_set: set[str] = set()  # dotted paths `gains set` changed, not yet saved

    @property
    def config(self) -> PlatformConfig:
        """The platform calibration (loaded with the rigid model, once)."""
        return self.rigid.config

    @cached_property
    def kinematics(self) -> Kinematics:
        """The IK model chosen by ``options.ik``: what moves and controllers command through."""
        if self.options.ik == "rigid":
            return self.rigid
        from stewart_cli.kinematics.registry import load

        return load(self.options.ik, self.config, self.options.calibration_dir)

    @cached_property
    def rigid(self) -> RigidKinematics:
        """The rigid model, whatever ``--ik`` says: FK, the Jacobian and the geometry. Loading
        it loads the calibration, which is refused (ConfigError) when the model cannot reach
        the calibration's own home pose: the twin would rest, and ``home`` would drive, outside
        the joint limits."""
        from stewart_cli.kinematics.rigid import RigidKinematics

        path = self.options.calibration_dir / PLATFORM_FILE
        config = load_platform_config(self.options.calibration_dir)
        with numerical_failure_is_config_error(path, "the rigid model",
                                               "[geometry], [home] and [struts]"):
            rigid = RigidKinematics(config)
        if (why := rigid.home_unreachable()) is not None:
            raise ConfigError(f"{path}: [home] is not reachable: {why}")
        return rigid

    @property
    def control(self) -> ControlConfig:
        """The controllers' gains and limits: ``control.toml``, read on first use, unless the
        session set its own (``gains set`` in the shell, for the session's next runs)."""
        if self._control is None:
            from stewart_cli.control.control_file import load_control_config

            self._control = load_control_config(self.options.calibration_dir)
        return self._control

    def set_gains(self, config: ControlConfig, path: str) -> None:
        """The session's gains from now on: ``config``, which ``gains set`` made by changing
        ``path`` (kept: ``gains save`` writes only what the session set)."""
        self._control = config
        self._gains_set.add(path)

    @property
    def control_overridden(self) -> bool:
        """True once the session set its own gains (they may still equal the file's)."""
        return bool(self._gains_set)

    @property
    def gains_set(self) -> frozenset[str]:
        """The dotted paths the session's ``gains set`` changed since control.toml was read."""
        return frozenset(self._gains_set)

    def unsaved_gains(self) -> dict[str, tuple[float, float]]:
        """Dotted path -> (control.toml's value, the session's) where the session's gains
        (``gains set`` in the shell) differ from the file as it is on disk now: what a run
        uses that its recorded control.toml does not say."""
        if not self._gains_set:
            return {}
        from stewart_cli.control.control_file import changed, load_control_config

        return changed(self.control, load_control_config(self.options.calibration_dir))

    def gains_to_save(self, unsaved: dict[str, tuple[float, float]] | None = None
                      ) -> dict[str, tuple[float, float]]:
        """Of :meth:`unsaved_gains` (``unsaved``, when the caller has them: control.toml read
        once), those this session's ``gains set`` changed: what ``gains save`` writes, and what
        leaving the shell drops. The others are values another process or an editor wrote to
        control.toml since the session read it."""
        differing = self.unsaved_gains() if unsaved is None else unsaved
        return {path: values for path, values in differing.items() if path in self._gains_set}

    def reload_control(self) -> None:
        """Drop the session's gains, overrides included: the next use reads control.toml
        (after ``gains save`` wrote it, or to discard what ``gains set`` changed)."""
        self._control = None
        self._gains_set.clear()

    def reload_calibration(self) -> None:
        """Forget the loaded calibration and its models: the next use reads the files again
        (after a calibration command rewrote them). Gains the session set survive: a camera or
        strut calibration in the middle of tuning must not silently undo ``gains set``; gains
        not overridden are read from control.toml again."""
        for name in ("rigid", "kinematics"):
            self.__dict__.pop(name, None)
        if not self._gains_set:
            self._control = None

    def calibration_written(self) -> None:
        """After a calibration command rewrote a file: close the platform, opened with the old
        offsets, strut map or camera pose (the camera stream and the twin's camera read
        camera.toml when it opens), so it neither drives nor measures with them again, and
        forget the loaded calibration: the next command opens both from the files."""
        self.close()
        self.reload_calibration()

    @property
    def backend_name(self) -> str:
        return self.options.backend or self.config.backend

    @property
    def has_camera(self) -> bool:
        """Whether the platform can measure the plate: the twin always has its camera model;
        the hardware only with a camera source (``camera``), without which every observation
        reports the plate as not seen."""
        return self.backend_name == "sim" or self.options.camera is not None

    @property
    def port(self) -> str:
        """The servo bus port: ``--port``, else the calibration's."""
        return self.options.port or self.config.servos.port

    @cached_property
    def bus_latch(self) -> FileLatch:
        """The e-stop latch of the real servo bus on this session's port: the one `motors`
        commands obey whatever the backend, because they always talk to that bus."""
        from stewart_cli.platform.shared_state import FileLatch, port_key

        return FileLatch(port_key(self.port), reset_command=self.reset_command)

    @cached_property
    def twin_latch(self) -> FileLatch:
        """The twin's e-stop latch: the twin is known by its calibration folder."""
        from stewart_cli.platform.shared_state import FileLatch, sim_key

        return FileLatch(sim_key(self.options.calibration_dir), reset_command=self.reset_command)

    @property
    def reset_command(self) -> str:
        """The `estop --reset` that clears this session's latches from any terminal: with the
        calibration folder and the port when they are not the ones it would take by itself."""
        import shlex

        words = ["stewart"]
        if self.options.calibration_dir != DEFAULT_CALIBRATION_DIR:
            words += ["--calibration", shlex.quote(str(self.options.calibration_dir))]
        if self.port != self.config.servos.port:
            words += ["--port", shlex.quote(self.port)]
        return " ".join([*words, "estop", "--reset"])

    @property
    def latch(self) -> FileLatch:
        """This session's platform's e-stop latch, shared by every process."""
        return self.bus_latch if self.backend_name == "hardware" else self.twin_latch

    @property
    def latches(self) -> dict[str, FileLatch]:
        """Every platform this session can drive, by name: its twin and the servo bus on its
        port. An e-stop latches both, so a stop typed without `--backend hardware` (the
        calibration says sim) still stops the robot another terminal drives on that port."""
        return {f"the twin of calibration folder {self.options.calibration_dir}":
                self.twin_latch,
                f"the servo bus on {self.port}": self.bus_latch}

    @property
    def platform(self) -> Platform:
        """The connected backend, opened on first use (and again after its port went away)."""
        self._forget_lost_bus()
        if self._platform is None:
            platform = open_platform(self.backend_name, self.config, self.options, self.latch)
            platform.connect()
            self._platform = platform
        return self._platform

    @contextlib.contextmanager
    def servo_bus(self) -> Iterator[DynamixelBus]:
        """The servo bus below the Platform (motors commands, calibration): the open hardware
        platform's own (the REPL holds the port), or the configured port opened for now."""
        from stewart_cli.platform.hardware import HardwarePlatform

        self._forget_lost_bus()
        if isinstance(self._platform, HardwarePlatform):
            yield self._platform.bus
            return
        from stewart_cli.dynamixel.driver import DynamixelBus

        bus = DynamixelBus(self.config.servos, self.options.port)
        try:
            bus.open()
        except BackendError as exc:
            if self.backend_name == "hardware" or isinstance(exc, PortInUseError):
                raise
            raise BackendError(f"{exc} {twin_bus_hint()}") from None
        try:
            yield bus
        finally:
            bus.close()

    def servo_torque(self, enabled: bool, ids: list[int] | None = None) -> list[int]:
        """`motors torque on|off` on ``ids`` (default every servo); returns the ids. On is
        refused while the e-stop is latched; it checks every servo answers (the right model,
        no hardware error) and writes the servos' settings first, as the platform does before
        its first torque-on: torque on over factory EEPROM (no position limits, 500 us return
        delay) would skip them, and the next move, unable to change EEPROM with torque on,
        would refuse."""
        if enabled:
            self.require_not_stopped()
        with self.servo_bus() as bus:
            if enabled:
                bus.connect()
                bus.configure(self.config.joint_min, self.config.joint_max)
            bus.set_torque(enabled, ids)
            return list(ids or bus.ids)

    def reboot_servo(self, servo_id: int) -> tuple[int, int]:
        """`motors reboot`: reboot one servo (clears a hardware-error shutdown; torque comes
        back off) and ping it again; returns its model number and Hardware Error Status. An
        open platform (the REPL's) writes its settings again before it next drives."""
        import time

        from stewart_cli.platform.hardware import HardwarePlatform

        with self.servo_bus() as bus:
            bus.reboot(servo_id)
            if isinstance(self._platform, HardwarePlatform):
                self._platform.forget_settings()
            time.sleep(0.05)  # a real XM430 takes a moment before it answers again
            info = bus.ping(servo_id)
            return info.model_number, bus.read(servo_id, "hardware_error_status")

    def emergency_stop(self) -> EStopped:
        """Latch the e-stop for every process and every platform of this session (the twin and
        the servo bus on the port, see ``latches``), stop and drop torque; returns the latched
        reason and whether the bus's servos were told to drop torque.

        The latches are written first: every process driving either platform refuses its next
        command (a control loop checks it every tick). With no platform open in this process
        (another terminal's `stewart move` may hold the port), a torque-off broadcast that needs
        nothing but the port stops the servos now: an error if the backend is the hardware,
        skipped if the port cannot be opened on the twin (no U2D2 plugged in: then nothing was
        sent, and the result says so); an open platform (the REPL's) halts and drops torque
        itself. Torque is dropped even if a latch cannot be written.
        """
        reason = "operator e-stop"
        sent = False
        try:
            try:
                if self._platform is not None:
                    self._platform.emergency_stop(reason)  # halts first: no file I/O before it
            finally:
                for latch in self.latches.values():
                    latch.set(reason)
        finally:
            if self._platform is not None:
                self._platform.disable_torque()
            sent = self._drop_torque_on_port()
        return EStopped(self.latch.reason() or reason,
                        self._platform is not None or sent)

    def _drop_torque_on_port(self) -> bool:
        """The torque-off broadcast on the port; False if it could not be sent (the twin's
        backend with no bus there)."""
        from stewart_cli.platform.hardware import HardwarePlatform, drop_torque_on_port

        if isinstance(self._platform, HardwarePlatform):
            return True  # its own bus, torque dropped above
        try:
            drop_torque_on_port(self.config, self.options.port)
        except BackendError as exc:
            if self.backend_name != "hardware":
                return False
            # The latches are already written: say so, or an operator reading only "cannot
            # open" would not know the stop holds for every process (nor that torque is on).
            latched = [name for name, latch in self.latches.items()
                       if latch.reason() is not None]
            if not latched:
                raise
            raise BackendError(f"e-stop latched for {' and '.join(latched)}, but torque off "
                               f"was not sent: {exc}") from None
        return True

    def reset_emergency_stop(self) -> None:
        """Clear every latch ``emergency_stop`` sets, for every process; needs no backend (the
        servos keep torque off until the next move turns it on, and says so)."""
        for latch in self.latches.values():
            latch.clear()

    def require_not_stopped(self) -> None:
        """EStopError if the servo bus's e-stop is latched (for commands below the Platform:
        `motors`, which drive the bus on the port whatever the backend)."""
        from stewart_cli.platform.shared_state import require_clear

        require_clear(self.bus_latch)

    def _forget_lost_bus(self) -> None:
        """Close an open hardware platform whose port went away (the U2D2 unplugged): its file
        descriptor is dead for good, so in `stewart shell` every later command would fail the
        same way even after the U2D2 is plugged back in; the next use opens the port afresh."""
        from stewart_cli.platform.hardware import HardwarePlatform

        if isinstance(self._platform, HardwarePlatform) and self._platform.bus.lost:
            self.close()

    def close(self) -> None:
        if self._platform is not None:
            platform, self._platform = self._platform, None
            platform.close()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_platform(name: str, config: PlatformConfig, options: SessionOptions,
                  latch: EStopLatch | None = None) -> Platform:
    if name == "sim":
        from stewart_cli.sim.params import SIM_FILE, SimConfig, load_sim_config
        from stewart_cli.sim.platform import SimPlatform

        sim_path = options.calibration_dir / SIM_FILE
        sim_config = load_sim_config(sim_path) if sim_path.exists() else SimConfig()
        if options.wear_hours is not None:
            sim_config = sim_config.model_copy(update={"plate": sim_config.plate.model_copy(
                update={"wear_hours": options.wear_hours})})
        files = f"{sim_path} and {options.calibration_dir / PLATFORM_FILE}"
        with numerical_failure_is_config_error(
                files, "the digital twin's statics",
                "[plate] masses and inertias, [strut] stiffnesses and the strut length map"):
            platform = SimPlatform(config, sim_config, seed=options.seed,
                                   realtime=options.realtime,
                                   observation=_sim_camera(options, sim_config), latch=latch)
            if not platform.true_pose.is_finite():
                raise FloatingPointError("the plate's rest pose is not finite")
        return platform
    if name == "hardware":
        from stewart_cli.platform.hardware import HardwarePlatform
        from stewart_cli.platform.types import WallClock

        clock = WallClock()
        camera = None
        if options.camera is not None:
            from stewart_cli.perception.camera_config import load_camera_config
            from stewart_cli.perception.stream import CameraStream

            camera = CameraStream(options.camera, load_camera_config(options.calibration_dir),
                                  clock)
        return HardwarePlatform(config, port=options.port or config.servos.port,
                                observation=camera, clock=clock, latch=latch)
    raise BackendError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")


@contextlib.contextmanager
def numerical_failure_is_config_error(files: object, model: str, check: str) -> Iterator[None]:
    """A numerical failure while building a model from the calibration (a singular matrix, an
    overflow, a NaN rest pose) is the calibration's fault: one ConfigError naming the files,
    the model and what to check, not a traceback. Values that pass the files' validation can
    still be absurd together (a plate of a tonne on HSA struts). numpy's overflow and invalid
    results raise here rather than warn, so a model is never built on NaNs."""
    import numpy as np

    try:
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            yield
    except (ArithmeticError, ValueError) as exc:  # numpy's LinAlgError is a ValueError
        raise ConfigError(f"{files}: {model} failed numerically ({exc}); check {check}"
                          ) from None


def _sim_camera(options: SessionOptions, sim: SimConfig):  # noqa: ANN202 - ObservationModel
    """The twin's camera: the fast measurement model, blind where the pipeline is (beyond
    camera.toml's ball_area_radius_mm, when the folder has one), or rendered frames through the
    real pipeline."""
    from stewart_cli.perception.camera_config import CAMERA_FILE, load_camera_config

    camera_path = options.calibration_dir / CAMERA_FILE
    if options.sim_camera == "fast":
        from stewart_cli.sim.fast_observation import FastObservation

        reach = (load_camera_config(options.calibration_dir).ball_area_radius
                 if camera_path.exists() else None)
        return FastObservation(sim.camera, options.seed, reach)
    if options.sim_camera == "render":
        from stewart_cli.sim.render_observation import RenderedObservation

        return RenderedObservation(load_camera_config(options.calibration_dir), options.seed,
                                   latency_frames=sim.camera.latency_frames)
    raise BackendError(f"unknown sim camera {options.sim_camera!r}; choose one of "
                       f"{', '.join(SIM_CAMERAS)}")
