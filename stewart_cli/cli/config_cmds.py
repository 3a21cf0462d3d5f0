"""`stewart config show|check`: the calibration as loaded, and its validation (with a
trajectory file checked against it, before anything moves)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.context import JsonFlag, emit, state
from stewart_cli.wording import plural

if TYPE_CHECKING:
    from rich.text import Text

    from stewart_cli.control.gains import ControlConfig


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Show or check the calibration files.", no_args_is_help=True)
    group.command("show")(show)
    group.command("check")(check)
    app.add_typer(group, name="config")


def show(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Print the platform calibration as loaded (defaults filled in), as TOML in the file's
    mm and degrees: what could be pasted back into platform.toml (--json: a JSON object)."""
    from stewart_cli.config import PLATFORM_FILE, config_toml

    config = state(ctx).session.config
    path = state(ctx).options.calibration_dir / PLATFORM_FILE
    # soft wrap: a line broken at the terminal's width would not be TOML
    emit(json, config.model_dump(),
         lambda out: out.print(f"# {path}\n{config_toml(config)}", end="", soft_wrap=True))


def check(
    ctx: typer.Context,
    trajectory: Annotated[Optional[Path], typer.Option(  # noqa: UP045 - typer needs Optional
        "--trajectory", metavar="FILE", help="Also check a trajectory file: its schema, and "
        "every waypoint within control.toml's usable_radius_mm; prints a summary.")] = None,
    segments: Annotated[Optional[list[str]], typer.Option(  # noqa: UP045
        "--segment", metavar="NAME", help="With --trajectory: only the segments of this name "
        "(repeatable).")] = None,
    json: JsonFlag = False,
) -> None:
    """Validate every calibration file present, as it is on disk now (in the shell too: an
    edit made during the session is checked); exits 2 with the first problem (3 for a
    trajectory waypoint beyond the usable radius)."""
    from stewart_cli.config import PLATFORM_FILE
    from stewart_cli.control.control_file import CONTROL_FILE, load_control_config
    from stewart_cli.perception.camera_config import (
        CAMERA_FILE,
        camera_problems,
        load_camera_config,
    )
    from stewart_cli.session import Session
    from stewart_cli.sim.params import SIM_FILE, load_sim_config

    options = state(ctx).options
    folder = options.calibration_dir
    if segments and trajectory is None:
        raise typer.BadParameter("needs --trajectory FILE", param_hint="--segment")
    # not the shell's Session: it loaded the files when it opened
    config = Session(options).config  # ConfigError: file:line: field: problem, or home
    checked, warnings = [PLATFORM_FILE], []
    if (folder / CAMERA_FILE).exists():
        warnings += [f"{CAMERA_FILE}: {problem}; run `stewart calibrate camera` again"
                     for problem in camera_problems(load_camera_config(folder))]
        checked.append(CAMERA_FILE)
    if (folder / SIM_FILE).exists():
        load_sim_config(folder / SIM_FILE)
        checked.append(SIM_FILE)
    if (folder / CONTROL_FILE).exists() or trajectory is not None:
        control = load_control_config(folder)
        checked.append(CONTROL_FILE)
    data = {"ok": True, "calibration": str(folder), "files": checked,
            "created": config.meta.created, "produced_by": config.meta.produced_by,
            "warnings": warnings}
    from rich.text import Text

    lines = [Text.assemble(("ok", "green"), f": {folder}: {', '.join(checked)} (platform.toml "
                           f"written {config.meta.created} by {config.meta.produced_by})"),
             *(Text(f"warning: {warning}", style="yellow") for warning in warnings)]
    if trajectory is not None:
        data["trajectory"] = _check_trajectory(trajectory, segments or [], control)
        lines.append(_trajectory_lines(data["trajectory"]))
    emit(json, data, lambda out: out.print(Text("\n").join(lines)))


def _check_trajectory(path: Path, names: list[str], control: ControlConfig) -> dict[str, Any]:
    """Load, select and check a trajectory against the usable radius; its summary in mm, s."""
    from stewart_cli.control.trajectory_file import (
        check_reachable,
        load_trajectory,
        scale_warnings,
        select_segments,
        step_warnings,
        summarize,
    )

    loaded = select_segments(load_trajectory(path), names)
    check_reachable(loaded, control.usable_radius)
    rows = summarize(loaded)
    return {"file": str(path), "name": loaded.name, "object": loaded.object,
            "segments": [{"name": r.name, "waypoints": r.waypoints, "dwell_s": r.dwell_s,
                          "max_radius_mm": r.max_radius * 1000.0, "duration_s": r.duration_s}
                         for r in rows],
            "waypoints": sum(r.waypoints for r in rows),
            "max_radius_mm": max(r.max_radius for r in rows) * 1000.0,
            "usable_radius_mm": control.usable_radius * 1000.0,
            "duration_s": sum(r.duration_s for r in rows),
            "warnings": [*scale_warnings(loaded), *step_warnings(
                loaded, loaded.object, control.for_object(loaded.object).outer.output_limit)]}


def _trajectory_lines(summary: dict[str, Any]) -> Text:
    letters = ", ".join(f"{s['name']} {s['waypoints']}" for s in summary["segments"])
    seconds = summary["duration_s"]
    trial = f"{seconds:.0f} s" if seconds < 120.0 else f"{seconds / 60.0:.1f} min"
    from rich.text import Text

    text = Text.assemble(("ok", "green"), f": {summary['file']}: {summary['name']!r} for the "
                         f"{summary['object']}, {plural(len(summary['segments']), 'segment')} "
                         f"({letters} waypoints), farthest waypoint "
                         f"{summary['max_radius_mm']:.1f} mm of "
                         f"{summary['usable_radius_mm']:.0f} mm usable, one trial {trial} at "
                         "its dwell")
    for warning in summary["warnings"]:
        text.append_text(Text.assemble("\n", ("warning", "yellow"), f": {warning}"))
    return text
