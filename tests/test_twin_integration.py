"""The twin's compiled chunks against the plain scheme they stand for: the plate's chunk against
its maps stepped in numpy, the zero-order hold against SciPy's expm, and the servo bank's
torque-clipped chunks against explicit 1 ms steps written out on Python floats, on large moves
that bind the motor curve."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm
from test_twin_support import platform_config

from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.sim import plant
from stewart_cli.sim.linear import zero_order_hold
from stewart_cli.sim.params import SimConfig
from stewart_cli.sim.plant import Plant, PlateDynamics
from stewart_cli.sim.servo import ServoBank

STEPS = 20


def test_the_compiled_plate_chunk_steps_the_linearisation_written_out_in_numpy():
    """The plate's chunk (compiled) against its linearised maps stepped one product at a time:
    z' = a z + b_joint q + b_held h, acceleration = acc_state z' + acc_joint q + acc_held h,
    and the final map on the end pose, the last joints and the held inputs."""
    config, sim = platform_config(), SimConfig()
    plate = PlateDynamics(Plant(config, sim, seed=0), config.home_joints(), 1e-3)
    rng = np.random.default_rng(4)
    for n in (1, 7, STEPS):
        plate.pose = plate.pose + rng.normal(scale=1e-4, size=6)
        plate.rate = rng.normal(scale=1e-2, size=6)
        joints = config.home_joints() + np.cumsum(rng.normal(scale=1e-3, size=(n, 6)), axis=0)
        m, held = plate.absolute, np.concatenate([plate.hysteresis, plate.strain, [1.0]])
        state, rows = np.concatenate([plate.pose, plate.rate]), []
        for q in joints:
            state = m.a @ state + m.b_joint @ q + m.b_held @ held
            rows.append(np.concatenate([state, m.acc_state @ state + m.acc_joint @ q
                                        + m.acc_held @ held]))
        final = plate.final_map @ np.concatenate([state[:6], joints[-1], held])
        motion, compiled_final = np.empty((n, 18)), np.empty(len(final))
        plant._run_plate(m.a, m.b_joint, m.b_held, m.acc_state, m.acc_joint, m.acc_held,
                         plate.final_map, plate.pose, plate.rate, plate.hysteresis,
                         plate.strain, joints, motion, compiled_final)
        assert np.allclose(motion, rows, rtol=1e-10, atol=1e-10), n
        assert np.allclose(compiled_final, final, rtol=1e-10, atol=1e-10), n


def plate_continuous(plant: Plant, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The continuous (a, b) the plate's linearisation discretises: pose rates, and the
    acceleration rows it keeps as ``acceleration_map``."""
    acceleration_state, acceleration_input = PlateDynamics(plant, joints, 1e-3).acceleration_map
    a = np.vstack([np.hstack([np.zeros((6, 6)), np.eye(6)]), acceleration_state])
    return a, np.vstack([np.zeros((6, 18)), acceleration_input])


@pytest.mark.parametrize("which", ["plate", "random"])
def test_the_zero_order_hold_matches_the_exponential_of_the_augmented_matrix(which):
    if which == "plate":
        config = platform_config()
        a, b = plate_continuous(Plant(config, SimConfig()), config.home_joints())
    else:
        rng = np.random.default_rng(9)
        a, b = rng.normal(scale=300.0, size=(5, 5)), rng.normal(scale=50.0, size=(5, 3))
    ns = len(a)
    augmented = np.zeros((ns + b.shape[1], ns + b.shape[1]))
    augmented[:ns, :ns], augmented[:ns, ns:] = a, b
    exact = expm(augmented * 1e-3)
    phi, gamma = zero_order_hold(a, b, 1e-3)
    assert np.abs(phi - exact[:ns, :ns]).max() <= 1e-12 * np.abs(exact[:ns, :ns]).max()
    assert np.abs(gamma - exact[:ns, ns:]).max() <= 1e-12 * np.abs(exact[:ns, ns:]).max()


