"""`stewart doctor`: is this machine ready to drive the platform? Each check says how to fix it.

Checks run in order and stop at the first that makes the rest meaningless (no calibration, no
port). When a check fails, the table (or the JSON, with status "error") is still printed, the
first failure is the one error line on stderr, and the exit code is that check's: 2 the
calibration, 6 the port or the bus settings (port, USB latency timer, baud rate), 5 a servo
(missing, wrong model, hardware error), 4 the e-stop latched on that port (checked after the
calibration: it refuses the next move however well the rest is set up).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from stewart_cli.cli.context import JsonFlag, emit, state, table
from stewart_cli.wording import pass_global

if TYPE_CHECKING:
    from stewart_cli.platform.shared_state import EStopLatch

USB_SERIAL_SYSFS = Path("/sys/bus/usb-serial/devices")


@dataclass(frozen=True)
class Check:
    name: str
    status: str  # "ok", "fail" or "skip"
    detail: str
    exit_code: int = 6  # of the command, when this check fails

    def summary(self) -> dict[str, str]:
        return {"name": self.name, "status": self.status, "detail": self.detail}


def register(app: typer.Typer) -> None:
    app.command("doctor")(doctor)


def latency_timer_check(port: str, wanted_ms: int, sysfs: Path = USB_SERIAL_SYSFS) -> Check:
    """The FTDI latency timer: 16 ms by default, which makes every reply wait up to 16 ms."""
    device = Path(os.path.realpath(port))
    path = sysfs / device.name / "latency_timer"
    if not path.exists():
        # Only a usb-serial driver's ttyUSBn has the file; naming a sysfs path built from
        # /dev/pts/3 would send the operator looking for something that cannot exist.
        where = (f"{path} not found" if device.name.startswith("ttyUSB")
                 else f"{device} is not a ttyUSB device; the U2D2 appears as /dev/ttyUSB*")
        return Check("usb latency timer", "skip",
                     f"{port} is not a USB serial device with a latency timer ({where})")
    value = int(path.read_text().strip())
    if value <= wanted_ms:
        return Check("usb latency timer", "ok", f"{value} ms ({path})")
    return Check("usb latency timer", "fail",
                 f"{value} ms, want {wanted_ms} ms: echo {wanted_ms} | sudo tee {path} (or a "
                 f'udev rule: ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", '
                 f'ATTR{{latency_timer}}="{wanted_ms}")')


def _checks(ctx: typer.Context) -> list[Check]:
    from stewart_cli.errors import StewartError

    cli = state(ctx)
    try:
        config = cli.session.config
    except StewartError as exc:
        return [Check("calibration", "fail", str(exc), exc.exit_code)]
    servos = config.servos
    checks = [Check("calibration", "ok", f"{cli.options.calibration_dir}: written "
                    f"{config.meta.created} by {config.meta.produced_by}"),
              _estop_check(cli.session.bus_latch, cli.session.port)]
    port = cli.options.port or servos.port
    if not os.path.exists(port):
        from stewart_cli.session import twin_bus_hint

        hint = f" {twin_bus_hint()}" if cli.session.backend_name == "sim" else ""
        return [*checks, Check("port", "fail", f"{port} does not exist: plug in the U2D2, or "
                               "for its device (ls /dev/serial/by-id/), "
                               f"{pass_global('--port', 'PORT')}{hint}")]
    if not stat.S_ISCHR(os.stat(port).st_mode):
        kind = "a directory" if os.path.isdir(port) else "not a character device"
        return [*checks, Check("port", "fail", f"{port} is {kind}, not a serial port: for the "
                               "U2D2's device (ls /dev/serial/by-id/), "
                               f"{pass_global('--port', 'PORT')}")]
    if not os.access(port, os.R_OK | os.W_OK):
        return [*checks, Check("port", "fail", f"{port} is not readable and writable by you: "
                               "sudo usermod -aG dialout $USER, then log in again")]
    checks.append(Check("port", "ok", f"{port} exists, readable and writable"))
    checks.append(latency_timer_check(port, servos.latency_timer_ms))
    from stewart_cli.cli.motors_cmds import servo_bus

    stage = "port"  # the check a failure belongs to: opening (in use, not a tty), then ...
    try:
        with servo_bus(ctx) as bus:
            checks.append(Check("baud rate", "ok", f"{servos.baud_rate} bps opens"))
            stage = "servos"
            infos = bus.connect()
            checks.append(Check("servos", "ok", "ids " + ", ".join(
                f"{i.id} (model {i.model_number}, fw {i.firmware})" for i in infos)))
            stage = "hardware errors"
            present = bus.read_present()
            bus.raise_hardware_errors(present)
            checks.append(Check("hardware errors", "ok", "none"))
    except StewartError as exc:
        checks.append(Check(stage, "fail", str(exc), exc.exit_code))
    return checks


def _estop_check(latch: EStopLatch, port: str) -> Check:
    """The e-stop latch of the bus on the port: a latched one refuses the next move however
    well the rest is set up, so "all ok" would mislead."""
    if (reason := latch.reason()) is None:
        return Check("e-stop", "ok", f"clear for the servo bus on {port}")
    return Check("e-stop", "fail", f"latched: {reason}; run '{latch.reset_command}' once the "
                 "platform is safe", 4)


def doctor(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Check the calibration, the port, the USB latency timer, the baud rate, every servo and
    the e-stop."""
    from stewart_cli.errors import BackendError, ConfigError, EStopError, PlatformFault

    checks = _checks(ctx)
    failed = [c for c in checks if c.status == "fail"]
    data = {"status": "error" if failed else "ok", "ok": not failed,
            "checks": [c.summary() for c in checks]}

    def render(out: Any) -> None:
        from rich.text import Text

        colour = {"ok": "green", "fail": "red", "skip": "yellow"}
        out.print(table("stewart doctor", ["check", "status", "detail"],
                        [[c.name, Text(c.status, style=colour[c.status]), c.detail]
                         for c in checks]))

    emit(json, data, render)
    if failed:
        error = {2: ConfigError, 4: EStopError, 5: PlatformFault}.get(failed[0].exit_code,
                                                                       BackendError)
        raise error(f"doctor: {failed[0].name}: {failed[0].detail}")
