"""`stewart load-test` and `stewart speed-test`, the shared raster visits, the peak-rate estimate,
and the runner's tolerance of the faults an experiment expects."""

from __future__ import annotations

import contextlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.analysis.motion import peak_rate
from stewart_cli.config import load_platform_config
from stewart_cli.control.runner import run
from stewart_cli.control.sequence import Sequence
from stewart_cli.datasets.sampling import RASTER_DEG, raster_joints
from stewart_cli.errors import ConfigError, PlatformFault
from stewart_cli.experiments.load import TwinPayload, run_load_test
from stewart_cli.experiments.raster import RasterScan, wilson_interval
from stewart_cli.experiments.speed import SpeedParts
from stewart_cli.recording import Recorder, read_recording
from stewart_cli.sim.params import load_sim_config
from stewart_cli.sim.plant import equilibrium
from stewart_cli.sim.platform import SimPlatform

from clirun import assert_contract, stewart
from conftest import CALIBRATION
from runner_fakes import FakePlatform, Script

QUICK = ["--poses", "3", "--hold", "1"]


def cli_json(argv: list[str]) -> tuple[int, dict, str]:
    result = stewart(argv)
    data = assert_contract(result, argv)
    return result.code, data, result.stderr


@pytest.fixture
def weak_calibration(calibration_copy: Path) -> Path:
    """Struts that buckle at 20 N: the twin holds 0 and 2 kg at rest at home, not 5 kg."""
    sim = calibration_copy / "sim.toml"
    sim.write_text(re.sub(r"buckling_load_n = [0-9.]+", "buckling_load_n = 20.0",
                          sim.read_text()))
    return calibration_copy


# ------------------------------------------------------------------ the raster and its figures
def test_the_raster_is_every_combination_once_shuffled_by_the_seed(config):
    joints = raster_joints(config)
    assert joints.shape == (4096, 6)
    assert len({tuple(row) for row in np.round(np.degrees(joints), 6)}) == 4096
    assert set(np.round(np.degrees(joints), 6).ravel()) == set(RASTER_DEG)
    assert np.array_equal(joints, raster_joints(config, seed=0))
    assert not np.array_equal(joints[:10], raster_joints(config, seed=1)[:10])


def test_the_raster_needs_the_joint_range(calibration_copy):
    platform = calibration_copy / "platform.toml"
    platform.write_text(platform.read_text().replace("joint_max_deg = 270.0",
                                                     "joint_max_deg = 200.0"))
    with pytest.raises(ConfigError, match="the raster needs joints 0 to 270 deg"):
        raster_joints(load_platform_config(calibration_copy))


@pytest.mark.parametrize(("successes", "n", "low", "high"), [
    (5, 10, 0.2366, 0.7634), (0, 10, 0.0, 0.2775), (10, 10, 0.7225, 1.0),
    (98, 100, 0.9300, 0.9945)])
def test_the_wilson_interval_matches_the_textbook(successes, n, low, high):
    assert wilson_interval(successes, n) == pytest.approx((low, high), abs=1e-4)


def test_the_peak_rate_of_a_noisy_ramp_and_of_a_minimum_jerk_move():
    rng = np.random.default_rng(1)
    t = np.sort(np.arange(0, 1, 1 / 45) + rng.uniform(-0.003, 0.003, 45))
    ramp = 0.07 * t + rng.normal(0, 1e-4, len(t))
    assert peak_rate(t, ramp) == pytest.approx(0.07, rel=0.05)
    # minimum jerk over 0.8 s and 50 mm: peak 1.875 x 50 mm / 0.8 s
    s = np.clip(t / 0.8, 0, 1)
    move = 0.05 * s ** 3 * (10 - 15 * s + 6 * s * s)
    assert peak_rate(t, move) == pytest.approx(1.875 * 0.05 / 0.8, rel=0.03)
    assert peak_rate(t[:3], move[:3]) == 0.0  # fewer samples than one window


