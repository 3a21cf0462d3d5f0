"""`stewart gains show|set|save`: the ball and puck controllers' gains (calibration/control.toml).

``gains set`` changes the session's gains only, so it belongs in ``stewart shell`` (where the
next ``trace``, ``balance`` or ``disturb`` of the session uses them); a one-off command line
would forget the value as it exits, so outside the shell it needs ``--save``. Values and paths
are the file's (mm, deg, s), as ``gains show`` prints them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer
from typer._click.exceptions import UsageError

from stewart_cli.cli.ball_cmds import OBJECTS
from stewart_cli.cli.completion_hints import choices
from stewart_cli.cli.confirm import DECLINED, YesFlag, confirm_write, require_confirmable
from stewart_cli.cli.context import INVOCATION, JsonFlag, NumbersCommand, console, emit, state
from stewart_cli.wording import plural

if TYPE_CHECKING:
    from rich.console import Console

    from stewart_cli.cli.context import CliState

PRODUCER = "stewart gains save"
UNSAVED = "*"


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Show, set (in the shell) or save the ball and puck controllers' "
                        "gains and limits (calibration/control.toml).", no_args_is_help=True)
    group.command("show")(show)
    # a negative value is a value (refused by its range), not an option: `gains set x.kp -1`
    group.command("set", cls=NumbersCommand)(set_gain)
    group.command("save")(save)
    app.add_typer(group, name="gains")


def _object(value: str | None) -> str | None:
    if value is not None and value not in OBJECTS:
        raise typer.BadParameter(f"choose one of {', '.join(OBJECTS)} (got {value!r})")
    return value


ObjectOption = Annotated[
    Optional[str],  # noqa: UP045 - typer needs Optional at runtime on 3.11
    typer.Option("--object", **choices(OBJECTS), callback=_object,
                 help="Show this object's gains only. Default: both.")]


def show(ctx: typer.Context, object_: ObjectOption = None, json: JsonFlag = False) -> None:
    """Print the gains and limits the session's next run uses, in the file's units; values
    changed with `gains set` and not saved are marked *."""
    from stewart_cli.control.control_file import UNITS, describe

    cli = state(ctx)
    rows = [row for row in describe(cli.session.control)
            if object_ is None or "." not in row.path or row.path.startswith(f"{object_}.")]
    unsaved = cli.session.unsaved_gains()
    data = {"file": str(_path(cli)), "values": {row.path: row.value for row in rows},
            "units": {row.path: UNITS[row.path] for row in rows},
            "unsaved": {p: {"file": old, "session": new} for p, (old, new) in unsaved.items()
                        if p in {row.path for row in rows}}}
    emit(json, data, lambda out: _render(out, cli, data["values"], unsaved))


def set_gain(
    ctx: typer.Context,
    path: Annotated[str, typer.Argument(
        metavar="PATH", show_default=False,
        help="Dotted name as in control.toml and `gains show`, e.g. ball.inner.kp.")],
    value: Annotated[float, typer.Argument(
        metavar="VALUE", show_default=False,
        help="New value in the file's unit (`gains show` lists them).")],
    save_now: Annotated[bool, typer.Option(
        "--save", help="Also write control.toml (asks first; --yes: don't). Needed outside "
        "`stewart shell`, where a session's gains end with the command.")] = False,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Set one gain or limit for the session's next runs (in `stewart shell`), validated like
    the file; with --save, write it to control.toml as well."""
    from stewart_cli.control.control_file import UNITS, file_values, set_value

    cli = state(ctx)
    before = cli.session.control
    updated = set_value(before, path, value)  # ConfigError: unknown path or a refused value
    if not (save_now or INVOCATION.get().in_shell):
        raise UsageError(f"gains set changes the session's gains, and this command's session "
                         f"ends with it: run it in 'stewart shell', or add --save to write "
                         f"{_path(cli)}", ctx)
    cli.session.set_gains(updated, path)
    result = {"path": path, "value": file_values(updated)[path],
              "previous": file_values(before)[path], "unit": UNITS[path]}
    if save_now:
        _save(cli, yes, json, result)
        return
    emit(json, {**result, "saved": False}, lambda out: out.print(
        f"{path} = {result['value']:g} {UNITS[path]} (was {result['previous']:g}) for the "
        "session's next runs; 'gains save' writes it"))


def save(ctx: typer.Context, yes: YesFlag = False, json: JsonFlag = False) -> None:
    """Write the session's changed gains to control.toml, keeping its comments and stamping
    [meta]; shows old -> new and asks first (--yes: don't)."""
    _save(state(ctx), yes, json, {})


