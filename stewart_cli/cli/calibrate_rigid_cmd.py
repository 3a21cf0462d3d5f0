"""`stewart calibrate rigid [DATASET...]`: the rigid model's strut length map fitted to measured
poses (the paper's "appropriately calibrated" rigid model): measured on the platform by the
IK-consistent protocol (no DATASET), or fitted to pose datasets."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from stewart_cli.cli.confirm import DECLINED, YesFlag, confirm_write, require_confirmable
from stewart_cli.cli.context import JsonFlag, UnitsCommand, console, emit, state, table
from stewart_cli.cli.dataset_args import read_session_datasets
from stewart_cli.cli.units import SEED_MAX, number_option

if TYPE_CHECKING:
    from stewart_cli.cli.context import CliState
    from stewart_cli.experiments.rigid_calibration import RigidCalibration
    from stewart_cli.kinematics.fit import RigidFit

PRODUCER = "stewart calibrate rigid (linear strut map, soft-L1 least squares per strut)"
PRODUCER_MEASURED = ("stewart calibrate rigid (IK-consistent protocol: targets through the rigid "
                     "IK, strut map refitted each round)")
HELD_OUT = 0.2  # of the samples, for the before/after errors
MIN_SAMPLES = 30
OPTIONAL_DATASETS = Annotated[list[Path] | None, typer.Argument(
    metavar="[DATASET]...", show_default=False,
    help="Pose datasets (.parquet) of the current calibration to fit instead of measuring "
    "(stewart scan, collect; a raster's conflicting commands bias the fit flat).")]


def register_into(group: typer.Typer) -> None:
    group.command("rigid", cls=UnitsCommand)(rigid)


def rigid(
    ctx: typer.Context,
    datasets: OPTIONAL_DATASETS = None,
    poses: Annotated[int, number_option(
        "--poses", low=10, high=10_000,
        help="Without DATASET: target poses per round, spread over the working range.")] = 60,
    rounds: Annotated[int, number_option(
        "--rounds", low=1, high=10, help="Without DATASET: fit-and-command rounds.")] = 3,
    seed: Annotated[int, number_option("--seed", low=0, high=SEED_MAX,
                                       help="Seed of the targets, or of the held-out split."
                                       )] = 0,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Fit the strut length map (length_at_zero_mm, mm_per_deg per strut; linear in the joint
    angle) and write platform.toml (comments kept, [meta] stamped; asks first, --yes: don't).
    Without DATASET it measures on the platform: --poses targets through the present rigid IK,
    held 3 s each, the map refitted to what the camera saw, --rounds times, then anchored at
    home (its offsets stepped until the map meets the plate's pose at the home joints) and the
    final model's home error measured. With DATASET it fits those samples by robust least
    squares and prints the strut length error before and after on held-out samples."""
    require_confirmable(_platform_file(state(ctx)), yes)  # before anything moves or is read
    if not datasets:
        _measure(ctx, poses, rounds, seed, yes, json)
        return
    import numpy as np

    from stewart_cli.errors import ConfigError
    from stewart_cli.kinematics.fit import fit_strut_map, measured_lengths

    cli = state(ctx)
    config = cli.session.config
    collection, _ = read_session_datasets(cli, datasets, MIN_SAMPLES)
    data = collection.data
    order = np.random.default_rng(seed).permutation(len(data))
    held = order[:max(1, round(HELD_OUT * len(data)))]
    fit_rows = order[len(held):]
    try:
        fit = fit_strut_map(config, data.commanded[fit_rows], data.pose[fit_rows])
    except ValueError as exc:
        raise ConfigError(f"{', '.join(str(p) for p in datasets)}: {exc}; nothing was "
                          "written") from None

    def length_error_mm(model_config: Any) -> float:
        """Median |strut length the measured pose needs - the map's length for the commanded
        joint| over the held-out samples: the rigid model's error where it lives (the pose
        error it causes is `stewart ik eval`'s rigid column)."""
        needed = measured_lengths(model_config, data.pose[held])
        mapped = (model_config.length_at_zero
                  + model_config.length_per_rad * data.commanded[held])
        return float(np.median(np.abs(needed - mapped)) * 1000.0)

    before, after = length_error_mm(config), length_error_mm(fit.apply(config))
    _write(cli, fit, {"held_out": len(held), "held_out_length_error_mm": {
        "before": round(before, 4), "after": round(after, 4)}}, PRODUCER, yes, json,
        lambda out: out.print(f"rigid model on {len(held)} held-out samples: median strut "
                              f"length error {before:.2f} mm before, {after:.2f} mm after"))


