"""`stewart sweep roll|pitch|yaw`: the paper's frequency sweep, recorded, then its Bode summary.

The experiment is :mod:`stewart_cli.experiments.sweep`; the analysis is the one `stewart bode`
runs, on the recording the sweep just wrote (read back through the one reader), and the figure
is written beside it; with --no-record, on the samples the run kept in memory (no figure).
Everything is checked before the backend opens: the options, then every
pose of every block through the IK.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Annotated, Any

import typer

from stewart_cli.cli.completion_hints import choices
from stewart_cli.cli.context import JsonFlag, UnitsCommand, emit, one_line, state
from stewart_cli.cli.motion_cmds import recorder_for
from stewart_cli.cli.progress import progress_bar
from stewart_cli.cli.units import number_option

if TYPE_CHECKING:
    from pathlib import Path

    from stewart_cli.experiments.sweep import SweepPlan, SweepResult
    from stewart_cli.recording.writer import Recorder

AXES = ("roll", "pitch", "yaw")  # experiments.sweep.AXES, without importing numpy for --help
MIN_HZ, MAX_HZ = 0.01, 40.0  # 40 Hz: 2.5 ticks a period at the loop's 100 Hz
MAX_FREQUENCIES = 200
STATIC_GAIN_NOTE_DB = 0.5  # a lowest-frequency gain this far from 0 dB gets a note
QUASI_STATIC_HZ = 1.0  # well below the plate's first mode (4 Hz): there the gain is the IK's error
MIN_PERIODS = 2  # of the lowest frequency in a block: the analysis needs one whole period seen


def register(app: typer.Typer) -> None:
    app.command("sweep", cls=UnitsCommand)(sweep)


def _frequencies(value: str) -> tuple[float, float, int]:
    """LO:HI:N, checked as a usage error naming --freqs."""
    def bad(problem: str) -> typer.BadParameter:
        return typer.BadParameter(problem, param_hint="--freqs")

    parts = value.split(":")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise bad(f"expected LO:HI:N, e.g. 0.1:30:30 (got {value!r})") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and MIN_HZ <= lo <= hi <= MAX_HZ):
        raise bad(f"LO and HI must be finite, {MIN_HZ:g} <= LO <= HI <= {MAX_HZ:g} Hz "
                  f"(got {value!r})")
    if not 2 <= n <= MAX_FREQUENCIES:
        raise bad(f"N must be 2..{MAX_FREQUENCIES}: a Bode curve needs two frequencies or more "
                  f"(got {n})")
    if n > 1 and lo == hi:
        raise bad(f"LO and HI are equal: {n} copies of {lo:g} Hz")
    return lo, hi, n


def sweep(
    ctx: typer.Context,
    axis: Annotated[str, typer.Argument(**choices(AXES), help="The rotation axis to sweep.",
                                        show_default=False)],
    freqs: Annotated[str, typer.Option(
        "--freqs", metavar="LO:HI:N",
        help="N frequencies log-spaced from LO to HI Hz (paper: 0.1:30:30).")] = "0.1:30:30",
    amplitude_pct: Annotated[float, number_option(
        "--amplitude-pct", low=0.1, high=100.0, unit="%",
        help="Sine amplitude, in percent of the axis's working range (paper, Table Workspace "
             "Limits: roll 34.0, pitch 34.3, yaw 29.7 deg).")] = 10.0,
    z_offset_pct: Annotated[float, number_option(
        "--z-offset-pct", low=-50.0, high=50.0, unit="%",
        help="Centre of the sweep above home, in percent of the z working range (79 mm).")
    ] = 20.0,
    seconds: Annotated[float, number_option(
        "--seconds", low=0.1, high=600.0, unit="s",
        help="Length of each frequency's block (paper: 60 s; shorter for a quick look, at "
             "least two periods of the lowest frequency).")] = 60.0,
    gap: Annotated[float, number_option(
        "--gap", low=0.0, high=60.0, unit="s",
        help="Hold at the centre before each block, for the platform to settle.")] = 3.0,
    json: JsonFlag = False,
) -> None:
    """The paper's frequency sweep of one axis (30 log-spaced sines, 0.1 to 30 Hz, 10 % of the
    axis's range about +20 % z, 60 s each with 3 s between; 31 minutes at the defaults),
    recorded, then its Bode summary and figure (beside the recording; with --no-record the
    Bode of what was measured, and no figure). The response is the
    plate pose of every camera frame (90 Hz: all of 0.1-30 Hz resolved), and blocks that ask
    the servos for more than their calibrated speed show the speed limit, not the plate."""
    from stewart_cli.experiments.sweep import check_sweep, log_frequencies, plan_sweep

    if axis not in AXES:
        raise typer.BadParameter(f"choose one of {', '.join(AXES)} (got {axis!r})",
                                 param_hint="AXIS")
    lo, hi, n = _frequencies(freqs)
    if seconds < MIN_PERIODS / lo:
        raise typer.BadParameter(f"{seconds:g} s is shorter than {MIN_PERIODS} periods of the "
                                 f"lowest frequency ({lo:g} Hz: {MIN_PERIODS / lo:g} s); raise "
                                 "--seconds or LO of --freqs", param_hint="--seconds")
    cli = state(ctx)
    cli.require_camera("sweep")
    session = cli.session
    plan = plan_sweep(axis, session.kinematics.home, log_frequencies(lo, hi, n), amplitude_pct,
                      z_offset_pct, seconds, gap)
    check = check_sweep(plan, session.kinematics, session.config.max_speed)  # nothing opened yet
    from stewart_cli.errors import StewartError
    from stewart_cli.experiments.sweep import RECORDING_KIND, run_sweep

    started = time.perf_counter()
    partial: list[SweepResult] = []
    recorder = None
    try:
        with recorder_for(cli, RECORDING_KIND, sweep=plan.summary()) as recorder, \
                progress_bar(f"{axis} sweep", plan.duration_s, json, "platform s") as update:
            result = run_sweep(session.platform, session.kinematics, plan, check, recorder,
                               lambda elapsed, label: update(
                                   completed=min(elapsed, plan.duration_s), description=label),
                               partial)
    except (KeyboardInterrupt, StewartError) as exc:  # the recording is closed and says why
        began = recorder is not None and recorder.began  # a run refused at once has no file
        if partial and (partial[0].blocks or began):  # what it measured, where it is recorded
            stopped = ({"status": "interrupted"} if isinstance(exc, KeyboardInterrupt) else
                       {"status": "error", "error": one_line(str(exc))})
            _show(partial[0], recorder, time.perf_counter() - started, plan, json, stopped)
        raise
    _show(result, recorder, time.perf_counter() - started, plan, json, {"status": "ok"})


def _show(result: SweepResult, recorder: Recorder | None, wall_s: float, plan: SweepPlan,
          as_json: bool, stopped: dict[str, str]) -> None:
    """The sweep's result, whole or up to where it stopped (``stopped``: its JSON status, and
    the error that stopped it): the Bode of its complete blocks, when there are two or more."""
    from stewart_cli.analysis.sweep import UnanalysableSweep

    recording = recorder.path if recorder is not None else None
    try:
        bode, figure = _analyse(result, recording)
    except UnanalysableSweep as exc:
        if stopped["status"] == "ok":
            raise
        bode, figure = {"error": one_line(str(exc))}, None
    data = {**result.summary(), "wall_s": wall_s,
            "recording": str(recording) if recording else None,
            "figure": str(figure) if figure else None, "bode": bode, **stopped}
    emit(as_json, data, lambda out: _render(out, plan, data))


def _analyse(result: SweepResult, recording: Path | None) -> tuple[dict[str, Any], Path | None]:
    """``stewart bode`` (fit method, no latency removed) on the new recording, read back
    through the one reader, and its figure beside it; without a recording (--no-record) on
    the samples the run kept in memory, and no figure (it is written beside a recording)."""
    from stewart_cli.analysis.bode import bode, speed_limited, summarise
    from stewart_cli.cli.analysis_cmds import draw

    if recording is None:
        from stewart_cli.analysis.sweep_recording import sweep_from_samples

        assert result.samples is not None, "an unrecorded sweep keeps its samples"
        sweep = sweep_from_samples(result.samples, f"the {result.plan.axis} sweep (not "
                                   "recorded)", result.check.demand)
        return summarise(sweep, bode(sweep)), None
    from stewart_cli.analysis.sources import read_sweeps

    (sweep,) = read_sweeps(recording)
    analysed = bode(sweep)
    figure = recording.with_name(f"{recording.stem}_bode.png")
    draw({sweep.name: analysed}, figure, speed_limited=speed_limited([sweep]))
    return summarise(sweep, analysed), figure


def _render(out: Any, plan: SweepPlan, data: dict[str, Any]) -> None:
    from stewart_cli.cli.analysis_cmds import render_bode

    status = data["status"]
    stopped = {"ok": "", "interrupted": " (interrupted)"}.get(status, " (stopped early)")
    out.print(f"{plan.axis} sweep{stopped}: {data['completed']} of {data['total']} frequencies, "
              f"{data['amplitude_deg']:.2f} deg about z {data['centre']['z_mm']:.1f} mm, "
              f"{plan.seconds:g} s each; {data['wall_s']:.1f} s of wall time")
    limited = data["speed_limited_from_hz"]
    if limited is not None:
        out.print(f"from {limited:.3g} Hz the sine asks a joint for more than "
                  f"{data['max_joint_speed_deg_s']:.0f} deg/s (the calibrated speed): the "
                  "response there is the servos' speed limit", style="yellow")
    if "error" in data["bode"]:  # stopped before its second block: nothing to analyse
        out.print(f"no Bode: {data['bode']['error']}")
        if data["recording"]:
            out.print(f"recording: {data['recording']}")
        return
    render_bode(out, plan.axis, data["bode"])
    lowest_hz, static_db = data["bode"]["freq_hz"][0], data["bode"]["magnitude_db"][0]
    if abs(static_db) >= STATIC_GAIN_NOTE_DB:
        why = " (the IK's static error)" if lowest_hz <= QUASI_STATIC_HZ else ""
        again = (f"stewart bode {data['recording']} --method paper" if data["recording"] else
                 "stewart bode --method paper on a recorded sweep")
        out.print(f"the lowest frequency's gain is {static_db:+.2f} dB{why}: the bandwidth "
                  f"above is against 0 dB; the paper normalised to its lowest frequency: {again}")
    if data["figure"]:
        out.print(f"figure: {data['figure']}")
    else:
        out.print("figure: none (--no-record: the figure is written beside a recording)")
    if data["recording"]:
        out.print(f"recording: {data['recording']}  (again: stewart bode {data['recording']})")
