"""`stewart runs`, `stewart replay RUN`, `stewart report RUN...`: recordings after the fact.

The library does the work (:mod:`stewart_cli.replay`, :mod:`stewart_cli.reports`); this module
parses, opens the backend a replay drives, and prints. A truncated recording is read with one
``warning:`` line on stderr (exit 0); anything that is not a recording, a run id that names no
run or several, is one ``error:`` line and exit 2.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.completion_hints import runs as runs_hint
from stewart_cli.cli.context import (
    JsonFlag,
    UnitsCommand,
    emit,
    fmt,
    given,
    one_line,
    state,
    table,
)
from stewart_cli.cli.units import number_option
from stewart_cli.errors import StewartError
from stewart_cli.wording import drop_global, pass_global

if TYPE_CHECKING:
    from stewart_cli.cli.context import CliState
    from stewart_cli.recording import Recording
    from stewart_cli.session import Session

SERVO_TICK_DEG = 360.0 / 4096  # the XM430's position resolution
WIDE_TABLE = 120  # columns a terminal needs for the runs table (narrower: three lines a run)
RUN_HELP = ("A run: its file name in the runs folder (--runs), a unique prefix of it, 'last', "
            "or a path to a recording.")


def register(app: typer.Typer) -> None:
    app.command("runs")(runs)
    app.command("replay", cls=UnitsCommand)(replay)
    app.command("report", cls=UnitsCommand)(report)


@contextlib.contextmanager
def one_line_warnings() -> Iterator[None]:
    """A truncated recording's warning as one ``warning:`` line on stderr (not Python's two)."""
    from stewart_cli.recording import TruncatedRecordingWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TruncatedRecordingWarning)
        try:
            yield
        finally:
            shown = set()
            for warning in caught:
                if not issubclass(warning.category, TruncatedRecordingWarning):
                    warnings.showwarning(warning.message, warning.category, warning.filename,
                                         warning.lineno)  # not ours to reword: as before
                    continue
                text = " ".join(str(warning.message).split())
                if text not in shown:
                    shown.add(text)
                    typer.echo(f"warning: {text}", err=True)


def runs(
    ctx: typer.Context,
    since: Annotated[Optional[str], typer.Option(  # noqa: UP045 - typer needs Optional
        metavar="DATE", help="Only runs started then or later: 2026-12-15, 2026-12-15T20:30 "
        "(UTC), or a time back from now: 30m, 2h, 7d.")] = None,
    command: Annotated[Optional[str], typer.Option(  # noqa: UP045
        metavar="NAME", help="Only runs of this command (move, home, demo, replay...).")] = None,
    json: JsonFlag = False,
) -> None:
    """One row per recording in the runs folder (--runs): id, start, command, backend,
    duration, how it stopped, headline figure. Ids are what replay and report accept."""
    from stewart_cli.replay.runs import RECORDING_SUFFIX, list_runs, parse_since

    cli = state(ctx)
    try:
        after = parse_since(since) if since is not None else None
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--since") from None
    entries = list_runs(cli.runs_dir, after, command)
    data = {"runs_dir": str(cli.runs_dir), "count": len(entries),
            "runs": [e.summary() for e in entries]}

    def render(out: Any) -> None:
        from rich.text import Text

        if not entries:
            absent = "" if cli.runs_dir.is_dir() else (
                " (the folder does not exist: nothing was recorded there; for another, "
                f"{pass_global('--runs', 'DIR')})")
            out.print(f"no runs in {cli.runs_dir}/" + (" match" if since or command else "")
                      + absent + _kinds_held(cli.runs_dir, command))
            return
        rows = [[e.id.removesuffix(RECORDING_SUFFIX),
                 e.started_utc.strftime("%Y-%m-%d %H:%M:%S") if e.started_utc else "-",
                 _command(ctx, e.argv, e.in_shell) or "-", e.backend or "-", e.duration_s,
                 e.status if e.error is None else f"unreadable: {e.error}", e.headline_text]
                for e in entries]
        title = f"runs in {cli.runs_dir}/ (--json for full command lines)"
        if out.width >= WIDE_TABLE:
            out.print(table(title, ["id", "started (UTC)", "command", "backend",
                                    "duration (platform s)", "stopped by", "headline"], rows))
            return
        out.print(title)  # narrow: a run in three lines, so nothing is cut
        for run_id, started, line, backend, duration, status, headline in rows:
            out.print(Text.assemble((run_id, "bold"),
                                    f"  {started}  {backend}  {fmt(duration)} s  {status}"))
            out.print(f"    {line}" + (f"\n    {headline}" if headline else ""))

    emit(json, data, render)


def _command(ctx: typer.Context, argv: list[str] | None, in_shell: bool) -> str:
    """The command a run's command line ran, without the global options before it."""
    import shlex

    if not argv:
        return ""
    if in_shell:
        return shlex.join(argv)
    takes_value, flags = set(), set()
    for param in ctx.find_root().command.params:
        names = [*param.opts, *param.secondary_opts]
        (flags if getattr(param, "is_flag", False) else takes_value).update(names)
    index = 0
    while index < len(argv):
        token = argv[index]
        if token in takes_value:
            index += 2
        elif token in flags or token.split("=", 1)[0] in takes_value:
            index += 1
        else:
            break
    return shlex.join(argv[index:])