# ------------------------------------------------------------------ speed on the twin
class TrueZ:
    """Wraps a controller and samples the twin's true plate z every tick (test-only truth)."""

    def __init__(self, inner, sim: SimPlatform):
        self.inner, self.sim, self.samples = inner, sim, []

    @property
    def result(self):
        return self.inner.result

    def start(self, platform, t):
        self.inner.start(platform, t)

    def step(self, tick):
        self.samples.append((tick.t, self.sim.true_pose.z))
        return self.inner.step(tick)


def test_the_camera_reads_the_top_speed_the_plate_truly_reaches(config, kinematics):
    parts = SpeedParts(kinematics)
    with SimPlatform(config) as sim:
        truth = TrueZ(Sequence(parts.controllers()), sim)
        run(sim, truth)
    measured = parts.result()
    t, z = np.array(truth.samples).T
    # the true speed averaged over 90 ms (the camera's five-sample window): below that the
    # plate ripples with the 100 Hz command steps and its own modes (+-8 % tick to tick)
    speed = np.convolve(np.diff(z) / np.diff(t), np.ones(9) / 9, mode="valid")
    assert measured.top_speed_m_s == pytest.approx(np.abs(speed).max(), rel=0.03)
    assert measured.rates["z_up_m_s"] > 0.03 and measured.tilt_rate_deg_s > 5.0


def test_speed_test_measures_unloaded_then_loaded(tmp_path):
    code, data, err = cli_json(["--runs", str(tmp_path), "speed-test", "--payload", "2",
                                "--json"])
    assert code == 0, err
    trials = data["trials"]
    assert [t["payload_kg"] for t in trials] == [0.0, 2.0]
    for trial in trials:
        recording = read_recording(trial["recording"])
        assert recording.meta["kind"] == "speed_test"
        assert recording.meta["payload_kg"] == trial["payload_kg"]
        assert trial["top_speed_m_s"] == max(trial["z_up_m_s"], trial["z_down_m_s"])
    loss = 100 * (1 - trials[1]["top_speed_m_s"] / trials[0]["top_speed_m_s"])
    assert data["speed_loss_pct"] == pytest.approx(loss, abs=1e-3)


# ------------------------------------------------------------------ load test on the twin
def test_load_test_reports_sag_speed_and_the_usable_share_per_payload(tmp_path, config,
                                                                      kinematics):
    code, data, err = cli_json(["--runs", str(tmp_path), "load-test", "--payloads", "5",
                                *QUICK, "--json"])
    assert code == 0, err
    unloaded, loaded = data["payloads"]
    assert (unloaded["payload_kg"], loaded["payload_kg"]) == (0.0, 5.0)  # reference first
    assert unloaded["sag_mm"] == 0.0
    # the sag against the twin's own statics at the home joints loaded from rest: read after
    # the speed moves, the struts' memory of them adds about a millimetre
    sim = SimPlatform(config, load_sim_config(CALIBRATION / "sim.toml"))
    home = kinematics.ik(kinematics.home).joints[None]
    static_z = []
    for payload in (0.0, 5.0):
        sim.plant.payload_kg = payload
        static_z.append(equilibrium(home, sim.plant).poses[0, 2])
    static_sag = (static_z[0] - static_z[1]) * 1e3
    assert static_sag < loaded["sag_mm"] < static_sag + 1.5
    for trial in (unloaded, loaded):
        assert trial["visited"] == trial["planned"] == 3
        verdicts = trial["verdicts"]
        assert sum(verdicts[k] for k in ("usable", "buckled", "servo_error", "unseen",
                                         "unsteady")) == 3
        assert trial["usable_fraction"] == verdicts["usable"] / 3
        low, high = trial["usable_interval95"]
        assert low <= trial["usable_fraction"] <= high
        assert trial["top_speed_m_s"] > 0.03
        assert read_recording(trial["recording"]).meta["payload_kg"] == trial["payload_kg"]
    assert data["raster_poses"] == 3 and data["hold_s"] == 1.0


