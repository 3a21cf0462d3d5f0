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
    """Validate every calibration file present; exits non-zero with the first problem."""
    from stewart_cli.errors import ConfigError
    from stewart_cli.perception.camera_config import CAMERA_FILE, load_camera_config
    from stewart_cli.sim.params import SIM_FILE, load_sim_config

    cli = state(ctx)
    folder = cli.options.calibration_dir
    config = cli.session.config  # raises ConfigError with file:line: field: problem
    kin = cli.session.kinematics
    home = kin.ik(kin.home)
    if not home.ok:
        raise ConfigError(f"{folder / 'platform.toml'}: [home] is not reachable: {home.reason}")
    checked = ["platform.toml"]
    if (folder / CAMERA_FILE).exists():
        load_camera_config(folder)
        checked.append(CAMERA_FILE)
    if (folder / SIM_FILE).exists():
        load_sim_config(folder / SIM_FILE)
        checked.append(SIM_FILE)
    data = {"ok": True, "calibration": str(folder), "files": checked,
            "created": config.meta.created, "produced_by": config.meta.produced_by}
    emit(json, data, lambda out: out.print(
        f"[green]ok[/]: {folder}: {', '.join(checked)} (platform.toml written "
        f"{config.meta.created} by {config.meta.produced_by})"))
