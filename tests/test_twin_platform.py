"""SimPlatform as the digital twin: the Platform contract, servos, camera, faults, determinism."""

from __future__ import annotations

import math
import shutil
import threading

import numpy as np
import pytest
from test_twin_support import CALIBRATION, platform_config, symmetric_sim_config

from stewart_cli.errors import EStopError, LimitError, PlatformFault
from stewart_cli.geometry import Pose
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.platform.types import Observation
from stewart_cli.session import SessionOptions, open_platform
from stewart_cli.sim.clock import SimClock
from stewart_cli.sim.fast_observation import FastObservation
from stewart_cli.sim.observation import Truth
from stewart_cli.sim.params import SIM_FILE, CameraParams, ServoParams, SimConfig
from stewart_cli.sim.platform import SimPlatform
from stewart_cli.sim.servo import ServoBank

TICK = 2.0 * math.pi / 4096


@pytest.fixture
def sim() -> SimPlatform:
    with SimPlatform(platform_config(), seed=1) as platform:
        platform.enable_torque()
        yield platform


def run_trace(seed: int) -> tuple[np.ndarray, list[Observation], np.ndarray]:
    """A short disturbance run: tilt, ball, impulse; everything the run observed."""
    config = platform_config()
    kinematics = RigidKinematics(config)
    observations, joints = [], []
    with SimPlatform(config, seed=seed) as platform:
        platform.enable_torque()
        platform.place_object("ball", (0.02, -0.01))
        for k in range(60):
            roll = math.radians(2.0) * math.sin(2 * math.pi * 1.5 * k / 100)
            platform.command_joints(kinematics.ik(Pose(z=kinematics.home.z, roll=roll)).joints)
            if k == 30:
                platform.apply_impulse((0.002, 0.0))
            platform.clock.sleep_until((k + 1) / 100)
            observations.append(platform.observe())
            joints.append(platform.read_joints().angles)
        return platform.true_pose.as_array(), observations, np.array(joints)


def test_limits_are_refused_by_the_base_class_and_nothing_moves(sim: SimPlatform):
    sim.clock.sleep_until(3.0)  # settle on the servos' holding torque
    before = sim.true_pose
    with pytest.raises(LimitError, match="joint 3 command"):
        sim.command_joints(np.array([1.0, 1.0, math.radians(290), 1.0, 1.0, 1.0]))
    sim.clock.sleep_until(4.0)
    assert sim.true_pose.as_array() == pytest.approx(before.as_array(), abs=1e-6)


def test_estop_latches_halts_and_refuses_until_reset(sim: SimPlatform):
    goal = np.full(6, math.radians(200))
    sim.command_joints(goal)
    sim.clock.sleep_until(0.1)
    sim.emergency_stop("test")  # at ~158 deg on the way from 135 to 200 deg
    sim.clock.sleep_until(1.0)
    stopped = sim.read_joints().angles
    sim.clock.sleep_until(1.5)
    assert np.array_equal(sim.read_joints().angles, stopped)
    assert np.all(stopped < math.radians(165))
    with pytest.raises(EStopError):
        sim.command_joints(goal)
    with pytest.raises(EStopError):
        sim.set_servo_torque(0, True)
    sim.reset_emergency_stop()
    sim.command_joints(goal)
    sim.clock.sleep_until(2.0)
    assert np.allclose(sim.read_joints().angles, goal, atol=math.radians(1.0))


def test_an_estop_from_another_thread_lands_between_physics_chunks(sim: SimPlatform):
    """The e-stop is safe from any thread: a halt that arrives while a chunk integrates waits
    for it, so the goal that chunk was taking up cannot take effect after the stop."""
    sim.enable_torque()
    sim.command_joints(np.full(6, math.radians(200)))
    servos = sim._servos
    advance = servos.advance
    stopper = threading.Thread(target=sim.emergency_stop, args=("other thread",))

    def advance_while_stopping(steps: int, load, switch):  # noqa: ANN001, ANN202 - the hook
        if switch is not None and not stopper.is_alive() and sim.estop_reason is None:
            stopper.start()  # the e-stop arrives while this chunk takes up the goal
            stopper.join(timeout=0.5)  # returns early only if the halt did not wait
        return advance(steps, load, switch)

    servos.advance = advance_while_stopping
    sim.clock.sleep_until(0.2)
    stopper.join()
    servos.advance = advance
    sim.clock.sleep_until(1.5)
    assert sim.estop_reason == "other thread"
    # stopped within a few ms of starting toward 200 deg from home (about 135 deg)
    assert np.all(sim.read_joints().angles < math.radians(150))


