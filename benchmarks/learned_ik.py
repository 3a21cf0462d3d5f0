"""Learned IK on the twin: the issue's figures, measured.

    .venv/bin/python benchmarks/learned_ik.py [--datasets A.parquet B.parquet] [--poses 100]

Without ``--datasets`` it first collects the paper's data on the twin through the platform
(`stewart scan` and `stewart collect --random 5904 --seed 1`, each pose held 3 s, back to
neutral after each): ``collect_wall_s`` is that collection's wall time. With ``--datasets``
(e.g. the shipped ``datasets/twin/*.parquet``) it trains on those and reads ``collect_wall_s``
from their wall-time stamps (first to last sample of each file, summed).

Then: ``train_s`` (`ik train`, learned kind, seed 0, on all samples), the paper's evaluation on
the running twin (`ik eval`, ``--poses`` held-out targets reached from random commands, each
commanded through the learned and the rigid model; mean |error| per axis) with the closed loop
on the same targets, and the numpy inference speed: ``infer_single_us`` (median of one pose
through ``LearnedKinematics.ik``, the domain check and the joint limits included) and
``infer_batch_per_s`` (100k poses through ``ik_batch``, best of 7; numpy's BLAS threads as
configured, ``OPENBLAS_NUM_THREADS``), and ``calibrated_home_error_mm`` / ``_deg``: `stewart
calibrate rigid`'s protocol run on the twin from the shipped calibration (60 targets about home
through the rigid IK, three rounds), the largest component of the home error it measures at
the end with the map it fitted (nothing is written).

Targets (issue 11): every learned axis better than the paper's (x 4, y 3, z 5 mm; roll 0.69,
pitch 1.37, yaw 1.37 deg) and means <= 3 mm / 0.8 deg; improvement_pct_min >= 60; train_s <= 60;
infer_single_us <= 15; infer_batch_per_s >= 1e6; closed_loop_mm / _deg <= 1 / 0.2. The last
line is JSON. Timings read slower on a machine shared with other work.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from targets import print_results, timed

from stewart_cli.config import load_platform_config
from stewart_cli.datasets.dataset import read_dataset, read_datasets
from stewart_cli.experiments.learned_ik import evaluate
from stewart_cli.experiments.protocols import ClosedLoopSpec
from stewart_cli.experiments.rigid_calibration import calibrate_rigid, calibration_targets
from stewart_cli.experiments.visits import VisitTiming
from stewart_cli.geometry import POSE_FIELDS_MM_DEG, Pose
from stewart_cli.identity import calibration_hash
from stewart_cli.kinematics.learned import LearnedKinematics
from stewart_cli.kinematics.model_file import MIN_TRAIN_SAMPLES
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.kinematics.train import TrainingOptions, train
from stewart_cli.sim.params import load_sim_config
from stewart_cli.sim.platform import SimPlatform

REPO = Path(__file__).resolve().parents[1]
CALIBRATION = REPO / "calibration"
PAPER_LEARNED = {"x_mm": 4.0, "y_mm": 3.0, "z_mm": 5.0, "roll_deg": 0.69, "pitch_deg": 1.37,
                 "yaw_deg": 1.37}
TARGETS = {"learned_mean_mm": ("<=", 3.0), "learned_mean_deg": ("<=", 0.8),
           "improvement_pct_min": (">=", 60.0), "train_s": ("<=", 60.0),
           "infer_single_us": ("<=", 15.0), "infer_batch_per_s": (">=", 1e6),
           "closed_loop_mm": ("<=", 1.0), "closed_loop_deg": ("<=", 0.2),
           "calibrated_home_error_mm": ("<=", 2.0), "calibrated_home_error_deg": ("<=", 0.3)}


def collect_datasets(folder: Path) -> tuple[list[Path], float]:
    """The paper's 4096 raster and 5904 random poses through the CLI; their wall time."""
    import subprocess
    import sys

    paths = [folder / "raster.parquet", folder / "random.parquet"]
    commands = [["scan", "--out", str(paths[0])],
                ["collect", "--random", "5904", "--seed", "1", "--out", str(paths[1])]]
    start = time.perf_counter()
    for command in commands:
        subprocess.run([sys.executable, "-m", "stewart_cli", "--calibration", str(CALIBRATION),
                        "--no-record", *command, "--json"], check=True, capture_output=True)
    return paths, time.perf_counter() - start


def stamped_wall_s(paths: list[Path]) -> float:
    """Wall time the datasets took, from their own stamps (first to last sample of each)."""
    total = 0.0
    for path in paths:
        stamps = read_dataset(path).unix_time_s
        total += float(stamps.max() - stamps.min())
    return total


