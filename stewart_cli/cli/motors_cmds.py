"""`stewart motors scan|status|torque|reboot`: the servo bus itself, below the Platform.

These talk to the servos directly (no joint limits, no trajectory), so they work when the
platform cannot: a servo missing, one shut down by a hardware error, torque to drop by hand.
A servo id given on the command line must be one of the calibration's ``servos.ids`` (254, the
broadcast id, would reach every servo).
"""

from __future__ import annotations

import contextlib
import math
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.completion_hints import choices
from stewart_cli.cli.context import JsonFlag, UnitsCommand, emit, state, table

if TYPE_CHECKING:
    from stewart_cli.dynamixel.driver import DynamixelBus, PresentState

WATCH_PERIOD_S = 0.1
TORQUE = ("on", "off")  # `motors torque on|off`
ServoIds = Annotated[Optional[list[int]], typer.Option(  # noqa: UP045
    "--id", metavar="ID", help="Only this servo (repeatable). Default: every configured servo.")]


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="The XM430 servos on the bus: scan, status, torque, reboot.",
                        no_args_is_help=True)
    group.command("scan")(scan)
    group.command("status")(status)
    group.command("torque", cls=UnitsCommand)(torque)
    group.command("reboot", cls=UnitsCommand)(reboot)
    app.add_typer(group, name="motors")


def servo_bus(ctx: typer.Context) -> contextlib.AbstractContextManager[DynamixelBus]:
    return state(ctx).session.servo_bus()


def configured_ids(ctx: typer.Context, ids: list[int], param_hint: str) -> list[int]:
    """``ids`` if every one is a configured servo id; else a usage error naming them."""
    configured = state(ctx).session.config.servos.ids
    unknown = [i for i in ids if i not in configured]
    if unknown:
        raise typer.BadParameter(
            f"servo id {', '.join(map(str, unknown))} is not on this platform; its servos are "
            f"ids {', '.join(map(str, configured))} (servos.ids in platform.toml)",
            param_hint=param_hint)
    return ids


