"""`stewart calibrate ...`: commands that measure the platform and rewrite calibration files.

`zero` is the servo zero; `camera` and `extrinsics` (cli/calibrate_camera_cmds.py) calibrate
the camera; `rigid` (cli/calibrate_rigid_cmd.py) fits the rigid model's strut map.
"""

from __future__ import annotations

import typer

from stewart_cli.cli import calibrate_camera_cmds, calibrate_rigid_cmd
from stewart_cli.cli.confirm import DECLINED, YesFlag, confirm_write, require_confirmable
from stewart_cli.cli.context import JsonFlag, console, emit, state, table

PRODUCER = "stewart calibrate zero"


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Measure the platform and update the calibration files.",
                        no_args_is_help=True)
    group.command("zero")(zero)
    calibrate_camera_cmds.register_into(group)
    calibrate_rigid_cmd.register_into(group)
    app.add_typer(group, name="calibrate")


def zero(ctx: typer.Context, yes: YesFlag = False, json: JsonFlag = False) -> None:
    """Put the platform at its mechanical zero first: present positions become the zero offsets
    (servos.zero_offset_ticks in platform.toml, comments kept, date stamped). Shows the old and
    new offsets and asks first (--yes: don't ask); refuses offsets the servos cannot have."""
    from pydantic import ValidationError

    from stewart_cli.cli.motors_cmds import servo_bus
    from stewart_cli.config import (
        PLATFORM_FILE,
        PlatformConfig,
        load_platform_config,
        update_toml,
    )
    from stewart_cli.dynamixel.control_table import POSITION_MODE
    from stewart_cli.dynamixel.driver import position_limits
    from stewart_cli.errors import ConfigError

    cli = state(ctx)
    path = cli.options.calibration_dir / PLATFORM_FILE
    require_confirmable(path, yes)  # before the bus is opened
    with servo_bus(ctx) as bus:
        ticks = bus.read_present().ticks.tolist()
        torque_on = any(bus.read(servo_id, "torque_enable") for servo_id in bus.ids)
    config = load_platform_config(cli.options.calibration_dir)  # the file it replaces (see confirm)
    try:  # the file's own validation: offsets within the encoder's range
        updated = PlatformConfig.model_validate(
            {**config.model_dump(), "servos": {**config.servos.model_dump(),
                                               "zero_offset_ticks": ticks}})
    except ValidationError as exc:
        problem = exc.errors()[0]["msg"].removeprefix("Value error, ")
        raise ConfigError(f"the present positions {ticks} are not a zero: {problem}; nothing "
                          "was written") from None
    if updated.servos.operating_mode == POSITION_MODE:
        position_limits(  # refuse a wrap
            updated.servos, config.joint_min, config.joint_max,
            remedy="is the platform at its mechanical zero (every joint at 0 deg)? Put it "
                   "there and retry, or use servos.operating_mode = 4; nothing was written")
    data = {"file": str(path), "previous": config.servos.zero_offset_ticks,
            "zero_offset_ticks": ticks}

    if not json:
        rows = [[j + 1, config.servos.ids[j], data["previous"][j], ticks[j]] for j in range(6)]
        console().print(table(f"zero offsets for {path}",
                              ["joint", "id", "previous (tick)", "new (tick)"], rows))
    if not confirm_write(path, yes):
        emit(json, {**data, "status": DECLINED, "written": False},
             lambda out: out.print("nothing written"))
        return
    update_toml(path, {("servos", "zero_offset_ticks"): ticks}, PRODUCER)
    cli.session.calibration_written()
    emit(json, {**data, "written": True, "torque_on": torque_on}, lambda out: out.print(
        f"written to {path}{_limits_note(updated.servos.operating_mode, torque_on)}"))


def _limits_note(operating_mode: int, torque_on: bool) -> str:
    """What the new offsets need before the next move: in position mode the servos' position
    limits (EEPROM) follow them, written at the next torque-on or goal, which a servo refuses
    while its torque is on; said here, not only as the next move's refusal."""
    from stewart_cli.dynamixel.control_table import POSITION_MODE

    if operating_mode != POSITION_MODE:
        return ""
    if torque_on:
        return ("; torque is on, so the servos' position limits cannot follow yet: run "
                "'stewart motors torque off' with the platform supported before the next move")
    return "; the servos' position limits follow at the next torque-on or move"