def explicit_reference(servos: ServoBank, goals: list[tuple[int, int, np.ndarray]],
                       load: np.ndarray, chunks: int) -> np.ndarray:
    """The servo scheme written out step by step: the profile reference toward the goal
    register, each chunk's exact (zero-order-hold) run per servo, and for each servo whose run
    exceeds the motor curve somewhere in the chunk, explicit 1 ms steps with its torque
    clipped to the curve instead. (step, goal) pairs switch the register at that step."""
    p = servos.params
    (a11, a12), (a21, a22) = servos.discrete[0]
    (b11, b12), (b21, b22) = servos.discrete[1]
    angle, velocity = servos.angles.tolist(), servos.velocities.tolist()
    reference, goal = servos.reference.tolist(), servos.goal.tolist()
    reach = servos.max_speed * servos.dt
    switches = {step: register.tolist() for _, step, register in goals}
    out = []
    step = 0
    for _ in range(chunks):
        n = STEPS
        held = []
        for k in range(n):
            if step + k in switches:
                goal = switches[step + k]
            held.append(list(reference))
            reference = [r + min(max(g - r, -reach), reach) for r, g in zip(reference, goal,
                                                                           strict=True)]
        rows = [[0.0] * 6 for _ in range(n)]
        for i in range(6):
            theta, omega, bound = angle[i], velocity[i], False
            linear = []
            for k in range(n):
                effort = servos.kp * (held[k][i] - theta) - servos.kd * omega
                fade = min(max(1.0 - abs(omega) / p.no_load_speed_rad_s, 0.0), 1.0)
                limit = p.stall_torque_nm * (fade if effort * omega > 0.0 else 1.0)
                bound = bound or abs(effort) > limit
                theta, omega = (a11 * theta + a12 * omega + b11 * held[k][i] + b12 * load[i],
                                a21 * theta + a22 * omega + b21 * held[k][i] + b22 * load[i])
                linear.append((theta, omega))
            if bound:
                theta, omega = angle[i], velocity[i]
                linear = []
                for k in range(n):
                    effort = servos.kp * (held[k][i] - theta) - servos.kd * omega
                    fade = min(max(1.0 - abs(omega) / p.no_load_speed_rad_s, 0.0), 1.0)
                    limit = p.stall_torque_nm * (fade if effort * omega > 0.0 else 1.0)
                    effort = min(max(effort, -limit), limit)
                    omega = omega + (effort - load[i]) / p.output_inertia_kg_m2 * servos.dt
                    theta = theta + omega * servos.dt
                    linear.append((theta, omega))
            for k, (theta, _) in enumerate(linear):
                rows[k][i] = theta
            angle[i], velocity[i] = linear[-1]
        out += rows
        step += n
    return np.array(out)


def torque_on_bank(config, sim: SimConfig) -> ServoBank:
    home = RigidKinematics(config).ik(RigidKinematics(config).home).joints
    servos = ServoBank(sim.servo, home, config.max_speed, sim.plate.physics_dt_s)
    for index in range(6):
        servos.set_torque(index, True)
    return servos


def test_a_large_torque_limited_move_follows_the_explicit_clipped_steps():
    """Six servos slewing 1-2.5 rad, goals switched inside chunks: the chunked bank (compiled
    linear run, motor-curve test, clipped steps for the servos that bind) agrees with the
    scheme written out step by step to 1e-9 rad (the two sum the same terms in another order;
    the motion is continuous across the clip, so rounding does not grow)."""
    config, sim = platform_config(), SimConfig()
    servos = torque_on_bank(config, sim)
    start = servos.angles.copy()
    far = start + np.array([2.5, -2.0, 1.5, -1.0, 2.2, -2.4])
    back = start + np.array([-0.5, 0.8, -1.2, 1.5, 0.3, 0.1])
    goals = [(0, 3, servos.quantise(far)), (12, 7, servos.quantise(back))]
    load = np.array([0.3, -0.2, 0.1, 0.4, -0.3, 0.0])
    expected = explicit_reference(servos, [(c, c * STEPS + k, g) for c, k, g in goals], load, 40)
    rows, clipped = [], 0
    for chunk in range(40):
        switch = next(((k, g) for c, k, g in goals if c == chunk), None)
        rows.append(servos.advance(STEPS, load, switch))
        clipped += servos.clipped
    assert clipped >= 20  # the motor curve bound for most of the move
    assert np.abs(np.vstack(rows) - expected).max() < 1e-9