def scan(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Every servo on the bus (broadcast ping): id, model, firmware, and the baud rate it
    answered at."""
    with servo_bus(ctx) as bus:
        servos = [{"id": info.id, "joint": bus.joint_of(info.id) if info.id in bus.ids else None,
                   "model_number": info.model_number, "firmware": info.firmware,
                   "baud_rate": info.baud_rate}
                  for info in bus.scan()]
        missing = sorted(set(bus.ids) - {s["id"] for s in servos})
        data = {"status": "error" if missing else "ok", "port": bus.port_name,
                "port_baud_rate": bus.config.baud_rate, "servos": servos, "missing": missing}

    def render(out: Any) -> None:
        rows = [[s["id"], s["joint"], s["model_number"], s["firmware"], s["baud_rate"]]
                for s in servos]
        out.print(table(f"servos on {data['port']} at {data['port_baud_rate']} bps",
                        ["id", "joint", "model", "firmware", "answered at (bps)"], rows))
        if missing:
            out.print(f"configured but not answering: ids {missing}", style="red")

    emit(json, data, render)
    if missing:
        _not_answering(missing, data["port"], bus.ids)


def _not_answering(missing: list[int], port: str, ids: list[int]) -> None:
    """The exit of a bus command some configured servos did not answer (after its table),
    each named as everywhere else ("servo id 3 (joint 3)"); it is `motors scan` or `status`
    itself, so it does not send the operator to `motors scan`."""
    from stewart_cli.errors import PlatformFault

    names = ", ".join(f"servo id {i} (joint {ids.index(i) + 1})" for i in missing)
    raise PlatformFault(f"{names} did not answer on {port}; the others are shown. Check the "
                        "power, the cabling and the ids", missing[0], "no reply")


def _read_present(bus: DynamixelBus) -> tuple[PresentState, list[int]]:
    """One sync read; if a servo does not answer, each servo on its own, so the ones that do
    still show (the missing ones are listed, their values meaningless)."""
    from stewart_cli.dynamixel.control_table import PRESENT_BLOCK_SIZE
    from stewart_cli.dynamixel.driver import PortLost
    from stewart_cli.errors import PlatformFault

    try:
        return bus.read_present(), []
    except PortLost:  # not six missing servos: `--watch` would show them missing for ever,
        raise         # on a port that cannot come back
    except PlatformFault:
        blocks, missing = [], []
        for servo_id in bus.ids:
            try:
                blocks.append(bus.read_present_block(servo_id))
            except PortLost:
                raise
            except PlatformFault:
                blocks.append(bytes(PRESENT_BLOCK_SIZE))
                missing.append(servo_id)
        return bus.decode_present(blocks), missing


def _status_data(bus: DynamixelBus) -> dict[str, Any]:
    from stewart_cli.dynamixel.control_table import hardware_error_names

    present, missing = _read_present(bus)

    def column(values: Any, convert: Any = float) -> list[Any]:
        return [None if i in missing else convert(v) for i, v in zip(bus.ids, values, strict=True)]

    return {
        "status": "error" if missing else "ok",
        "ids": bus.ids,
        "missing": missing,
        "ticks": column(present.ticks, int),
        "joints_deg": column(present.angles, math.degrees),
        "velocities_deg_s": column(present.velocities, math.degrees),
        "currents_a": column(present.currents),
        "temperatures_c": column(present.temperatures),
        "torque": [None if i in missing else bool(bus.read(i, "torque_enable"))
                   for i in bus.ids],
        "hardware_errors": column(present.hardware_errors, hardware_error_names),
    }


def _status_table(data: dict[str, Any]) -> Any:
    from rich.text import Text

    def cells(j: int) -> list[Any]:
        if data["ids"][j] in data["missing"]:
            return [Text("missing", style="red"), *[None] * 6]
        return [data["ticks"][j], data["joints_deg"][j], data["velocities_deg_s"][j],
                data["currents_a"][j], data["temperatures_c"][j],
                "on" if data["torque"][j] else "off", ", ".join(data["hardware_errors"][j]) or "-"]

    rows = [[j + 1, data["ids"][j], *cells(j)] for j in range(len(data["ids"]))]
    return table("servos", ["joint", "id", "position (tick)", "angle (deg)", "velocity (deg/s)",
                            "current (A)", "temperature (C)", "torque", "errors"], rows)


def status(
    ctx: typer.Context,
    watch: Annotated[bool, typer.Option(
        "--watch", help="Refresh live until Ctrl-C (or SIGTERM; exit 0).")] = False,
    json: JsonFlag = False,
) -> None:
    """Present state of every servo: position, velocity, current, temperature, torque, errors.
    A servo that does not answer is marked and the others shown; then exit 5."""

    if watch and json:
        raise typer.BadParameter("--watch refreshes a table for people; drop it with --json",
                                 param_hint="--watch")
    if watch and state(ctx).in_script:  # it would hold every later line of the script
        raise typer.BadParameter("refreshes until Ctrl-C, which a shell script cannot type; "
                                 "use 'motors status' (one read) in scripts", param_hint="--watch")
    with servo_bus(ctx) as bus:
        if not watch:
            data = _status_data(bus)
            emit(json, data, lambda out: out.print(_status_table(data)))
            if data["missing"]:
                _not_answering(data["missing"], bus.port_name, bus.ids)
            return
        import time

        from rich.live import Live

        from stewart_cli.cli.context import console

        out = console()
        with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C, SIGTERM: stop watching
            if not out.is_terminal:  # a log or a pipe: a table per refresh, each printed at once
                while True:
                    out.print(_status_table(_status_data(bus)))
                    out.file.flush()
                    time.sleep(WATCH_PERIOD_S)
            with Live(_status_table(_status_data(bus)), console=out,
                      refresh_per_second=1 / WATCH_PERIOD_S) as live:
                while True:
                    time.sleep(WATCH_PERIOD_S)
                    live.update(_status_table(_status_data(bus)))


def torque(
    ctx: typer.Context,
    enabled: Annotated[str, typer.Argument(**choices(TORQUE), help="on or off.")],
    ids: ServoIds = None,
    json: JsonFlag = False,
) -> None:
    """Torque on or off on every servo, or on those given with --id (off: the platform goes
    limp; support it first). On is refused while the e-stop is latched."""
    if enabled not in TORQUE:
        raise typer.BadParameter(f"expected on or off (got {enabled!r})", param_hint="on|off")
    chosen = configured_ids(ctx, ids, "--id") if ids else None
    data = {"torque": enabled, "ids": state(ctx).session.servo_torque(enabled == "on", chosen)}
    emit(json, data, lambda out: out.print(
        f"torque {enabled}: servo ids {', '.join(map(str, data['ids']))}"))


def reboot(
    ctx: typer.Context,
    servo_id: Annotated[int, typer.Argument(metavar="ID", help="Servo id to reboot (one of "
                                            "servos.ids).")],
    json: JsonFlag = False,
) -> None:
    """Reboot one servo: clears a hardware-error shutdown (torque comes back off)."""
    configured_ids(ctx, [servo_id], "ID")
    model, errors = state(ctx).session.reboot_servo(servo_id)
    data = {"rebooted": servo_id, "model_number": model, "hardware_error_status": errors}
    emit(json, data, lambda out: out.print(
        f"servo id {servo_id} rebooted; hardware error status {errors}"))
