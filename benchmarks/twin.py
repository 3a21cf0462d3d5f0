"""Digital-twin figures beside the paper's (Ketchum et al., Force and Speed in a Soft Stewart
Platform). Every number is measured on the twin as it ships (calibration/sim.toml, seed 0).

    .venv/bin/python benchmarks/twin.py

The last line is JSON: workspace_bounds (m and deg, [min, max] over the 4096-pose raster),
raster_s, home_error_mm / _deg (the rigid model's home joints held 3 s on the running twin:
the largest position and rotation component of the camera's pose against the model's home),
rigid_ik_error_mm / _deg (mean per-axis |error| of commanding 100 reached poses through
the rigid IK, the paper's protocol run on the twin); from the sweep command's library (the
paper's 30 frequencies, 20 s each, recorded, then `stewart bode`'s analysis of the camera's
view): resonances_hz (peaks at least 1 dB above the trend beside them in the small-amplitude
roll and pitch sweeps and the 10 % yaw sweep), roll_bandwidth_hz and pitch_bandwidth_hz (-3 dB,
gain normalised to the lowest frequency, at 0.75 % of the range: the plate's dynamics) and
roll_bandwidth_10pct_hz (at the paper's 10 %: the servos' speed limit); sag_mm_2kg,
top_speed_m_s and speed_loss_2kg_pct (`stewart speed-test` on the twin: z speed unloaded, %
lost with 2 kg),
realtime_factor (sim s per wall s of the twin's share of a 100 Hz ball-balancing loop, best of
three runs), usable_fraction (share of the raster with a stable equilibrium and no buckled
strut, by payload), realtime_factor_large (sim s per wall s of a teleoperation-like sequence of
large 6-DoF moves commanded at 100 Hz through the Platform API, best of three) and raster_api_s
(wall s for the 4096-pose raster through the API: command the combination, sleep the paper's
3 s hold, observe).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from targets import machine_loop_s

from stewart_cli.analysis.bode import BodeResult, bode
from stewart_cli.analysis.crossings import bandwidth
from stewart_cli.analysis.sources import read_sweeps
from stewart_cli.analysis.speed_demand import PAPER_ROLL_BANDWIDTH_HZ
from stewart_cli.analysis.workspace import PAPER_LIMITS
from stewart_cli.config import load_platform_config
from stewart_cli.datasets.sampling import raster_joints
from stewart_cli.errors import PlatformFault
from stewart_cli.experiments.load import TwinPayload, run_load_test
from stewart_cli.experiments.raster import HOLD_S
from stewart_cli.experiments.sweep import RECORDING_KIND, plan_sweep, run_sweep
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.recording import Recorder
from stewart_cli.sim.params import SimConfig, load_sim_config
from stewart_cli.sim.plant import Plant, PlateDynamics, equilibrium
from stewart_cli.sim.platform import SimPlatform

CALIBRATION = Path(__file__).resolve().parents[1] / "calibration"
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
# the paper's Table "Workspace Limits" in to_display's units (m, deg)
PAPER_BOUNDS = {name.split("_")[0]: (low / 1e3, high / 1e3) if name.endswith("_mm") else (low, high)
                for name, (low, high, _) in PAPER_LIMITS.items()}
PAPER_IK_ERROR = (13.0, 15.0, 17.0, 3.58, 2.86, 2.55)  # mm, mm, mm, deg, deg, deg
MM_DEG = np.array([1e3] * 3 + [1.0] * 3)  # to_display's m to mm
# Teleoperation: minimum-jerk moves between random poses this far from home (m, m, m, rad x3).
TELEOP_SPAN = np.array([0.03, 0.03, 0.025, math.radians(8.0), math.radians(8.0),
                        math.radians(8.0)])
TELEOP_S = 60.0
SWEEP_S = 20.0  # per frequency: two periods of the paper's lowest (0.1 Hz)
# Sweep amplitudes (% of the axis's working range): small tilts keep the servos' speed limit out
# (0.75 % of roll is 0.26 deg; 20 Hz then asks 140 deg/s of a joint); the paper's 10 % for the
# 10 % bandwidth and for yaw, whose joints turn little (small yaw is below the 4096-tick
# quantisation) and whose sweep is not speed-limited at 10 %.
SMALL_PCT = 0.75
PAPER_PCT = 10.0
PAPER_RESONANCES_HZ = (4.0, 6.0, 9.0, 20.0)


def to_display(poses: np.ndarray) -> np.ndarray:
    out = poses.copy()
    out[:, 3:] = np.degrees(out[:, 3:])
    return out


def raster(plant: Plant) -> tuple[dict[str, list[float]], float, dict[float, float]]:
    joints = np.radians(np.array(list(itertools.product([0, 90, 180, 270], repeat=6)), float))
    start = time.perf_counter()
    result = equilibrium(joints, plant)
    elapsed = time.perf_counter() - start
    assert result.converged.all(), "raster: some equilibria did not converge"
    shown = to_display(result.poses)
    bounds = {axis: [round(float(shown[:, i].min()), 4), round(float(shown[:, i].max()), 4)]
              for i, axis in enumerate(AXES)}
    usable = {}
    for payload in (0.0, 2.0, 3.5, 5.0):
        plant.payload_kg = payload
        loaded = equilibrium(joints, plant)
        usable[payload] = float((loaded.converged & loaded.stable
                                 & ~loaded.buckled.any(axis=1)).mean())
    plant.payload_kg = 0.0
    return bounds, elapsed, usable


def random_commands(kinematics: RigidKinematics) -> np.ndarray:
    return np.random.default_rng(2024).uniform(kinematics.joint_min, kinematics.joint_max,
                                               (100, 6))


def rigid_ik_error_static(plant: Plant, kinematics: RigidKinematics) -> np.ndarray:
    """Reached poses of random servo commands, commanded back through the rigid IK (joints
    clipped to their limits): static equilibria, struts loaded monotonically from rest."""
    targets = equilibrium(random_commands(kinematics), plant).poses
    joints = np.clip(kinematics.ik_batch(targets).joints, kinematics.joint_min,
                     kinematics.joint_max)
    reached = equilibrium(joints, plant).poses
    return np.abs(to_display(reached) - to_display(targets)) * MM_DEG


def held_pose(sim: SimPlatform, joints: np.ndarray, seconds: float) -> np.ndarray:
    """Command ``joints``, hold them ``seconds`` and average the camera's pose over the last
    0.5 s (the paper's settle window), SI."""
    sim.command_joints(joints)
    end = sim.clock.now() + seconds
    sim.clock.sleep_until(end - 0.5)
    seen = []
    while sim.clock.now() < end - 1e-9:
        sim.clock.sleep_until(sim.clock.now() + 1 / 45)
        seen.append(sim.observe().plate_pose.as_array())
    return np.mean(seen, axis=0)


def home_error(config, sim_config: SimConfig, kinematics: RigidKinematics
               ) -> tuple[float, float]:
    """The rigid model's home error on the running twin: its home joints held 3 s, the camera's
    pose against the model's home; the largest position (mm) and rotation (deg) component."""
    with SimPlatform(config, sim_config, seed=0) as sim:
        sim.enable_torque()
        seen = held_pose(sim, kinematics.ik(kinematics.home).joints, HOLD_S)
    error = np.abs(to_display((seen - kinematics.home.as_array())[None, :])[0]) * MM_DEG
    return float(error[:3].max()), float(error[3:].max())


def speed_loss(config, sim_config: SimConfig, kinematics: RigidKinematics,
               payload_kg: float = 2.0) -> tuple[float, float]:
    """`stewart speed-test` on the twin: top plate speed along z (m/s) unloaded, and its loss
    (%) with ``payload_kg``."""
    with SimPlatform(config, sim_config, seed=0) as sim:
        sim.enable_torque()
        result = run_load_test(sim, kinematics, [payload_kg], TwinPayload(sim),
                               lambda payload: contextlib.nullcontext(None))
    unloaded, loaded = (t.speed.top_speed_m_s for t in result.trials)
    return unloaded, 100.0 * (1.0 - loaded / unloaded)


def rigid_ik_error_dynamic(config, sim_config: SimConfig, kinematics: RigidKinematics
                           ) -> np.ndarray:
    """The paper's protocol on the running twin: from neutral, a random servo command held 3 s
    and its pose measured by the camera model (last 0.5 s averaged); back to neutral; that pose
    commanded through the rigid IK, held and measured the same way. Hysteresis, servo holding
    error and camera noise all take part."""
    neutral = kinematics.ik(kinematics.home).joints
    errors = []
    with SimPlatform(config, sim_config, seed=0) as sim:
        sim.enable_torque()

        def hold(joints: np.ndarray, seconds: float) -> np.ndarray:
            return held_pose(sim, joints, seconds)

        for command in random_commands(kinematics):
            hold(neutral, 1.5)
            target = hold(command, 3.0)
            hold(neutral, 1.5)
            joints = np.clip(kinematics.ik_batch(target[None, :]).joints[0],
                             kinematics.joint_min, kinematics.joint_max)
            reached = hold(joints, 3.0)
            errors.append(np.abs(to_display((reached - target)[None, :])[0]))
    return np.array(errors) * MM_DEG


def sweep_pose(kinematics: RigidKinematics) -> Pose:
    """The paper's sweep centre: 20 % of the z range above home."""
    return plan_sweep("roll", kinematics.home).centre


def sweep_bode(config, sim_config: SimConfig, kinematics: RigidKinematics, axis: str,
               amplitude_pct: float, folder: Path) -> BodeResult:
    """``stewart sweep AXIS --amplitude-pct P --seconds 20`` on the twin (the paper's 30
    frequencies), recorded, and ``stewart bode`` on its recording: the camera's view (the plate
    pose of every 90 Hz frame, so all 30 frequencies)."""
    plan = plan_sweep(axis, kinematics.home, amplitude_pct=amplitude_pct, seconds=SWEEP_S)
    path = folder / f"{axis}_{amplitude_pct:g}pct.rrd"
    with SimPlatform(config, sim_config, seed=0) as sim, \
            Recorder(path, RECORDING_KIND, {"sweep": plan.summary()}) as recorder:
        run_sweep(sim, kinematics, plan, recorder=recorder)
    (sweep,) = read_sweeps(path)
    return bode(sweep)


def normalised_bandwidth(result: BodeResult) -> float | None:
    """The -3 dB bandwidth of the magnitude normalised to the lowest frequency, as the paper
    plots it (the soft plate tilts a little less than the rigid IK commands: static gain below
    0 dB)."""
    return bandwidth(result.freq_hz, result.magnitude_db - result.magnitude_db[0])


def modes(config, sim: SimConfig, kinematics: RigidKinematics) -> np.ndarray:
    joints = kinematics.ik(sweep_pose(kinematics)).joints
    return PlateDynamics(Plant(config, sim, seed=0), joints, sim.plate.physics_dt_s).frequencies_hz


def sag_2kg(plant: Plant, kinematics: RigidKinematics) -> float:
    joints = kinematics.ik(kinematics.home).joints[None, :]
    plant.payload_kg = 0.0
    unloaded = equilibrium(joints, plant).poses[0, 2]
    plant.payload_kg = 2.0
    loaded = equilibrium(joints, plant).poses[0, 2]
    plant.payload_kg = 0.0
    return (unloaded - loaded) * 1e3


def ball_loop(config, sim_config: SimConfig, kinematics: RigidKinematics, seconds: float = 30.0
              ) -> tuple[float, float, float]:
    """PID ball balancing at 100 Hz on the fast camera model, with a push at 5 s.
    Returns (realtime factor of the twin's share: observe, command, advance; realtime factor
    of the whole loop including the controller and its rigid IK; final ball distance, m)."""
    with SimPlatform(config, sim_config, seed=0) as sim:
        sim.enable_torque()
        sim.place_object("ball", (0.04, -0.03))
        z = kinematics.home.z
        velocity = np.zeros(2)
        integral = np.zeros(2)
        twin_wall = 0.0
        start = time.perf_counter()
        for tick in range(round(seconds * 100)):
            t0 = time.perf_counter()
            obs = sim.observe()
            t1 = time.perf_counter()
            roll = pitch = 0.0
            if obs.ball is not None:
                if obs.ball_velocity is not None:
                    velocity += 0.3 * (obs.ball_velocity - velocity)  # the paper filters too
                integral += 0.01 * obs.ball  # the twin's plate is not level: scatter
                wanted = -1.2 * obs.ball - 1.2 * velocity - 0.4 * integral  # m/s^2, to centre
                pitch = float(np.clip(wanted[0] / 7.0, -0.12, 0.12))
                roll = float(np.clip(-wanted[1] / 7.0, -0.12, 0.12))
            joints = kinematics.ik(Pose(z=z, roll=roll, pitch=pitch)).joints
            t2 = time.perf_counter()
            sim.command_joints(joints)
            if tick == 500:
                sim.apply_impulse((0.004, 0.003))
            sim.clock.sleep_until((tick + 1) / 100)
            twin_wall += (t1 - t0) + (time.perf_counter() - t2)
        wall = time.perf_counter() - start
        return seconds / twin_wall, seconds / wall, float(np.linalg.norm(sim.object_state.position))


def teleoperation_joints(kinematics: RigidKinematics, seconds: float = TELEOP_S
                         ) -> np.ndarray:
    """(n, 6) rad per 100 Hz tick: an operator's moves across the workspace, each a minimum-jerk
    ramp of 0.5-1.5 s between random poses around home, through the rigid IK."""
    rng = np.random.default_rng(7)
    home = kinematics.home.as_array()
    ticks: list[np.ndarray] = []
    current = home
    while len(ticks) < seconds * 100:
        target = home + rng.uniform(-1.0, 1.0, 6) * TELEOP_SPAN
        s = np.linspace(0.0, 1.0, int(rng.uniform(0.5, 1.5) * 100) + 1)[1:, None]
        ticks += list(current + (10 * s**3 - 15 * s**4 + 6 * s**5) * (target - current))
        current = target
    solution = kinematics.ik_batch(np.array(ticks[: round(seconds * 100)]))
    return np.clip(solution.joints, kinematics.joint_min, kinematics.joint_max)


def realtime_large(config, sim_config: SimConfig, joints: np.ndarray) -> float:
    """Sim s per wall s of the teleoperation sequence through the Platform API."""
    with SimPlatform(config, sim_config, seed=0) as sim:
        sim.enable_torque()
        start = time.perf_counter()
        for tick, command in enumerate(joints):
            sim.command_joints(command)
            sim.clock.sleep_until((tick + 1) / 100)
        return len(joints) / 100 / (time.perf_counter() - start)


def raster_api(config, sim_config: SimConfig) -> float:
    """Wall s for the paper's raster through the API: each combination commanded, held 3 s,
    observed (a buckle is reported and the raster goes on)."""
    with SimPlatform(config, sim_config, seed=0) as sim:
        sim.enable_torque()
        start = time.perf_counter()
        for joints in raster_joints(config):
            sim.command_joints(joints)
            try:
                sim.clock.sleep_until(sim.clock.now() + HOLD_S)
            except PlatformFault:
                pass
            sim.observe()
        return time.perf_counter() - start


def _hz(value: float | None) -> str:
    return "not reached" if value is None else f"{value:.1f} Hz"


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 2)


