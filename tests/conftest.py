from pathlib import Path

import pytest

from stewart_cli.perception.camera_config import CameraConfig, load_camera_config
from stewart_cli.sim.render import Renderer

CALIBRATION = Path(__file__).resolve().parents[1] / "calibration"


@pytest.fixture(scope="session")
def camera_config() -> CameraConfig:
    return load_camera_config(CALIBRATION)


@pytest.fixture(scope="session")
def renderer(camera_config: CameraConfig) -> Renderer:
    return Renderer(camera_config)