def _measure(ctx: typer.Context, poses: int, rounds: int, seed: int, yes: bool,
             as_json: bool) -> None:
    """The IK-consistent protocol on the session's platform, then the write; the recording
    is kept open for the operator's answer, so its result says whether the fit was written."""
    import contextlib

    from stewart_cli.cli.motion_cmds import recorder_for
    from stewart_cli.cli.progress import progress_bar
    from stewart_cli.experiments.rigid_calibration import (
        calibrate_rigid,
        calibration_targets,
        visit_count,
    )

    cli = state(ctx)
    session = cli.session
    targets = calibration_targets(session.config.home.pose(), poses, seed)
    with recorder_for(cli, "calibrate_rigid", poses=poses, rounds=rounds, seed=seed) as recorder, \
            (contextlib.nullcontext() if recorder is None else recorder.kept_open()):
        with progress_bar("rigid calibration", visit_count(rounds, poses), as_json,
                          "poses") as update:
            result = calibrate_rigid(session.platform, targets, rounds, recorder=recorder,
                                     progress=lambda done, total: update(completed=done))
        summary = {**result.summary(), "recording": str(recorder.path) if recorder else None}
        written = _write(cli, result.fit, summary, PRODUCER_MEASURED, yes, as_json,
                         lambda out: out.print(_home_errors(result)))
        if recorder is not None:
            recorder.set_result(written=written, file=str(_platform_file(cli)))


def _home_errors(result: RigidCalibration) -> str:
    """The fitted model's home error, at its home joints and as reached after moves."""
    after = result.home_after_moves_mm_deg()
    return ("home error of the fitted model (measured at its home joints): "
            + ("not seen" if result.home_error is None else
               "{:.2f} mm / {:.2f} deg".format(*result.home_error_mm_deg()))
            + ("" if after is None else
               "; reached straight after each of {} moves: up to {:.2f} mm / {:.2f} deg (the "
               "struts' memory)".format(len(result.home_checks), *after)))


def _write(cli: CliState, fit: RigidFit, result: dict[str, Any], producer: str, yes: bool,
           as_json: bool, extra: Any) -> bool:
    """Show the map before (the file's, see confirm) and after, ask, write platform.toml,
    reload the session; whether it was written (False: the operator declined)."""
    from stewart_cli.config import load_platform_config

    path = _platform_file(cli)
    config = load_platform_config(cli.options.calibration_dir)
    result = {"file": str(path), "samples": fit.samples,
              "length_at_zero_mm": list(fit.length_at_zero_mm), "mm_per_deg": list(fit.mm_per_deg),
              "previous": {"length_at_zero_mm": config.struts.length_at_zero_mm,
                           "mm_per_deg": config.struts.mm_per_deg},
              "residual_rms_mm": list(fit.residual_rms_mm), **result}
    if not as_json:
        rows = [[i + 1, config.struts.length_at_zero_mm[i], fit.length_at_zero_mm[i],
                 config.struts.mm_per_deg[i], fit.mm_per_deg[i], fit.residual_rms_mm[i]]
                for i in range(6)]
        console().print(table(f"strut length map for {path}",
                              ["strut", "L(0) before (mm)", "L(0) after (mm)",
                               "before (mm/deg)", "after (mm/deg)", "residual rms (mm)"], rows))
        extra(console())
    if not confirm_write(path, yes):
        emit(as_json, {**result, "status": DECLINED, "written": False},
             lambda out: out.print("nothing written"))
        return False
    fit.write(path, producer)
    cli.session.calibration_written()
    emit(as_json, {"status": "ok", **result, "written": True},
         lambda out: out.print(f"written to {path}; a residual model trained on the old map is "
                               "refused until trained again"))
    return True


def _platform_file(cli: CliState) -> Path:
    from stewart_cli.config import PLATFORM_FILE

    return cli.options.calibration_dir / PLATFORM_FILE