def test_same_seed_reproduces_a_run_bit_for_bit_and_another_seed_does_not():
    pose_a, obs_a, joints_a = run_trace(5)
    pose_b, obs_b, joints_b = run_trace(5)
    pose_c, obs_c, _ = run_trace(6)
    assert np.array_equal(pose_a, pose_b) and np.array_equal(joints_a, joints_b)
    assert all(a.stamp == b.stamp and np.array_equal(a.ball, b.ball)
               and a.plate_pose == b.plate_pose for a, b in zip(obs_a, obs_b, strict=True))
    assert not np.array_equal(pose_a, pose_c)
    assert not np.array_equal(obs_a[-1].ball, obs_c[-1].ball)


def test_servo_state_is_sampled_at_30_hz_quantised_and_late(sim: SimPlatform):
    sim.command_joints(np.full(6, math.radians(150)))
    stamps = set()
    for k in range(1, 101):
        sim.clock.sleep_until(k * 0.005)
        state = sim.read_joints()
        assert state.stamp <= sim.clock.now() - ServoParams().measurement_latency_s + 1e-9
        stamps.add(round(state.stamp * 30))
        ticks = state.angles / TICK
        assert np.allclose(ticks, np.round(ticks))
    assert len(stamps) == 15  # 0.5 s at 30 Hz


def test_goal_takes_effect_after_the_command_latency(sim: SimPlatform):
    sim.clock.sleep_until(3.0)
    start = sim.true_pose.z
    sim.command_joints(np.full(6, math.radians(150)))
    sim.clock.sleep_until(3.0 + ServoParams().command_latency_s - 0.001)
    assert sim.true_pose.z == pytest.approx(start, abs=1e-7)
    sim.clock.sleep_until(3.2)
    assert sim.true_pose.z > start + 1e-3


def test_per_servo_torque_off_leaves_that_servo_where_it_is(sim: SimPlatform):
    before = sim.read_joints().angles.copy()
    sim.set_servo_torque(2, False)
    sim.command_joints(np.full(6, math.radians(160)))
    sim.clock.sleep_until(1.0)
    after = sim.read_joints()
    assert after.angles[2] == pytest.approx(before[2])
    assert after.currents[2] == 0.0
    assert np.allclose(np.delete(after.angles, 2), math.radians(160), atol=math.radians(1))


def test_current_follows_load_and_temperature_rises_with_it_and_falls_at_rest():
    params = ServoParams(thermal_time_constant_s=20.0)  # a fast housing keeps the test short
    bank = ServoBank(params, np.full(6, 2.0), 4.0, 1e-3)
    for i in range(6):
        bank.set_torque(i, True)
    loads = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])
    for _ in range(200):
        bank.advance(20, loads)
    current = bank.currents()
    assert np.all(np.diff(np.abs(current)) > 0)
    assert current[-1] == pytest.approx(2.5 / params.torque_per_amp_nm, rel=0.05)
    for _ in range(1000):
        bank.advance(20, loads)  # 20 s, one time constant
    hot = bank.temperature.copy()
    assert np.all(np.diff(hot) > 0) and hot[-1] > params.ambient_c + 10
    for _ in range(1000):
        bank.advance(20, np.zeros(6))
    ambient = params.ambient_c
    loaded = loads > 0  # the unloaded servo only ever saw its standby current
    assert np.all((bank.temperature - ambient)[loaded] < 0.8 * (hot - ambient)[loaded])


