"""The plate's tilt response fitted while a loop runs: a synthetic plate with a known gain, lag
and offset, a level plate that says nothing, and the twin under rigid maps that are wrong about
how far it tilts."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.config import PlatformConfig
from stewart_cli.control.control_file import load_control_config
from stewart_cli.control.tilt_response import GAIN_RANGE, TiltResponse
from stewart_cli.experiments.balance import Balance, Reference
from stewart_cli.experiments.ball_control import BallControl, place_on_twin, run_levelled
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.session import Session, SessionOptions

CALIBRATION = Path(__file__).resolve().parents[1] / "calibration"
FRAME_S = 1 / 45
LAG_S = 0.065  # s: the plate follows the synthetic commands this late


def drive(response: TiltResponse, seconds: float, command, plate) -> None:
    """Commands at 100 Hz from ``command(t)``; frames at 45 Hz seeing ``plate(t)``."""
    rng = np.random.default_rng(0)
    t, next_frame = 0.0, 0.0
    while t < seconds:
        response.commanded(t, *command(t))
        if t >= next_frame:
            roll, pitch = plate(next_frame)
            response.measured(next_frame, roll + rng.normal(0, 3e-4), pitch + rng.normal(0, 3e-4))
            next_frame += FRAME_S
        t += 0.01


def test_the_fit_finds_a_lagging_plates_gain_and_offset_and_commands_what_it_needs():
    def command(t):
        return 0.05 * math.sin(2 * math.pi * 0.4 * t), 0.04 * math.sin(2 * math.pi * 0.7 * t + 1)

    def plate(t):  # tilts 0.6 (roll) and 0.4 (pitch) of the command, lagging, 0.5 deg off level
        roll, pitch = command(t - LAG_S)
        return 0.6 * roll + math.radians(0.5), 0.4 * pitch - math.radians(0.2)

    response = TiltResponse(prior_gain=0.5, window_s=3.0, lag_s=LAG_S)
    drive(response, 12.0, command, plate)
    assert response.roll.gain == pytest.approx(0.6, rel=0.05)
    assert response.pitch.gain == pytest.approx(0.4, rel=0.05)
    assert math.degrees(response.roll.offset) == pytest.approx(0.5, abs=0.1)
    assert math.degrees(response.pitch.offset) == pytest.approx(-0.2, abs=0.1)
    roll, pitch = response.command_for(math.radians(3.0), math.radians(-2.0))
    assert math.degrees(0.6 * roll + math.radians(0.5)) == pytest.approx(3.0, abs=0.2)
    assert math.degrees(0.4 * pitch - math.radians(0.2)) == pytest.approx(-2.0, abs=0.2)


def test_a_level_plate_keeps_the_prior_gain_and_fits_only_its_offset():
    response = TiltResponse(prior_gain=0.5, window_s=3.0, lag_s=LAG_S)
    drive(response, 10.0, lambda t: (0.0, 0.0), lambda t: (math.radians(0.3), 0.0))
    assert response.roll.gain == pytest.approx(0.5, rel=0.01)
    assert math.degrees(response.roll.offset) == pytest.approx(0.3, abs=0.02)


def test_the_gain_stays_within_its_range_of_the_prior():
    response = TiltResponse(prior_gain=0.5, window_s=3.0, lag_s=LAG_S)
    drive(response, 10.0, lambda t: (0.05 * math.sin(3 * t), 0.05 * math.sin(2 * t)),
          lambda t: (0.0, 0.2 * 0.05 * math.sin(2 * (t - LAG_S))))
    assert response.roll.gain == pytest.approx(0.5 * GAIN_RANGE[0])  # a plate that never tilts
    assert response.pitch.gain == pytest.approx(0.5 * GAIN_RANGE[0])


def mis_scaled(config: PlatformConfig, factor: float) -> PlatformConfig:
    """The strut map ``factor`` times too shallow about the home joints: the rigid IK then
    commands ``factor`` times the joint motion, and the plate tilts about that much farther."""
    slope = np.asarray(config.struts.mm_per_deg)
    zero = np.asarray(config.struts.length_at_zero_mm)
    home_deg = 134.6
    shallow = slope / factor
    struts = config.struts.model_copy(update={
        "mm_per_deg": shallow.tolist(),
        "length_at_zero_mm": (zero + (slope - shallow) * home_deg).tolist()})
    return config.model_copy(update={"struts": struts})


def balance_circle(factor: float) -> tuple[float, float, float]:
    """A puck around a 30 mm circle for 16 s on the twin under a mis-scaled rigid map: the
    fitted roll and pitch gains and the RMS error (mm)."""
    control = load_control_config(CALIBRATION).puck
    task = Balance(Reference(np.zeros(2), 0.03, 8.0), 16.0, control)
    with Session(SessionOptions(calibration_dir=CALIBRATION, seed=0)) as session:
        kinematics = RigidKinematics(mis_scaled(session.config, factor))
        place_on_twin(session.platform, "puck")
        controller = BallControl(task, kinematics, control)
        run_levelled(session.platform, kinematics, [controller])
    assert controller.response is not None and task.result is not None
    return controller.response.roll.gain, controller.response.pitch.gain, task.result.rms_mm


def test_on_the_twin_the_fit_follows_a_rigid_map_that_is_wrong_about_the_tilt():
    """The shipped puck gains fit the plate's response; a map that tilts the plate 1.4 times as
    far (the way `calibrate rigid`'s map does by 1.25) is fitted as a gain 1.4 times as high,
    and the puck follows as well as with the map the gains were tuned with."""
    roll, pitch, rms = balance_circle(1.0)
    steep_roll, steep_pitch, steep_rms = balance_circle(1.4)
    assert 0.35 < roll < 0.6 and 0.35 < pitch < 0.6
    assert steep_roll / roll == pytest.approx(1.4, rel=0.12)
    assert steep_pitch / pitch == pytest.approx(1.4, rel=0.12)
    assert steep_rms < 1.5 * rms


def test_without_a_prior_gain_the_loop_commands_its_own_tilts():
    control = replace(load_control_config(CALIBRATION).puck, plate_tilt_gain=0.0)
    with Session(SessionOptions(calibration_dir=CALIBRATION)) as session:
        controller = BallControl(Balance(Reference(np.zeros(2)), 1.0, control), session.rigid,
                                 control)
    assert controller.response is None


def test_a_trace_shares_one_fit_over_its_trials_and_reports_the_whole_runs():
    from stewart_cli.control.trajectory_file import load_trajectory, select_segments
    from stewart_cli.experiments.trace import Tracing, run_trace

    control = load_control_config(CALIBRATION)
    hello = load_trajectory(CALIBRATION.parent / "trajectories" / "hello_world.toml")
    letter = select_segments(hello, ["H"]).segments[0]
    short = replace(hello, segments=(replace(letter, waypoints=letter.waypoints[:4],
                                             dwell_s=3.0),))
    with Session(SessionOptions(calibration_dir=CALIBRATION)) as session:
        tracing = Tracing(short, 2, session.kinematics, control.puck)
        assert tracing.response is not None
        assert all(part.response is tracing.response for part in tracing.parts)
        assert Tracing(short, 2, session.kinematics, control.ball).response is None
        result = run_trace(session.platform, session.kinematics, short, control.puck, "puck", 2)
    fit = result.summary()["tilt_fit"]
    assert fit["prior_gain"] == control.puck.plate_tilt_gain
    assert 0.35 < fit["roll_gain"] < 0.6 and 0.35 < fit["pitch_gain"] < 0.6
    assert abs(fit["roll_offset_deg"]) < 1.5 and abs(fit["pitch_offset_deg"]) < 1.5
