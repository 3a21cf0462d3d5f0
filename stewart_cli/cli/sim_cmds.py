"""`stewart sim ...`: the digital twin's tools. `bus` serves emulated servos on a pty."""

from __future__ import annotations

import contextlib
from typing import Annotated

import typer

from stewart_cli.cli.context import JsonFlag, emit, state
from stewart_cli.cli.units import number_option


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Digital-twin tools.", no_args_is_help=True)
    group.command("bus")(bus)
    app.add_typer(group, name="sim")


def bus(
    ctx: typer.Context,
    missing: Annotated[list[int] | None, typer.Option(
        "--missing", metavar="ID", help="Servo id that does not answer (repeatable; one of "
        "servos.ids).")] = None,
    drop_rate: Annotated[float, number_option(
        "--drop-rate", help="Fraction of replies to drop at random (a noisy bus).", low=0.0,
        high=1.0, metavar="FRACTION")] = 0.0,
    json: JsonFlag = False,
) -> None:
    """Emulate the six servos on a pty backed by the real-time twin; print its port and serve
    until Ctrl-C or SIGTERM. Use it from another shell:
    stewart --backend hardware --port PORT ..."""
    import time

    from stewart_cli.cli.motors_cmds import configured_ids
    from stewart_cli.dynamixel.emulator import EmulatedBus, FaultPlan

    cli = state(ctx)
    configured_ids(ctx, missing or [], "--missing")
    faults = FaultPlan(missing=set(missing or ()), drop_probability=drop_rate)
    with EmulatedBus(cli.session.config, seed=cli.options.seed, faults=faults) as emulated:
        ids = cli.session.config.servos.ids
        silent = sorted(faults.missing)
        data = {"port": emulated.port, "ids": ids, "missing": silent, "drop_rate": drop_rate}
        emit(json, data, lambda out: out.print(
            f"emulated servo bus on {emulated.port} (ids {ids}"
            + (f"; not answering: {silent}" if silent else "")
            + (f"; dropping {drop_rate:.0%} of replies" if drop_rate else "")
            + "); Ctrl-C to stop"))
        with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C, SIGTERM: stop serving
            while True:
                time.sleep(0.5)
