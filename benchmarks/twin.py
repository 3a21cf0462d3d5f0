"""Digital-twin figures beside the paper's (Ketchum et al., Force and Speed in a Soft Stewart
Platform). Every number is measured on the twin as it ships (calibration/sim.toml, seed 0).

    .venv/bin/python benchmarks/twin.py

The last line is JSON: workspace_bounds (m and deg, [min, max] over the 4096-pose raster),
raster_s, home_error_mm / _deg (the rigid model's home joints held 3 s on the running twin:
the largest position and rotation component of the camera's pose against the model's home),
rigid_ik_error_mm / _deg (mean per-axis |error| of commanding 100 reached poses through
the rigid IK, the paper's protocol run on the twin), roll_bandwidth_hz (the frequency above
which the commanded-roll gain stays below -3 dB, from a short sweep on the twin), sag_mm_2kg,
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
import time
from pathlib import Path

import numpy as np

from stewart_cli.config import load_platform_config
from stewart_cli.datasets.sampling import raster_joints
from stewart_cli.errors import PlatformFault
from stewart_cli.experiments.load import TwinPayload, run_load_test
from stewart_cli.experiments.raster import HOLD_S
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.sim.params import SimConfig, load_sim_config
from stewart_cli.sim.plant import Plant, PlateDynamics, equilibrium
from stewart_cli.sim.platform import SimPlatform

CALIBRATION = Path(__file__).resolve().parents[1] / "calibration"
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
PAPER_BOUNDS = {"x": (-0.06, 0.06), "y": (-0.056, 0.061), "z": (0.237, 0.316),
                "roll": (-15.5, 18.6), "pitch": (-18.2, 16.0), "yaw": (-14.8, 14.4)}
PAPER_IK_ERROR = (13.0, 15.0, 17.0, 3.58, 2.86, 2.55)  # mm, mm, mm, deg, deg, deg
PAPER_ROLL_BANDWIDTH_HZ = 16.0
# Teleoperation: minimum-jerk moves between random poses this far from home (m, m, m, rad x3).
TELEOP_SPAN = np.array([0.03, 0.03, 0.025, math.radians(8.0), math.radians(8.0),
                        math.radians(8.0)])
TELEOP_S = 60.0
SWEEP_HZ = (0.5, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 24.0, 28.0)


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
    return np.abs(to_display(reached) - to_display(targets)) * np.array([1e3] * 3 + [1] * 3)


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
    error = np.abs(to_display((seen - kinematics.home.as_array())[None, :])[0])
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
    return np.array(errors) * np.array([1e3] * 3 + [1] * 3)


def sweep_pose(kinematics: RigidKinematics) -> Pose:
    """The paper's sweep: 20 % of the z range above home."""
    z_range = PAPER_BOUNDS["z"][1] - PAPER_BOUNDS["z"][0]
    return Pose(z=kinematics.home.z + 0.2 * z_range)


def roll_sweep(config, sim_config: SimConfig, kinematics: RigidKinematics
               ) -> tuple[list[float], float]:
    """Commanded roll sinusoids at 100 Hz through the rigid IK; gain of the true roll,
    normalised to the slowest frequency. Small amplitude so the servo speed limit stays out."""
    amplitude = math.radians(0.25)
    centre = sweep_pose(kinematics)
    gains = []
    for frequency in SWEEP_HZ:
        with SimPlatform(config, sim_config, seed=0) as sim:
            sim.enable_torque()
            base = kinematics.ik(centre).joints
            sim.command_joints(base)
            sim.clock.sleep_until(2.0)
            rest = sim.true_pose.roll
            cycles = max(3, round(frequency * 1.5))
            duration = cycles / frequency
            t0 = 2.0
            times, rolls = [], []
            tick = 0
            while sim.clock.now() < t0 + 1.0 + duration:
                t = t0 + tick * 0.01
                command = Pose(z=centre.z, roll=amplitude * math.sin(2 * math.pi * frequency
                                                                      * (t - t0)))
                sim.command_joints(kinematics.ik(command).joints)
                for sub in range(10):  # sample the true roll at 1 kHz
                    sim.clock.sleep_until(t + (sub + 1) * 0.001)
                    if sim.clock.now() >= t0 + 1.0:
                        times.append(sim.clock.now())
                        rolls.append(sim.true_pose.roll - rest)
                tick += 1
            phase = 2 * math.pi * frequency * np.array(times)
            design = np.c_[np.sin(phase), np.cos(phase), np.ones_like(phase)]
            coef = np.linalg.lstsq(design, np.array(rolls), rcond=None)[0]
            gains.append(math.hypot(coef[0], coef[1]) / amplitude)
    gains_db = 20 * np.log10(np.array(gains) / gains[0])
    return [round(float(g), 2) for g in gains_db], crossing(np.array(SWEEP_HZ), gains_db)


def crossing(frequencies: np.ndarray, gains_db: np.ndarray) -> float:
    """First frequency where the gain falls below -3 dB and stays below (log interpolation)."""
    above = np.flatnonzero(gains_db >= -3.0)
    last = above.max()
    if last == len(gains_db) - 1:
        return float(frequencies[-1])
    f0, f1 = np.log(frequencies[last]), np.log(frequencies[last + 1])
    g0, g1 = gains_db[last], gains_db[last + 1]
    return float(np.exp(f0 + (f1 - f0) * (-3.0 - g0) / (g1 - g0)))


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
    gains_db, bandwidth = roll_sweep(config, sim, kinematics)
    print("roll sweep gain (dB): " + ", ".join(f"{f:g} Hz {g:+.1f}" for f, g in
                                              zip(SWEEP_HZ, gains_db, strict=True)))
    print(f"roll bandwidth (-3 dB): twin {bandwidth:.1f} Hz, paper {PAPER_ROLL_BANDWIDTH_HZ} Hz")

    sag = sag_2kg(plant, kinematics)
    print(f"sag at home with the 2 kg working payload: {sag:.2f} mm")
    top_speed, loss = speed_loss(config, sim, kinematics)
    print(f"top speed along z: {top_speed:.3f} m/s unloaded, {loss:.1f} % slower with 2 kg "
          "(paper: 0.1 m/s, 10 % slower; issue 12: 5-15 %)")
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

    print(json.dumps({
        "workspace_bounds": bounds,
        "raster_s": round(raster_s, 3),
        "rigid_ik_error_mm": round(ik_mm, 2),
        "rigid_ik_error_deg": round(ik_deg, 2),
        "roll_bandwidth_hz": round(bandwidth, 2),
        "home_error_mm": round(home_mm, 3),
        "home_error_deg": round(home_deg, 3),
        "sag_mm_2kg": round(sag, 3),
        "top_speed_m_s": round(top_speed, 4),
        "speed_loss_2kg_pct": round(loss, 2),
        "realtime_factor": round(realtime, 1),
        "usable_fraction": {f"{p:g}kg": round(f, 4) for p, f in usable.items() if p > 0.0},
        "realtime_factor_large": round(large, 1),
        "raster_api_s": round(raster_wall, 1),
    }))


if __name__ == "__main__":
    main()