def test_the_sag_does_not_depend_on_the_raster_before_it(config, kinematics):
    """The loaded trial's sag is read after the speed moves, which are the same in every trial,
    not straight after the unloaded trial's raster: read first, it was 1.15 / 0.94 / 0.44 mm
    after 1 / 4 / 16 raster poses (the struts' memory of them)."""
    sags = []
    for poses in (1, 4):
        with SimPlatform(config, load_sim_config(CALIBRATION / "sim.toml")) as sim:
            sim.enable_torque()
            result = run_load_test(sim, kinematics, [2.0], TwinPayload(sim),
                                   lambda payload: contextlib.nullcontext(None),
                                   raster_joints(config)[:poses], hold_s=1.0)
        sags.append(result.trials[1].sag_mm)
    assert sags[0] == pytest.approx(sags[1], abs=0.1)


def test_a_payload_the_twin_cannot_hold_is_refused_before_anything_moves(tmp_path,
                                                                         weak_calibration):
    code, data, err = cli_json(["--calibration", str(weak_calibration), "--runs", str(tmp_path),
                                "load-test", "--payloads", "0,2,5", *QUICK, "--json"])
    assert code == 5 and "the twin cannot hold a 5 kg payload" in err
    assert "nothing was commanded" in err and data["status"] == "error"
    assert not list(tmp_path.glob("*.rrd"))  # no run began


class FakeTwin:
    """payload_kg and a rest_fault that buckles above 3 kg, like SimPlatform's."""

    def __init__(self):
        self.payload_kg = 0.5

    def rest_fault(self, payload_kg):
        return (PlatformFault("strut 2 (40 N) buckled", fault="buckled") if payload_kg > 3.0
                else None)


def test_the_twin_check_names_the_payload_and_leaves_the_twins():
    twin = FakeTwin()
    change = TwinPayload(twin)
    change.check([0.0, 2.0])
    assert twin.payload_kg == 0.5
    with pytest.raises(PlatformFault, match="cannot hold a 3.5 kg payload at rest: strut 2"):
        change.check([0.0, 2.0, 3.5, 5.0])
    assert twin.payload_kg == 0.5


def test_asking_the_twin_about_a_payload_changes_nothing(config):
    """The check before a load or speed test is a question, not an experiment: the unloaded
    trial after it is the one a twin that was never asked runs (same pose, same time, same
    strut memory), so the baseline does not depend on the payloads asked about."""
    with SimPlatform(config, seed=0) as asked, SimPlatform(config, seed=0) as fresh:
        TwinPayload(asked).check([0.0, 2.0, 3.5])
        assert asked.clock.now() == fresh.clock.now()
        for sim in (asked, fresh):
            sim.enable_torque()
            sim.command_joints(np.radians([150.0, 120.0, 150.0, 120.0, 150.0, 120.0]))
            sim.clock.sleep_until(2.0)
        assert asked.true_pose.as_array() == pytest.approx(fresh.true_pose.as_array(), abs=0.0)
        assert asked.observe().plate_pose.as_array() == pytest.approx(
            fresh.observe().plate_pose.as_array(), abs=0.0)


def test_the_twin_check_sees_a_payload_the_struts_cannot_hold(weak_calibration):
    with SimPlatform(load_platform_config(weak_calibration),
                     load_sim_config(weak_calibration / "sim.toml")) as sim:
        assert sim.rest_fault(2.0) is None
        fault = sim.rest_fault(5.0)
        assert fault is not None and fault.fault == "buckled" and "buckled" in str(fault)
        assert sim.payload_kg == 0.0


def test_buckles_during_raster_visits_are_counted_and_the_scan_goes_on(config, kinematics,
                                                                       weak_calibration,
                                                                       tmp_path):
    sim_config = load_sim_config(weak_calibration / "sim.toml")
    neutral = kinematics.ik(kinematics.home).joints
    joints = raster_joints(config)[:12]
    path = tmp_path / "scan.rrd"
    with SimPlatform(config, sim_config) as sim:
        scan = RasterScan(joints, neutral, hold_s=1.0)
        run(sim, scan, recorder=Recorder(path, "test"), tolerate=scan.note_fault)
        faults = sim.faults
    result = scan.result
    assert len(result.visits) == 12 and result.counts()["buckled"] >= 1
    assert result.counts()["buckled"] <= len(faults)
    events = [e.data for e in read_recording(path).events()]
    tolerated = [e for e in events if e["event"] == "fault_tolerated"]
    assert len(tolerated) == len(faults) and tolerated[0]["fault"] == "buckled"
    assert events[-1]["stopped_by"] == "done"


