"""`stewart scan` and `stewart collect`: pose datasets from the platform (the paper's raster and
random samples), resumable, with a progress bar; the scan also writes the workspace tables and
point clouds."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.context import (
    INVOCATION,
    Invocation,
    JsonFlag,
    emit,
    state,
    stop_details,
    table,
)
from stewart_cli.cli.motion_cmds import recorder_for
from stewart_cli.cli.progress import progress_bar
from stewart_cli.cli.units import SEED_MAX, number_option
from stewart_cli.errors import ConfigError, StewartError, refuse_unwritable
from stewart_cli.wording import pass_global, plural

if TYPE_CHECKING:
    from stewart_cli.cli.context import CliState
    from stewart_cli.datasets.dataset import PoseDataset
    from stewart_cli.experiments.collect import (
        CollectionOptions,
        CollectionPlan,
        CollectionResult,
    )
    from stewart_cli.identity import PlatformIdentity

DATASET_SUFFIX = ".parquet"  # --out's: the file is Parquet whatever it is named

HOLD = Annotated[Optional[float], number_option(  # noqa: UP045 - typer needs Optional on 3.11
    "--hold", low=0.5, high=600.0, unit="s",
    help="How long each command is held before its sample is taken (the camera is averaged "
    "over the last 0.5 s of it). Default: 3; with --resume, the dataset's.")]
RESUME = Annotated[Optional[Path], typer.Option(  # noqa: UP045
    metavar="PARQUET", help="Continue a dataset in place, visiting only the samples it lacks. "
    "Every option left out (--seed, the plan's size, --hold, --payload-kg, the global "
    "--wear-hours) is the dataset's; one given must equal it, except the size: a larger one "
    "extends the plan.")]
OUT = Annotated[Optional[Path], typer.Option(  # noqa: UP045
    metavar="PARQUET", help="Dataset file; an existing one is refused (continue it with "
    "--resume, or replace it with --force). Default: <runs>/<UTC time>_<kind>.parquet.")]
FORCE = Annotated[bool, typer.Option(
    "--force", help="Replace an existing --out dataset (its samples are lost).")]
PAYLOAD = Annotated[Optional[float], number_option(  # noqa: UP045
    "--payload-kg", low=0.0, high=10.0, unit="kg",
    help="Payload on the plate, recorded with every sample (the twin carries it). Default: the "
    "twin's own, 0 on hardware; with --resume, the dataset's.")]
SEED_HELP = "Default: 0; with --resume, the dataset's."


def register(app: typer.Typer) -> None:
    app.command("scan")(scan)
    app.command("collect")(collect)


def scan(
    ctx: typer.Context,
    hold: HOLD = None,
    limit: Annotated[Optional[int], number_option(  # noqa: UP045
        "--limit", low=1, high=4096,
        help="Only the first N combinations of the shuffled raster (a quick look). Default: "
        "all 4096; with --resume, the dataset's planned (a larger N extends it).")] = None,
    seed: Annotated[Optional[int], number_option(  # noqa: UP045
        "--seed", low=0, high=SEED_MAX,
        help=f"Seed of the raster's shuffled order. {SEED_HELP}")] = None,
    resume: RESUME = None,
    out: OUT = None,
    force: FORCE = False,
    payload_kg: PAYLOAD = None,
    json: JsonFlag = False,
) -> None:
    """The paper's workspace scan: every combination of 0, 90, 180 and 270 deg over the six
    joints (4096), shuffled, each held, sampled and followed by a return to neutral. Writes the
    dataset, the workspace tables (bounds; correlation between axes) and the point clouds.
    Interrupted, it continues with `stewart scan --resume PARQUET` (the dataset's own settings;
    the command is printed when it starts); a larger --limit extends a limited scan."""
    from stewart_cli.analysis.workspace import (
        BOUNDS_COLUMNS,
        axis_correlation,
        bounds_beside_paper,
        plot_point_clouds,
        workspace_bounds,
    )
    from stewart_cli.experiments.collect import raster_plan

    cli = state(ctx)
    result, recording = _collect(cli, "raster", lambda o: raster_plan(cli.session.config,
                                                                      o.seed or 0, o.size),
                                 _given(cli, seed, limit, hold, payload_kg), resume, out, force,
                                 json)
    dataset = result.dataset
    poses = dataset.pose[dataset.seen]
    bounds = workspace_bounds(poses) if len(poses) else None
    correlation = axis_correlation(poses) if len(poses) > 2 else None
    tables = result.path.with_name(result.path.stem + "_workspace.json")
    figure = result.path.with_name(result.path.stem + "_workspace.png")
    import json as json_module

    tables.write_text(json_module.dumps({"workspace_bounds": bounds, "correlation": correlation},
                                        indent=1) + "\n", encoding="utf-8")
    if len(poses) > 4:
        plot_point_clouds(poses, figure, title="Workspace scan")
    data = {**_summary(result, recording), "workspace_bounds": bounds,
            "correlation": correlation,
            "tables": str(tables), "figure": str(figure) if len(poses) > 4 else None}

    def render(out: Any) -> None:
        _render_summary(out, result, None)
        if bounds is not None:
            out.print(table("workspace limits (mm, deg; the paper's: all 4096 combinations)",
                            BOUNDS_COLUMNS, bounds_beside_paper(bounds)))
        if correlation is not None:
            axes = list(correlation)
            out.print(table("workspace correlation", ["", *axes],
                            [[row, *(correlation[row][col] for col in axes)] for row in axes]))
        out.print(f"tables: {tables}" + (f"; point clouds: {figure}" if data["figure"] else ""))
        if recording is not None:
            out.print(f"recording: {recording}")

    emit(json, data, render)


def collect(
    ctx: typer.Context,
    random: Annotated[Optional[int], number_option(  # noqa: UP045
        "--random", low=1, high=1_000_000,
        help="Number of random joint combinations, uniform over the calibrated range. "
        "Required for a new dataset; with --resume, the dataset's planned (a larger N extends "
        "it).")] = None,
    seed: Annotated[Optional[int], number_option(  # noqa: UP045
        "--seed", low=0, high=SEED_MAX, help=f"Seed of the random commands. {SEED_HELP}")
    ] = None,
    hold: HOLD = None,
    resume: RESUME = None,
    out: OUT = None,
    force: FORCE = False,
    payload_kg: PAYLOAD = None,
    json: JsonFlag = False,
) -> None:
    """Random samples of the control space (the paper's 5904 beside the raster): each random
    joint combination held, sampled and followed by a return to neutral. Interrupted, it
    continues with `stewart collect --resume PARQUET` (the dataset's own settings)."""
    from stewart_cli.experiments.collect import random_plan

    if random is None and resume is None:
        raise typer.BadParameter("is required: the number of random samples (or --resume to "
                                 "continue a dataset)", param_hint="--random")
    cli = state(ctx)

    def plan(options: CollectionOptions) -> CollectionPlan:
        assert options.size is not None  # given, or the resumed file's planned
        return random_plan(cli.session.config, options.size, options.seed or 0)

    result, recording = _collect(cli, "random", plan, _given(cli, seed, random, hold,
                                                             payload_kg), resume, out, force,
                                 json)
    emit(json, _summary(result, recording),
         lambda out: _render_summary(out, result, recording))


def _given(cli: CliState, seed: int | None, size: int | None, hold: float | None,
           payload_kg: float | None) -> CollectionOptions:
    """The collection options the command line gave (None: left out), the global
    --wear-hours included."""
    from stewart_cli.experiments.collect import CollectionOptions

    return CollectionOptions(seed, size, hold, payload_kg, cli.options.wear_hours)


def _collect(cli: CliState, kind: str, make_plan: Callable[[CollectionOptions], CollectionPlan],
             given: CollectionOptions, resume: Path | None, out: Path | None, force: bool,
             as_json: bool) -> tuple[CollectionResult, Path | None]:
    """Check everything (a resume against its file, a new --out against what is there), then
    run the collection with a progress bar; returns its result and its recording (None with
    --no-record)."""
    from stewart_cli.experiments.collect import (
        COMMANDS,
        carrying,
        collect,
        dataset_meta,
        saved_so_far,
    )
    from stewart_cli.experiments.raster import HOLD_S
    from stewart_cli.experiments.visits import VisitTiming
    from stewart_cli.identity import calibration_hash, platform_identity

    if resume is not None and force:
        raise typer.BadParameter("replaces a dataset, --resume continues one: give one of them",
                                 param_hint="--force")
    if resume is not None and out is not None and out != resume:
        raise typer.BadParameter(f"a resume writes to its own file ({resume}): leave --out out",
                                 param_hint="--out")
    cli.require_camera(COMMANDS[kind].removeprefix("stewart "))
    session = cli.session
    folder = cli.options.calibration_dir
    digest = calibration_hash(folder, session.config)
    identity = platform_identity(session.backend_name, folder, session.options.seed)
    if resume is not None:
        path = resume
        earlier, options, plan = _resumed(kind, make_plan, given, resume, digest, identity)
    else:
        earlier, options, plan = None, given, make_plan(given)
        path = _new_dataset_path(cli, kind, out, force)
    timing = VisitTiming(hold_s=HOLD_S if options.hold_s is None else options.hold_s)
    platform = session.platform
    typer.echo(f"dataset: {path} (if interrupted: {_resume_hint(plan, path)})", err=True)
    with carrying(platform, options.payload_kg, options.wear_hours) as (payload, wear):
        meta = dataset_meta(plan, timing, payload, wear, None if earlier is None else earlier.meta,
                            calibration_hash=digest, backend=identity.backend,
                            seed=identity.seed, twin_hash=identity.twin_hash,
                            produced_by=COMMANDS[kind])
        twin_wear = {"wear_hours": wear} if session.backend_name == "sim" else {}
        with recorder_for(cli, "scan" if kind == "raster" else "collect",
                          **_recorded_span(cli, plan, path, earlier), **twin_wear) as recorder, \
                progress_bar(f"{kind} samples", len(plan.samples), as_json, "samples") as update:
            update(completed=0 if earlier is None else len(earlier))
            before = _modified(path)  # a --force run has not replaced the file until it saves
            try:
                return (collect(platform, plan, path, meta, timing, earlier, payload, wear,
                                recorder, lambda count, total: update(completed=count)),
                        None if recorder is None else recorder.path)
            except (KeyboardInterrupt, StewartError):  # Ctrl-C, SIGTERM, e-stop, fault
                ours = earlier is not None or _modified(path) not in (None, before)
                hint = _resume_hint(plan, path) if ours else None
                typer.echo(f"dataset: {saved_so_far(path, len(plan.samples))}; continue it "
                           f"with: {hint}" if ours else
                           f"dataset: {path} was not written (no sample was taken)", err=True)
                if (details := stop_details.get()) is not None:  # None outside a command
                    details.update({"dataset": str(path) if ours else None, "resume": hint})
                raise


def _modified(path: Path) -> int | None:
    return path.stat().st_mtime_ns if path.exists() else None


def _recorded_span(cli: CliState, plan: CollectionPlan, path: Path,
                   earlier: PoseDataset | None) -> dict[str, Any]:
    """What the run's recording says of its place in the dataset: the file, the samples
    planned, those it held when the run began (the run's own follow them in the file), and
    for a resume the run that last wrote it; so `replay` and `report` tell an interrupted run
    and the run that resumed it apart."""
    resumes = None
    if earlier is not None and cli.record:
        from stewart_cli.replay.runs import last_run_writing

        resumes = last_run_writing(cli.runs_dir, path)
    return {"dataset": str(path.absolute()), "planned": len(plan.samples),
            "samples_before": 0 if earlier is None else len(earlier), "resumes": resumes}


def _resumed(kind: str, make_plan: Callable[[CollectionOptions], CollectionPlan],
             given: CollectionOptions, path: Path, digest: str, identity: PlatformIdentity
             ) -> tuple[PoseDataset, CollectionOptions, CollectionPlan]:
    """The dataset being resumed, the options it continues with (its own where none were
    given) and its plan; any mismatch is a usage error naming --resume."""
    from stewart_cli.datasets.dataset import read_dataset
    from stewart_cli.experiments.collect import check_plan, resumed_options

    try:
        earlier = read_dataset(path, digest)
        refuse_unwritable(path, "a pose dataset (a .parquet file)")
        options = resumed_options(kind, given, earlier, path)
        plan = make_plan(options)
        check_plan(plan, earlier, path)
    except ConfigError as exc:
        raise typer.BadParameter(str(exc), param_hint="--resume") from None
    theirs = earlier.meta.platform
    if theirs != identity:
        seed = (f"; to resume it, {pass_global('--seed', theirs.seed)}"
                if theirs.seed is not None and theirs.seed != identity.seed else "")
        raise typer.BadParameter(f"{path}: collected on {theirs.describe()}, this session drives "
                                 f"{identity.describe()}{seed}", param_hint="--resume")
    return earlier, options, plan


def _new_dataset_path(cli: CliState, kind: str, out: Path | None, force: bool) -> Path:
    """Where a new dataset goes: --out (refused when it exists, unless --force), or a new file
    in the runs folder."""
    from stewart_cli.experiments.collect import refuse_existing
    from stewart_cli.recording import new_run_path

    if out is not None and out.suffix.lower() != DATASET_SUFFIX:  # x.csv would hold Parquet
        raise typer.BadParameter(f"{out}: a pose dataset is written as Parquet: name it "
                                 f"{out.stem}{DATASET_SUFFIX}", param_hint="--out")
    path = out or new_run_path("random" if kind == "random" else "scan",
                               cli.runs_dir).with_suffix(DATASET_SUFFIX)
    try:
        if not force:
            refuse_existing(path)
        refuse_unwritable(path, "a pose dataset (a .parquet file)")  # before anything moves
    except ConfigError as exc:
        raise typer.BadParameter(str(exc), param_hint="--out") from None
    return path


def _resume_hint(plan: CollectionPlan, path: Path) -> str:
    """The command line that continues ``path``: the global options this one was given (the
    platform, calibration, wear), then the command with ``--resume PATH`` and the plan's size
    (so it holds even before the file's metadata has it); the dataset supplies the rest."""
    import shlex

    from stewart_cli.cli.shell_cmd import leading_global_options
    from stewart_cli.experiments.collect import COMMANDS, SIZE_OPTIONS
    from stewart_cli.experiments.raster import RASTER_SIZE

    size = len(plan.samples)
    words = [COMMANDS[plan.kind].split()[-1], "--resume", shlex.quote(str(path)),
             *([] if plan.kind == "raster" and size == RASTER_SIZE
               else [SIZE_OPTIONS[plan.kind], str(size)])]
    invocation = INVOCATION.get(Invocation())
    if invocation.in_shell:  # the shell's global options hold for every line
        return " ".join(words)
    given = [shlex.quote(word) for option in leading_global_options(list(invocation.argv))
             for word in option]
    return " ".join(["stewart", *given, *words])


def _summary(result: CollectionResult, recording: Path | None) -> dict[str, Any]:
    """The JSON summary: the whole file's counts (resumed samples included), what this run
    added, and where this run is recorded (to `stewart replay` it)."""
    dataset = result.dataset
    return {"status": "ok", "dataset": str(result.path), "samples": len(dataset),
            "seen": int(dataset.seen.sum()), "new_samples": result.new_samples,
            "goal_misses": result.goal_misses, "worst_miss_deg": round(result.worst_miss_deg, 3),
            "new_goal_misses": result.visits.goal_misses,
            "calibration_hash": dataset.meta.calibration_hash,
            "recording": None if recording is None else str(recording)}


def _render_summary(out: Any, result: CollectionResult, recording: Path | None) -> None:
    """The counts, the goal misses and, given ``recording``, where the run is recorded (the
    scan names it after its tables instead)."""
    dataset = result.dataset
    out.print(f"{plural(len(dataset), 'sample')} ({result.new_samples} new, "
              f"{int(dataset.seen.sum())} with a pose) in {result.path}")
    if result.goal_misses:
        out.print(f"{plural(result.goal_misses, 'sample')} of the file "
                  f"({result.visits.goal_misses} of this run's) held a joint beyond the goal "
                  f"tolerance (worst {result.worst_miss_deg:.1f} deg): the dataset keeps the "
                  "measured joints", style="yellow")
    if recording is not None:
        out.print(f"recording: {recording}")
