"""Rigid kinematics and CLI start-up: the figures of the foundation issue.

Prints a table, then one JSON line last (``json.dumps`` of the figures, by
``targets.print_results``) with ik_single_us (median, one pose through the public IK call,
reachability included), ik_batch_poses_per_s (100k poses), fk_single_us (median, converged to
1e-9 m), fk_worst_error (m and rad, over 300 poses) and help_startup_s (`stewart --help` wall
time, median of 5 runs).
Targets: ik_single_us <= 10, ik_batch_poses_per_s >= 5e6, fk_single_us <= 100,
help_startup_s <= 0.3.

    python benchmarks/kinematics.py
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from targets import print_results, timed

from stewart_cli.config import load_platform_config
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics

REPO = Path(__file__).resolve().parents[1]
TARGETS = {"ik_single_us": ("<=", 10.0), "ik_batch_poses_per_s": (">=", 5e6),
           "fk_single_us": ("<=", 100.0), "help_startup_s": ("<=", 0.3)}


def workspace_poses(kin: RigidKinematics, count: int, seed: int) -> np.ndarray:
    """Random poses across the reachable workspace (the IK must accept all of them)."""
    rng = np.random.default_rng(seed)
    n = count * 3
    poses = np.c_[rng.uniform(-0.05, 0.05, n), rng.uniform(-0.05, 0.05, n),
                  rng.uniform(0.245, 0.31, n), rng.uniform(-0.25, 0.25, (n, 3))]
    return poses[kin.ik_batch(poses).ok][:count]


def median_us(call, repeats: int = 200) -> float:  # noqa: ANN001
    start = time.perf_counter()
    for _ in range(repeats):
        call()
    return (time.perf_counter() - start) / repeats * 1e6


def main() -> None:
    kin = RigidKinematics(load_platform_config(REPO / "calibration"))
    poses = [Pose.from_array(p) for p in workspace_poses(kin, 500, seed=1)]
    ik_us = statistics.median(median_us(lambda p=p: kin.ik(p)) for p in poses)

    batch = np.vstack([workspace_poses(kin, 25_000, seed=s) for s in range(4)])[:100_000]
    kin.ik_batch(batch)  # warm
    best = min(timed(lambda: kin.ik_batch(batch)) for _ in range(7))
    batch_rate = len(batch) / best

    joints = [kin.ik(p).joints for p in poses[:300]]
    assert all(kin.fk(q).converged for q in joints)
    fk_us = statistics.median(median_us(lambda q=q: kin.fk(q), repeats=20) for q in joints)
    fk_err = max(float(np.max(np.abs(kin.fk(q).pose.as_array() - p.as_array())))
                 for q, p in zip(joints, poses, strict=False))

    help_s = statistics.median(timed(lambda: subprocess.run(
        [sys.executable, "-m", "stewart_cli", "--help"], capture_output=True, check=True))
        for _ in range(5))

    figures = {"ik_single_us": round(ik_us, 2), "ik_batch_poses_per_s": round(batch_rate, -3),
               "fk_single_us": round(fk_us, 1), "fk_worst_error": float(f"{fk_err:.3g}"),
               "help_startup_s": round(help_s, 3)}
    print_results(figures, TARGETS,
                  (f"FK worst pose error over {len(joints)} poses: {fk_err:.2e} (m and rad)",))



if __name__ == "__main__":
    main()
