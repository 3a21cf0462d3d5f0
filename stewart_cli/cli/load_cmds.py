"""`stewart load-test` and `stewart speed-test`: payload characterisation (paper, System
Characterization). The experiments are :mod:`stewart_cli.experiments.load` and ``.speed``.

The payload is changed between runs: on the twin by setting its payload (twin-only API, chosen
by backend), on hardware by the operator, asked on the terminal before each payload (refused
without a terminal unless ``--yes``). Everything that can be checked is checked before the
backend opens; on the twin, every payload is tried at rest before anything is commanded.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Annotated, Any

import typer

from stewart_cli.cli.context import CliState, JsonFlag, emit, one_line, state, table
from stewart_cli.cli.motion_cmds import recorder_for
from stewart_cli.cli.progress import progress_bar
from stewart_cli.cli.units import number_list, number_option
from stewart_cli.interrupts import operator_prompt

if TYPE_CHECKING:
    from stewart_cli.experiments.load import LoadTestResult, TwinPayload
    from stewart_cli.recording.writer import Recorder

MAX_PAYLOAD_KG = 10.0  # far past the paper's 3.5 kg maximum load; beyond it is a typo
RASTER_SIZE = 4096  # experiments.raster.RASTER_SIZE, without importing numpy for --help
# The paper's figures (System Characterization): what the load test measures, the raster it
# holds with a payload and its top speed; what the speed test measures, the top speed alone.
PAPER_LOAD = "full control space with 2 kg, half with 3.5 kg"
PAPER_SPEED = "0.1 m/s unloaded, 0.09 m/s with 2 kg"
YesFlag = Annotated[bool, typer.Option(
    "--yes", "-y", help="Hardware: do not ask the operator to put each payload on (scripts: "
    "the payloads are placed without asking). Nothing is written either way.")]


def register(app: typer.Typer) -> None:
    app.command("load-test")(load_test)
    app.command("speed-test")(speed_test)


def _payloads(value: str) -> list[float]:
    """A comma-separated list of payloads in kg, as a usage error if it is not one."""
    payloads: list[float] = []
    for kg in number_list(value, "payload", "kg", 0.0, MAX_PAYLOAD_KG, "0,1,2,3.5,5",
                          "--payloads"):
        if kg in payloads:
            raise typer.BadParameter(f"{kg:g} kg is given twice", param_hint="--payloads")
        payloads.append(kg)
    return payloads


def load_test(
    ctx: typer.Context,
    payloads: Annotated[str, typer.Option(
        "--payloads", metavar="KG,KG,...",
        help="Payloads to test, in kg on top of the 1 kg plate and fence; the unloaded "
             "platform is always measured first (the sag's reference).")] = "0,1,2,3.5,5",
    poses: Annotated[int, number_option(
        "--poses", low=1, high=RASTER_SIZE, metavar="N",
        help="Raster combinations visited per payload: the whole raster (paper), or the first "
             "N of its shuffled order for a quicker estimate (with its 95 % interval).")
    ] = RASTER_SIZE,
    hold: Annotated[float, number_option(
        "--hold", low=0.5, high=30.0, unit="s",
        help="Hold at each raster combination before it is measured (paper: 3 s).")] = 3.0,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Per payload: sag at home, top speed along z and in tilt, and the share of the raster
    (every joint at 0, 90, 180 or 270 deg) the platform holds: standing still, no strut
    buckled, no servo error. One recording per payload. On hardware the operator puts each
    payload on when asked. The whole raster takes about 5 s per combination and payload on
    the real platform (hours): --poses samples it."""
    from stewart_cli.datasets.sampling import raster_joints

    cli = state(ctx)
    order = _order(_payloads(payloads))
    raster = raster_joints(cli.session.config, cli.options.seed)[:poses]
    def show(out: Any, result: LoadTestResult) -> None:
        _render_load(out, result, poses)

    result = _run(cli, order, raster, hold, yes, json, "load test",
                  lambda done: {**done.summary(), "raster_poses": poses, "hold_s": hold}, show)
    emit(json, {"status": "ok", **result.summary(), "raster_poses": poses, "hold_s": hold},
         lambda out: show(out, result))


