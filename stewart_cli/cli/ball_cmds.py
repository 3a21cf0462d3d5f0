"""`stewart trace`, `balance` and `disturb`: the closed-loop ball and puck experiments (paper,
PID Control). The experiments are :mod:`stewart_cli.experiments.trace`, ``.balance`` and
``.disturb``; this module parses, checks what it can before the backend opens, and prints.

On the twin the object is placed at the plate centre at the start of the run (and, for
disturb, pushed by an impulse); on hardware the operator puts it on the plate when asked
(refused without a terminal unless ``--yes``) and pushes it by hand. Ctrl-C levels the plate
and prints the result so far before the usual one-line error (exit 130); a fault, the object
lost or the e-stop prints the result so far too (its JSON ``"status": "error"`` with the
``"error"`` beside the result's fields, as Ctrl-C's is ``"interrupted"``) and draws the figure
of what was done, before its error line and exit code.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial as bind
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.completion_hints import choices, trajectory_files
from stewart_cli.cli.confirm import yes_needed
from stewart_cli.cli.context import (
    CliState,
    JsonFlag,
    UnitsCommand,
    emit,
    given,
    one_line,
    state,
    table,
)
from stewart_cli.cli.figure_option import plot_option, write_figure
from stewart_cli.cli.motion_cmds import recorder_for
from stewart_cli.cli.progress import progress_bar
from stewart_cli.cli.units import number_list, number_option, number_pair_option
from stewart_cli.errors import ImageFileError, StewartError
from stewart_cli.plausible import DWELL_MAX_S, DWELL_MIN_S
from stewart_cli.wording import plural

if TYPE_CHECKING:
    from stewart_cli.control.gains import ControlConfig, ObjectControl
    from stewart_cli.experiments.balance import BalanceResult
    from stewart_cli.experiments.disturb import DisturbResult, DisturbTrialResult
    from stewart_cli.experiments.trace import TraceResult

YesFlag = Annotated[bool, typer.Option(
    "--yes", "-y", help="Hardware: the object is on the plate already; do not ask (scripts).")]
PlotFlag = Annotated[Optional[Path], plot_option(  # noqa: UP045 - typer needs Optional
    help="Write the figure to this PNG file (checked before anything moves). Default: beside "
         "the recording (none with --no-record).")]
OBJECTS = ("ball", "puck")  # control.gains.OBJECTS, without importing it for --help
ADVANCES = ("time", "reached")
# The paper's one tracing figure is the puck's on HELLO WORLD: said as such whatever was traced.
PAPER_TRACE = ("for comparison: the paper's puck on HELLO WORLD, MSE 0.085 cm2 over 50 trials, "
               "five per letter")
PAPER_DISTURB = "paper: 95 % of each push rejected within 20 s on average (ball)"
LOWER_BOUND = "≥"  # marks a peak the camera may have missed (the ball out of its view)


def _object_flag(default: str) -> Any:
    """``--object``, with the command's own default said in its help."""
    return typer.Option(
        "--object", **choices(OBJECTS),
        help="The object on the plate: a ball, or a puck (a ring over the ball: static "
             f"friction). Default: {default}.")


TraceObjectFlag = Annotated[Optional[str], _object_flag("the file's")]  # noqa: UP045
BalanceObjectFlag = Annotated[Optional[str], _object_flag("ball")]  # noqa: UP045


@dataclass(frozen=True)
class Stop:
    """How a run ended, for its printed result: done (``ok``), ``interrupted`` (Ctrl-C), or
    stopped by an ``error`` (a fault, the object lost, the e-stop) whose one line the JSON
    carries beside the result so far, so a script reading stdout alone learns both."""

    status: str = "ok"
    error: str | None = None

    def fields(self) -> dict[str, Any]:
        return {"status": self.status, **({"error": self.error} if self.error else {})}

    @property
    def note(self) -> str:
        """For a table's title: the result is of part of the run."""
        return {"ok": "", "interrupted": " (interrupted)"}.get(self.status, " (stopped early)")


DONE = Stop()
Show = Callable[[Any, Optional[Path], Optional[Path], bool, Stop], None]  # noqa: UP045


def register(app: typer.Typer) -> None:
    app.command("trace", cls=UnitsCommand)(trace)
    app.command("balance")(balance)
    app.command("disturb")(disturb)


