"""`stewart config show|check`: the calibration as loaded, and its validation."""

from __future__ import annotations

import typer

from stewart_cli.cli.context import JsonFlag, emit, state


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Show or check the calibration files.", no_args_is_help=True)
    group.command("show")(show)
    group.command("check")(check)
    app.add_typer(group, name="config")


def show(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Print the platform calibration (mm and degrees, as in the file)."""
    config = state(ctx).session.config
    data = config.model_dump()

    def render(out) -> None:  # noqa: ANN001
        from rich.pretty import Pretty

        out.print(f"{state(ctx).options.calibration_dir / 'platform.toml'}")
        out.print(Pretty(data))

    emit(json, data, render)


def check(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Validate the calibration files; exits non-zero with the first problem."""
    cli = state(ctx)
    config = cli.session.config  # raises ConfigError with file:line: field: problem
    kin = cli.session.kinematics
    home = kin.ik(kin.home)
    if not home.ok:
        from stewart_cli.errors import ConfigError

        raise ConfigError(f"{cli.options.calibration_dir / 'platform.toml'}: [home] is not "
                          f"reachable: {home.reason}")
    data = {"ok": True, "calibration": str(cli.options.calibration_dir),
            "created": config.meta.created, "produced_by": config.meta.produced_by}
    emit(json, data, lambda out: out.print(
        f"[green]ok[/]: {cli.options.calibration_dir} (written {config.meta.created} by "
        f"{config.meta.produced_by})"))
