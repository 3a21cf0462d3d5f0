"""Camera calibration on rendered checkerboards, extrinsics from the base tags, the CLI."""

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from stewart_cli.cli.main import run
from stewart_cli.geometry import Pose
from stewart_cli.perception.calibration import calibrate_intrinsics
from stewart_cli.perception.camera_config import load_camera_config
from stewart_cli.sim.render import Scene

from conftest import CALIBRATION

BOARD = (9, 6)
SQUARE = 0.025


def _boards(renderer, folder: Path, count: int = 8) -> list[Path]:
    """Rendered checkerboard views at random tilts and distances (seeded)."""
    rng = np.random.default_rng(7)
    paths = []
    for k in range(count):
        rotation = Pose(roll=rng.uniform(-0.5, 0.5), pitch=rng.uniform(-0.5, 0.5),
                        yaw=rng.uniform(-0.3, 0.3)).rotation_matrix()
        board = np.eye(4)
        board[:3, :3] = rotation
        centre = np.array([(BOARD[0] - 1) / 2, (BOARD[1] - 1) / 2, 0.0]) * SQUARE
        board[:3, 3] = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.06, 0.06),
                                 rng.uniform(0.45, 0.6)]) - rotation @ centre
        path = folder / f"board{k}.png"
        cv2.imwrite(str(path), renderer.render_board(board, BOARD, SQUARE, rng=rng))
        paths.append(path)
    return paths


def test_calibrate_camera_recovers_focal_length_and_principal_point(camera_config, renderer,
                                                                    tmp_path) -> None:
    result = calibrate_intrinsics(_boards(renderer, tmp_path), BOARD, SQUARE)
    truth = camera_config.camera_matrix
    for (i, j) in ((0, 0), (1, 1), (0, 2), (1, 2)):
        assert result.camera_matrix[i, j] == pytest.approx(truth[i, j], rel=0.01)
    assert result.rms_px < 0.5


@pytest.fixture()
def calibration_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "calibration"
    shutil.copytree(CALIBRATION, folder)
    return folder


def test_calibrate_camera_names_the_views_it_skipped_and_keeps_the_distortions_digits(
        calibration_copy, renderer, tmp_path, capsys) -> None:
    """A coefficient of 8.3e-06 was written as 8e-06 (rounded to 6 decimals), and the table
    said "8 of 9 images" without saying which one had no board."""
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((720, 1280), 128, np.uint8))
    images = [*map(str, _boards(renderer, tmp_path)), str(blank)]
    code = run(["--calibration", str(calibration_copy), "calibrate", "camera", *images,
                "--board", f"{BOARD[0]}x{BOARD[1]}", "--square-mm", str(SQUARE * 1e3), "--yes",
                "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["written"] and data["skipped"] == [str(blank)]
    written = load_camera_config(calibration_copy).intrinsics.distortion
    assert written == pytest.approx(data["distortion"], rel=1e-5, abs=1e-9)  # JSON: 9 decimals


def test_calibrate_extrinsics_writes_the_camera_pose(calibration_copy, renderer, tmp_path,
                                                     capsys) -> None:
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), renderer.render(Scene(Pose.from_mm_deg(z_mm=276.5)),
                                            rng=np.random.default_rng(0)))
    text = (calibration_copy / "camera.toml").read_text()
    (calibration_copy / "camera.toml").write_text(text.replace("y_mm = -550.0", "y_mm = -500.0"))
    assert run(["--calibration", str(calibration_copy), "calibrate", "extrinsics", str(image),
                "--yes", "--json"]) == 0
    written = json.loads(capsys.readouterr().out)
    assert written["y_mm"] == pytest.approx(-550.0, abs=1.0)
    config = load_camera_config(calibration_copy)
    assert config.extrinsics.y_mm == pytest.approx(-550.0, abs=1.0)
    assert config.meta.produced_by.startswith("stewart calibrate extrinsics")
    assert "# in front of the platform" in (calibration_copy / "camera.toml").read_text()


