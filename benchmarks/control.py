"""Ball and puck control on the twin against the issue's targets (the paper's PID Control).

On the twin with its fast camera model (the measured noise), the gains in calibration/:

- ``hello_world_mse_cm2``: HELLO WORLD (trajectories/hello_world.toml), the paper's protocol:
  five trials of every letter with the puck, 8 s dwell (target <= 0.04, half the paper's 0.085);
  ``worst_letter_mse_cm2`` (<= 0.08); ``hello_world_true_mse_cm2`` from the true position;
- ``more_letters_mse_cm2``: the same gains on letters HELLO WORLD does not contain
  (trajectories/more_letters.toml, one trial each): robustness, not a fit to HELLO WORLD;
- ``disturb_t95_max_s`` / ``disturb_t95_mean_s``: 3 directions x 3 trials, ball, 0.4 m/s push
  (target max <= 5 s; the paper's mean is 20 s);
- ``circle_rms_mm``: `stewart balance --circle 30 --period 20` with the ball, 30 s: the median
  RMS distance from the moving set point over CIRCLE_SEEDS twins (the puck's trace and the
  ball's pushes hold fixed set points; this is the one moving reference);
- ``reached_speedup``: HELLO WORLD's tracing time with ``--advance time`` over ``--advance
  reached`` (one trial per letter; target >= 3), with both MSEs (the accuracy it keeps);
- ``trace_realtime_factor``: simulated over wall seconds of the HELLO WORLD tracing (>= 100);
- ``latency_mse_cm2`` / ``latency_worst_ratio`` / ``latency_lost``: the render letter's first
  eight waypoints (4 s each) on twins whose camera is a frame faster or slower than sim.toml's 2
  frames, LATENCY_SEEDS twins each: the median MSE of the trials that kept the puck (None: most
  lost it or never settled), and how many did not; the ratio is the worst median over the
  shipped latency's (target <= 2: a real camera's latency is not known to the frame). One
  trial per latency was a coin toss: at 3 frames late 10-17 % of the seeds lose the puck
  (90 seeds, 2026-12-25);
- ``render_letter_mse_cm2``: one letter (``--render-letter``, H by default), 4 s per waypoint,
  with ``--sim-camera render``, the real detector on rendered frames in the loop and sim.toml's
  camera latency (target <= 2x the fast camera's figure on the same letter,
  ``render_reference_mse_cm2``); the rendered camera costs about 4 s of CPU per simulated
  second (90 frames drawn and detected), so this letter takes 12-14 minutes.

Prints a table and one JSON line (last). Tens of minutes at the defaults; ``--quick`` runs one
trial per letter and only the first six waypoints of the render letter, for a look.

    .venv/bin/python benchmarks/control.py [--quick] [--trajectories DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import tomlkit
from targets import machine_loop_s

from stewart_cli.control.control_file import load_control_config
from stewart_cli.control.trajectory import Trajectory
from stewart_cli.control.trajectory_file import load_trajectory, select_segments
from stewart_cli.errors import StewartError
from stewart_cli.experiments.balance import Reference, run_balance
from stewart_cli.experiments.disturb import run_disturb
from stewart_cli.experiments.trace import TraceResult, run_trace
from stewart_cli.session import Session, SessionOptions
from stewart_cli.sim.params import load_sim_config

ROOT = Path(__file__).resolve().parents[1]
RENDER_DWELL_S = 4.0  # s per waypoint with the rendered camera (its cost: the docstring)
LATENCY_WAYPOINTS = 8  # of the render letter, 4 s each
QUICK_RENDER_WAYPOINTS = 6
CALIBRATION = ROOT / "calibration"
CAMERA_LATENCY_FRAMES = load_sim_config(CALIBRATION / "sim.toml").camera.latency_frames
LATENCIES = (CAMERA_LATENCY_FRAMES - 1, CAMERA_LATENCY_FRAMES, CAMERA_LATENCY_FRAMES + 1)
LATENCY_SEEDS = 10  # twins per latency
CIRCLE = Reference(centre=np.zeros(2), radius=0.030, period_s=20.0)  # m, s
CIRCLE_S = 30.0  # s followed
CIRCLE_SEEDS = 3  # twins: the ball is chaotic at rounding level, one run says little
TARGETS = {"hello_world_mse_cm2": ("<=", 0.04), "worst_letter_mse_cm2": ("<=", 0.08),
           "disturb_t95_max_s": ("<=", 5.0), "reached_speedup": (">=", 3.0),
           "trace_realtime_factor": (">=", 100.0), "latency_worst_ratio": ("<=", 2.0)}


def session(sim_camera: str = "fast", calibration: Path = CALIBRATION, seed: int = 0
            ) -> Session:
    return Session(SessionOptions(calibration_dir=calibration, backend="sim",
                                  sim_camera=sim_camera, seed=seed))


def trace(trajectory: Trajectory, trials: int, advance: str = "time",
          sim_camera: str = "fast", calibration: Path = CALIBRATION, seed: int = 0
          ) -> tuple[TraceResult, float]:
    """The trace and its wall seconds (on a fresh twin)."""
    control = load_control_config(CALIBRATION)
    with session(sim_camera, calibration, seed) as s:
        kind = trajectory.object
        started = time.perf_counter()
        result = run_trace(s.platform, s.kinematics, trajectory, control.for_object(kind), kind,
                           trials, advance, rate_hz=control.rate_hz)  # type: ignore[arg-type]
        return result, time.perf_counter() - started


def note(what: str) -> None:
    """A step done (stderr: the table and the JSON line stay the output)."""
    print(f"[{time.strftime('%H:%M:%S')}] {what}", file=sys.stderr, flush=True)


def latency_check(letter: Trajectory) -> tuple[dict[str, float | None], dict[str, int]]:
    """Per latency of :data:`LATENCIES` frames (the twin's camera delivering its observations
    that late, the rest of the calibration as shipped): the median MSE (cm2) of ``letter`` over
    LATENCY_SEEDS twins, of the trials that settled at the first waypoint and kept the puck
    (None: fewer than half did), and how many did not. A real camera's latency is not known to
    the frame, so gains that work only at the twin's own are not robust."""
    medians: dict[str, float | None] = {}
    lost: dict[str, int] = {}
    for frames in LATENCIES:
        with tempfile.TemporaryDirectory() as folder:
            calibration = Path(folder) / "calibration"
            shutil.copytree(CALIBRATION, calibration)
            sim = calibration / "sim.toml"
            document = tomlkit.parse(sim.read_text(encoding="utf-8"))
            document["camera"]["latency_frames"] = frames  # type: ignore[index]
            sim.write_text(tomlkit.dumps(document), encoding="utf-8")
            kept = []
            for seed in range(LATENCY_SEEDS):
                try:
                    result, _ = trace(letter, 1, calibration=calibration, seed=seed)
                except StewartError:
                    continue
                if result.trials[0].settled:
                    kept.append(result.mse_cm2)
            lost[str(frames)] = LATENCY_SEEDS - len(kept)
            medians[str(frames)] = (statistics.median(kept) if 2 * len(kept) > LATENCY_SEEDS
                                    else None)
    return medians, lost


