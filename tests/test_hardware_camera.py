"""The hardware backend with a camera: recorded footage stands in for the live camera, the
servos are the emulated bus; observations come from the real perception pipeline."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from stewart_cli.cli.main import run
from stewart_cli.config import load_platform_config, update_toml
from stewart_cli.dynamixel.emulator import EmulatedBus
from stewart_cli.geometry import Pose
from stewart_cli.perception.camera_config import load_camera_config
from stewart_cli.perception.stream import CameraStream
from stewart_cli.platform.hardware import HardwarePlatform
from stewart_cli.platform.types import WallClock
from stewart_cli.sim.render import WEBCAM, Lighting, Scene

from conftest import CALIBRATION

FOOTAGE_POSE = Pose.from_mm_deg(12.0, -8.0, 280.0, 3.0, -2.0, 4.0)


@pytest.fixture(scope="module")
def footage(tmp_path_factory: pytest.TempPathFactory, renderer) -> Path:  # noqa: ANN001
    folder = tmp_path_factory.mktemp("footage")
    rng = np.random.default_rng(5)
    for i in range(12):
        image = renderer.render(Scene(FOOTAGE_POSE, np.array([0.02, 0.01])), Lighting.random(rng),
                                WEBCAM, rng)
        cv2.imwrite(str(folder / f"frame_{i:03d}.png"), image)
    return folder


@pytest.fixture
def calibration(tmp_path: Path) -> Path:
    folder = tmp_path / "calibration"
    shutil.copytree(CALIBRATION, folder)
    update_toml(folder / "platform.toml", {("servos", "latency_timer_ms"): 16}, "tests")
    return folder


def test_hardware_observations_come_from_the_camera(calibration: Path, footage: Path) -> None:
    config = load_platform_config(calibration)
    clock = WallClock()
    camera = CameraStream(str(footage), load_camera_config(calibration), clock)
    with EmulatedBus(config) as bus, HardwarePlatform(config, bus.port, camera,
                                                      clock) as platform:
        # Connecting waits for the camera's first publication: the first read sees the plate.
        observation = platform.observe()
    assert observation.plate_pose is not None
    error = observation.plate_pose.as_array() - FOOTAGE_POSE.as_array()
    assert np.all(np.abs(error[:3]) < 1e-3) and np.all(np.abs(error[3:]) < math.radians(0.2))
    assert observation.ball is not None and np.allclose(observation.ball, [0.02, 0.01], atol=2e-3)
    # The publication carries its frames' plate poses (a sweep reads the plate at 90 Hz).
    frames = observation.plate_frames
    assert len(frames) == 2 and frames[-1].stamp == observation.stamp
    assert frames[0].stamp < frames[1].stamp and frames[-1].pose == observation.plate_pose


def test_move_on_hardware_reports_the_camera_pose(calibration: Path, footage: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    with EmulatedBus(load_platform_config(calibration)) as bus:
        code = run(["--calibration", str(calibration), "--backend", "hardware", "--port",
                    bus.port, "--camera", str(footage), "--no-record", "move", "--pitch", "2",
                    "--json"])
    assert code == 0
    reached = json.loads(capsys.readouterr().out)["reached"]
    assert reached is not None and math.isclose(reached["x_mm"], 12.0, abs_tol=1.0)


@pytest.mark.parametrize("source", ["footage", "one image"])
def test_status_on_hardware_reports_the_camera_pose(calibration: Path, footage: Path,
                                                   capsys: pytest.CaptureFixture[str],
                                                   source: str) -> None:
    """One image is one frame of footage: published when the footage ends, not left waiting
    for the second frame of a 45 Hz publication (status said the plate was not seen)."""
    camera = footage if source == "footage" else sorted(footage.iterdir())[0]
    with EmulatedBus(load_platform_config(calibration)) as bus:
        code = run(["--calibration", str(calibration), "--backend", "hardware", "--port",
                    bus.port, "--camera", str(camera), "status", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    pose = json.loads(captured.out)["plate_pose"]
    assert pose is not None
    assert math.isclose(pose["x_mm"], 12.0, abs_tol=1.0)
    assert math.isclose(pose["z_mm"], 280.0, abs_tol=1.0)
    assert captured.err == ""


def test_a_camera_without_a_first_frame_in_time_is_not_seen(calibration: Path,
                                                            footage: Path) -> None:
    """A camera slower than the wait: start returns, and the plate is reported not seen."""
    slow = load_camera_config(calibration)
    slow = slow.model_copy(update={"image": slow.image.model_copy(update={"fps": 0.2})})
    camera = CameraStream(str(footage), slow, WallClock())
    try:
        camera.start(wait_s=0.05)
        assert camera.latest().plate_pose is None and camera.frames == 0
    finally:
        camera.stop()


def test_snapshot_on_hardware_takes_the_frame_from_the_camera_option(
        calibration: Path, footage: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "snap.png"
    code = run(["--calibration", str(calibration), "--backend", "hardware", "--camera",
                str(footage), "camera", "snapshot", "-o", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    data = json.loads(captured.out)
    assert data["source"] == f"camera {footage}"
    assert math.isclose(data["plate_pose"]["x_mm"], 12.0, abs_tol=1.0)
    assert data["ball_mm"] == pytest.approx([20.0, 10.0], abs=2.0)
    assert cv2.imread(str(out)).shape == (720, 1280, 3)


@pytest.mark.parametrize("damage", ["small", "corrupt"])
def test_footage_the_pipeline_cannot_read_is_one_line(calibration: Path, footage: Path,
                                                      tmp_path: Path, damage: str,
                                                      capfd: pytest.CaptureFixture[str]
                                                      ) -> None:
    folder = tmp_path / "footage"
    shutil.copytree(footage, folder)
    first = sorted(folder.iterdir())[0]
    if damage == "small":  # the camera delivers 640x480: another aspect, another size
        cv2.imwrite(str(first), np.zeros((480, 640), np.uint8))
        expected = "640x480 px frames, but the camera calibration is for 1280x720 px"
    else:
        first.write_bytes(first.read_bytes()[:2000])
        expected = "damaged or truncated image"
    with EmulatedBus(load_platform_config(calibration)) as bus:
        code = run(["--calibration", str(calibration), "--backend", "hardware", "--port",
                    bus.port, "--camera", str(folder), "status"])
    err = capfd.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: "), err
    assert expected in err and (str(folder) in err or str(first) in err)


def test_a_camera_that_cannot_open_is_one_line(calibration: Path,
                                               capfd: pytest.CaptureFixture[str]) -> None:
    with EmulatedBus(load_platform_config(calibration)) as bus:
        code = run(["--calibration", str(calibration), "--backend", "hardware", "--port",
                    bus.port, "--camera", "/dev/video97", "status"])
    err = capfd.readouterr().err  # fd 2: OpenCV's own [ WARN ] lines would show
    assert code == 6 and "camera /dev/video97: cannot open (no such device)" in err
    assert err.count("\n") == 1
    assert run(["--calibration", str(calibration), "camera", "snapshot", "-o",
                str(calibration / "x.png"), "--device", "/dev/video97"]) == 6
    err = capfd.readouterr().err
    assert err == "error: camera /dev/video97: cannot open (no such device)\n"


def test_a_truncated_video_is_one_line_and_nothing_native(calibration: Path, footage: Path,
                                                          tmp_path: Path,
                                                          capfd: pytest.CaptureFixture[str]
                                                          ) -> None:
    """OpenCV's AVI parser printed "Unexpected element. Expected: LIST. Got: ..." with the
    file's raw bytes on fd 2, above the error line."""
    video = tmp_path / "run.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (1280, 720))
    for frame in sorted(footage.iterdir())[:3]:
        writer.write(cv2.imread(str(frame)))
    writer.release()
    video.write_bytes(video.read_bytes()[:3000])
    code = run(["--calibration", str(calibration), "camera", "snapshot", "-o",
                str(tmp_path / "x.png"), "--device", str(video)])
    err = capfd.readouterr().err
    assert code == 6 and err == f"error: {video}: not a video OpenCV can read\n"