def test_perceive_json_and_errors(renderer, tmp_path, capsys) -> None:
    image = tmp_path / "frame.png"
    truth = Pose.from_mm_deg(20, -10, 290, 5, -3, 8)
    cv2.imwrite(str(image), renderer.render(Scene(truth, np.array([0.04, -0.03])),
                                            rng=np.random.default_rng(0)))
    assert run(["--calibration", str(CALIBRATION), "perceive", str(image), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["plate_pose"]["z_mm"] == pytest.approx(290.0, abs=1.0)
    assert data["plate_pose"]["yaw_deg"] == pytest.approx(8.0, abs=0.2)
    assert data["ball_mm"] == pytest.approx([40.0, -30.0], abs=1.0)

    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((720, 1280), 90, np.uint8))
    assert run(["--calibration", str(CALIBRATION), "perceive", str(blank), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["plate_pose"] is None and data["ball_mm"] is None

    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    assert run(["--calibration", str(CALIBRATION), "perceive", str(broken)]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and str(broken) in err and "\n" not in err


def test_snapshot_annotates_an_image(renderer, tmp_path, capsys) -> None:
    image, out = tmp_path / "frame.png", tmp_path / "annotated.png"
    cv2.imwrite(str(image), renderer.render(Scene(Pose.from_mm_deg(z_mm=276.5), np.zeros(2)),
                                            rng=np.random.default_rng(0)))
    assert run(["--calibration", str(CALIBRATION), "camera", "snapshot", "-o", str(out),
                "--image", str(image), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["tag_ids"]) == 11 and data["ball_mm"] is not None
    annotated = cv2.imread(str(out))
    assert annotated.shape == (720, 1280, 3) and annotated[..., 2].max() == 255  # red marks


@pytest.mark.parametrize("board", ["0x6", "1x1", "-9x6", "2x6", "9x101", "100000x100000"])
def test_a_board_no_camera_could_detect_is_a_usage_error(calibration_copy, board,
                                                         capsys) -> None:
    """OpenCV's detector refuses fewer than 3 inner corners a side: that was an internal
    error (exit 1) with OpenCV's message, or numpy's for a negative count; a typo of a huge
    board was numpy's MemoryError for its 1e10 corners."""
    code = run(["--calibration", str(calibration_copy), "calibrate", "camera", "a.png",
                "--board", board, "--yes"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--board" in err and "at least 3 and at most 100" in err
    assert "\n" not in err
    assert "internal error" not in err


def test_views_of_another_size_than_the_camera_are_refused(calibration_copy, renderer,
                                                           tmp_path, capsys) -> None:
    """Half-size views fitted fx = 450 px into a camera.toml of 1280x720 frames, and passed
    every sanity check: the camera's frames were then read with half the focal length."""
    before = (calibration_copy / "camera.toml").read_text()
    images = []
    for path in _boards(renderer, tmp_path):
        small = tmp_path / f"small_{path.name}"
        cv2.imwrite(str(small), cv2.resize(cv2.imread(str(path)), (640, 360),
                                           interpolation=cv2.INTER_AREA))
        images.append(str(small))
    code = run(["--calibration", str(calibration_copy), "calibrate", "camera", *images, "--yes"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and images[0] in err and "640x360" in err and "1280x720" in err
    assert "nothing was written" in err and "\n" not in err
    assert (calibration_copy / "camera.toml").read_text() == before


def test_repeated_views_are_not_counted_as_views(calibration_copy, renderer, tmp_path,
                                                 capsys) -> None:
    """One view given three times was "intrinsics from 3 of 3 images": fx 640 px against the
    camera's 900, written with an RMS of 0.02 px."""
    first = _boards(renderer, tmp_path, count=1)[0]
    copy = tmp_path / "copy.png"
    shutil.copy(first, copy)
    before = (calibration_copy / "camera.toml").read_text()
    code = run(["--calibration", str(calibration_copy), "calibrate", "camera", str(first),
                str(first), str(copy), "--yes"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "found in 3 of 3 images, 2 of them repeating" in err
    assert (calibration_copy / "camera.toml").read_text() == before
    images = [str(p) for p in _boards(renderer, tmp_path)] + [str(copy)]
    assert run(["--calibration", str(calibration_copy), "calibrate", "camera", *images,
                "--yes", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert str(copy) in data["skipped"] and len(data["views"]) == 8
    assert data["skipped_why"][str(copy)] == f"the same view as {tmp_path / 'board0.png'}"


@pytest.mark.parametrize("seen", [(), (2,), (1, 3)])
def test_extrinsics_from_too_few_base_tags_are_refused(calibration_copy, renderer, tmp_path,
                                                      seen, capsys) -> None:
    """One base tag (2) was enough: the camera pose was written 7 mm and 0.6 deg off."""
    image = tmp_path / "frame.png"
    hidden = frozenset({0, 1, 2, 3, 4} - set(seen))
    cv2.imwrite(str(image), renderer.render(Scene(Pose.from_mm_deg(z_mm=276.5),
                                                  hidden_tags=hidden),
                                            rng=np.random.default_rng(0)))
    before = (calibration_copy / "camera.toml").read_text()
    code = run(["--calibration", str(calibration_copy), "calibrate", "extrinsics", str(image),
                "--yes"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and str(image) in err and f"only {len(seen)}" in err
    assert "at least 3" in err and "nothing was written" in err and "\n" not in err
    assert (calibration_copy / "camera.toml").read_text() == before


@pytest.mark.parametrize(("old", "new"), [("fx_px = 900.0", "fx_px = 3.6"),
                                          ("size_mm = 40.0", "size_mm = 0.04")])
def test_a_camera_file_no_pose_fits_is_a_calibration_error_not_opencvs(
        calibration_copy, renderer, tmp_path, old, new, capsys) -> None:
    """A focal length in mm (a 179 deg lens, which config check only warns of) or the tags'
    size in metres made OpenCV's SQPnP assert: an internal error (exit 1) from `calibrate
    extrinsics` and `perceive`. The extrinsics now say the tags were seen and what to check;
    `perceive` reports the plate as not seen."""
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), renderer.render(Scene(Pose.from_mm_deg(z_mm=276.5)),
                                            rng=np.random.default_rng(0)))
    path = calibration_copy / "camera.toml"
    path.write_text(path.read_text().replace(old, new))
    before = path.read_text()
    code = run(["--calibration", str(calibration_copy), "calibrate", "extrinsics", str(image),
                "--yes"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err, err
    assert "base tags 0 1 2 3 4 were detected, but no camera pose fits" in err
    assert "nothing was written" in err and path.read_text() == before
    assert run(["--calibration", str(calibration_copy), "perceive", str(image), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["base_seen"] is False


def test_extrinsics_say_which_base_tags_they_were_solved_from(calibration_copy, renderer,
                                                              tmp_path, capsys) -> None:
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), renderer.render(Scene(Pose.from_mm_deg(z_mm=276.5),
                                                  hidden_tags=frozenset({0})),
                                            rng=np.random.default_rng(0)))
    assert run(["--calibration", str(calibration_copy), "calibrate", "extrinsics", str(image),
                "--yes", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["tags"] == [1, 2, 3, 4] and data["rejected_tags"] == []


def test_snapshot_labels_its_axes_and_gives_the_pose_with_units(renderer, tmp_path,
                                                                monkeypatch) -> None:
    """The frame said only "base seen / plate seen / ball seen", and the two sets of axes
    (one drawn over the top plate, where the hidden base's origin projects) had no names."""
    import stewart_cli.perception.annotate as annotate_module

    written: list[str] = []
    put_text = cv2.putText
    monkeypatch.setattr(annotate_module.cv2, "putText",
                        lambda image, text, *a, **k: written.append(text)
                        or put_text(image, text, *a, **k))
    image, out = tmp_path / "frame.png", tmp_path / "annotated.png"
    truth = Pose.from_mm_deg(20, -10, 290, 5, -3, 8)
    cv2.imwrite(str(image), renderer.render(Scene(truth, np.array([0.03, -0.02])),
                                            rng=np.random.default_rng(0)))
    assert run(["--calibration", str(CALIBRATION), "camera", "snapshot", "-o", str(out),
                "--image", str(image)]) == 0
    assert {"base", "plate", "x", "y", "z"} <= set(written)
    plate = next(text for text in written if text.startswith("plate x "))
    assert " mm, roll " in plate and plate.endswith(" deg") and "z 290." in plate
    assert "ball x 30.0 y -20.0 mm (plate frame)" in written
    assert "base tags 0 1 2 3 4" in written
    assert "axes 80 mm: x red, y green, z blue" in written


def test_blurred_views_are_skipped_and_named(calibration_copy, renderer, tmp_path,
                                             capsys) -> None:
    """Six views blurred out of focus (sigma 12 px) were all used: fx 932 px against the
    camera's 900, cx 15 px off, an RMS of 0.29 px that passed, and written."""
    sharp = _boards(renderer, tmp_path)
    blurred = []
    for path in sharp[:6]:
        out = tmp_path / f"blurred_{path.name}"
        cv2.imwrite(str(out), cv2.GaussianBlur(cv2.imread(str(path)), (0, 0), 12))
        blurred.append(str(out))
    before = (calibration_copy / "camera.toml").read_text()
    code = run(["--calibration", str(calibration_copy), "calibrate", "camera", *blurred, "--yes"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "found in 6 of 6 images, 6 of them blurred" in err and "\n" not in err
    assert (calibration_copy / "camera.toml").read_text() == before
    assert run(["--calibration", str(calibration_copy), "calibrate", "camera",
                *map(str, sharp), blurred[0], "--yes", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["skipped"] == [blurred[0]] and len(data["views"]) == 8
    assert data["skipped_why"][blurred[0]].startswith("blurred: edges ")


def test_the_snapshot_legend_writes_no_negative_zero() -> None:
    """A pitch of -0.0025 deg was written "pitch -0.00 deg"."""
    from stewart_cli.perception.annotate import legend
    from stewart_cli.perception.pipeline import FrameResult

    result = FrameResult(0.0, (), None, None, Pose.from_mm_deg(0.0, -0.04, 270.0, 0.0, -0.0025,
                                                               0.001), None)
    plate = legend(result)[0]
    assert plate == "plate x 0.0 y 0.0 z 270.0 mm, roll 0.00 pitch 0.00 yaw 0.00 deg"


def test_an_uncalibrated_file_shows_no_previous_rms(calibration_copy, renderer, tmp_path,
                                                    capsys) -> None:
    """The table's previous RMS read "0.000" px, a perfect fit, for a file never calibrated
    (camera.toml: "0: not calibrated")."""
    images = [str(p) for p in _boards(renderer, tmp_path)]
    assert run(["--calibration", str(calibration_copy), "calibrate", "camera", *images,
                "--yes"]) == 0
    rms_row = next(line for line in capsys.readouterr().out.splitlines() if "RMS (px)" in line)
    assert "none (not calibrated)" in rms_row and "0.000" not in rms_row


def test_calibrate_camera_help_names_every_check_it_refuses_a_fit_by(capsys) -> None:
    """The README names four checks; the help named three (not the principal point)."""
    from stewart_cli.perception.camera_config import fit_problems

    assert any("principal point" in p for p in fit_problems(900, 900, 5000, 360, 0.1, 1280, 720))
    assert run(["calibrate", "camera", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "non-square pixels) unless --force, and a principal point off the image" in text
