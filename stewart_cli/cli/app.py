"""The command tree shared by `stewart ...` and `stewart shell`.

Each command group lives in its own module and is registered here; the REPL dispatches every
line to this same tree, so the two can never drift apart.
"""

from __future__ import annotations

from difflib import get_close_matches
from pathlib import Path
from typing import Annotated, Optional

import typer
from typer._click.exceptions import NoSuchOption, UsageError
from typer.core import TyperGroup

from stewart_cli.cli import (
    analysis_cmds,
    ball_cmds,
    calibrate_cmds,
    collect_cmds,
    config_cmds,
    doctor_cmd,
    gains_cmds,
    init_cmd,
    kinematics_cmds,
    load_cmds,
    motion_cmds,
    motors_cmds,
    perception_cmds,
    replay_cmds,
    shell_cmd,
    sim_cmds,
    sweep_cmd,
)
from stewart_cli.cli.context import INVOCATION, CliState, Invocation, given
from stewart_cli.cli.units import SEED_MAX, number_option

LINE_OPTIONS = ("--help", "--version")  # the root's options a shell line may give


class RootGroup(TyperGroup):
    """The command tree's root, where a mistyped command's "Did you mean" names only what the
    line may run. typer's own suggests from every command: in the shell ``stats`` and ``shel``
    were offered ``shell``, which a shell line refuses, and ``hepl`` not the shell's ``help``;
    ``help --bogus`` was offered ``--runs`` and ``--verbose``, global options a line refuses."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)
        except NoSuchOption as exc:
            if INVOCATION.get(Invocation()).in_shell:
                exc.possibilities = get_close_matches(exc.option_name, LINE_OPTIONS)
            raise

    def resolve_command(self, ctx: typer.Context, args: list[str]):  # noqa: ANN201 - click's
        in_shell = INVOCATION.get(Invocation()).in_shell
        if in_shell and args[:1] and args[0] in shell_cmd.NOT_IN_SHELL:
            raise UsageError("already in the shell", ctx=ctx)
        try:  # click's resolution, without typer's suggestions from every command
            return self._click_resolve_command(ctx, args)
        except UsageError as exc:
            names = ([*shell_cmd.line_commands(self), *shell_cmd.SHELL_WORDS] if in_shell
                     else [name for name, command in self.commands.items() if not command.hidden])
            if args and (matches := get_close_matches(args[0], names)):
                exc.message = (f"{exc.message.rstrip('.')}. Did you mean "
                               f"{', '.join(map(repr, matches))}?")
            raise


app = typer.Typer(
    name="stewart",
    cls=RootGroup,
    help="Operate a soft Stewart platform (HSA struts, XM430 servos, AprilTag camera), "
    "real or simulated.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"stewart {version('stewart-cli')}")
        raise typer.Exit()


@app.callback()
def main_options(
    ctx: typer.Context,
    backend: Annotated[
        Optional[str],  # noqa: UP045 - typer needs Optional at runtime on 3.11
        typer.Option(metavar="sim|hardware", envvar="STEWART_BACKEND",
                     help="Backend: the digital twin or the real platform. Default: the "
                     "calibration's."),
    ] = None,
    calibration: Annotated[
        Path, typer.Option(metavar="DIR", help="Calibration folder (platform.toml and friends).",
                           envvar="STEWART_CALIBRATION")
    ] = Path("calibration"),
    port: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(metavar="PORT", envvar="STEWART_PORT",
                     help="Serial port of the servo bus (hardware backend), e.g. /dev/ttyUSB0. "
                     "Default: the calibration's servos.port."),
    ] = None,
    seed: Annotated[int, number_option("--seed", help="Random seed of the simulated platform.",
                                       low=0, high=SEED_MAX)] = 0,
    realtime: Annotated[
        bool, typer.Option(help="Run the simulated platform at wall-clock speed.")
    ] = False,
    camera: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(metavar="SOURCE", envvar="STEWART_CAMERA",
                     help="Hardware backend only (refused on sim: see --sim-camera): camera "
                     "device index or path, or recorded footage (a video file, a folder of "
                     "frames or one image). Default: no camera."),
    ] = None,
    sim_camera: Annotated[
        str, typer.Option(metavar="fast|render",
                          help="Simulated camera: fast (measurement model) or render (draw "
                          "1280x720 frames and run the real AprilTag and ball pipeline; slow).")
    ] = "fast",
    ik: Annotated[
        str, typer.Option(metavar="MODEL", envvar="STEWART_IK",
                          help="IK model that move, home and the controllers command through: "
                          "rigid (closed form), learned (the paper's network, "
                          "calibration/learned_ik.npz) or residual (rigid plus a learned "
                          "correction, calibration/residual_ik.npz).")
    ] = "rigid",
    wear_hours: Annotated[
        Optional[float],  # noqa: UP045
        number_option("--wear-hours", low=0.0, high=100_000.0, unit="h",
                      help="Simulated platform: operating hours of its HSA set, which lengthen "
                      "and soften the struts (0: freshly printed; the paper's PID tests ran on "
                      "a set worn 120 h). Default: sim.toml's plate.wear_hours.")
    ] = None,
    runs: Annotated[Path, typer.Option(metavar="DIR", help="Folder for recordings.")] = Path(
        "runs"),
    record: Annotated[bool, typer.Option(help="Record runs that move the platform.")] = True,
    verbose: Annotated[
        bool, typer.Option("-v", "--verbose", help="Log bus retries, late replies, dropped "
                           "camera frames and control-loop overruns (stderr).")
    ] = False,
    version: Annotated[bool, typer.Option("--version", is_eager=True, callback=_version,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Global options come before the command (in `stewart shell`: when the shell starts)."""
    if verbose:
        from stewart_cli.log import enable_verbose_logging

        enable_verbose_logging()
    if ctx.obj is not None:  # inside `stewart shell`: the Session is already open
        return
    from typer._click.core import ParameterSource

    from stewart_cli.kinematics.registry import IK_MODELS
    from stewart_cli.session import BACKENDS, SIM_CAMERAS, SessionOptions

    if backend is not None and backend not in BACKENDS:
        raise typer.BadParameter(f"choose one of {', '.join(BACKENDS)}", param_hint="--backend")
    if sim_camera not in SIM_CAMERAS:
        raise typer.BadParameter(f"choose one of {', '.join(SIM_CAMERAS)}",
                                 param_hint="--sim-camera")
    if ik not in IK_MODELS:
        raise typer.BadParameter(f"choose one of {', '.join(IK_MODELS)}", param_hint="--ik")
    if port is not None and not port.strip():
        raise typer.BadParameter("is empty: give the servo bus's serial port, e.g. "
                                 "/dev/ttyUSB0 (or leave --port out for the calibration's)",
                                 param_hint="--port")
    if camera is not None and not camera.strip():
        raise typer.BadParameter("is empty: give a camera index, device or footage (or leave "
                                 "--camera out)", param_hint="--camera")
    ctx.obj = CliState(
        SessionOptions(calibration, backend, port, seed, realtime, sim_camera, camera, ik,
                       wear_hours),
        runs_dir=runs, record=record,
        camera_from_env=ctx.get_parameter_source("camera") == ParameterSource.ENVIRONMENT,
        twin_flags=tuple(flag for flag, typed in (
            ("--wear-hours", wear_hours is not None), ("--realtime", realtime),
            ("--sim-camera", given(ctx, "sim_camera")))
            if typed),
    )
    ctx.call_on_close(ctx.obj.close)


for module in (kinematics_cmds, motion_cmds, collect_cmds, config_cmds, motors_cmds,
               calibrate_cmds, perception_cmds, analysis_cmds, sim_cmds, doctor_cmd, init_cmd,
               shell_cmd, sweep_cmd, load_cmds, replay_cmds, gains_cmds, ball_cmds):
    module.register(app)