def _object(value: str | None, default: str) -> str:
    kind = value or default
    if kind not in OBJECTS:
        raise typer.BadParameter(f"the platform (and its twin) has a ball and a puck: choose "
                                 f"one of {', '.join(OBJECTS)} (got {kind!r})",
                                 param_hint="--object")
    return kind


def _control(cli: CliState) -> ControlConfig:
    """The session's gains: control.toml, or what `gains set` changed in the REPL."""
    return cli.session.control


def _operator_places(cli: CliState, command: str, kind: str, yes: bool, what: str) -> None:
    """On hardware: the operator puts the object on the plate (asked on a terminal). Every
    run that asks steers by the camera's view of the object, so one without a camera is
    refused first."""
    cli.require_camera(command)
    if cli.session.backend_name == "sim" or yes:
        return
    if not sys.stdin.isatty():
        raise yes_needed(f"the operator puts the {kind} on the plate when asked: run it on a "
                         "terminal, or pass --yes (it is on the plate already)")
    typer.confirm(f"put the {kind} on the plate near the centre{what}; ready?", default=True,
                  abort=True, err=True)


def _figure_path(plot: Path | None, recording: Path | None, suffix: str) -> Path | None:
    if plot is not None:
        return plot
    if recording is None:
        return None
    return recording.with_name(f"{recording.name.removesuffix('.rrd')}_{suffix}.png")