# ------------------------------------------------------------------ the runner's tolerance
class FaultyClock:
    """The fake clock, raising a platform fault once when it passes ``at``."""

    realtime = False

    def __init__(self, clock, at: float, fault: PlatformFault):
        self.clock, self.at, self.fault = clock, at, fault

    def now(self):
        return self.clock.now()

    def sleep_until(self, t):
        self.clock.sleep_until(t)
        if self.fault is not None and t >= self.at:
            fault, self.fault = self.fault, None
            raise fault


def buckle() -> PlatformFault:
    return PlatformFault("strut 4 (60 N) buckled", fault="buckled")


def test_a_tolerated_platform_fault_is_recorded_and_the_run_goes_on(config, tmp_path):
    platform = FakePlatform(config)
    platform.clock = FaultyClock(platform.clock, 0.05, buckle())
    seen = []
    path = tmp_path / "tolerated.rrd"
    outcome = run(platform, Script(20, joints=config.home_joints()),
                  recorder=Recorder(path, "test"),
                  tolerate=lambda fault: seen.append(fault) or True)
    assert outcome.stopped_by == "done" and len(seen) == 1
    assert outcome.result.steps == 20  # the faulted tick was skipped, not the rest
    events = [e.data for e in read_recording(path).events()]
    assert {"event": "fault_tolerated", "fault": "buckled", "servo_id": None,
            "message": "strut 4 (60 N) buckled"} in events


def test_an_untolerated_fault_and_a_controllers_own_fault_still_stop_the_run(config):
    platform = FakePlatform(config)
    platform.clock = FaultyClock(platform.clock, 0.05, buckle())
    with pytest.raises(PlatformFault):
        run(platform, Script(20), tolerate=lambda fault: False)

    def own(tick):
        raise buckle()

    with pytest.raises(PlatformFault):
        run(FakePlatform(config), Script(20, {3: own}), tolerate=lambda fault: True)


def test_a_fault_is_never_tolerated_with_the_estop_latched(config):
    platform = FakePlatform(config)

    class LatchingClock(FaultyClock):
        def sleep_until(self, t):
            if self.fault is not None and t >= self.at:
                platform.latch.set("servo 3 overload")
            super().sleep_until(t)

    platform.clock = LatchingClock(platform.clock, 0.05, buckle())
    with pytest.raises(PlatformFault):
        run(platform, Script(20), tolerate=lambda fault: True)


# ------------------------------------------------------------------ bad input, hardware
@pytest.mark.parametrize(("payloads", "words"), [
    ("abc", "expected kg values"), ("-1", "0..10"), ("11", "0..10"), ("nan", "finite"),
    ("2,2", "given twice"), ("", "expected kg values")])
def test_bad_payloads_are_usage_errors(tmp_path, payloads, words):
    code, data, err = cli_json(["--runs", str(tmp_path), "load-test", "--payloads", payloads,
                                "--json"])
    assert code == 2 and words in err and not list(tmp_path.glob("*.rrd"))
    assert "Invalid value for --payloads: " in err  # names the option, as the others do


@pytest.mark.parametrize("command", [["load-test", "--poses", "1"], ["speed-test"]])
def test_on_hardware_without_a_terminal_the_operator_cannot_be_asked(tmp_path, command):
    code, data, err = cli_json(["--backend", "hardware", "--port", str(tmp_path / "nope"),
                                "--runs", str(tmp_path), *command, "--json"])
    assert code == 2 and "--yes" in err and "terminal" in err
    assert not list(tmp_path.glob("*.rrd"))


def test_a_buckle_outside_the_raster_ends_the_test_naming_the_payload(weak_calibration,
                                                                      tmp_path):
    """The weak struts buckle in the speed moves: a fault, exit 5, with the payload named."""
    code, data, err = cli_json(["--calibration", str(weak_calibration), "--runs", str(tmp_path),
                                "speed-test", "--payload", "0", "--json"])
    assert code == 5 and err.startswith("error: with 0 kg: strut")
    recording = read_recording(next(tmp_path.glob("*.rrd")))
    assert recording.result["stopped_by"] == "fault"
    assert json.dumps(recording.result).count("buckled") >= 1
    assert math.isfinite(recording.result["ended_s"]) and data["status"] == "error"