def main() -> None:
    config = load_platform_config(CALIBRATION)
    sim = load_sim_config(CALIBRATION / "sim.toml")
    kinematics = RigidKinematics(config)
    plant = Plant(config, sim, seed=0)

    bounds, raster_s, usable = raster(plant)
    print(f"raster: 4096 equilibria in {raster_s:.2f} s")
    print(f"{'axis':6} {'twin min':>9} {'twin max':>9} {'paper min':>10} {'paper max':>10}"
          "  within 25%")
    hits = {}
    for axis in AXES:
        (tmin, tmax), (pmin, pmax) = bounds[axis], PAPER_BOUNDS[axis]
        ok = abs(tmin - pmin) <= 0.25 * abs(pmin) and abs(tmax - pmax) <= 0.25 * abs(pmax)
        hits[axis] = ok
        verdict = "yes" if ok else "NO"
        print(f"{axis:6} {tmin:9.3f} {tmax:9.3f} {pmin:10.3f} {pmax:10.3f}  {verdict}")
    print("usable raster combinations (equilibrium found, stable, no strut buckled): "
          + ", ".join(f"{p:g} kg payload {f:.1%}" for p, f in usable.items())
          + " (paper: full control space at 2 kg, half at 3.5 kg)")

    static = rigid_ik_error_static(plant, kinematics).mean(axis=0)
    per_axis = rigid_ik_error_dynamic(config, sim, kinematics).mean(axis=0)
    print("rigid-IK error, mean |reached - target| per axis over 100 reached poses "
          "(paper's protocol on the running twin; static equilibria in brackets):")
    for axis, twin, still, paper in zip(AXES, per_axis, static, PAPER_IK_ERROR, strict=True):
        unit = "mm" if axis in ("x", "y", "z") else "deg"
        print(f"  {axis:6} twin {twin:6.2f} {unit:3} ({still:5.2f})  paper {paper:5.2f} {unit}")
    ik_mm, ik_deg = float(per_axis[:3].mean()), float(per_axis[3:].mean())
    print(f"  mean   twin {ik_mm:.1f} mm / {ik_deg:.2f} deg ({static[:3].mean():.1f} mm / "
          f"{static[3:].mean():.2f} deg)   paper 14.8 mm / 3.00 deg")

    home_mm, home_deg = home_error(config, sim, kinematics)
    print(f"rigid model's home error (its home joints held {HOLD_S:g} s, camera): "
          f"{home_mm:.2f} mm / {home_deg:.2f} deg (issue 12: <= 2 mm / 0.3 deg)")

    natural = modes(config, sim, kinematics)
    print("plate modes at the sweep pose (Hz): " + ", ".join(f"{f:.1f}" for f in natural)
          + "   (paper Bode peaks: 4, 6, 9, 20 Hz)")
    with tempfile.TemporaryDirectory() as folder:
        sweeps = {(axis, pct): sweep_bode(config, sim, kinematics, axis, pct, Path(folder))
                  for axis, pct in (("roll", SMALL_PCT), ("pitch", SMALL_PCT),
                                    ("yaw", PAPER_PCT), ("roll", PAPER_PCT))}
    peaked = (("roll", SMALL_PCT), ("pitch", SMALL_PCT), ("yaw", PAPER_PCT))
    resonances = sorted({round(f, 2) for key in peaked for f in sweeps[key].resonances_hz})
    for (axis, pct), result in sweeps.items():
        shown = ""
        if (axis, pct) in peaked:
            shown = "; peaks " + (", ".join(f"{f:.2f} Hz" for f in result.resonances_hz)
                                  or "none")
        print(f"{axis} sweep at {pct:g} % of its range: bandwidth "
              f"{_hz(normalised_bandwidth(result))} (normalised to {result.freq_hz[0]:g} Hz; "
              f"static gain {result.magnitude_db[0]:+.1f} dB){shown}")
    roll_bw = normalised_bandwidth(sweeps["roll", SMALL_PCT])
    roll_10 = normalised_bandwidth(sweeps["roll", PAPER_PCT])
    pitch_bw = normalised_bandwidth(sweeps["pitch", SMALL_PCT])
    print(f"resonant peaks (>= 1 dB above the trend beside them): {resonances} Hz "
          f"(paper: {', '.join(f'{f:g}' for f in PAPER_RESONANCES_HZ)} Hz)")
    print(f"roll bandwidth {_hz(roll_bw)} at {SMALL_PCT:g} %, {_hz(roll_10)} at the paper's 10 % "
          f"(paper {PAPER_ROLL_BANDWIDTH_HZ:g} Hz at 10 %: at that amplitude 16 Hz needs about "
          "1500 deg/s at the joint, more than an XM430 turns (276 deg/s), so the twin's servo "
          f"speed limit sets it); pitch {_hz(pitch_bw)} at {SMALL_PCT:g} % (paper: pitch slower "
          "than roll)")

    sag = sag_2kg(plant, kinematics)
    print(f"sag at home with the 2 kg working payload: {sag:.2f} mm")
    top_speed, loss = speed_loss(config, sim, kinematics)
    print(f"top speed along z: {top_speed:.3f} m/s unloaded, {loss:.1f} % slower with 2 kg "
          "(paper: 0.1 m/s, 10 % slower; issue 12: 5-15 %)")
    phase_before = machine_loop_s()
    # Best of three: the figure is the twin's speed, not other load on a shared machine.
    runs = [ball_loop(config, sim, kinematics) for _ in range(3)]
    realtime, whole, final = max(r[0] for r in runs), max(r[1] for r in runs), runs[0][2]
    print(f"ball loop at 100 Hz (plate dynamics, servos, ball, fast camera): twin {realtime:.0f}x "
          f"real time, {whole:.0f}x with the controller's rigid IK; ball {final * 1e3:.1f} mm "
          "from centre after 30 s")

    teleop = teleoperation_joints(kinematics)
    large = max(realtime_large(config, sim, teleop) for _ in range(3))
    print(f"teleoperation, large 6-DoF moves at 100 Hz through the API: twin {large:.0f}x real "
          "time (issue 12: >= 100x)")
    raster_wall = raster_api(config, sim)
    print(f"raster through the API, 4096 combinations held {HOLD_S:g} s: {raster_wall:.0f} s wall "
          "(issue 12: <= 60 s)")
    phase = (round(phase_before, 2), round(machine_loop_s(), 2))
    print(f"the machine's phase before and after the speed figures: a loop of 2e7 additions "
          f"took {phase[0]:.2f} / {phase[1]:.2f} s (benchmarks/targets.py)")

    print(json.dumps({
        "workspace_bounds": bounds,
        "raster_s": round(raster_s, 3),
        "rigid_ik_error_mm": round(ik_mm, 2),
        "rigid_ik_error_deg": round(ik_deg, 2),
        "home_error_mm": round(home_mm, 3),
        "home_error_deg": round(home_deg, 3),
        "resonances_hz": resonances,
        "roll_bandwidth_hz": _rounded(roll_bw),
        "roll_bandwidth_10pct_hz": _rounded(roll_10),
        "pitch_bandwidth_hz": _rounded(pitch_bw),
        "sag_mm_2kg": round(sag, 3),
        "top_speed_m_s": round(top_speed, 4),
        "speed_loss_2kg_pct": round(loss, 2),
        "realtime_factor": round(realtime, 1),
        "usable_fraction": {f"{p:g}kg": round(f, 4) for p, f in usable.items() if p > 0.0},
        "realtime_factor_large": round(large, 1),
        "raster_api_s": round(raster_wall, 1),
        "machine_loop_s": phase,
    }))


if __name__ == "__main__":
    main()
