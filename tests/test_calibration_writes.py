"""What a calibration command in `stewart shell` shows as "previous" and what the session holds
after it writes: the file as it is when the command writes (an editor or another process may
have rewritten it since the session loaded it), and after the write, the new file."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from stewart_cli.cli.context import CliState
from stewart_cli.cli.shell_cmd import run_line
from stewart_cli.config import update_toml
from stewart_cli.geometry import Pose
from stewart_cli.session import SessionOptions
from stewart_cli.sim.render import Renderer, Scene

from learned_data import static_samples, write

EDITED_MM_PER_DEG = [0.12, 0.121, 0.122, 0.123, 0.124, 0.125]


def json_line(cli: CliState, line: str) -> dict:
    """One shell line with --json in the session ``cli``: its JSON object."""
    with CliRunner().isolation() as (out, err, *_):
        code = run_line(cli, f"{line} --json")
        assert code == 0, err.getvalue().decode()
        return json.loads(out.getvalue().decode().splitlines()[-1])


def test_calibrate_rigid_shows_the_map_the_file_holds_when_it_writes(
        tmp_path: Path, calibration_copy: Path) -> None:
    """The "before" columns were the session's map, loaded when the shell first used it:
    another process had rewritten platform.toml since, and the table hid what was replaced."""
    data = write(tmp_path / "d.parquet", static_samples(200, 21))
    cli = CliState(SessionOptions(calibration_dir=calibration_copy))
    loaded = json_line(cli, "config show")["struts"]["mm_per_deg"]
    assert loaded != EDITED_MM_PER_DEG
    update_toml(calibration_copy / "platform.toml", {("struts", "mm_per_deg"): EDITED_MM_PER_DEG},
                "another process")
    written = json_line(cli, f"calibrate rigid {data} --yes")
    assert written["written"] and written["previous"]["mm_per_deg"] == EDITED_MM_PER_DEG
    assert cli.session.config.struts.mm_per_deg == pytest.approx(written["mm_per_deg"], abs=1e-5)
    cli.close()


def test_calibrate_extrinsics_in_the_shell_reopens_the_platform_with_the_new_camera_pose(
        calibration_copy: Path, renderer: Renderer, tmp_path: Path) -> None:
    """Zero and rigid closed the shell's platform after writing; the camera writers did not,
    so its camera (the hardware stream, the twin's rendered camera) kept the old camera.toml
    until the shell was restarted."""
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), renderer.render(Scene(Pose.from_mm_deg(z_mm=276.5)),
                                            rng=np.random.default_rng(0)))
    cli = CliState(SessionOptions(calibration_dir=calibration_copy))
    before = cli.session.platform
    update_toml(calibration_copy / "camera.toml", {("extrinsics", "y_mm"): -500.0},
                "an editor")
    written = json_line(cli, f"calibrate extrinsics {image} --yes")
    assert written["written"] and written["previous"]["y_mm"] == -500.0
    assert not before.connected and cli.session.platform is not before
    cli.close()
