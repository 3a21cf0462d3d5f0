"""`stewart ik train` (and `ik eval`): the learned IK models, made from the platform's poses."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.closed_loop_options import (
    ITERATIONS,
    TOLERANCE_DEG,
    TOLERANCE_MM,
    refuse_without_closed_loop,
)
from stewart_cli.cli.confirm import DECLINED, YesFlag, confirm_write, require_confirmable
from stewart_cli.cli.context import JsonFlag, UnitsCommand, emit, state, table
from stewart_cli.cli.dataset_args import DATASETS, read_session_datasets
from stewart_cli.cli.motion_cmds import recorder_for
from stewart_cli.cli.progress import progress_bar
from stewart_cli.cli.units import SEED_MAX, number_option
from stewart_cli.wording import plural

if TYPE_CHECKING:
    from stewart_cli.cli.context import CliState
    from stewart_cli.kinematics.model_file import LearnedModel, ModelMeta

KIND = Annotated[str, typer.Option(
    "--kind", metavar="learned|residual",
    help="learned: pose to joints (the paper's network); residual: a correction of the rigid "
    "model's joints.")]


def _seed(what: str) -> Any:
    """The --seed option of one command, with that command's meaning of it."""
    return number_option("--seed", low=0, high=SEED_MAX, help=what)


TRAIN_SEED = Annotated[int, _seed(
    "Seed of the split, the initial weights and the batches: one seed, one file.")]
EVAL_SEED = Annotated[int, _seed(
    "Seed of the random joint commands whose reached poses are the targets (a stream of its "
    "own, not collect's: the targets are held out): one seed, one set of targets.")]


def register_into(group: typer.Typer) -> None:
    group.command("train", cls=UnitsCommand)(train)
    group.command("eval", cls=UnitsCommand)(evaluate)


