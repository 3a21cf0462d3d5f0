"""Shared fixtures: the shipped calibration, its kinematics, the camera, a scratch calibration."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from stewart_cli.config import PlatformConfig, load_platform_config
from stewart_cli.kinematics.rigid import RigidKinematics
from stewart_cli.perception.camera_config import CameraConfig, load_camera_config
from stewart_cli.platform.shared_state import STATE_DIR_ENV
from stewart_cli.sim.render import Renderer

REPO = Path(__file__).resolve().parents[1]
CALIBRATION = REPO / "calibration"
# Subprocesses (`python -m stewart_cli`, the emulated bus) import this checkout's package, as
# the tests in-process do, not the editable install's, which may be another worktree's.
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO),
                                                         os.environ.get("PYTHONPATH")]))



def sdk_latency_calibration(tmp_path: Path) -> Path:
    """A calibration folder with the shipped platform.toml and the SDK's default 16 ms latency
    timer: the emulated bus shares two cores (and in-process the GIL) with the SDK's busy-poll."""
    from stewart_cli.config import update_toml

    folder = tmp_path / "calibration"
    folder.mkdir()
    shutil.copy(CALIBRATION / "platform.toml", folder / "platform.toml")
    update_toml(folder / "platform.toml", {("servos", "latency_timer_ms"): 16}, "tests")
    return folder
@pytest.fixture(autouse=True)
def state_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Each test its own e-stop latches and port locks (subprocesses inherit the variable)."""
    folder = tmp_path_factory.mktemp("state")
    monkeypatch.setenv(STATE_DIR_ENV, str(folder))
    return folder



@contextlib.contextmanager
def module_state_dir(factory: pytest.TempPathFactory) -> Iterator[None]:
    """What ``state_dir`` gives each test, for a module-scoped fixture's runs."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(STATE_DIR_ENV, str(factory.mktemp("state")))
        yield
@pytest.fixture(scope="session")
def config() -> PlatformConfig:
    return load_platform_config(CALIBRATION)


@pytest.fixture(scope="session")
def kinematics(config: PlatformConfig) -> RigidKinematics:
    return RigidKinematics(config)


@pytest.fixture
def calibration_copy(tmp_path: Path) -> Path:
    """A writable copy of the shipped calibration folder."""
    target = tmp_path / "calibration"
    shutil.copytree(CALIBRATION, target)
    return target


@pytest.fixture(scope="session")
def camera_config() -> CameraConfig:
    return load_camera_config(CALIBRATION)


@pytest.fixture(scope="session")
def renderer(camera_config: CameraConfig) -> Renderer:
    return Renderer(camera_config)