def speed_test(
    ctx: typer.Context,
    payload: Annotated[float, number_option(
        "--payload", low=0.0, high=MAX_PAYLOAD_KG, unit="kg",
        help="The loaded run's payload (paper: 2 kg); 0 measures the unloaded platform only.")
    ] = 2.0,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """The fastest plate motion along z and in roll and pitch (moves at the calibrated speed
    limit across most of the range, measured from the camera), unloaded and with a payload.
    On hardware the operator puts the payload on when asked."""
    cli = state(ctx)
    order = _order([payload])
    result = _run(cli, order, None, 0.0, yes, json, "speed test", _speed_data,
                  lambda out, done: _render_speed(out, _speed_data(done)))
    data = {"status": "ok", **_speed_data(result)}
    emit(json, data, lambda out: _render_speed(out, data))


def _speed_data(result: LoadTestResult) -> dict[str, Any]:
    speeds = [t.speed.top_speed_m_s for t in result.trials if t.speed is not None]
    loss = 100.0 * (1.0 - speeds[-1] / speeds[0]) if len(speeds) == 2 and speeds[0] else None
    return {"trials": [_speed_summary(t.summary()) for t in result.trials],
            "speed_loss_pct": loss}


def _order(payloads: list[float]) -> list[float]:
    from stewart_cli.experiments.load import with_unloaded_first

    return with_unloaded_first(payloads)


def _run(cli: CliState, order: list[float], raster: Any, hold_s: float, yes: bool,
         as_json: bool, what: str, fields: Callable[[LoadTestResult], dict[str, Any]],
         show: Callable[[Any, LoadTestResult], None]) -> LoadTestResult:
    """The trials; stopped early (Ctrl-C, SIGTERM, a fault, the e-stop) once a recording
    began, the trials finished so far (``fields`` for the JSON, ``show`` for the text) and
    every recording made, each closed, before the error goes on up."""
    from stewart_cli.errors import StewartError

    partial: list[LoadTestResult] = []
    made: list[Recorder] = []
    try:
        return _trials(cli, order, raster, hold_s, yes, as_json, what, partial, made)
    except (KeyboardInterrupt, StewartError) as exc:
        recordings = [str(r.path) for r in made if r.began]
        if partial and (recordings or partial[0].trials):  # anything measured or recorded
            stopped = ({"status": "interrupted"} if isinstance(exc, KeyboardInterrupt) else
                       {"status": "error", "error": one_line(str(exc))})
            done = partial[0]
            data = {**fields(done), "recordings": recordings, **stopped}

            def render(out: Any) -> None:
                if done.trials:
                    show(out, done)
                how = "interrupted" if stopped["status"] == "interrupted" else "stopped early"
                where = f"; recordings (closed): {', '.join(recordings)}" if recordings else ""
                out.print(f"{what} {how} after {len(done.trials)} of {len(order)} "
                          f"payloads{where}")

            emit(as_json, data, render)
        raise


def _trials(cli: CliState, order: list[float], raster: Any, hold_s: float, yes: bool,
            as_json: bool, what: str, partial: list[LoadTestResult],
            made: list[Recorder]) -> LoadTestResult:
    from stewart_cli.experiments.load import run_load_test, trial_units
    from stewart_cli.experiments.speed import SpeedParts

    session = cli.session
    SpeedParts(session.kinematics)  # every speed pose through the IK before the backend opens
    change: Callable[[float], None]
    twin: TwinPayload | None = None
    if session.backend_name == "sim":
        twin = _twin_payload(cli)
        twin.check(order)  # a payload it cannot hold: PlatformFault, nothing commanded
        change = twin
    else:
        change = _operator(yes)
        cli.require_camera(f"the {what}")
    total = len(order) * trial_units(raster)

    @contextlib.contextmanager
    def recorded(kg: float) -> Iterator[Recorder | None]:
        with recorder_for(cli, what.replace(" ", "_"), payload_kg=kg, trial=order.index(kg),
                          trials=len(order)) as recorder:
            if recorder is not None:
                made.append(recorder)
            yield recorder

    try:
        with progress_bar(what, total, as_json, "steps") as update:
            return run_load_test(
                session.platform, session.kinematics, order, change, recorded, raster,
                hold_s, lambda done, _, label: update(completed=done, description=label),
                partial)
    finally:
        if twin is not None:
            twin.restore()


def _twin_payload(cli: CliState) -> TwinPayload:
    from stewart_cli.experiments.load import TwinPayload
    from stewart_cli.sim.platform import SimPlatform

    platform = cli.session.platform
    assert isinstance(platform, SimPlatform), "the sim backend opens a SimPlatform"
    return TwinPayload(platform)


def _operator(yes: bool) -> Callable[[float], None]:
    """Asks the operator to put each payload on (checked now: no terminal needs --yes)."""
    if not yes and not sys.stdin.isatty():
        from stewart_cli.cli.confirm import yes_needed

        raise yes_needed("the operator puts each payload on when asked: run it on a terminal, "
                         "or pass --yes (the payloads are placed without asking)")

    def change(payload_kg: float) -> None:
        if yes:
            return
        what = ("take every payload off the plate" if payload_kg == 0.0 else
                f"put {payload_kg:g} kg on the plate, centred (on top of its own 1 kg)")
        with operator_prompt():  # between runs: Ctrl-C here is the operator's answer
            typer.confirm(f"{what}; ready?", default=True, abort=True, err=True)

    return change


def _speed_summary(summary: dict[str, Any]) -> dict[str, Any]:
    keys = ("payload_kg", "top_speed_m_s", "tilt_rate_deg_s", "z_up_m_s", "z_down_m_s",
            "roll_plus_deg_s", "roll_minus_deg_s", "pitch_plus_deg_s", "pitch_minus_deg_s",
            "recording")
    return {key: summary.get(key) for key in keys}


def _render_load(out: Any, result: LoadTestResult, poses: int) -> None:
    rows = []
    for trial in result.trials:
        s = trial.summary()
        interval = s.get("usable_interval95")
        verdicts = s.get("verdicts") or {}
        usable = s.get("usable_fraction")
        shown = _shown(None if usable is None else 100 * usable, 1)
        if interval is not None:
            shown += f" ({100 * interval[0]:.0f}-{100 * interval[1]:.0f})"
        rows.append([f"{s['payload_kg']:g}", _shown(s["sag_mm"], 2),
                     _shown(s.get("top_speed_m_s"), 3), _shown(s.get("tilt_rate_deg_s"), 1),
                     shown, verdicts.get("buckled"), verdicts.get("unsteady", 0)
                     + verdicts.get("servo_error", 0) + verdicts.get("unseen", 0)])
    sample = "the whole raster" if poses >= RASTER_SIZE else f"{poses} of the raster's 4096"
    out.print(table(f"load test ({sample} per payload)",
                    ["payload (kg)", "sag (mm)", "z speed (m/s)", "tilt (deg/s)", "usable (%)",
                     "buckled", "other"], rows))
    if poses < RASTER_SIZE:
        out.print("usable: of the combinations visited (95 % interval for the whole raster)")
    out.print("other: not standing still at the end of the hold, a servo error, or not seen")
    out.print(f"paper: {PAPER_LOAD}; {PAPER_SPEED}")
    for trial in result.trials:
        if trial.recording:
            out.print(f"{trial.payload_kg:g} kg: {trial.recording}")


def _shown(value: float | None, decimals: int) -> str:
    return "-" if value is None else f"{value:.{decimals}f}"


def _render_speed(out: Any, data: dict[str, Any]) -> None:
    rows = [[f"{t['payload_kg']:g}", *(_shown(t[key], 3) for key in ("z_up_m_s", "z_down_m_s")),
             *(_shown(t[f"{axis}_{sign}_deg_s"], 1) for axis in ("roll", "pitch")
               for sign in ("plus", "minus"))] for t in data["trials"]]
    out.print(table("speed test (peak rate seen by the camera)",
                    ["payload (kg)", "z up (m/s)", "z down (m/s)", "roll + (deg/s)",
                     "roll - (deg/s)", "pitch + (deg/s)", "pitch - (deg/s)"], rows))
    loss = data["speed_loss_pct"]
    if loss is not None:
        out.print(f"top speed {abs(loss):.1f} % {'lower' if loss >= 0 else 'higher'} with the "
                  "payload")
    out.print(f"paper: {PAPER_SPEED}")
    for trial in data["trials"]:
        if trial["recording"]:
            out.print(f"{trial['payload_kg']:g} kg: {trial['recording']}")