def test_fast_observation_publishes_averaged_ball_at_45_hz_with_latency():
    params = CameraParams()
    model = FastObservation(params, seed=0)
    published = []
    for frame in range(90):
        stamp = frame / params.frame_rate_hz
        model.update(Truth(stamp, Pose(z=0.27), np.array([0.1 * stamp, 0.0]), 0.019, "ball"))
        latest = model.latest()
        if not published or latest.stamp != published[-1].stamp:
            published.append(latest)
        lag_frames = round((stamp - latest.stamp) * params.frame_rate_hz)
        if frame >= params.latency_frames:
            assert params.latency_frames <= lag_frames <= params.latency_frames + 1
    assert 44 <= len(published) <= 46
    # Each publication carries the plate pose of every frame since the one before, itself last:
    # every frame once, in order (before the first arrives, latest() is an empty placeholder).
    seen = [o for o in published if o.plate_pose is not None]
    frames = [round(f.stamp * params.frame_rate_hz) for o in seen for f in o.plate_frames]
    assert np.all(np.diff(frames) == 1) and len(frames) >= 86
    assert all((o.plate_frames[-1].stamp, o.plate_frames[-1].pose) == (o.stamp, o.plate_pose)
               for o in seen)
    last = published[-1]
    # 4-sample average of a ramp lags its newest sample by 1.5 frames.
    expected = 0.1 * (last.stamp - 1.5 / params.frame_rate_hz)
    assert last.ball[0] == pytest.approx(expected, abs=4 * params.ball_noise_m)
    # The velocity is the slope of the line through the same 4 samples, 1/90 s apart: its
    # noise is ball_noise * 90 / sqrt(5) (1.6 mm/s). Every publication after the first sees
    # the ball rolling at 0.1 m/s along x and not at all along y.
    slope_sigma = params.ball_noise_m * params.frame_rate_hz / math.sqrt(5.0)
    for observation in published[2:]:
        assert observation.ball_velocity[0] == pytest.approx(0.1, abs=5 * slope_sigma)
        assert observation.ball_velocity[1] == pytest.approx(0.0, abs=5 * slope_sigma)


@pytest.mark.parametrize("latency_frames", [0, 2, 5])
def test_fast_observation_read_now_and_then_reports_what_it_would_read_every_frame(
        latency_frames):
    """Frames are measured when an observation is asked for and the ones nothing can depend
    on any more are skipped: reads at irregular gaps (a raster hold reads once in 270 frames)
    return, bit for bit, what a model read after every frame returns then, ball gaps, the
    tracker's reach and every frame's plate pose included."""
    params = CameraParams(latency_frames=latency_frames)
    every, sparse = FastObservation(params, seed=3, reach=0.14), FastObservation(
        params, seed=3, reach=0.14)
    rng = np.random.default_rng(0)
    reads = 0
    for frame in range(2000):
        stamp = frame / params.frame_rate_hz
        x = 0.13 + 0.02 * math.sin(stamp)  # in and out of the reach
        ball = None if frame % 300 < 7 else np.array([x, -0.01])  # and off the plate
        truth = Truth(stamp, Pose(x=1e-3 * math.sin(3 * stamp), z=0.27), ball, 0.019, "ball")
        every.update(truth)
        sparse.update(truth)
        expected = every.latest()
        if rng.random() < 0.05 or frame % 270 == 0:
            reads += 1
            got = sparse.latest()
            assert (got.stamp, got.plate_pose, got.plate_frames) == (
                expected.stamp, expected.plate_pose, expected.plate_frames), frame
            for name in ("ball", "ball_velocity"):
                mine, theirs = getattr(got, name), getattr(expected, name)
                assert (mine is None and theirs is None) or np.array_equal(mine, theirs), frame
    assert reads > 80