def replay(
    ctx: typer.Context,
    run: Annotated[str, typer.Argument(help=RUN_HELP, metavar="RUN", show_default=False,
                                       autocompletion=runs_hint)],
    view: Annotated[bool, typer.Option(
        "--view", help="Open it in the rerun viewer with the saved layout (writes RUN.rbl and "
        "RUN.view.rrd beside it); without a display, say how to open it.")] = False,
    execute: Annotated[bool, typer.Option(
        "--execute", help="Send its joint commands again at their recorded times, record a new "
        "run and compare the measured joints and pose with the recorded ones.")] = False,
    backend: Annotated[str, typer.Option(
        metavar="sim|hardware", help="With --execute: the platform to drive (the twin unless "
        "you say hardware).")] = "sim",
    speed: Annotated[float, number_option(
        "--speed", low=0.05, high=4.0, unit="x", metavar="X",
        help="With --execute: time scale (2 = twice as fast; refused where a joint would pass "
        "the calibrated speed).")] = 1.0,
    yes: Annotated[bool, typer.Option(
        "--yes", help="With --execute --backend hardware: move the real platform.")] = False,
    export: Annotated[Optional[tuple[str, Path]], typer.Option(  # noqa: UP045
        metavar="csv|parquet DIR", help="Write every timeline as tables (units in the column "
        "names), run.json and the recorded calibration files (DIR/calibration/) into "
        "DIR: a new or empty folder, or an earlier export with --force.")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="With --export: replace an earlier export in DIR (its tables, run.json "
        "and calibration files).")] = False,
    json: JsonFlag = False,
) -> None:
    """What a run did: command, calibration (and whether the present one differs), result and
    metrics, loop overruns and faults. --view, --execute and --export act on it."""
    from stewart_cli.recording import read_recording
    from stewart_cli.replay.runs import resolve_run
    from stewart_cli.replay.summary import read_for_summary, summarise
    from stewart_cli.session import BACKENDS

    cli = state(ctx)
    if backend not in BACKENDS:
        raise typer.BadParameter(f"choose one of {', '.join(BACKENDS)}", param_hint="--backend")
    if not execute:
        typed = [name for name, default in (("--backend", backend == "sim"),
                                            ("--speed", speed == 1.0), ("--yes", not yes))
                 if not default]
        if typed:
            verb = "applies" if len(typed) == 1 else "apply"
            raise typer.BadParameter(f"{', '.join(typed)} only {verb} to --execute",
                                     param_hint=typed[0])
    if force and export is None:
        raise typer.BadParameter("--force only applies to --export", param_hint="--force")
    if export is not None:
        from stewart_cli.replay.export import FORMATS

        if export[0] not in FORMATS:
            raise typer.BadParameter(f"format {export[0]!r}: choose one of {', '.join(FORMATS)}",
                                     param_hint="--export")
    if execute and cli.session.backend_name == "hardware" and not given(ctx, "backend") \
            and given(ctx.find_root(), "backend"):
        raise typer.BadParameter(
            "the global --backend hardware does not choose where a replay runs (the twin, "
            "unless told): add `--backend hardware --yes` after `replay` to move the real "
            f"platform, or to replay on the twin, {drop_global('--backend')}",
            param_hint="--backend")
    if execute and backend == "hardware" and not yes:
        from stewart_cli.cli.confirm import yes_needed

        raise yes_needed("replaying on the hardware moves the real platform through the "
                         "recorded commands; add --yes once it is clear to move")
    path = resolve_run(cli.runs_dir, run)
    with one_line_warnings():
        whole = view or execute or export is not None
        recording = read_recording(path) if whole else read_for_summary(path)
    data = summarise(recording, cli.options.calibration_dir)
    if view:
        data["view"] = _view(recording)
    if export is not None:
        from stewart_cli.replay.export import export as write_tables

        files = write_tables(recording, export[0], export[1], replace=force)
        data["export"] = {"format": export[0], "folder": str(export[1]),
                          "files": [str(f) for f in files]}
    if execute:
        data["execute"] = _execute(ctx, cli, recording, backend, speed, data, json)
    emit(json, data, lambda out: _render(out, data))


