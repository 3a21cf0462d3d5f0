"""The runner's stops (e-stop, fault, interrupt), sequences, and what it records."""

import logging
import math
import threading

import numpy as np
import pytest

from stewart_cli.control.runner import Command, run
from stewart_cli.control.sequence import Sequence
from stewart_cli.errors import EStopError, LimitError, PlatformFault
from stewart_cli.experiments.move import Move, move_joints
from stewart_cli.geometry import Pose
from stewart_cli.recording import Recorder, read_recording
from stewart_cli.sim.platform import SimPlatform

from runner_fakes import FakePlatform, Script


@pytest.fixture
def platform(config):
    return FakePlatform(config)


def _joints(config):
    return config.home_joints()


def test_an_estop_latched_by_a_controller_stops_the_sequence_within_the_tick(
        platform, config, tmp_path):
    home = _joints(config)

    def latch(tick):
        platform.emergency_stop("test: plate hit the fence")
        return Command(joints=home)  # must not be sent

    first, second = Script(3, joints=home), Script(50, {4: latch}, joints=home)
    third = Script(5, joints=home)
    path = tmp_path / "estop.rrd"
    with pytest.raises(EStopError, match="plate hit the fence") as caught:
        run(platform, Sequence([first, second, third]), recorder=Recorder(path, "test"))
    assert caught.value.exit_code == 4
    assert len(second.seen) == 5 and not third.seen
    assert len(platform.commands) == 3 + 4  # nothing after the tick that latched
    recording = read_recording(path)
    assert recording.result["stopped_by"] == "estop"
    assert "plate hit the fence" in recording.result["stop_reason"]
    assert recording.result["result"]["completed"] == 1
    assert recording.events()[-1].data["stopped_by"] == "estop"


def test_an_estop_from_another_thread_is_seen_before_the_next_command(platform, config):
    """The other thread latches while tick 3 is being computed: tick 3's command is refused."""
    computing, latched = threading.Event(), threading.Event()

    def wait_for_the_stop(tick):
        computing.set()
        assert latched.wait(timeout=10.0)
        return Command(joints=_joints(config))

    def operator():
        assert computing.wait(timeout=10.0)
        platform.emergency_stop("operator e-stop")
        latched.set()

    thread = threading.Thread(target=operator)
    thread.start()
    script = Script(100, {3: wait_for_the_stop}, joints=_joints(config))
    with pytest.raises(EStopError):
        run(platform, script)
    thread.join(timeout=10.0)
    assert len(script.seen) == 4 and len(platform.commands) == 3


def test_a_latched_estop_refuses_the_run_before_anything_moves_and_records_nothing(
        config, tmp_path):
    with SimPlatform(config) as sim:
        sim.emergency_stop("test")
        path = tmp_path / "refused.rrd"
        with pytest.raises(EStopError):
            move_joints(sim, config.home_joints(), Recorder(path, "move"))
    assert not path.exists()


def test_a_fault_stops_the_run_halts_and_is_recorded(platform, config, tmp_path):
    def fail(tick):
        raise PlatformFault("servo id 3 (joint 3): hardware error: overload", 3, "overload")

    path = tmp_path / "fault.rrd"
    with pytest.raises(PlatformFault) as caught:
        run(platform, Script(10, {2: fail}, joints=_joints(config)),
            recorder=Recorder(path, "test"))
    assert caught.value.exit_code == 5 and platform.halts == 1
    result = read_recording(path).result
    assert result["stopped_by"] == "fault" and "overload" in result["stop_reason"]
    assert result["result"] == {"steps": 3}


def test_an_interrupt_halts_the_platform_and_is_recorded(platform, config, tmp_path):
    def interrupt(tick):
        raise KeyboardInterrupt

    path = tmp_path / "interrupted.rrd"
    with pytest.raises(KeyboardInterrupt):
        run(platform, Script(10, {5: interrupt}, joints=_joints(config)),
            recorder=Recorder(path, "test"))
    assert platform.halts == 1
    result = read_recording(path).result
    assert result["stopped_by"] == "interrupted" and result["loop"]["ticks"] == 6


def test_a_move_whose_servo_ends_far_from_its_goal_fails(config, tmp_path):
    """Joint 3 goes limp after the move's torque check: the move must fail, naming it."""

    class LimpJoint3(Move):
        def start(self, platform, t):
            super().start(platform, t)
            platform.set_servo_torque(2, False)

    goal = config.home_joints() + math.radians(40)
    path = tmp_path / "miss.rrd"
    with SimPlatform(config) as sim, pytest.raises(PlatformFault) as caught:
        run(sim, LimpJoint3(goal), recorder=Recorder(path, "move"))
    message = str(caught.value)
    assert caught.value.exit_code == 5
    assert message.startswith("joint 3 ended ")
    assert "deg from its goal (tolerance 2.0 deg): stalled, overloaded or torque off" in message
    assert float(message.split()[3]) > 30  # it barely moved
    result = read_recording(path).result
    assert result["stopped_by"] == "fault"
    assert result["result"]["failure"] == message