def trace(
    ctx: typer.Context,
    file: Annotated[Path, typer.Argument(metavar="FILE", show_default=False,
                                         autocompletion=trajectory_files,
                                         help="Trajectory file (trajectories/*.toml).")],
    segment: Annotated[Optional[list[str]], typer.Option(  # noqa: UP045
        "--segment", metavar="NAME", help="Trace only this segment (repeat for more; in the "
        "file's order). Default: every segment.")] = None,
    trials: Annotated[int, number_option("--trials", low=1, high=100, metavar="N",
                                         help="Trials per segment (paper: 5).")] = 1,
    object_: TraceObjectFlag = None,
    dwell: Annotated[Optional[float], number_option(  # noqa: UP045
        "--dwell", low=DWELL_MIN_S, high=DWELL_MAX_S, unit="s",
        help="Time at each waypoint (with --advance reached: at most). Default: the file's "
             "(paper: 8 s).")] = None,
    advance: Annotated[str, typer.Option(
        "--advance", **choices(ADVANCES),
        help="Next waypoint after the dwell (time, the paper's), or once the RMS distance over "
             "the last quarter of the stay (at least the hold time) is within control.toml's "
             "reached tolerance (reached).")] = "time",
    plot: PlotFlag = None,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Trace a trajectory file's segments with the ball or puck (the paper's HELLO WORLD): each
    trial starts with the object settled at the segment's first waypoint; reports the MSE per
    segment and trial (the last quarter of each waypoint's dwell, cm2) and draws the letters
    with every trial overlaid. Every waypoint is checked against the plate's usable area
    before anything moves."""
    from stewart_cli.control.trajectory_file import (
        check_reachable,
        load_trajectory,
        scale_warnings,
        select_segments,
        step_warnings,
    )

    if advance not in ADVANCES:
        raise typer.BadParameter(f"choose one of {', '.join(ADVANCES)} (got {advance!r})",
                                 param_hint="--advance")
    cli = state(ctx)
    trajectory = select_segments(load_trajectory(file), segment or [])
    kind = _object(object_, trajectory.object)
    config = _control(cli)
    check_reachable(trajectory, config.usable_radius)  # nothing opened or moved yet
    control = config.for_object(kind)  # type: ignore[arg-type]
    for warning in [*scale_warnings(trajectory),
                    *step_warnings(trajectory, kind, control.outer.output_limit)]:
        typer.echo(f"warning: {warning}", err=True)
    _check_tilt(cli, control)
    _operator_places(cli, "trace", kind, yes, "")
    from stewart_cli.experiments.trace import run_trace

    meta = {"trajectory": {"name": trajectory.name, "file": str(file),
                           "segments": [s.name for s in trajectory.segments]},
            "object": kind, "trials": trials, "advance": advance, "dwell_s": dwell}
    session = cli.session
    _recorded_run(
        cli, "trace", meta, f"tracing {trajectory.name}", _planned(trajectory, trials, dwell),
        json, lambda recorder, progress, partial: run_trace(
            session.platform, session.kinematics, trajectory, control, kind,  # type: ignore[arg-type]
            trials, advance, dwell, recorder, progress, config.rate_hz, partial),  # type: ignore[arg-type]
        _print_trace, plot, "letters", _draw_letters, lambda result: bool(result.segments))


def _draw_letters(result: TraceResult, figure: Path) -> None:
    from stewart_cli.analysis.tracking import letters_of, plot_trace, trace_title

    plot_trace(letters_of(result), figure,
               trace_title(result.trajectory.name, result.object, result.advance))


def _recorded_run(cli: CliState, kind: str, meta: dict[str, Any], label: str, planned: float,
                  as_json: bool, run: Callable[[Any, Any, list[Any]], Any], show: Show,
                  plot: Path | None = None, suffix: str = "",
                  draw: Callable[[Any, Path], None] | None = None,
                  did_anything: Callable[[Any], bool] = lambda result: True) -> None:
    """One recorded run with progress: ``run(recorder, progress, partial)``; Ctrl-C shows the
    result so far (``partial``) before the interruption goes on up. Done, or stopped by a
    StewartError (a fault, the object lost, the e-stop) with a result so far: the figure of
    what was done (beside the recording unless ``plot``, checked when the command line was
    parsed; none without ``draw``) and ``show``, then that error goes on up, so nothing the run
    did is left unsaid (a run stopped before it ``did_anything``, e.g. by a latched e-stop,
    has only its error to say). A figure that cannot be written after all still shows the result
    (without it) before the run's error, or else the figure's."""
    partial: list[Any] = []
    stopped: StewartError | None = None
    recorder = None
    try:
        with recorder_for(cli, kind, **meta) as recorder:
            try:
                with progress_bar(label, planned, as_json, "platform s") as update:
                    result = run(recorder, lambda done, total, what: update(
                        completed=done, total=total, description=what), partial)
            except KeyboardInterrupt:
                if partial:
                    show(partial[0], recorder.path if recorder else None, None, as_json,
                         Stop("interrupted"))
                raise
    except StewartError as exc:  # the recording is closed and says how the run stopped
        if not partial or not did_anything(partial[0]):
            raise
        result, stopped = partial[0], exc
    stop = DONE if stopped is None else Stop("error", one_line(str(stopped)))
    recording = recorder.path if recorder else None
    figure = None if draw is None else _figure_path(plot, recording, suffix)
    if figure is not None and draw is not None:
        try:
            write_figure(lambda path: draw(result, path), figure, given=plot is not None)
        except ImageFileError:
            show(result, recording, None, as_json, stop)
            if stopped is not None:
                raise stopped from None
            raise
    show(result, recording, figure, as_json, stop)
    if stopped is not None:
        raise stopped


def _planned(trajectory: Any, trials: int, dwell: float | None) -> float:
    from stewart_cli.experiments.trace import ESTIMATED_SETTLE_S

    return trials * sum(ESTIMATED_SETTLE_S + (dwell or s.dwell_s) * len(s.waypoints)
                        for s in trajectory.segments)


def _check_tilt(cli: CliState, control: ObjectControl) -> None:
    from stewart_cli.experiments.ball_control import check_tilt_reachable

    check_tilt_reachable(cli.session.kinematics, control.max_tilt)


def trace_json(result: TraceResult, recording: Path | None, figure: Path | None,
               stop: Stop = DONE) -> dict[str, Any]:
    """The issue's --json shape (plus the twin's true-position figures)."""
    return {**stop.fields(),
            "segments": [{"name": s.segment.name, "waypoints": len(s.segment.waypoints),
                          "mse_cm2": s.mse_cm2, "true_mse_cm2": s.true_mse_cm2,
                          "trials": [{"mse_cm2": t.mse_cm2, "true_mse_cm2": t.true_mse_cm2,
                                      "duration_s": t.duration_s, "settle_s": t.settle_s,
                                      "visited": t.visited, "complete": t.complete}
                                     for t in s.trials]}
                         for s in result.segments],
            "mse_cm2": result.mse_cm2, "true_mse_cm2": result.true_mse_cm2,
            "object": result.object, "advance": result.advance,
            "duration_s": result.duration_s, "tilt_fit": result.tilt_fit,
            "figure": str(figure) if figure else None,
            "recording": str(recording) if recording else None}


def _waypoints_cell(segment: dict[str, Any], stop: Stop) -> str:
    """The segment's waypoints; where the run's stop cut its last trial short, as `stewart
    replay` and the report mark it: 'visited/waypoints, why' (its MSE is over those)."""
    short = [t for t in segment["trials"] if not t["complete"]]
    if not short:
        return str(segment["waypoints"])
    why = "interrupted" if stop.status == "interrupted" else "cut short"
    return f"{short[-1]['visited']}/{segment['waypoints']}, {why}"


def _print_trace(result: TraceResult, recording: Path | None, figure: Path | None,
                 as_json: bool, stop: Stop) -> None:
    data = trace_json(result, recording, figure, stop)

    def render(out: Any) -> None:
        rows = [[s["name"], _waypoints_cell(s, stop), len(s["trials"]), s["mse_cm2"],
                 s["true_mse_cm2"], sum(t["duration_s"] for t in s["trials"])]
                for s in data["segments"]]
        out.print(table(f"{result.trajectory.name}: {result.object}, advance {result.advance}"
                        + stop.note,
                        ["segment", "waypoints", "trials", "MSE (cm2)", "true MSE (cm2)",
                         "tracing (s)"], rows))
        shown = "-" if data["mse_cm2"] is None else f"{data['mse_cm2']:.4f}"
        out.print(f"MSE over all trials {shown} cm2 ({PAPER_TRACE})")
        if result.tilt_fit is not None:
            fit = result.tilt_fit
            out.print(f"plate tilt fit: roll {fit['roll_gain']:.3f}, pitch {fit['pitch_gain']:.3f}"
                      f" of the command, level at {fit['roll_offset_deg']:+.2f} / "
                      f"{fit['pitch_offset_deg']:+.2f} deg (control.toml plate_tilt_gain "
                      f"{fit['prior_gain']:g})")
        if figure:
            out.print(f"figure: {figure}")
        if recording:
            out.print(f"recording: {recording}")

    emit(as_json, data, render)


def balance(
    ctx: typer.Context,
    object_: BalanceObjectFlag = None,
    at: Annotated[tuple[float, float], number_pair_option(
        "--at", low=-200.0, high=200.0, unit="mm", metavar="X Y",
        help="The point to hold (or the circle's centre), plate frame.")] = (0.0, 0.0),
    circle: Annotated[float, number_option(
        "--circle", low=0.0, high=200.0, unit="mm", metavar="R_MM",
        help="Follow a circle of this radius about --at (0: hold the point).")] = 0.0,
    period: Annotated[float, number_option(
        "--period", low=1.0, high=600.0, unit="s",
        help="Time per turn of the circle (with --circle only).")] = 20.0,
    duration: Annotated[float, number_option(
        "--duration", low=0.1, high=3600.0, unit="s",
        help="Time to hold or follow, after the object has settled at its start.")] = 30.0,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Hold the ball (or puck) at a point, or lead it round a circle; reports the RMS distance
    from the set point (on the twin from the true position too)."""
    import numpy as np

    from stewart_cli.experiments.balance import Reference, run_balance

    if given(ctx, "period") and not circle:
        raise typer.BadParameter("is the time per turn of a circle: give --circle R_MM too, or "
                                 "drop --period to hold the point", param_hint="--period")
    cli = state(ctx)
    kind = _object(object_, "ball")
    config = _control(cli)
    centre = np.array(at) / 1000.0
    reach = math.hypot(*centre) + circle / 1000.0
    if reach > config.usable_radius:
        from stewart_cli.errors import UnreachablePoseError

        typed = [f"{flag} {value}" for flag, name, value in (
            ("--at", "at", f"{at[0]:g} {at[1]:g}"), ("--circle", "circle", f"{circle:g}"))
            if given(ctx, name)]
        raise UnreachablePoseError(
            f"{' '.join(typed) or 'the set point'}: reaches {reach * 1e3:.0f} mm from the "
            f"plate centre, outside control.toml's usable_radius_mm "
            f"{config.usable_radius * 1e3:.0f}; nothing moved")
    control = config.for_object(kind)  # type: ignore[arg-type]
    _check_tilt(cli, control)
    _operator_places(cli, "balance", kind, yes, "")
    reference = Reference(centre, circle / 1000.0, period)
    session = cli.session
    _recorded_run(
        cli, "balance", {"object": kind, "reference": reference.summary(),
                         "duration_s": duration}, "balancing", duration, json,
        lambda recorder, progress, partial: run_balance(
            session.platform, session.kinematics, control, kind,  # type: ignore[arg-type]
            reference, duration, recorder, lambda done: progress(done, duration, "balancing"),
            config.rate_hz, partial),
        bind(_print_balance, kind, duration))


