"""The twin's fast integration paths against the plain scheme they stand for: the stacked chunk
maps against step-by-step recursion, the zero-order hold against SciPy's expm, the servo bank's
torque-clipped chunks against explicit 1 ms steps, and the coupled servo-plate chunk (fused or
separate) against the two systems run one after the other, on large moves that bind the motor
curve."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from test_twin_support import platform_config

from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.sim.coupled import ServoPlate
from stewart_cli.sim.linear import DiscreteSystem, zero_order_hold
from stewart_cli.sim.params import SimConfig
from stewart_cli.sim.plant import Plant, PlateDynamics
from stewart_cli.sim.servo import ServoBank

STEPS = 20


def random_system(rng: np.random.Generator, states: int, n_var: int, n_const: int,
                  outputs: int, finals: int) -> DiscreteSystem:
    a = rng.normal(size=(states, states))
    a *= 0.95 / np.abs(np.linalg.eigvals(a)).max()  # stable, so powers stay of order one
    b = rng.normal(size=(states, n_var + n_const))
    maps = (rng.normal(size=(outputs, states)), rng.normal(size=(outputs, states)),
            rng.normal(size=(outputs, n_var + n_const)))
    final = (rng.normal(size=(finals, states)), rng.normal(size=(finals, n_const)))
    return DiscreteSystem(a, b, STEPS, maps, n_const=n_const, final=final)


def step_by_step(system: DiscreteSystem, initial: np.ndarray, const: np.ndarray,
                 varying: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The recursion the stacked map stands for, one step at a time: outputs per step and
    the final outputs."""
    nv = system.n_var
    b_var, b_const = system.b[:, :nv], system.b[:, nv:]
    d_var, d_const = system.d[:, :nv], system.d[:, nv:]
    state, out = initial, []
    for u in varying:
        following = system.a @ state + b_var @ u + b_const @ const
        out.append(system.c_after @ following + system.c_before @ state + d_var @ u
                   + d_const @ const)
        state = following
    f_state, f_const = system.final
    return np.array(out), f_state @ state + f_const @ const


@pytest.mark.parametrize("trailing", [(), (3,)])
def test_the_stacked_map_of_every_chunk_length_equals_the_step_by_step_recursion(trailing):
    rng = np.random.default_rng(4)
    system = random_system(rng, states=7, n_var=2, n_const=3, outputs=5, finals=4)
    for n in range(1, STEPS + 1):
        initial = rng.normal(size=(7, *trailing))
        const = rng.normal(size=(3, *trailing))
        varying = rng.normal(size=(n, 2, *trailing))
        expected, expected_final = step_by_step(system, initial, const, varying)
        vector = np.concatenate([initial, const, varying.reshape(n * 2, *trailing)])
        out, final = system.apply(vector, n)
        assert np.allclose(out, expected, rtol=1e-10, atol=1e-10), n
        assert np.allclose(final, expected_final, rtol=1e-10, atol=1e-10), n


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
    """Six servos slewing 1-2.5 rad, goals switched inside chunks: the chunked bank (stacked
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


def test_large_moves_through_the_coupled_chunk_equal_the_two_systems_one_after_the_other():
    """Large steps (the clipped, separate path) and small held ones (the fused map) in turn."""
    config, sim = platform_config(), SimConfig()

    def build() -> tuple[ServoBank, PlateDynamics]:
        servos = torque_on_bank(config, sim)
        return servos, PlateDynamics(Plant(config, sim, seed=0), servos.angles, 1e-3)

    coupled_servos, coupled_plate = build()
    servos, plate = build()
    coupled = ServoPlate(coupled_servos, coupled_plate)
    home = servos.angles.copy()
    fused = separate = 0
    for tick in range(240):
        large = (tick // 60) % 2 == 0
        size = 1.2 if large else 0.01
        switch = None
        if large or tick % 10 == 0:  # a small goal is held for ten ticks
            goal = servos.quantise(home + size * math.sin(tick / 9.0) * np.array([1, -1] * 3))
            switch = (3, goal)
        held = switch is None and coupled_servos.holding()
        joints, trajectory = coupled.advance(10, switch)
        expected = servos.advance(10, plate.servo_torque, switch)
        alone = plate.advance(expected, servos.goal)
        fused += held and coupled._fused is not None and not coupled._clipped
        separate += coupled._clipped
        assert np.allclose(joints, expected, atol=1e-9)
        assert np.allclose(trajectory.poses, alone.poses, atol=1e-9)
        assert np.allclose(trajectory.rates, alone.rates, atol=1e-7)
    assert fused > 10 and separate > 10  # both paths ran
    assert np.allclose(coupled_plate.hysteresis, plate.hysteresis, atol=1e-10)