def test_a_move_says_when_it_turned_torque_back_on(config):
    with SimPlatform(config) as sim:
        first = move_joints(sim, config.home_joints())
        again = move_joints(sim, config.home_joints())
        sim.disable_torque()
        after_torque_off = move_joints(sim, config.home_joints())
    assert first.turned_torque_on  # the twin powers up with torque off, like the servos
    assert not again.turned_torque_on and after_torque_off.turned_torque_on


def test_a_sequence_starts_each_part_lazily_and_keeps_every_result(platform):
    made = []

    def parts():
        for n in (2, 3, 1):
            made.append(n)
            yield Script(n)

    sequence = Sequence(parts())
    outcome = run(platform, sequence)
    assert made == [2, 3, 1]
    assert [p.summary() for p in outcome.result.parts] == [{"steps": 2}, {"steps": 3},
                                                           {"steps": 1}]
    # a part starts, and steps, in the tick its predecessor ended: 2 + 3 + 1 steps, 4 ticks
    assert outcome.loop.ticks == 4
    assert outcome.result.summary()["completed"] == 3


def test_a_refusal_in_a_later_part_stops_the_run_and_keeps_the_finished_parts(
        platform, config, tmp_path):
    bad = np.full(6, math.radians(300))
    path = tmp_path / "refused_part.rrd"
    with pytest.raises(LimitError):
        run(platform, Sequence([Script(2), Move(bad)]), recorder=Recorder(path, "test"))
    result = read_recording(path).result
    assert result["stopped_by"] == "error" and "joint 1 command 300.0 deg" in result["stop_reason"]
    assert result["result"]["parts"] == [{"steps": 2}]


def test_the_recording_holds_commands_states_observations_and_terms(platform, config,
                                                                     tmp_path):
    home = _joints(config)

    def with_terms(tick):
        return Command(joints=home + 0.001 * tick.index, terms={"error_mm": tick.index * 0.5},
                       done=tick.index == 99)

    script = Script(100, {i: with_terms for i in range(100)})
    path = tmp_path / "all.rrd"
    run(platform, script, recorder=Recorder(path, "test", {"note": "from the test"}))
    recording = read_recording(path)
    assert recording.meta["kind"] == "test" and recording.meta["note"] == "from the test"
    assert recording.meta["schema_version"] == 2 and recording.meta["rate_hz"] == 100.0
    commands = recording.joint_commands()
    assert np.allclose(commands.t, np.arange(100) * 0.01)
    assert np.array_equal(commands.tick, np.arange(100))
    assert np.allclose(commands.values, home + 0.001 * np.arange(100)[:, None])
    states = recording.joint_states()  # the fake's 30 Hz samples, each once
    assert np.allclose(np.diff(states.t), 1 / 30) and len(states.t) == 30
    observations = recording.observations()
    assert np.allclose(np.diff(observations.t), 1 / 45) and len(observations.t) == 45
    assert observations.tags[0] == (0, 1)
    assert np.allclose(observations.plate_pose[:, 2], 0.2765)
    assert np.isnan(observations.ball).all()
    terms = recording.terms()
    assert list(terms) == ["error_mm"] and np.allclose(terms["error_mm"].values[:, 0],
                                                       np.arange(100) * 0.5)
    assert recording.result["stopped_by"] == "done"
    assert recording.result["result"] == {"steps": 100}


def test_an_overrun_is_logged_for_verbose_mode(platform, caplog):
    script = Script(4, {1: lambda tick: platform.clock.stall(0.015)})
    with caplog.at_level(logging.INFO, logger="stewart_cli"):
        run(platform, script)
    assert any("overrun: tick 2 started 5.00 ms late" in r.message for r in caplog.records)


def test_a_commanded_pose_is_recorded(platform, tmp_path):
    target = Pose.from_mm_deg(z_mm=280, roll_deg=3)
    script = Script(2, {0: lambda tick: Command(pose=target)})
    path = tmp_path / "pose.rrd"
    run(platform, script, recorder=Recorder(path, "test"))
    series = read_recording(path).series("plate/commanded_mm_deg")
    assert np.allclose(series.values, [[0, 0, 280, 3, 0, 0]])


def test_sequences_nest_like_letters_times_trials(platform, tmp_path):
    letters = [Sequence([Script(2), Script(1)]) for _ in range(2)]
    path = tmp_path / "nested.rrd"
    outcome = run(platform, Sequence(letters), recorder=Recorder(path, "test"))
    summary = outcome.result.summary()
    assert [p["completed"] for p in summary["parts"]] == [2, 2]
    assert summary["parts"][1]["parts"] == [{"steps": 2}, {"steps": 1}]
    done = [e.data for e in read_recording(path).events() if e.data["event"] == "part_done"]
    assert len(done) == 2 * 2 + 2  # every stroke of every letter, then every letter