def _print_balance(kind: str, duration: float, result: BalanceResult | None,
                   recording: Path | None, figure: Path | None, as_json: bool,
                   stop: Stop) -> None:
    """The RMS error, and whether the object had settled at the start: a hold that began
    unsettled (the settle timed out) scores the approach too, so its RMS says little."""
    from stewart_cli.experiments.ball_control import SETTLE_TIMEOUT_S

    data = {**stop.fields(), "object": kind, **(result.summary() if result else {}),
            "recording": str(recording) if recording else None}

    def render(out: Any) -> None:
        if result is not None:
            out.print(_balance_line(kind, result, duration, stop))
            if not result.settled:
                out.print(f"not settled: the {kind} had not come to rest at the start "
                          f"within {SETTLE_TIMEOUT_S:g} s; the run started anyway, so the RMS "
                          "includes the approach", style="yellow")
        if recording:
            out.print(f"recording: {recording}")

    emit(as_json, data, render)


def _balance_line(kind: str, result: BalanceResult, duration: float, stop: Stop) -> str:
    """What was held (or followed), for how long of the time asked, and the RMS error."""
    from stewart_cli.reports.balances import reference_text

    what = reference_text(**result.reference.summary())
    held = (f"{duration:g} s" if stop.status == "ok"
            else f"{result.duration_s:.1f} s of {duration:g} s{stop.note}")
    rms, true = result.rms_mm, result.true_rms_mm
    return (f"{kind}: {what}, {held}: RMS error {'-' if rms is None else f'{rms:.2f}'} mm"
            + ("" if true is None else f" (true position: {true:.2f} mm)"))


