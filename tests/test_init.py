"""`stewart init`: the shipped default calibration, and running from anywhere with it."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from stewart_cli.data import CALIBRATION_FILES

from clirun import stewart
from conftest import CALIBRATION, REPO


def test_init_writes_exactly_the_repository_calibration(tmp_path):
    """Also what keeps the package's copy and calibration/ from drifting apart."""
    folder = tmp_path / "cal"
    result = stewart(["init", str(folder), "--json"])
    assert result.code == 0, result.stderr
    assert json.loads(result.stdout) == {"status": "ok", "folder": str(folder),
                                         "files": list(CALIBRATION_FILES), "kept": []}
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        p.name for p in (*CALIBRATION.glob("*.toml"), *CALIBRATION.glob("*.npz")))
    for name in CALIBRATION_FILES:
        assert (folder / name).read_bytes() == (CALIBRATION / name).read_bytes(), name


def test_init_refuses_to_overwrite_without_force(tmp_path):
    folder = tmp_path / "cal"
    assert stewart(["init", str(folder)]).code == 0
    (folder / "platform.toml").write_text("# calibrated by hand\n")
    refused = stewart(["init", str(folder)])
    assert refused.code == 2 and refused.stderr.count("\n") == 1
    assert "already holds platform.toml, camera.toml, sim.toml" in refused.stderr
    assert "--force" in refused.stderr
    assert (folder / "platform.toml").read_text() == "# calibrated by hand\n"
    assert stewart(["init", str(folder), "--force"]).code == 0
    assert (folder / "platform.toml").read_bytes() == (CALIBRATION / "platform.toml").read_bytes()


def test_init_adds_only_the_missing_files_to_a_calibrated_folder(tmp_path):
    """A folder from before control.toml existed gains it; its calibrated files stay."""
    folder = tmp_path / "cal"
    assert stewart(["init", str(folder)]).code == 0
    (folder / "platform.toml").write_text("# calibrated by hand\n")
    (folder / "control.toml").unlink()
    result = stewart(["init", str(folder), "--json"])
    assert result.code == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["files"] == ["control.toml"] and "platform.toml" in data["kept"]
    assert (folder / "platform.toml").read_text() == "# calibrated by hand\n"
    assert (folder / "control.toml").read_bytes() == (CALIBRATION / "control.toml").read_bytes()


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_init_refuses_a_folder_where_a_calibration_file_goes(tmp_path, force):
    """A folder named platform.toml was "kept" (exit 0), leaving a calibration folder no
    command could read; with --force the error named the folder, not the file in the way."""
    (tmp_path / "platform.toml").mkdir()
    result = stewart(["init", str(tmp_path), *force])
    assert result.code == 2 and result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith(f"error: {tmp_path / 'platform.toml'}: is a folder, not a "
                                    "calibration file; nothing was written")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["platform.toml"]


def test_init_writes_into_the_calibration_option_by_default(tmp_path):
    folder = tmp_path / "elsewhere"
    result = stewart(["--calibration", str(folder), "init"])
    assert result.code == 0 and f"--calibration {folder} demo" in " ".join(result.stdout.split())
    assert sorted(p.name for p in folder.iterdir()) == sorted(CALIBRATION_FILES)


@pytest.mark.parametrize("command", [["ik", "--x", "5"], ["move", "--x", "5"], ["status"],
                                     ["demo"], ["home", "--json"]])
def test_without_a_calibration_folder_commands_say_to_run_init(tmp_path, monkeypatch,
                                                               command):
    monkeypatch.chdir(tmp_path)
    result = stewart(command)
    assert result.code == 2 and result.stderr.count("\n") == 1, result.stderr
    assert result.stderr.startswith("error: calibration: no calibration folder; run "
                                    "'stewart init'")
    assert "--calibration DIR" in result.stderr
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").iterdir())


def test_a_fresh_install_runs_init_then_demo_from_an_empty_folder(tmp_path):
    """Build the wheel from a copy of the sources, install it alone into a folder that comes
    first on the path, and run from an empty folder outside the repository."""
    source = tmp_path / "source"
    shutil.copytree(REPO / "stewart_cli", source / "stewart_cli",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source / name)
    wheels, site, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "work"
    work.mkdir()
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels),
                    str(source)], check=True, capture_output=True, timeout=300)
    (wheel,) = wheels.glob("stewart_cli-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    env = {**os.environ, "PYTHONPATH": str(site)}

    def stewart_installed(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "stewart_cli", *args], cwd=work, env=env,
                              capture_output=True, text=True, timeout=300)

    where = subprocess.run([sys.executable, "-c", "import stewart_cli; print(stewart_cli.__file__)"
                            ], cwd=work, env=env, capture_output=True, text=True, check=True)
    assert where.stdout.startswith(str(site))  # the installed copy, not the repository
    missing = stewart_installed("demo")
    assert missing.returncode == 2 and "stewart init" in missing.stderr
    init = stewart_installed("init", "cal")
    assert init.returncode == 0, init.stderr
    demo = stewart_installed("--calibration", "cal", "demo", "--json")
    assert demo.returncode == 0, demo.stderr
    data = json.loads(demo.stdout)
    assert data["status"] == "ok" and len(data["moves"]) == 10
    assert (work / data["recording"]).is_file()