def circle_rms_mm() -> float:
    """The median over CIRCLE_SEEDS twins of the ball's RMS distance from :data:`CIRCLE`."""
    control = load_control_config(CALIBRATION)
    rms = []
    for seed in range(CIRCLE_SEEDS):
        with session(seed=seed) as s:
            result = run_balance(s.platform, s.kinematics, control.ball, "ball", CIRCLE,
                                 CIRCLE_S, rate_hz=control.rate_hz)
        if result is None or result.rms_mm is None:
            raise StewartError(f"circle: seed {seed} never settled at the circle's start")
        rms.append(result.rms_mm)
    return statistics.median(rms)


def tracing_s(result: TraceResult) -> float:
    return sum(t.duration_s for t in result.trials)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one trial per letter")
    parser.add_argument("--trajectories", type=Path, default=ROOT / "trajectories")
    parser.add_argument("--render-letter", default="H", metavar="NAME",
                        help="the HELLO WORLD letter traced with the rendered camera")
    args = parser.parse_args()
    trials = 1 if args.quick else 5
    hello = load_trajectory(args.trajectories / "hello_world.toml")
    more = load_trajectory(args.trajectories / "more_letters.toml")
    figures: dict[str, Any] = {"trials_per_letter": trials, "load_1min": os.getloadavg()[0],
                               "machine_loop_s": machine_loop_s()}  # see targets.py

    result, wall = trace(hello, trials)
    figures["hello_world_mse_cm2"] = result.mse_cm2
    figures["hello_world_true_mse_cm2"] = result.true_mse_cm2
    letters = {f"{s.segment.name}{i}": s.mse_cm2 for i, s in enumerate(result.segments)}
    figures["worst_letter_mse_cm2"] = max(v for v in letters.values() if v is not None)
    figures["letters_mse_cm2"] = letters
    figures["trace_realtime_factor"] = result.duration_s / wall
    figures["hello_world_wall_s"] = wall
    note(f"HELLO WORLD x{trials}: MSE {result.mse_cm2:.4f} cm2, {wall:.0f} s")

    timed = result if trials == 1 else trace(hello, 1)[0]
    reached, _ = trace(hello, 1, "reached")
    figures["reached_speedup"] = tracing_s(timed) / tracing_s(reached)
    figures["time_mse_cm2"] = timed.mse_cm2
    figures["reached_mse_cm2"] = reached.mse_cm2
    note(f"advance reached: {figures['reached_speedup']:.2f}x")

    more_result, _ = trace(more, 1)
    figures["more_letters_mse_cm2"] = more_result.mse_cm2
    figures["more_letters_worst_mse_cm2"] = max(
        s.mse_cm2 for s in more_result.segments if s.mse_cm2 is not None)

    note(f"more letters: MSE {more_result.mse_cm2:.4f} cm2")
    control = load_control_config(CALIBRATION)
    with session() as s:
        disturb = run_disturb(s.platform, s.kinematics, control.ball, "ball", [0, 120, 240], 3,
                              0.4, 10.0, 20.0, rate_hz=control.rate_hz)
    figures["disturb_t95_max_s"] = disturb.t95_max_s
    figures["disturb_t95_mean_s"] = disturb.t95_mean_s
    note(f"disturb: t95 max {disturb.t95_max_s} s")

    figures["circle_rms_mm"] = circle_rms_mm()
    note(f"circle: median RMS {figures['circle_rms_mm']:.2f} mm")

    letter = select_segments(hello, [args.render_letter]).segments[0]
    short = replace(hello, segments=(replace(letter, waypoints=letter.waypoints[:LATENCY_WAYPOINTS],
                                             dwell_s=RENDER_DWELL_S),))
    by_latency, figures["latency_lost"] = latency_check(short)
    figures["latency_mse_cm2"] = by_latency
    shipped = by_latency[str(CAMERA_LATENCY_FRAMES)]
    figures["latency_worst_ratio"] = (max(v / shipped for v in by_latency.values())
                                      if shipped and None not in by_latency.values()
                                      else math.inf)
    note(f"latency: medians {by_latency}, lost {figures['latency_lost']} of {LATENCY_SEEDS}")

    waypoints = letter.waypoints[:QUICK_RENDER_WAYPOINTS] if args.quick else letter.waypoints
    first = replace(hello, segments=(replace(letter, waypoints=waypoints,
                                             dwell_s=RENDER_DWELL_S),))
    figures["render_letter"] = first.segments[0].name
    cpu = time.process_time()
    try:
        render, render_wall = trace(first, 1, sim_camera="render")
    except StewartError as error:  # a lost puck ends the letter: the JSON says so, the rest stands
        figures["render_error"] = str(error)
    else:
        reference, _ = trace(first, 1)
        figures["render_letter_mse_cm2"] = render.mse_cm2
        figures["render_reference_mse_cm2"] = reference.mse_cm2
        figures["render_ratio"] = (render.mse_cm2 / reference.mse_cm2
                                   if render.mse_cm2 is not None and reference.mse_cm2 else None)
        figures["render_wall_s"] = render_wall
    figures["render_cpu_s"] = time.process_time() - cpu
    figures["render_waypoints"] = len(first.segments[0].waypoints)

    print(f"{'figure':32} {'value':>12}  target")
    for key, value in figures.items():
        if isinstance(value, dict):
            continue
        target = TARGETS.get(key)
        if key == "render_ratio":
            target = ("<=", 2.0)
        shown = f"{value:12.4f}" if isinstance(value, float) else f"{value!s:>12}"
        print(f"{key:32} {shown}  {' '.join(map(str, target)) if target else ''}")
    print("letters (MSE cm2): " + ", ".join(f"{k} {v:.4f}" for k, v in letters.items()
                                            if v is not None))
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