def _directions(value: str) -> list[float]:
    return number_list(value, "direction", "degrees", -360.0, 360.0, "0,120,240",
                       "--directions")


def disturb(
    ctx: typer.Context,
    directions: Annotated[str, typer.Option(
        "--directions", metavar="DEG,DEG,...",
        help="Push directions in the plate frame (0: +x, 90: +y).")] = "0,120,240",
    trials: Annotated[int, number_option("--trials", low=1, high=100, metavar="N",
                                         help="Pushes per direction (paper: 3).")] = 3,
    push_speed: Annotated[float, number_option(
        "--push-speed", low=0.01, high=2.0, unit="m/s",
        help="The twin's push: an impulse of the ball's mass times this speed.")] = 0.4,
    settle: Annotated[float, number_option(
        "--settle", low=0.0, high=600.0, unit="s",
        help="Rest at the centre before each push (paper: at least 10 s).")] = 10.0,
    duration: Annotated[float, number_option(
        "--duration", low=1.0, high=600.0, unit="s", help="Recorded after each push.")] = 20.0,
    plot: PlotFlag = None,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Disturbance rejection (the paper's, with the ball): settle at the centre, push, bring it
    back; per trial the peak distance, the time to reject 95 % of it (t95) and the final
    offset. On the twin the push is an impulse; on hardware push the ball when asked (the
    push is detected from its speed)."""
    cli = state(ctx)
    angles = _directions(directions)
    config = _control(cli)
    control = config.ball
    _check_tilt(cli, control)
    _operator_places(cli, "disturb", "ball", yes, " and push it when asked")
    from stewart_cli.experiments.disturb import run_disturb

    session = cli.session
    meta = {"object": "ball", "directions_deg": angles, "trials": trials,
            "push_speed_m_s": push_speed, "settle_s": settle, "duration_s": duration}
    _recorded_run(
        cli, "disturb", meta, "disturbance rejection",
        len(angles) * trials * (settle + duration), json,
        lambda recorder, progress, partial: run_disturb(
            session.platform, session.kinematics, control, "ball", angles, trials, push_speed,
            settle, duration, recorder, progress, config.rate_hz, partial),
        _print_disturb, plot, "pushes", _draw_pushes, lambda result: bool(result.trials))


def _draw_pushes(result: DisturbResult, figure: Path) -> None:
    from stewart_cli.analysis.tracking import plot_disturb, pushes_of

    plot_disturb(pushes_of(result), figure, "disturbance rejection (ball)")


def _print_disturb(result: DisturbResult, recording: Path | None, figure: Path | None,
                   as_json: bool, stop: Stop) -> None:
    summary = result.summary()
    data = {**stop.fields(), "trials": summary["trials"], "t95_mean_s": summary["t95_mean_s"],
            "t95_max_s": summary["t95_max_s"], "push_speed_m_s": result.push_speed,
            "figure": str(figure) if figure else None,
            "recording": str(recording) if recording else None}

    def render(out: Any) -> None:
        from rich.text import Text

        rows = [[f"{t['direction_deg']:g}", t["trial"], _peak_cell(t), _t95_cell(t),
                 t["final_offset_mm"]] for t in data["trials"]]
        out.print(table("disturbance rejection (ball)" + stop.note,
                        ["direction (deg)", "trial", "peak (mm)", "t95 (s)",
                         "final offset (mm)"], rows))
        unseen = [t for t in data["trials"] if t["peak_is_lower_bound"]]
        if unseen:
            which = "; ".join(f"{t['direction_deg']:g} deg trial {t['trial']}: "
                              f"{t['unseen_s']:.2f} s unseen" for t in unseen)
            out.print(f"{LOWER_BOUND} peak: a lower bound, the ball was out of the "
                      f"camera's view after the push ({which})", style="yellow")
        mean, worst = data["t95_mean_s"], data["t95_max_s"]
        if mean is not None:
            out.print(f"t95 mean {mean:.2f} s, max {worst:.2f} s ({PAPER_DISTURB})")
        judged = [t for t in result.trials if t.judged]
        if any(t.t95_s is None for t in judged):
            out.print(Text.assemble(("some pushes were not rejected within the trial",
                                     "yellow"), f" ({PAPER_DISTURB})"))
        short = sum(not t.complete for t in result.trials)
        if short:
            out.print(Text.assemble((f"{plural(short, 'push', 'pushes')} cut short by the "
                                     "run's stop: not judged", "yellow"),
                                    f" ({PAPER_DISTURB})"))
        small = [t for t in result.trials if t.complete and t.below_noise]
        if small:
            out.print(f"{plural(len(small), 'push', 'pushes')} below the measurement noise: "
                      f"not judged ({_noise_text(small)}); push harder (--push-speed)",
                      style="yellow")
        if figure:
            out.print(f"figure: {figure}")
        if recording:
            out.print(f"recording: {recording}")

    emit(as_json, data, render)


def _noise_text(small: list[DisturbTrialResult]) -> str:
    """Why the pushes below the noise were not judged, in numbers."""
    from stewart_cli.experiments.disturb import NOISE_MARGIN, REJECTED_FRACTION

    return (f"{REJECTED_FRACTION:.0%} of the peak within {NOISE_MARGIN:g}x the resting RMS: "
            + "; ".join(f"{t.direction_deg:g} deg trial {t.trial}: {t.peak_mm:.2f} mm peak, "
                        f"{t.noise_mm:.2f} mm RMS" for t in small))


def _t95_cell(trial: dict[str, Any]) -> Any:
    """A push's t95; 'cut short' where the run's stop came before its trial's end, 'below
    noise' where the push was too small to judge."""
    if not trial.get("complete", True):
        return "cut short"
    return "below noise" if trial.get("below_noise") else trial["t95_s"]


def _peak_cell(trial: dict[str, Any]) -> str | None:
    """A peak as the table shows it: marked when it is only a lower bound."""
    peak = trial["peak_mm"]
    if peak is None:
        return None
    return f"{LOWER_BOUND}{peak:.3f}" if trial["peak_is_lower_bound"] else f"{peak:.3f}"