def _kinds_held(runs_dir: Path, command: str | None) -> str:
    """With a --command no run has: the commands the folder's runs are of (a typo, or the
    name of a command that records under another, reads at once)."""
    from stewart_cli.replay.runs import list_runs, of_command

    if command is None:
        return ""
    every = list_runs(runs_dir)
    if of_command(every, command):
        return ""  # its runs are there, only not since --since
    kinds = sorted({e.kind for e in every if e.kind})
    return f" (no {command} run; its runs are of: {', '.join(kinds)})" if kinds else ""


def _view(recording: Recording) -> dict[str, Any]:
    from stewart_cli.replay.view import has_display, open_viewer, write_view

    files = write_view(recording)
    why = open_viewer(files) if has_display() else "no display here"
    return {"blueprint": str(files.blueprint), "scene": str(files.scene),
            "command": files.command(), "opened": why is None, "not_opened": why}


def _execute(ctx: typer.Context, cli: CliState, recording: Recording, backend: str,
             speed: float, data: dict[str, Any], as_json: bool) -> dict[str, Any]:
    """Replay ``recording``: the comparison. Stopped once it moved (Ctrl-C, SIGTERM, a fault,
    the e-stop), it prints ``data`` with the comparison so far and where its recording is
    (``"status"`` ``"interrupted"``, or ``"error"`` with the error), then the stop goes on
    up: its error line and exit code."""
    from stewart_cli.cli.motion_cmds import recorder_for
    from stewart_cli.replay.execute import (
        history_note,
        load_twin,
        plan,
        recorded_payload,
        replay,
    )

    session, own = _replay_session(ctx, cli, recording, backend)
    payload = recorded_payload(recording)
    recorder = None
    partial: list[Any] = []

    def outcome(result: Any, approached: bool) -> dict[str, Any]:
        twin = session.backend_name == "sim"  # a seed and a wear are the twin's alone
        return {"backend": session.backend_name,
                "seed": session.options.seed if twin else None,
                "wear_hours": session.options.wear_hours if twin else None,
                "payload_kg": payload, "note": history_note(recording) if twin else None,
                "calibration": str(session.options.calibration_dir), "approach": approached,
                "recording": str(recorder.path) if recorder else None,
                **(result.summary() if result else {})}

    try:
        steps = plan(recording, session.config, speed)  # limits: refused before anything opens
        if payload is not None and session.backend_name == "sim":
            load_twin(session.platform, payload)
        extra: dict[str, Any] = {} if payload is None else {"payload_kg": payload}
        note = history_note(recording) if session.backend_name == "sim" else None
        if note:  # the report says it beside the differences it explains
            extra["note"] = note
        try:
            with recorder_for(cli, "replay", session=session, replay_of=recording.path.name,
                              speed=speed, **extra) as recorder:
                result, approached = replay(session.platform, steps, recorder, partial)
        except (KeyboardInterrupt, StewartError) as exc:
            if partial:  # it moved: the comparison so far and where its recording is
                stopped = ({"status": "interrupted"} if isinstance(exc, KeyboardInterrupt)
                           else {"status": "error", "error": one_line(str(exc))})
                data["execute"] = {**outcome(partial[0].result, partial[0].approached),
                                   "stopped": stopped.get("error", "interrupted")}
                emit(as_json, {**data, **stopped}, lambda out: _render(out, data))
            raise
    finally:
        if own:
            session.close()
    return outcome(result, approached)