def test_fast_observation_is_blind_beyond_the_trackers_reach(tmp_path):
    """A ball rolling outwards along x is seen until its centre passes the reach (camera.toml's
    ball_area_radius_mm, through the session) and not after, as the pipeline would lose it."""
    params = CameraParams()
    model = FastObservation(params, seed=0, reach=0.14)
    seen = []
    for frame in range(90):
        stamp = frame / params.frame_rate_hz
        x = 0.12 + 0.04 * stamp  # crosses 0.14 m at 0.5 s
        model.update(Truth(stamp, Pose(z=0.27), np.array([x, 0.0]), 0.019, "ball"))
        latest = model.latest()
        if frame >= params.latency_frames and (not seen or latest.stamp > seen[-1][0]):
            seen.append((latest.stamp, latest.ball is not None))
    seen = [(0.12 + 0.04 * stamp, visible) for stamp, visible in seen]
    assert len(seen) >= 40
    assert all(s for x, s in seen if x < 0.139) and not any(s for x, s in seen if x > 0.141)
    # The session's fast camera takes its reach from the calibration folder's camera.toml.
    with open_platform("sim", platform_config(), SessionOptions(calibration_dir=CALIBRATION)
                       ) as platform:
        assert platform._observation.reach == pytest.approx(0.14)


def test_twin_accepts_any_observation_model_and_calls_it_at_90_hz():
    class Counting:
        def __init__(self) -> None:
            self.truths: list[Truth] = []

        def update(self, truth: Truth) -> None:
            self.truths.append(truth)

        def latest(self) -> Observation:
            return Observation(stamp=self.truths[-1].stamp, plate_pose=self.truths[-1].plate_pose)

    model = Counting()
    with SimPlatform(platform_config(), observation=model) as platform:
        platform.place_object("puck", (0.01, 0.02))
        platform.clock.sleep_until(1.0)
        assert platform.observe().stamp == model.truths[-1].stamp
    stamps = np.array([t.stamp for t in model.truths])
    assert stamps[0] < 0.0 < stamps[-1]  # the camera ran before the platform connected
    assert np.count_nonzero(stamps > 0) == 90 and np.allclose(np.diff(stamps), 1 / 90)
    assert model.truths[-1].object_kind == "puck"
    assert np.allclose(model.truths[-1].ball, [0.01, 0.02], atol=1e-4)


def test_a_strut_buckling_during_motion_raises_a_fault_naming_it():
    config = platform_config()
    weak = symmetric_sim_config(buckling_load_n=6.0, buckling_load_drop_per_rad=0.0)
    with SimPlatform(config, weak, seed=0) as platform:
        platform.enable_torque()
        platform.payload_kg = 4.0
        with pytest.raises(PlatformFault, match=r"strut \d \(\d+ N\)") as fault:
            platform.clock.sleep_until(0.5)
        assert fault.value.fault == "buckled"
        assert any(platform.buckled)
        assert platform.faults and "buckled" in platform.faults[0]
        assert platform.clock.now() == 0.5
        platform.clock.sleep_until(1.0)  # reported once, not on every step
        platform.read_joints()


def test_a_fresh_twin_already_has_a_published_observation():
    with SimPlatform(platform_config()) as platform:
        observation = platform.observe()
        assert observation.plate_pose is not None and observation.stamp <= 0.0
        assert observation.plate_pose.z == pytest.approx(platform.true_pose.z, abs=3e-3)


def test_simulated_time_runs_free_unless_tied_to_the_wall_clock():
    """Free-running, the clock never waits; tied to the wall clock, it waits out exactly the
    simulated time the wall clock has not yet covered (a fake wall clock: no timing here)."""
    waits: list[float] = []
    free = SimClock(lambda t: None, realtime=False, wall=lambda: 0.0, wait=waits.append)
    free.sleep_until(0.3)
    assert waits == [] and free.now() == 0.3
    tied = SimClock(lambda t: None, realtime=True, wall=lambda: 10.0, wait=waits.append)
    tied.sleep_until(0.3)
    assert waits == [pytest.approx(0.3)] and tied.now() == 0.3


def test_an_advance_cut_short_leaves_the_clock_where_the_physics_got(sim: SimPlatform):
    """Ctrl-C inside a 600 s raster hold on the free-running twin, 50 chunks in: the clock
    (the run's recorded end, the next command's start) says where the physics got, not the
    hold's end (a scan stopped so recorded 601.67 s); the next sleep carries on from there."""
    sim.command_joints(sim.config.home_joints())
    advance_chunk, chunks = sim._advance_chunk, []

    def interrupted(target: int) -> bool:
        chunks.append(target)
        if len(chunks) == 50:
            raise KeyboardInterrupt
        return advance_chunk(target)

    sim._advance_chunk = interrupted
    with pytest.raises(KeyboardInterrupt):
        sim.clock.sleep_until(600.0)
    got = sim.clock.now()
    assert 49 * 0.02 <= got <= 49 * 0.1
    assert sim.read_joints().stamp <= got
    sim.clock.sleep_until(got + 1.0)
    assert sim.clock.now() == got + 1.0 and sim.read_joints().stamp > got