def test_raster_visits_sleep_through_their_holds_and_record_a_sample_each(config, kinematics,
                                                                         tmp_path):
    """The scan runs on the one visit loop: a hold is one sleep of the twin's clock, not a
    hundred ticks a second, and each visit is a `sample` event with what the camera saw."""
    neutral = kinematics.ik(kinematics.home).joints
    path = tmp_path / "scan.rrd"
    with SimPlatform(config, load_sim_config(CALIBRATION / "sim.toml")) as sim:
        scan = RasterScan(raster_joints(config)[:4], neutral, hold_s=1.0)
        run(sim, scan, recorder=Recorder(path, "test"), tolerate=scan.note_fault)
    recording = read_recording(path)
    samples = [e.data for e in recording.events() if e.data["event"] == "sample"]
    visits = scan.result.visits
    assert len(samples) == len(visits) == 4 and {s["source"] for s in samples} == {"raster"}
    # per visit: 2/3 of the 1 s hold and the 0.3 s at neutral slept, about 95 ticks
    assert recording.result["loop"]["slept"] > 4 * 80
    assert scan.result.counts()["usable"] == 4  # unloaded, the twin stands at every one
    for sample, visit in zip(samples, visits, strict=True):
        np.testing.assert_allclose(sample["pose_mm_deg"][:3], visit.pose[:3] * 1e3, atol=1e-3)
        assert ("goal_miss" in sample) == (visit.failure is not None)


@pytest.mark.parametrize("command", ["load-test", "speed-test"])
def test_yes_says_it_skips_the_payload_prompt_not_that_it_writes(command):
    result = stewart([command, "--help"])
    text = " ".join(result.stdout.split())
    assert result.code == 0 and "Write without asking" not in text
    assert "do not ask the operator to put each payload on" in text


def test_the_speed_test_quotes_the_papers_speeds_not_its_load_capacity():
    from rich.console import Console

    from stewart_cli.cli.load_cmds import _render_speed

    trial = {"payload_kg": 0.0, "z_up_m_s": 0.1, "z_down_m_s": 0.1, "recording": None,
             **{f"{axis}_{sign}_deg_s": 50.0 for axis in ("roll", "pitch")
                for sign in ("plus", "minus")}}
    out = Console(record=True, width=200)
    _render_speed(out, {"trials": [trial], "speed_loss_pct": None})
    text = out.export_text()
    assert "paper: 0.1 m/s unloaded, 0.09 m/s with 2 kg" in text
    assert "control space" not in text  # the load test's figure, not this test's


def test_an_interrupted_load_test_shows_the_trials_so_far_and_every_recording(tmp_path,
                                                                               monkeypatch):
    """Ctrl-C in the 2 kg trial: exit 130, and before the error line the unloaded trial's
    figures and both recordings (closed), which it used to leave unsaid."""
    from stewart_cli.cli import load_cmds

    @contextlib.contextmanager
    def interrupting_bar(label: str, total: float, as_json: bool, unit: str):
        def update(completed: float, description: str) -> None:
            if description.startswith("2 kg"):
                raise KeyboardInterrupt
        yield update

    monkeypatch.setattr(load_cmds, "progress_bar", interrupting_bar)
    result = stewart(["--runs", str(tmp_path), "load-test", "--payloads", "2", *QUICK,
                      "--json"])
    assert result.code == 130
    assert result.stderr == "error: interrupted; the platform was halted\n"
    (line,) = result.stdout.splitlines()
    data = json.loads(line)
    assert data["status"] == "interrupted"
    assert [t["payload_kg"] for t in data["payloads"]] == [0.0]
    recordings = sorted(tmp_path.glob("*_load_test*.rrd"))
    assert sorted(data["recordings"]) == [str(p) for p in recordings] and len(recordings) == 2
    assert read_recording(data["recordings"][-1]).result["stopped_by"] == "interrupted"