def test_one_image_file_is_footage_of_one_frame(calibration: Path, footage: Path,
                                                tmp_path: Path,
                                                capfd: pytest.CaptureFixture[str]) -> None:
    """A damaged image given as the camera said "delivered no frame" (exit 6), as if a device
    had failed, rather than what was wrong with the file."""
    frame = sorted(footage.iterdir())[0]
    out = tmp_path / "x.png"
    assert run(["--calibration", str(calibration), "camera", "snapshot", "-o", str(out),
                "--device", str(frame), "--json"]) == 0
    assert json.loads(capfd.readouterr().out)["plate_pose"] is not None
    broken = tmp_path / "broken.png"
    broken.write_bytes(frame.read_bytes()[:2000])
    code = run(["--calibration", str(calibration), "camera", "snapshot", "-o", str(out),
                "--device", str(broken)])
    err = capfd.readouterr().err
    assert code == 2 and err.startswith(f"error: {broken}: damaged or truncated image")
    assert err.count("\n") == 1


def test_a_camera_index_without_a_device_names_the_device_node(
        calibration: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """`--camera 7` said "unplugged, in use by another program, or no permission" when there
    is no /dev/video7 at all."""
    if not Path("/dev").is_dir() or Path("/dev/video97").exists():
        pytest.skip("needs Linux without a /dev/video97")
    code = run(["--calibration", str(calibration), "camera", "snapshot", "-o",
                str(calibration / "x.png"), "--device", "97"])
    err = capfd.readouterr().err
    assert code == 6 and err.count("\n") == 1
    assert "camera 97: cannot open (no such device: /dev/video97 does not exist" in err


def test_a_camera_from_the_environment_on_the_twin_names_the_variable(
        calibration: Path, monkeypatch: pytest.MonkeyPatch,
        capfd: pytest.CaptureFixture[str]) -> None:
    """With STEWART_CAMERA exported, every twin command said "Invalid value for --camera ...
    drop --camera", an option nobody had typed."""
    monkeypatch.setenv("STEWART_CAMERA", "0")
    assert run(["--calibration", str(calibration), "status"]) == 2
    err = capfd.readouterr().err
    assert err.startswith("error: Invalid value for STEWART_CAMERA: is for the hardware backend")
    assert "unset STEWART_CAMERA, or pass --backend hardware before the command" in err
    assert err.count("\n") == 1
    monkeypatch.delenv("STEWART_CAMERA")
    assert run(["--calibration", str(calibration), "--camera", "0", "status"]) == 2
    assert "drop --camera" in capfd.readouterr().err