def test_payload_sags_the_plate_in_the_dynamics_too(sim: SimPlatform):
    sim.clock.sleep_until(0.5)
    unloaded = sim.true_pose.z
    sim.payload_kg = 2.0
    sim.clock.sleep_until(2.0)
    assert 0.3e-3 < unloaded - sim.true_pose.z < 3e-3


def test_open_platform_reads_the_calibration_sim_toml(tmp_path):
    target = tmp_path / "calibration"
    shutil.copytree(CALIBRATION, target)
    text = (target / SIM_FILE).read_text().replace("mass_kg = 1.0 ", "mass_kg = 1.7 ")
    (target / SIM_FILE).write_text(text)
    platform = open_platform("sim", platform_config(), SessionOptions(calibration_dir=target))
    assert isinstance(platform, SimPlatform)
    assert platform.sim_config.plate.mass_kg == 1.7
    (target / SIM_FILE).unlink()
    default = open_platform("sim", platform_config(), SessionOptions(calibration_dir=target))
    assert default.sim_config == SimConfig()


def test_wear_hours_lengthen_the_struts_of_the_twin_a_session_opens(calibration_copy):
    from stewart_cli.session import Session

    heights = {}
    for hours in (0.0, 120.0):
        options = SessionOptions(calibration_dir=calibration_copy, wear_hours=hours)
        with Session(options) as session:
            session.platform.clock.sleep_until(1.0)
            heights[hours] = session.platform.true_pose.z
    assert heights[120.0] > heights[0.0] + 1e-3  # worn struts are longer (sim.toml: 2 mm)


@pytest.mark.parametrize("option", [["--wear-hours", "120"], ["--realtime"],
                                    ["--sim-camera", "render"], ["--sim-camera", "fast"]])
def test_the_twins_options_are_refused_on_the_hardware_backend(option):
    """--wear-hours was refused, --realtime and --sim-camera silently ignored."""
    from clirun import stewart

    result = stewart(["--backend", "hardware", *option, "status"])
    assert result.code == 2 and option[0] in result.stderr and "is the twin's" in result.stderr
    assert result.stderr.count("\n") == 1


def test_a_servo_whose_torque_never_binds_moves_the_same_whether_a_neighbour_saturates():
    """The torque-clipped steps run only for the servos whose own motor curve binds: the others
    keep their exact run, so servo 1's motion cannot depend on servo 2's goal."""
    config, sim = platform_config(), SimConfig()
    home = RigidKinematics(config).ik(RigidKinematics(config).home).joints

    def run(far: float) -> tuple[np.ndarray, bool]:
        servos = ServoBank(sim.servo, home, config.max_speed, sim.plate.physics_dt_s)
        for index in range(6):
            servos.set_torque(index, True)
        goal = home.copy()
        goal[0] += 0.01  # a small step: servo 1's loop stays on its linear part
        goal[1] += far  # a large one: servo 2 runs at the profile speed, torque-limited
        servos.set_goal(goal)
        chunks, clipped = [], False
        for _ in range(30):
            chunks.append(servos.advance(10, np.full(6, 0.3)))
            clipped |= servos.clipped
        return np.vstack(chunks), clipped

    quiet, quiet_clipped = run(0.0)
    busy, busy_clipped = run(1.5)
    assert busy_clipped and not quiet_clipped  # servo 2's motor curve binds
    assert not np.allclose(quiet[:, 1], busy[:, 1], atol=1e-3)  # servo 2 did move far
    assert np.allclose(quiet[:, 0], busy[:, 0], atol=1e-12)
    assert np.allclose(quiet[:, 2:], busy[:, 2:], atol=1e-12)
