"""The twin's rendered camera: observations come from frames through the real pipeline."""

import math

import numpy as np

from stewart_cli.perception.camera_config import load_camera_config
from stewart_cli.session import Session, SessionOptions
from stewart_cli.sim.platform import SimPlatform
from stewart_cli.sim.render_observation import RenderedObservation

from conftest import CALIBRATION


def test_rendered_observation_sees_the_twin_pose_and_ball(config):
    camera = RenderedObservation(load_camera_config(CALIBRATION), seed=3)
    with SimPlatform(config, seed=3, observation=camera) as sim:
        sim.place_object("ball", np.array([0.03, -0.02]))
        sim.clock.sleep_until(0.06)  # a few 90 Hz frames, drawn and processed
        observation = sim.observe()
        truth = sim.true_pose
    assert observation.frame is not None and observation.frame.shape == (720, 1280)
    assert observation.plate_pose is not None
    error = observation.plate_pose.as_array() - truth.as_array()
    assert np.all(np.abs(error[:3]) < 1e-3) and np.all(np.abs(error[3:]) < math.radians(0.2))
    assert observation.ball is not None
    assert np.linalg.norm(observation.ball - sim.object_state.position) < 2e-3


def test_rendered_observation_finds_the_ball_inside_the_puck_near_the_rim(config):
    camera = RenderedObservation(load_camera_config(CALIBRATION), seed=4)
    with SimPlatform(config, seed=4, observation=camera) as sim:
        sim.place_object("puck", np.array([-0.12, 0.065]))  # 136 mm out, beside tag 12
        sim.clock.sleep_until(0.06)
        observation = sim.observe()
        truth = sim.object_state.position
    assert observation.frame is not None
    assert observation.ball is not None
    assert np.linalg.norm(observation.ball - truth) < 2e-3


def test_session_option_selects_the_camera():
    for camera, has_frames in (("fast", False), ("render", True)):
        options = SessionOptions(calibration_dir=CALIBRATION, sim_camera=camera)
        with Session(options) as session:
            session.platform.clock.sleep_until(0.03)
            assert (session.platform.observe().frame is not None) is has_frames


def test_the_rendered_camera_delivers_its_observations_late_as_the_fast_one_does():
    """The session gives the rendered camera sim.toml's capture-to-publication latency: each
    observation reaches the controller two frames after its capture, as the fast model's do."""
    options = SessionOptions(calibration_dir=CALIBRATION, sim_camera="render")
    with Session(options) as session:
        sim = session.platform
        latency = sim.sim_config.camera.latency_frames
        assert latency == 2
        lags = []
        for frame in range(4, 12):
            sim.clock.sleep_until(frame / 90.0 + 1e-4)
            observation = sim.observe()
            lags.append(round((frame / 90.0 - observation.stamp) * 90.0))
    # published every second frame and visible `latency` frames later (a frame is drawn at the
    # first physics step after its instant, so one more frame may be pending): without the
    # transport the lag would start at 0
    assert min(lags) == latency and max(lags) <= latency + 2
