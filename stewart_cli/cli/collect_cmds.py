"""`stewart scan` and `stewart collect`: pose datasets from the platform (the paper's raster and
random samples), resumable, with a progress bar; the scan also writes the workspace tables and
point clouds."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.context import JsonFlag, emit, state, table
from stewart_cli.cli.motion_cmds import recorder_for
from stewart_cli.cli.progress import progress_bar
from stewart_cli.cli.units import SEED_MAX, number_option

if TYPE_CHECKING:
    from stewart_cli.cli.context import CliState
    from stewart_cli.experiments.collect import CollectionPlan, CollectionResult

HOLD = Annotated[float, number_option(
    "--hold", low=0.5, high=600.0, unit="s",
    help="How long each command is held before its sample is taken (the camera is averaged "
    "over the last 0.5 s of it).")]
RESUME = Annotated[Optional[Path], typer.Option(  # noqa: UP045 - typer needs Optional on 3.11
    metavar="PARQUET", help="Continue an interrupted collection: its dataset file (the same "
    "options); only the samples it lacks are visited.")]
OUT = Annotated[Optional[Path], typer.Option(  # noqa: UP045
    metavar="PARQUET", help="Dataset file. Default: <runs>/<UTC time>_<kind>.parquet.")]
PAYLOAD = Annotated[Optional[float], number_option(  # noqa: UP045
    "--payload-kg", low=0.0, high=10.0, unit="kg",
    help="Payload on the plate, recorded with every sample (the twin carries it). Default: the "
    "twin's own; 0 on hardware.")]


def register(app: typer.Typer) -> None:
    app.command("scan")(scan)
    app.command("collect")(collect)


def scan(
    ctx: typer.Context,
    hold: HOLD = 3.0,
    limit: Annotated[Optional[int], number_option(  # noqa: UP045
        "--limit", low=1, high=4096,
        help="Only the first N combinations of the shuffled raster (a quick look).")] = None,
    seed: Annotated[int, number_option("--seed", low=0, high=SEED_MAX,
                                       help="Seed of the raster's shuffled order.")] = 0,
    resume: RESUME = None,
    out: OUT = None,
    payload_kg: PAYLOAD = None,
    json: JsonFlag = False,
) -> None:
    """The paper's workspace scan: every combination of 0, 90, 180 and 270 deg over the six
    joints (4096), shuffled, each held, sampled and followed by a return to neutral. Writes the
    dataset, the workspace tables (bounds; correlation between axes) and the point clouds."""
    from stewart_cli.analysis.workspace import (
        axis_correlation,
        plot_point_clouds,
        workspace_bounds,
    )
    from stewart_cli.experiments.collect import raster_plan

    cli = state(ctx)
    result = _collect(cli, raster_plan(cli.session.config, seed, limit), hold, resume, out,
                      payload_kg, "stewart scan", f"stewart scan --seed {seed}",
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
    data = {**_summary(result), "workspace_bounds": bounds, "correlation": correlation,
            "tables": str(tables), "figure": str(figure) if len(poses) > 4 else None}

    def render(out: Any) -> None:
        _render_summary(out, result)
        if bounds is not None:
            rows = [[axis, b["min"], b["max"], b["total"]] for axis, b in bounds.items()]
            out.print(table("workspace limits", ["axis", "minimum", "maximum", "total"], rows))
        if correlation is not None:
            axes = list(correlation)
            out.print(table("workspace correlation", ["", *axes],
                            [[row, *(correlation[row][col] for col in axes)] for row in axes]))
        out.print(f"tables: {tables}" + (f"; point clouds: {figure}" if data["figure"] else ""))

    emit(json, data, render)


def collect(
    ctx: typer.Context,
    random: Annotated[int, number_option(
        "--random", low=1, high=1_000_000,
        help="Number of random joint combinations, uniform over the calibrated range.")],
    seed: Annotated[int, number_option("--seed", low=0, high=SEED_MAX,
                                       help="Seed of the random commands.")] = 0,
    hold: HOLD = 3.0,
    resume: RESUME = None,
    out: OUT = None,
    payload_kg: PAYLOAD = None,
    json: JsonFlag = False,
) -> None:
    """Random samples of the control space (the paper's 5904 beside the raster): each random
    joint combination held, sampled and followed by a return to neutral."""
    from stewart_cli.experiments.collect import random_plan

    cli = state(ctx)
    result = _collect(cli, random_plan(cli.session.config, random, seed), hold, resume, out,
                      payload_kg, "stewart collect",
                      f"stewart collect --random {random} --seed {seed}", json)
    emit(json, _summary(result), lambda out: _render_summary(out, result))


def _collect(cli: CliState, plan: CollectionPlan, hold: float, resume: Path | None,
             out: Path | None, payload_kg: float | None, producer: str, again: str,
             as_json: bool) -> CollectionResult:
    """Check everything, then run the collection with a progress bar."""
    from stewart_cli.datasets.dataset import DatasetMeta, now_iso, read_dataset
    from stewart_cli.experiments.collect import collect, resume_check
    from stewart_cli.experiments.visits import VisitTiming
    from stewart_cli.identity import calibration_hash, platform_identity
    from stewart_cli.recording import new_run_path

    session = cli.session
    folder = cli.options.calibration_dir
    digest = calibration_hash(folder, session.config)
    identity = platform_identity(session.backend_name, folder, session.options.seed)
    timing = VisitTiming(hold_s=hold)
    earlier = None
    if resume is not None:
        earlier = read_dataset(resume, digest)
        resume_check(plan, earlier, resume)
        if earlier.meta.platform != identity:
            raise typer.BadParameter(f"{resume}: collected on {earlier.meta.platform.describe()}"
                                     f", this session drives {identity.describe()}",
                                     param_hint="--resume")
        path = resume
        meta = earlier.meta
    else:
        path = out or new_run_path(plan.kind if plan.kind == "random" else "scan",
                                   cli.runs_dir).with_suffix(".parquet")
        meta = DatasetMeta(calibration_hash=digest, backend=identity.backend, seed=identity.seed,
                           twin_hash=identity.twin_hash, created=now_iso(), produced_by=producer,
                           hold_s=hold, settle_window_s=timing.window_s, details=plan.details)
    platform = session.platform
    payload, wear = _platform_state(platform, payload_kg)
    typer.echo(f"dataset: {path} (if interrupted: {again} --resume {path})", err=True)
    done = 0 if earlier is None else len(earlier)
    with recorder_for(cli, "scan" if plan.kind == "raster" else "collect",
                      dataset=str(path.absolute())) as recorder, \
            progress_bar(f"{plan.kind} samples", len(plan.samples), as_json) as update:
        update(completed=done)
        return collect(platform, plan, path, meta, timing, earlier, payload, wear, recorder,
                       lambda count, total: update(completed=count))


def _platform_state(platform: Any, payload_kg: float | None) -> tuple[float, float]:
    """The payload and wear to record: the twin's own (its payload set from --payload-kg when
    given, its wear from the global --wear-hours), or on hardware --payload-kg (0 when not
    given) and no wear (real struts' hours are not tracked)."""
    if hasattr(platform, "payload_kg") and hasattr(platform, "wear_hours"):  # the twin
        if payload_kg is not None:
            platform.payload_kg = payload_kg
        return platform.payload_kg, platform.wear_hours
    return payload_kg or 0.0, 0.0


def _summary(result: CollectionResult) -> dict[str, Any]:
    dataset = result.dataset
    visits = result.visits
    return {"status": "ok", "dataset": str(result.path), "samples": len(dataset),
            "seen": int(dataset.seen.sum()), "new_samples": result.new_samples,
            "goal_misses": visits.goal_misses, "worst_miss_deg": round(visits.worst_miss_deg, 3),
            "calibration_hash": dataset.meta.calibration_hash}


def _render_summary(out: Any, result: CollectionResult) -> None:
    dataset = result.dataset
    out.print(f"{len(dataset)} samples ({result.new_samples} new, {int(dataset.seen.sum())} with "
              f"a pose) in {result.path}")
    if result.visits.goal_misses:
        out.print(f"[yellow]{result.visits.goal_misses} samples held a joint beyond the goal "
                  f"tolerance (worst {result.visits.worst_miss_deg:.1f} deg): the dataset keeps "
                  "the measured joints[/]")