def _save(cli: CliState, yes: bool, as_json: bool, extra: dict[str, Any]) -> None:
    from stewart_cli.control.control_file import UNITS, save_control_config

    path = _path(cli)
    differing = cli.session.unsaved_gains()
    changes = cli.session.gains_to_save(differing)
    # Values the session did not set but reads differently from the file: another process or
    # an editor wrote them since the session read control.toml; the file's are kept.
    theirs = {p: v for p, v in differing.items() if p not in changes}
    result = {**extra, "file": str(path),
              "changes": {p: {"old": old, "new": new} for p, (old, new) in changes.items()},
              "kept_from_file": {p: {"file": old, "session": new}
                                 for p, (old, new) in theirs.items()}}
    kept = (f"; kept the file's {', '.join(theirs)} (changed in {path.name} since the session "
            "read it, not by this session), which the session now uses" if theirs else "")
    if not changes:
        if theirs:
            cli.session.reload_control()
        emit(as_json, {**result, "saved": False}, lambda out: out.print(
            f"nothing to save: the session set no gain {path} does not hold{kept}"))
        return
    require_confirmable(path, yes)  # refused before the table, as the calibrate commands do
    if not as_json:
        from stewart_cli.cli.context import table

        console().print(table(f"changes to {path}", ["name", "file", "session", "unit"],
                              [[p, f"{old:g}", f"{new:g}", UNITS[p]]
                               for p, (old, new) in changes.items()]))
    if not confirm_write(path, yes):
        emit(as_json, {**result, "status": DECLINED, "saved": False},
             lambda out: out.print("nothing written"))
        return
    save_control_config(path, cli.session.control, f"{PRODUCER}: {', '.join(changes)}", changes)
    cli.session.reload_control()
    emit(as_json, {**result, "saved": True}, lambda out: out.print(
        f"wrote {', '.join(changes)} to {path} (comments kept, [meta] stamped, the earlier "
        f"stamp kept in [meta] history){kept}"))


def unsaved_warning(cli: CliState) -> str | None:
    """What leaving the shell says while gains it set are not saved (they end with its
    session): each with the session's value, and the command that keeps them; None when
    nothing would be lost. A control.toml unreadable since (an editor mid-change) is no reason
    to stay quiet: every gain the session set is named."""
    from stewart_cli.control.control_file import file_values
    from stewart_cli.errors import StewartError

    session = cli.opened_session
    if session is None or not session.gains_set:
        return None
    try:
        paths = sorted(session.gains_to_save())
    except StewartError:
        paths = sorted(session.gains_set)
    if not paths:
        return None
    values = file_values(session.control)
    return (f"leaving the shell drops {plural(len(paths), 'gain')} set and not saved: "
            f"{', '.join(f'{path} {values[path]:g}' for path in paths)}; 'gains save' writes "
            f"{'it' if len(paths) == 1 else 'them'} to {_path(cli)}")


def _path(cli: CliState) -> Path:
    from stewart_cli.control.control_file import CONTROL_FILE

    return cli.options.calibration_dir / CONTROL_FILE


def _render(out: Console, cli: CliState, values: dict[str, float],
            unsaved: dict[str, Any]) -> None:
    from stewart_cli.cli.context import table
    from stewart_cli.control.control_file import LOOP_FIELDS, OBJECT_FIELDS, TOP_FIELDS
    from stewart_cli.control.gains import OBJECTS

    def cell(path: str) -> str:
        return f"{values[path]:g}" + (UNSAVED if path in unsaved else "")

    objects = [kind for kind in OBJECTS if f"{kind}.max_tilt_deg" in values]
    out.print(f"{_path(cli)}: " + ", ".join(f"{s.key} = {cell(s.key)} {s.unit}"
                                            for s in TOP_FIELDS))
    rows = [[f"{loop}.{s.key}", s.unit, *(cell(f"{kind}.{loop}.{s.key}") for kind in objects)]
            for loop, specs in LOOP_FIELDS.items() for s in specs]
    rows += [[s.key, s.unit, *(cell(f"{kind}.{s.key}") for kind in objects)]
             for s in OBJECT_FIELDS]
    out.print(table("outer: position error (mm) -> velocity (mm/s); inner: velocity error "
                    "(mm/s) -> tilt (deg)", ["name", "unit", *objects], rows))
    if unsaved:
        out.print(f"{UNSAVED} changed in this session, not saved: 'gains save' writes them")