def train(
    ctx: typer.Context,
    datasets: DATASETS,
    kind: KIND = "learned",
    seed: TRAIN_SEED = 0,
    epochs: Annotated[int, number_option(
        "--epochs", low=1, high=100_000,
        help="Most epochs (training stops earlier when the validation loss stops "
        "improving).")] = 300,
    out: Annotated[Optional[Path], typer.Option(  # noqa: UP045 - typer needs Optional on 3.11
        metavar="NPZ", help="Model file. Default: the calibration folder's learned_ik.npz or "
        "residual_ik.npz (what --ik learned / residual loads). Replacing a model file, there or "
        "at --out, asks first, as a calibration write does.")] = None,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Train the learned IK (three 128-unit ReLU layers, pose as Euler angles to six joint
    angles) on pose datasets of the current calibration; saves a numpy-loadable model file.
    Replacing a model file (the calibration folder's, or an existing --out) shows the old and
    new validation and asks first (--yes: don't)."""
    from stewart_cli.errors import ConfigError, refuse_unwritable
    from stewart_cli.kinematics.model_file import KINDS, MIN_TRAIN_SAMPLES, save_model
    from stewart_cli.kinematics.registry import model_path
    from stewart_cli.kinematics.train import TrainingOptions
    from stewart_cli.kinematics.train import train as train_model

    if kind not in KINDS:
        raise typer.BadParameter(f"choose one of {', '.join(KINDS)} (got {kind!r})",
                                 param_hint="--kind")
    cli = state(ctx)
    config = cli.session.config
    calibration_dir = cli.options.calibration_dir
    path = out or model_path(kind, calibration_dir)
    try:  # before the training, which a bad path would otherwise throw away
        refuse_unwritable(path, "a model file (.npz)")
    except ConfigError as exc:
        if out is None:
            raise
        raise typer.BadParameter(str(exc), param_hint="--out") from None
    collection, digest = read_session_datasets(cli, datasets, MIN_TRAIN_SAMPLES)
    replacing = path.exists()  # a model written before: the one every --ik run loads, or not
    if replacing:
        require_confirmable(path, yes)  # before the training, not after it
    options = TrainingOptions(kind=kind, seed=seed, max_epochs=epochs)
    stages = {"ik": f"training the {kind} IK", "check": "training the forward check"}
    check_epochs = min(epochs, options.check_epochs)
    with progress_bar(stages["ik"], epochs + check_epochs, json, "epochs") as update:
        def progress(stage: str, epoch: int) -> None:
            done = epoch if stage == "ik" else epochs + epoch
            update(completed=done, description=stages[stage])

        result = train_model(collection, config, digest, options, progress)
    meta = result.model.meta
    validation = meta.validation
    if replacing and not _confirm_replace(path, result.model, yes, json):
        emit(json, {"status": DECLINED, "model": str(path), "kind": kind, "saved": False},
             lambda out: out.print(f"nothing written; {path} left as it was"))
        return
    save_model(path, result.model)
    data: dict[str, Any] = {
        "status": "ok", "model": str(path), "kind": kind, "train_s": round(result.train_s, 2),
        "val_mm": validation.pose_mm, "val_deg": validation.pose_deg,
        "val_joints_deg": validation.joints_deg, "samples": meta.samples,
        "epochs": result.epochs_run, "best_epoch": result.best_epoch,
        "datasets": [d.model_dump() for d in meta.datasets],
        "calibration_hash": meta.calibration_hash,
    }

    def render(out) -> None:  # noqa: ANN001
        rows = [[axis, value] for axis, value in validation.per_axis.items()]
        out.print(table(f"{kind} IK: validation on {validation.samples} held-out samples",
                        ["axis", "mean |error| (mm | deg)"], rows))
        out.print(f"joints {validation.joints_deg:.2f} deg mean |error|; poses through the "
                  f"forward check (resolution {validation.check_mm:.2f} mm / "
                  f"{validation.check_deg:.2f} deg)")
        out.print(f"trained on {meta.samples['train']} samples in {result.train_s:.1f} s "
                  f"({result.epochs_run} epochs, best {result.best_epoch}); wrote {path}")

    emit(json, data, render)


def _confirm_replace(path: Path, model: LearnedModel, yes: bool, as_json: bool) -> bool:
    """Show the model in ``path`` beside the new one, then ask (``--yes``: don't)."""
    from stewart_cli.errors import ConfigError
    from stewart_cli.kinematics.model_file import load_model

    def summary(meta: ModelMeta) -> list[str]:
        check = meta.validation
        return [meta.created, f"{meta.samples['train']}", f"{check.pose_mm:.2f}",
                f"{check.pose_deg:.2f}"]

    try:
        old = summary(load_model(path).meta)
    except ConfigError as exc:
        old = [f"unreadable: {exc}", "", "", ""]
    if not as_json:
        from stewart_cli.cli.context import console

        console().print(table(f"replacing {path}",
                              ["model", "created", "train samples", "val mean |error| (mm)",
                               "val mean |error| (deg)"],
                              [["now", *old], ["new", *summary(model.meta)]]))
    return confirm_write(path, yes)


def evaluate(
    ctx: typer.Context,
    model: Annotated[Optional[Path], typer.Option(  # noqa: UP045
        metavar="NPZ", help="Model file to evaluate. Default: the --ik model's file (the "
        "calibration folder's learned_ik.npz when --ik is rigid).")] = None,
    poses: Annotated[int, number_option("--poses", low=1, high=100_000,
                                        help="Held-out target poses (the paper: 100).")] = 100,
    seed: EVAL_SEED = 0,
    hold: Annotated[float, number_option(
        "--hold", low=0.5, high=600.0, unit="s",
        help="How long each command is held before the camera's pose is taken (averaged over "
        "its last 0.5 s).")] = 3.0,
    closed_loop: Annotated[bool, typer.Option(
        "--closed-loop", help="Also run the closed loop (move --closed-loop) on every target, "
        "from neutral, and report its final errors.")] = False,
    tolerance_mm: TOLERANCE_MM = 0.5,
    tolerance_deg: TOLERANCE_DEG = 0.1,
    iterations: ITERATIONS = 8,
    json: JsonFlag = False,
) -> None:
    """The paper's evaluation on the current backend: targets the platform reached from random
    joint commands, each commanded through the learned model and through the rigid model, the
    reached poses measured by the camera after settling; the per-axis table (model, rigid,
    improvement)."""
    from stewart_cli.experiments.learned_ik import evaluate as run_evaluation
    from stewart_cli.experiments.protocols import ClosedLoopSpec
    from stewart_cli.experiments.visits import VisitTiming
    from stewart_cli.recording.metadata import model_record

    refuse_without_closed_loop(ctx, closed_loop)
    cli = state(ctx)
    session = cli.session
    kinematics, path = _model_under_test(cli, model)
    cli.require_camera("ik eval")
    closed = None
    if closed_loop:
        closed = ClosedLoopSpec(kinematics.model.forward, tolerance_mm, tolerance_deg, iterations)
    with recorder_for(cli, "ik_eval", ik_model=model_record(path)) as recorder, \
            progress_bar(f"{kinematics.name} vs rigid", poses, json, "poses") as update:
        result = run_evaluation(session.platform, kinematics, session.rigid, poses, seed,
                                VisitTiming(hold_s=hold), closed, recorder,
                                lambda done, total: update(completed=done))
    comparison = result.comparison
    data: dict[str, Any] = {"status": "ok", **result.summary(), "model_file": str(path),
                            "recording": str(recorder.path) if recorder else None}

    def render(out) -> None:  # noqa: ANN001
        columns = ["axis", f"{kinematics.name} model", "rigid approximation", "improvement",
                   "units"]
        rows = comparison.rows()
        loop = result.closed_loop_errors
        if loop is not None:
            columns.insert(4, "closed loop")
            for row, value in zip(rows, loop.values(), strict=True):
                row.insert(4, value)
        out.print(table(f"IK model comparison: mean |error| on {comparison.poses} held-out "
                        f"poses ({session.backend_name})", columns, rows))
        out.print(f"mean {comparison.mean_mm:.2f} mm / {comparison.mean_deg:.2f} deg ({path})")
        if result.refused:
            out.print(f"replaced, outside the model's data: {plural(result.refused, 'target')} "
                      f"(e.g. {result.refusals[0]})")
        if loop is not None:
            out.print(f"closed loop: {data['closed_loop_converged']} of {comparison.poses} "
                      f"within {tolerance_mm:g} mm / {tolerance_deg:g} deg, "
                      f"{data['closed_loop_iterations']:.1f} corrections on average")
        if recorder:
            out.print(f"recording: {recorder.path}")

    emit(json, data, render)


def _model_under_test(cli: CliState, model: Path | None):  # noqa: ANN202
    """The learned model to evaluate and its file: ``--model`` (its kind read from it), else
    the --ik model's file (learned_ik.npz for --ik rigid). It must belong to the current
    calibration and to this session's platform."""
    from stewart_cli.errors import ConfigError
    from stewart_cli.identity import (
        PlatformIdentity,
        calibration_hash,
        platform_identity,
        rigid_hash,
    )
    from stewart_cli.kinematics.learned import LearnedKinematics, ResidualKinematics
    from stewart_cli.kinematics.model_file import load_model
    from stewart_cli.kinematics.registry import model_path

    session = cli.session
    folder = cli.options.calibration_dir
    config = session.config
    kind = cli.options.ik if cli.options.ik != "rigid" else "learned"
    path = model or model_path(kind, folder)
    loaded = load_model(path, None if model else kind, calibration_hash(folder, config),
                        rigid_hash(config))
    identity = platform_identity(session.backend_name, folder, session.options.seed)
    theirs = PlatformIdentity(**loaded.meta.platform.model_dump())
    if theirs != identity:
        raise ConfigError(f"{path}: trained on {theirs.describe()}, but this session drives "
                          f"{identity.describe()}; evaluate a model on the platform it was "
                          f"trained on{theirs.seed_hint(identity)}")
    model_type = ResidualKinematics if loaded.meta.kind == "residual" else LearnedKinematics
    return model_type(loaded, config), path