def inference(kinematics: LearnedKinematics, poses: np.ndarray) -> tuple[float, float]:
    """(median us of one pose through ik, poses per second through ik_batch)."""
    poses = poses[kinematics.ik_batch(poses).ok]  # the data's poses the model answers
    single = [Pose.from_array(p) for p in poses[:200]]

    def per_call_us(pose: Pose, repeats: int = 300) -> float:
        start = time.perf_counter()
        for _ in range(repeats):
            kinematics.ik(pose)
        return (time.perf_counter() - start) / repeats * 1e6

    single_us = min(statistics.median(per_call_us(p) for p in single) for _ in range(3))
    batch = np.resize(poses, (100_000, 6))
    kinematics.ik_batch(batch)
    best = min(timed(lambda: kinematics.ik_batch(batch)) for _ in range(7))
    return single_us, len(batch) / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--datasets", nargs="+", type=Path)
    parser.add_argument("--poses", type=int, default=100)
    args = parser.parse_args()

    config = load_platform_config(CALIBRATION)
    digest = calibration_hash(CALIBRATION, config)
    with tempfile.TemporaryDirectory() as scratch:
        if args.datasets:
            paths, collect_s = args.datasets, stamped_wall_s(args.datasets)
            how = "from the datasets' stamps"
        else:
            paths, collect_s = collect_datasets(Path(scratch))
            how = "measured"
        collection = read_datasets(paths, digest, MIN_TRAIN_SAMPLES)
    print(f"datasets: {len(collection.data)} samples with a pose; collection {collect_s:.0f} s "
          f"wall ({how})")

    trained = train(collection, config, digest, TrainingOptions(kind="learned", seed=0))
    model = LearnedKinematics(trained.model, config)
    validation = trained.model.meta.validation
    print(f"train: {trained.train_s:.1f} s, {trained.epochs_run} epochs (best "
          f"{trained.best_epoch}); validation {validation.pose_mm:.2f} mm / "
          f"{validation.pose_deg:.2f} deg through the forward check")

    sim_config = load_sim_config(CALIBRATION / "sim.toml")
    rigid = RigidKinematics(config)
    closed = ClosedLoopSpec(trained.model.forward, 0.5, 0.1, 8)
    with SimPlatform(config, sim_config, seed=0) as sim:
        start = time.perf_counter()
        result = evaluate(sim, model, rigid, args.poses, 0, VisitTiming(hold_s=3.0), closed)
        eval_wall = time.perf_counter() - start
    table = result.comparison
    loop = result.closed_loop_errors
    assert loop is not None
    print(f"ik eval on the running twin ({table.poses} held-out poses, {result.refused} "
          f"outside the model's data replaced; {eval_wall:.0f} s wall):")
    print(f"  {'axis':10s}{'learned':>9s}{'paper':>8s}{'rigid':>9s}{'improve':>9s}"
          f"{'closed':>9s}")
    for key, axis in zip(POSE_FIELDS_MM_DEG, table.improvement_pct, strict=True):
        print(f"  {key:10s}{table.errors[key]:9.3f}{PAPER_LEARNED[key]:8.2f}"
              f"{table.rigid[key]:9.3f}{table.improvement_pct[axis]:8.1f}%{loop[key]:9.3f}")
    better_than_paper = all(table.errors[k] < PAPER_LEARNED[k] for k in PAPER_LEARNED)
    print(f"  better than the paper's learned model on every axis: {better_than_paper}")

    with SimPlatform(config, sim_config, seed=0) as sim:
        calibration = calibrate_rigid(sim, calibration_targets(rigid.home))
    home = calibration.home_error_mm_deg()
    assert home is not None, "the camera did not see the plate at home"
    print(f"calibrate rigid on the twin: home error {home[0]:.2f} mm / {home[1]:.2f} deg")

    single_us, batch_rate = inference(model, collection.data.pose)
    improvement_min = min(v for v in table.improvement_pct.values() if v is not None)
    figures = {
        "learned_mean_mm": round(table.mean_mm, 3), "learned_mean_deg": round(table.mean_deg, 3),
        "learned": table.errors, "rigid": table.rigid,
        "improvement_pct_min": round(improvement_min, 2),
        "better_than_paper_every_axis": better_than_paper,
        "train_s": round(trained.train_s, 2), "samples": len(collection.data),
        "collect_wall_s": round(collect_s, 1), "collect_wall_s_source": how,
        "infer_single_us": round(single_us, 2), "infer_batch_per_s": round(batch_rate, -3),
        "closed_loop_mm": round(float(np.mean(list(loop.values())[:3])), 3),
        "closed_loop_deg": round(float(np.mean(list(loop.values())[3:])), 3),
        "closed_loop_converged": sum(r.converged for r in result.closed_loop),
        "calibrated_home_error_mm": round(home[0], 3),
        "calibrated_home_error_deg": round(home[1], 3),
        "poses": table.poses, "refused": result.refused,
    }
    print_results(figures, TARGETS)



if __name__ == "__main__":
    main()
