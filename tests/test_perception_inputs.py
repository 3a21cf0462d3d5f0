"""Whatever image a user hands `perceive` or `camera snapshot`: a result or one error line.

Tiny images and thin strips used to kill the process inside pupil-apriltags (a segfault, exit
139, nothing printed), so those run in a child process. Damaged files used to let libpng and
libjpeg print on file descriptor 2, which ``capfd`` sees and ``capsys`` would not. Any warning
(numpy's RuntimeWarnings included) fails these tests.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from stewart_cli.cli.main import run
from stewart_cli.errors import ConfigError
from stewart_cli.geometry import Pose
from stewart_cli.perception.camera_config import load_camera_config
from stewart_cli.perception.pipeline import Perception
from stewart_cli.sim.render import Renderer, Scene

from conftest import CALIBRATION

pytestmark = pytest.mark.filterwarnings("error")

HOME = Pose.from_mm_deg(z_mm=276.5)
def one_error_line(err: str, *parts: str) -> bool:
    return (err.startswith("error: ") and err.count("\n") == 1
            and all(p in err for p in parts))


@pytest.fixture(scope="module")
def frame_file(tmp_path_factory: pytest.TempPathFactory, renderer: Renderer) -> Path:
    path = tmp_path_factory.mktemp("frame") / "frame.png"
    cv2.imwrite(str(path), renderer.render(Scene(HOME, np.array([0.03, -0.02])),
                                           rng=np.random.default_rng(0)))
    return path


TINY = [(1, 1), (2, 2), (3, 3), (4, 4), (19, 19), (1, 40), (40, 1), (1280, 1), (1280, 2), (2, 720)]
BATCH = ("import json, sys; from stewart_cli.cli.main import run\n"
         "for args in json.loads(sys.argv[1]): print(run(args), flush=True)")


def test_images_too_small_for_a_tag_are_refused(tmp_path: Path) -> None:
    """Every size in one child process: a segfault there fails the test, not the test run."""
    cases, expected = [], []
    out = tmp_path / "out.png"
    for width, height in TINY:
        image = tmp_path / f"tiny_{width}x{height}.png"
        cv2.imwrite(str(image), np.full((height, width), 120, np.uint8))
        for args in (["perceive", str(image)],
                     ["camera", "snapshot", "-o", str(out), "--image", str(image)]):
            cases.append(["--calibration", str(CALIBRATION), *args])
            expected.append((str(image), f"{width}x{height} px"))
    result = subprocess.run([sys.executable, "-c", BATCH, json.dumps(cases)],
                            capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() == ["2"] * len(cases)
    lines = result.stderr.splitlines()
    assert len(lines) == len(cases), result.stderr
    for line, (name, size) in zip(lines, expected, strict=True):
        assert one_error_line(line + "\n", name, size, "smallest image a tag can be found in")
    assert not out.exists()


def test_the_tag_detector_never_hands_pupil_an_image_too_small_for_a_tag() -> None:
    code = ("import numpy as np; from pathlib import Path; "
            "from stewart_cli.perception.camera_config import load_camera_config; "
            "from stewart_cli.perception.tags import TagDetector; "
            f"d = TagDetector(load_camera_config(Path({str(CALIBRATION)!r}))); "
            "shapes = [(h, w) for h in (1, 2, 3, 4, 5, 19) for w in (1, 2, 4, 5, 300)]; "
            "print(sum(len(d.detect(np.full(s, 90, np.uint8))) for s in shapes))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0 and result.stdout.strip() == "0", result


def test_a_frame_at_another_resolution_is_read_with_scaled_intrinsics(
        camera_config, tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """640x360 is the calibrated 1280x720 binned: the pinhole scales with it. Read with the
    1280x720 intrinsics the pose came out half a metre off."""
    truth = Pose.from_mm_deg(10, -5, 285, 2, -1, 3)
    half = Renderer(camera_config.scaled_to(640, 360)).render(
        Scene(truth, np.array([0.02, 0.01])), rng=np.random.default_rng(3))
    image = tmp_path / "half.png"
    cv2.imwrite(str(image), half)
    assert run(["--calibration", str(CALIBRATION), "perceive", str(image), "--json"]) == 0
    data = json.loads(capfd.readouterr().out)
    assert data["image_px"] == [640, 360] and data["intrinsics_scale"] == 0.5
    pose = data["plate_pose"]
    assert pose is not None
    measured = np.array([pose["x_mm"], pose["y_mm"], pose["z_mm"]])
    assert np.linalg.norm(measured - truth.translation * 1000.0) < 5.0
    assert run(["--calibration", str(CALIBRATION), "perceive", str(image)]) == 0
    assert "intrinsics scaled by 0.5" in capfd.readouterr().out  # the table says so, too


def test_a_frame_of_another_aspect_ratio_is_refused(tmp_path: Path,
                                                    capfd: pytest.CaptureFixture[str]) -> None:
    image = tmp_path / "vga.png"
    cv2.imwrite(str(image), np.full((600, 800), 90, np.uint8))
    assert run(["--calibration", str(CALIBRATION), "perceive", str(image)]) == 2
    assert one_error_line(capfd.readouterr().err, str(image), "800x600 px", "aspect ratio")


def test_the_pipeline_refuses_a_frame_of_the_wrong_size(camera_config) -> None:
    with pytest.raises(Exception, match=r"640x360 px frames, but the camera calibration is for "
                                        r"1280x720 px"):
        Perception(camera_config).process(np.zeros((360, 640), np.uint8), 0.0)


def test_non_finite_intrinsics_are_refused_on_load_and_at_run_time(
        calibration_copy: Path, frame_file: Path, capfd: pytest.CaptureFixture[str]) -> None:
    path = calibration_copy / "camera.toml"
    text = path.read_text()
    line = text.splitlines().index("cx_px = 639.5") + 1
    path.write_text(text.replace("cx_px = 639.5", "cx_px = nan"))
    assert run(["--calibration", str(calibration_copy), "perceive", str(frame_file)]) == 2
    assert one_error_line(capfd.readouterr().err, f"camera.toml:{line}: intrinsics.cx_px",
                          "finite")
    config = load_camera_config(CALIBRATION)
    broken = config.model_copy(update={"intrinsics": config.intrinsics.model_copy(
        update={"fx_px": float("inf")})})
    for build in (Perception, Renderer):
        with pytest.raises(ConfigError, match="intrinsics are not finite"):
            build(broken)


def test_missing_files_and_folders_are_named(tmp_path: Path,
                                             capfd: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.png"
    assert run(["--calibration", str(CALIBRATION), "perceive", str(missing)]) == 2
    assert one_error_line(capfd.readouterr().err, str(missing), "no such image file")
    assert run(["--calibration", str(CALIBRATION), "perceive", str(tmp_path)]) == 2
    assert one_error_line(capfd.readouterr().err, str(tmp_path), "is a folder")


@pytest.mark.parametrize("damage", ["text", "truncated_png", "crc_png", "truncated_jpeg",
                                    "empty"])
def test_damaged_images_are_one_line_and_nothing_else_on_stderr(
        frame_file: Path, tmp_path: Path, damage: str,
        capfd: pytest.CaptureFixture[str]) -> None:
    png = frame_file.read_bytes()
    if damage == "text":
        path, data = tmp_path / "notes.png", b"this is not a picture\n"
    elif damage == "truncated_png":
        path, data = tmp_path / "cut.png", png[: len(png) // 2]
    elif damage == "crc_png":
        corrupt = bytearray(png)
        corrupt[200:210] = b"0123456789"  # inside the first IDAT chunk
        path, data = tmp_path / "crc.png", bytes(corrupt)
    elif damage == "truncated_jpeg":
        _, jpeg = cv2.imencode(".jpg", cv2.imread(str(frame_file)))
        path, data = tmp_path / "cut.jpg", jpeg.tobytes()[: len(jpeg) // 2]
    else:
        path, data = tmp_path / "empty.png", b""
    path.write_bytes(data)
    out = tmp_path / "annotated.png"
    for args in (["perceive", str(path)], ["camera", "snapshot", "-o", str(out), "--image",
                                           str(path)]):
        assert run(["--calibration", str(CALIBRATION), *args]) == 2, args
        err = capfd.readouterr().err
        assert one_error_line(err, str(path)), err
    assert not out.exists()


@pytest.mark.parametrize("name, expected", [
    ("x.txt", "cannot write an image with suffix '.txt'"),
    ("noext", "cannot write an image with no suffix"),
    ("missing/x.png", "does not exist"),
    (".", "is a folder"),
])
def test_snapshot_outputs_that_cannot_be_written(frame_file: Path, tmp_path: Path, name: str,
                                                 expected: str,
                                                 capfd: pytest.CaptureFixture[str]) -> None:
    output = tmp_path / name
    for flag in ("-o", "--raw"):
        args = ["--calibration", str(CALIBRATION), "camera", "snapshot", "--image",
                str(frame_file), "-o", str(output if flag == "-o" else tmp_path / "ok.png")]
        if flag == "--raw":
            args += ["--raw", str(output)]
        assert run(args) == 2
        assert one_error_line(capfd.readouterr().err, str(output), expected)
    assert not (tmp_path / "ok.png").exists()  # refused before any work


def test_snapshot_writes_raw_and_annotated_frames(frame_file: Path, tmp_path: Path,
                                                  capfd: pytest.CaptureFixture[str]) -> None:
    out, raw = tmp_path / "a.jpg", tmp_path / "raw.png"
    assert run(["--calibration", str(CALIBRATION), "camera", "snapshot", "--image",
                str(frame_file), "-o", str(out), "--raw", str(raw), "--json"]) == 0
    captured = capfd.readouterr()
    assert captured.err == ""
    data = json.loads(captured.out)
    assert data["status"] == "ok" and data["ball_mm"] == pytest.approx([30.0, -20.0], abs=1.0)
    assert np.array_equal(cv2.imread(str(raw), cv2.IMREAD_UNCHANGED),
                          cv2.imread(str(frame_file), cv2.IMREAD_UNCHANGED))
    assert cv2.imread(str(out)).shape == (720, 1280, 3)



def test_a_snapshot_says_where_its_raw_frame_went(frame_file: Path, tmp_path: Path,
                                                 capfd: pytest.CaptureFixture[str]) -> None:
    """Without --json the README's `camera snapshot -o annotated.png --raw raw.png` named only
    the annotated file; the raw one was written unannounced."""
    out, raw = tmp_path / "annotated.png", tmp_path / "raw.png"
    assert run(["--calibration", str(CALIBRATION), "camera", "snapshot", "--image",
                str(frame_file), "-o", str(out), "--raw", str(raw)]) == 0
    assert capfd.readouterr().out.splitlines() == [
        f"{out}: annotated frame from {frame_file}", f"{raw}: the same frame, unannotated"]

@pytest.mark.parametrize("kind", ["rgba", "u16", "palette"])
def test_other_pixel_formats_are_read(frame_file: Path, tmp_path: Path, kind: str,
                                      capfd: pytest.CaptureFixture[str]) -> None:
    grey = cv2.imread(str(frame_file), cv2.IMREAD_GRAYSCALE)
    path = tmp_path / f"{kind}.png"
    if kind == "rgba":
        cv2.imwrite(str(path), cv2.cvtColor(grey, cv2.COLOR_GRAY2BGRA))
    elif kind == "u16":
        cv2.imwrite(str(path), grey.astype(np.uint16) * 257)
    else:
        from PIL import Image

        Image.fromarray(grey).convert("P").save(path)
    assert run(["--calibration", str(CALIBRATION), "perceive", str(path), "--json"]) == 0
    captured = capfd.readouterr()
    assert captured.err == ""
    assert json.loads(captured.out)["ball_mm"] == pytest.approx([30.0, -20.0], abs=1.0)


@pytest.mark.parametrize("flag", ["--raw", "--image"])
def test_snapshot_refuses_to_write_the_annotated_frame_over_another_image(
        frame_file: Path, tmp_path: Path, flag: str, capfd: pytest.CaptureFixture[str]) -> None:
    """`-o a.png --raw a.png` wrote the raw frame over the annotated one and still printed
    "a.png: annotated frame"; `--image a.png -o a.png` replaced the frame with its drawing."""
    target = tmp_path / "a.png"
    target.write_bytes(frame_file.read_bytes())
    args = ["--calibration", str(CALIBRATION), "camera", "snapshot", "-o", str(target),
            flag, str(target)]
    if flag == "--raw":
        args += ["--image", str(frame_file)]
    assert run(args) == 2
    assert one_error_line(capfd.readouterr().err, str(target), f"also the {flag} file")
    assert target.read_bytes() == frame_file.read_bytes()


def test_snapshot_help_says_the_twin_is_rendered_without_a_device() -> None:
    """The help said "else device 0": on the twin a snapshot without --device renders the
    plate, and opens no device."""
    from typer.testing import CliRunner

    from stewart_cli.cli.app import app

    text = " ".join(CliRunner().invoke(app, ["camera", "snapshot", "--help"]).output.split())
    assert "on sim the twin's plate, rendered" in text and "else device 0" not in text
