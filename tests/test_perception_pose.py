"""The pipeline on rendered frames at known poses across the workspace."""

import cv2
import numpy as np
import pytest

from stewart_cli.geometry import Pose
from stewart_cli.perception.pipeline import Perception
from stewart_cli.perception.tags import corner_points
from stewart_cli.sim.render import Lighting, Scene, Sensor

HOME = Pose.from_mm_deg(z_mm=276.5)


def random_pose(rng: np.random.Generator) -> Pose:
    return Pose.from_mm_deg(*rng.uniform(-60, 60, 2), rng.uniform(237, 316),
                            *rng.uniform(-15, 15, 3))


def random_ball(rng: np.random.Generator) -> np.ndarray:
    radius, angle = 0.11 * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
    return radius * np.array([np.cos(angle), np.sin(angle)])


def pose_errors(truth: Pose, measured: Pose) -> tuple[float, float]:
    delta = np.linalg.inv(truth.matrix()) @ measured.matrix()
    angle = np.linalg.norm(cv2.Rodrigues(delta[:3, :3])[0])
    return float(np.linalg.norm(delta[:3, 3]) * 1000.0), float(np.degrees(angle))


def test_pose_and_ball_accuracy_across_the_workspace(camera_config, renderer) -> None:
    rng = np.random.default_rng(5)
    translation, rotation, ball_errors = [], [], []
    for _ in range(16):
        truth, ball = random_pose(rng), random_ball(rng)
        frame = renderer.render(Scene(truth, ball), Lighting.random(rng),
                                Sensor(rng.uniform(0.5, 1.0), 2.0), rng)
        result = Perception(camera_config).process(frame, 0.0)
        assert result.plate_pose is not None and result.base_seen
        mm, deg = pose_errors(truth, result.plate_pose)
        translation.append(mm)
        rotation.append(deg)
        if result.ball is not None:
            ball_errors.append(np.linalg.norm(result.ball.position - ball) * 1000.0)
    assert np.median(translation) <= 1.0
    assert np.median(rotation) <= 0.2
    assert len(ball_errors) >= 12
    assert np.median(ball_errors) <= 1.0


def test_tag_ids_and_corner_order_match_the_layout(camera_config, renderer) -> None:
    frame = renderer.render(Scene(HOME), rng=np.random.default_rng(0))
    result = Perception(camera_config).process(frame, 0.0)
    assert sorted(s.id for s in result.sightings) == sorted(t.id for t in camera_config.tags)
    camera_from_base = np.linalg.inv(camera_config.base_from_camera)
    placements = camera_config.placements()
    for s in result.sightings:
        tag = placements[s.id]
        plate = camera_from_base if tag.plate == "base" else camera_from_base @ HOME.matrix()
        rvec = cv2.Rodrigues(plate[:3, :3])[0]
        expected, _ = cv2.projectPoints(corner_points(tag), rvec, plate[:3, 3],
                                        camera_config.camera_matrix, camera_config.dist_coeffs)
        assert np.abs(expected.reshape(-1, 2) - s.corners).max() < 0.5, s.id


def test_hidden_top_tags_mean_no_plate_pose_and_no_ball(camera_config, renderer) -> None:
    top = frozenset(t.id for t in camera_config.tags if t.plate == "top")
    frame = renderer.render(Scene(HOME, np.zeros(2), top), rng=np.random.default_rng(1))
    result = Perception(camera_config).process(frame, 0.0)
    assert result.base_seen
    assert result.top is None and result.plate_pose is None and result.ball is None


def test_hidden_base_tags_fall_back_to_the_calibrated_camera_pose(camera_config,
                                                                   renderer) -> None:
    base = frozenset(t.id for t in camera_config.tags if t.plate == "base")
    truth = Pose.from_mm_deg(30, -20, 300, 8, -6, 10)
    frame = renderer.render(Scene(truth, np.zeros(2), base), rng=np.random.default_rng(2))
    result = Perception(camera_config).process(frame, 0.0)
    assert not result.base_seen
    mm, deg = pose_errors(truth, result.plate_pose)
    assert mm < 2.0 and deg < 0.3


def test_no_ball_is_not_seen(camera_config, renderer) -> None:
    frame = renderer.render(Scene(HOME, None), rng=np.random.default_rng(3))
    result = Perception(camera_config).process(frame, 0.0)
    assert result.plate_pose is not None and result.ball is None


@pytest.mark.parametrize("lighting, sensor", [
    # nearly black: 3 grey levels between tag black and white under the noise of 2 (at 0.03,
    # 6 levels, the detector finds the tags in most noise draws, as a real one would)
    (Lighting(gain=0.015), Sensor()),
    (Lighting(), Sensor(blur_sigma=8.0)),  # badly out of focus
])
def test_dark_or_blurred_frames_report_nothing(camera_config, renderer, lighting,
                                               sensor) -> None:
    perception = Perception(camera_config)
    good = renderer.render(Scene(HOME, np.zeros(2)), rng=np.random.default_rng(4))
    assert perception.process(good, 0.0).plate_pose is not None
    bad = renderer.render(Scene(HOME, np.zeros(2)), lighting, sensor, np.random.default_rng(4))
    result = perception.process(bad, 1 / 90)
    assert result.plate_pose is None and result.ball is None
    published = perception.published
    assert published.stamp == 1 / 90 and published.plate_pose is None and published.ball is None


def test_each_publication_carries_the_plate_pose_of_every_frame_since_the_last(
        camera_config, renderer) -> None:
    """Published at every second frame (45 Hz), with the pose each of those frames measured:
    a frequency sweep reads the plate at the camera's 90 Hz; a frame that did not see the plate
    is there as None, not left out."""
    perception = Perception(camera_config)
    rng = np.random.default_rng(2)
    poses = [Pose.from_mm_deg(z_mm=276.5, roll_deg=r) for r in (0.0, 2.0, 4.0, 6.0)]
    dark = Lighting(gain=0.015)
    published = []
    for k, pose in enumerate(poses):
        frame = renderer.render(Scene(pose, np.zeros(2)), dark if k == 2 else Lighting(),
                                Sensor(), rng)
        results = perception.process(frame, k / 90)
        published.append(perception.published)
    assert published[0] is None and published[2] is published[1]
    first, second = published[1].plate_frames, published[3].plate_frames
    assert [f.stamp for f in first + second] == [k / 90 for k in range(4)]
    assert second[0].pose is None and second[1].pose == results.plate_pose
    for frame, truth in zip(first + second[1:], poses[:2] + poses[3:], strict=True):
        assert pose_errors(truth, frame.pose)[1] <= 0.2