def _replay_session(ctx: typer.Context, cli: CliState, recording: Recording,
                    backend: str) -> tuple[Session, bool]:
    """The session a replay drives, and whether it is ours to close. Hardware: the command
    line's own when it is on the hardware (the shell's open port). The twin: always a fresh
    one (a twin that has run before is not where the recording started), with the recording's
    seed, HSA wear and camera model, unless --seed or --wear-hours is given on the command
    line."""
    from stewart_cli.session import Session

    if backend == "hardware" and cli.session.backend_name == "hardware":
        return cli.session, False
    options = replace(cli.options, backend=backend)
    meta = recording.meta
    if backend == "sim" and meta.get("backend") == "sim":
        root = ctx.find_root()
        if not given(root, "seed") and isinstance(meta.get("seed"), int):
            options = replace(options, seed=meta["seed"])
        if not given(root, "wear_hours") and isinstance(meta.get("wear_hours"), int | float):
            options = replace(options, wear_hours=float(meta["wear_hours"]))
        if meta.get("sim_camera") in ("fast", "render"):
            options = replace(options, sim_camera=meta["sim_camera"])
    return Session(options), True


def _render(out: Any, data: dict[str, Any]) -> None:
    from rich.text import Text

    from stewart_cli.recording.metadata import ran_with
    from stewart_cli.reports.registry import report_for

    run, result, loop = data["run"], data["result"], data["loop"]
    out.print(Text.assemble((data["id"], "bold"), f": {run['kind']} on the {ran_with(run)}, "
                            f"started {run['started_utc']}",
                            (" (truncated)" if data["truncated"] else "", "yellow")))
    shell = " (a line of stewart shell)" if run.get("in_shell") else ""
    out.print(f"command: {run['command_line']}{shell}", soft_wrap=True)
    calibration = data["calibration"]
    if not calibration["differs"]:
        out.print(f"calibration: the same as {calibration['compared_with']}/ now")
    else:
        changed = [f"{name} {how}" for name, how in calibration["files"].items() if how != "same"]
        where = (", ".join(changed) if calibration["found"]
                 else f"{calibration['compared_with']}/ not found")
        out.print(f"calibration differs from {calibration['compared_with']}/: "
                  f"{where}", style="yellow")
    if calibration["gains_set"]:
        out.print("gains set in the session, not in the recorded control.toml: "
                  + ", ".join(f"{path} {v['used']:g} (file {v['file']:g})"
                              for path, v in calibration["gains_set"].items()), style="yellow")
    if result["stopped_by"] is None:
        out.print("result: none (the run was cut short)")
    else:
        reason = f": {result['stop_reason']}" if result["stop_reason"] else ""
        # no duration: the run stopped (an error) before its loop wrote its start
        after = "" if result["duration_s"] is None else f" after {result['duration_s']:.2f} s"
        out.print(f"stopped by {result['stopped_by']}{reason}{after}")
    metrics = data["metrics"]
    report = report_for(run["kind"])
    if metrics and metrics.get("headline") and report:
        out.print(f"headline: {report.describe(metrics['headline'])}")
        shown = report.table(metrics) if report.table else None
        if shown:
            out.print(table(*shown))
    if metrics and metrics.get("bode_error"):  # a sweep too short to analyse: say why
        out.print(f"Bode: not analysed: {metrics['bode_error']}", style="yellow")
    if loop:
        counts = (f"{loop['missed']} missed, {loop['slept']} slept" if not loop["from_rows"]
                  else f"{loop['missed_or_slept']} missed or slept (from its rows)")
        out.print(f"loop: {loop['ticks']} ticks at {run['rate_hz']:g} Hz, {loop['overruns']} "
                  f"overruns, {counts}, worst lateness {loop['worst_lateness_ms']:.1f} ms")
    rows = data["rows"]
    out.print(f"rows: {rows['commands']} commands, {rows['joint_states']} joint states, "
              f"{rows['observations']} observations")
    out.print("faults: " + ("none" if not data["faults"] else ""))
    for fault in data["faults"]:
        out.print(f"  {fault}", style="red")
    if "view" in data:
        view = data["view"]
        out.print("opened in the rerun viewer" if view["opened"] else
                  f"{view['not_opened']}: open it with {view['command']}", soft_wrap=True)
    if "export" in data:
        out.print(f"exported {len(data['export']['files'])} files ({data['export']['format']}) "
                  f"to {data['export']['folder']}/", soft_wrap=True)
    if "execute" in data:
        _render_execute(out, data["execute"])


def _render_execute(out: Any, execute: dict[str, Any]) -> None:
    if "of" not in execute:
        out.print("replay: no result")
        return
    seed = "" if execute["seed"] is None else f" (seed {execute['seed']})"
    out.print(f"replayed {execute['sent']} of {execute['commands']} commands on the "
              f"{execute['backend']} backend{seed} at speed "
              f"{execute['speed']:g}" + (", after a move to the recorded start"
                                         if execute["approach"] else "")
              + (f"; stopped early ({execute['stopped']})" if execute.get("stopped") else ""))
    if execute.get("note"):
        out.print(execute["note"], style="yellow")
    if execute["payload_kg"] is not None:
        out.print(f"the run had {execute['payload_kg']:g} kg on the plate: "
                  + ("so had the twin" if execute["backend"] == "sim"
                     else "it was up to you to put it on"))
    joints = execute.get("joints")
    if joints:
        rows = [[j, joints["rms_deg"][j], joints["max_deg"][j]] for j in joints["rms_deg"]]
        out.print(table(f"measured joints, replayed - recorded ({joints['samples']} samples; "
                        f"one servo tick is {SERVO_TICK_DEG:.3f} deg)",
                        ["joint", "RMS diff (deg)", "max diff (deg)"], rows))
    pose = execute.get("pose")
    if pose:
        rows = [[axis, pose["rms"][axis], pose["max"][axis]] for axis in pose["rms"]]
        out.print(table(f"measured plate pose, replayed - recorded ({pose['samples']} samples)",
                        ["axis", "RMS diff (mm|deg)", "max diff (mm|deg)"], rows))
    else:
        out.print("plate pose: not measured in one of the runs")
    if execute["recording"]:
        out.print(f"recording: {execute['recording']}", soft_wrap=True)


def report(
    ctx: typer.Context,
    run: Annotated[list[str], typer.Argument(help="Runs to report, each " + RUN_HELP[7:],
                                             metavar="RUN", show_default=False,
                                             autocompletion=runs_hint)],
    out: Annotated[Optional[Path], typer.Option(  # noqa: UP045
        metavar="DIR", help="Folder for report.md and its figures. Default: "
        "reports/<UTC time>/.")] = None,
    json: JsonFlag = False,
) -> None:
    """The paper's tables and figures from recordings: one report.md, a section per kind of
    run, figures linked beside it."""
    from stewart_cli.replay.runs import resolve_run
    from stewart_cli.reports.build import build_report
    from stewart_cli.wording import plural

    cli = state(ctx)
    paths = [resolve_run(cli.runs_dir, ref) for ref in run]
    with one_line_warnings():
        result = build_report(paths, out)  # None: a new reports/<UTC time>/
    data = result.summary()

    def render(console: Any) -> None:
        console.print(f"report: {result.path} ({plural(len(result.runs), 'run')}, "
                      f"{plural(len(result.sections), 'section')}, "
                      f"{plural(len(result.figures), 'figure')})")
        for kind, ids in result.unreported.items():
            console.print(f"kind {kind}: no report section yet ({', '.join(ids)})", style="yellow")

    emit(json, data, render)
