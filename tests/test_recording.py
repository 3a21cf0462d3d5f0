"""The recording reader: what it refuses in one line, and what it reads from a broken file."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.control.runner import run
from stewart_cli.errors import ConfigError
from stewart_cli.recording import Recorder, TruncatedRecordingWarning, read_recording
from stewart_cli.recording.schema import SCHEMA_VERSION

from clirun import stewart
from conftest import REPO
from runner_fakes import FakePlatform, Script


@pytest.fixture
def complete(config, tmp_path):
    """A finished 20 s run on the fake platform: 2000 commands, 600 joint states, sent in
    many batches (flushed every tick: the default, every 2 s of wall time, would send a run
    this quick in one)."""
    path = tmp_path / "complete.rrd"
    run(FakePlatform(config), Script(2000, joints=config.home_joints()),
        recorder=Recorder(path, "test", flush_every_s=0.0))
    return path


def _one_line_config_error(path, match):
    with pytest.raises(ConfigError, match=match) as caught:
        read_recording(path)
    assert caught.value.exit_code == 2 and "\n" not in str(caught.value)
    assert str(caught.value).startswith(str(path))


def test_a_file_that_is_not_a_recording_is_a_one_line_error(tmp_path):
    garbage = tmp_path / "notes.rrd"
    garbage.write_text("hello, these are not rerun bytes\n" * 20)
    _one_line_config_error(garbage, "not a recording")
    empty = tmp_path / "empty.rrd"
    empty.write_bytes(b"")
    _one_line_config_error(empty, "not a recording")
    _one_line_config_error(tmp_path / "missing.rrd", "no such recording")
    _one_line_config_error(tmp_path, "is a folder")


def test_a_rerun_file_that_is_not_ours_is_refused(tmp_path):
    import rerun as rr

    path = tmp_path / "other.rrd"
    rec = rr.RecordingStream("someone_else")
    rec.save(str(path))
    rec.log("points", rr.Points3D([[0, 0, 0]]))
    rec.flush()
    rec.disconnect()
    _one_line_config_error(path, "not a stewart recording")


def test_a_recording_from_a_newer_schema_is_refused(tmp_path):
    path = tmp_path / "future.rrd"
    recorder = Recorder(path, "test", {"schema_version": SCHEMA_VERSION + 1})
    recorder.begin()
    recorder.close()
    _one_line_config_error(path, "newer than this stewart-cli reads")


def test_a_truncated_recording_reads_what_it_holds_with_a_warning(complete, tmp_path):
    whole = read_recording(complete)
    assert not whole.truncated and whole.result["stopped_by"] == "done"
    data = complete.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(TruncatedRecordingWarning, match="stops mid-write"):
        partial = read_recording(cut)
    assert partial.truncated and partial.result is None
    assert partial.meta == whole.meta
    commands = partial.joint_commands()
    assert 0 < len(commands) < len(whole.joint_commands())
    assert np.array_equal(commands.values, whole.joint_commands().values[: len(commands)])


def test_entities_come_back_by_name_and_unknown_names_are_refused(complete):
    recording = read_recording(complete)
    assert "joints/angle_deg" in recording.entities
    assert recording.series("/joints/angle_deg").values.shape == (600, 6)
    assert len(recording.series("plate/commanded_mm_deg")) == 0  # known, not logged: empty
    assert np.isnan(recording.series("ball/position_mm").values).all()  # logged, not seen
    with pytest.raises(KeyError, match="joints/angles"):
        recording.series("joints/angles")


def test_a_killed_run_leaves_a_recording_the_reader_reads(tmp_path):
    """SIGKILL (no clean-up at all): the rows written so far, with a warning."""
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1"}
    process = subprocess.Popen([sys.executable, "-m", "stewart_cli", "--realtime", "--runs",
                                str(tmp_path), "demo"], cwd=REPO, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:  # polling, with a deadline, for rows on disk
            files = list(tmp_path.glob("*.rrd"))
            if files and files[0].stat().st_size > 20_000:
                break
            assert process.poll() is None
            time.sleep(0.05)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    (path,) = tmp_path.glob("*.rrd")
    with pytest.warns(TruncatedRecordingWarning):
        recording = read_recording(path)
    assert recording.result is None and recording.meta["kind"] == "demo"
    assert len(recording.joint_commands()) > 0
    assert json.loads(json.dumps(recording.meta))["command_line"].endswith("demo")


def test_an_interrupt_the_moment_the_file_appears_still_leaves_a_complete_recording(
        tmp_path, monkeypatch):
    """A signal handled right after rerun creates the file (before anything else of begin()
    runs): close() must still write meta/run and meta/result into it."""
    import rerun as rr

    save = rr.RecordingStream.save

    def save_then_interrupt(self, path, *args, **kwargs):
        save(self, path, *args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(rr.RecordingStream, "save", save_then_interrupt)
    path = tmp_path / "interrupted.rrd"
    recorder = Recorder(path, "test")
    with pytest.raises(KeyboardInterrupt):
        recorder.begin(command="demo")
    recorder.set_result(stopped_by="interrupted")
    recorder.close()
    recording = read_recording(path)
    assert recording.meta["command"] == "demo"
    assert recording.result["stopped_by"] == "interrupted"



def _runs_dir(tmp_path, kind):
    """A --runs folder of each kind that cannot take recordings."""
    if kind == "virtual":
        return Path("/proc")
    (tmp_path / "f").write_text("x")
    return tmp_path / "f" if kind == "file" else tmp_path / "f" / "runs"


@pytest.mark.parametrize(("kind", "reason"), [
    ("file", "is a file, not a folder"),
    ("under a file", "cannot write recordings there (not a directory)"),
    ("virtual", "cannot write recordings there (the file system there takes no new files)"),
])
def test_a_runs_folder_that_cannot_take_recordings_is_one_line(tmp_path, kind, reason):
    """/proc said "no such file or directory" of a folder that is plainly there."""
    from stewart_cli.recording.writer import check_runs_dir

    runs = _runs_dir(tmp_path, kind)
    if kind == "virtual" and not runs.is_dir():
        pytest.skip("no /proc on this system")
    if kind == "virtual" and os.geteuid() != 0:  # a user is refused before the file system
        reason = "cannot write recordings there (permission denied)"
    with pytest.raises(ConfigError) as caught:
        check_runs_dir(runs)
    assert str(caught.value).startswith(f"--runs {runs}: {reason}")
    assert "--no-record" in str(caught.value)


def test_every_key_a_run_writes_to_meta_run_is_in_recording_md(tmp_path):
    """docs/RECORDING.md's `meta/run` is how a reader learns what a recording holds: every
    run recorded `gains_set` (the gains set in the shell and not saved) and the section never
    named it."""
    result = stewart(["--calibration", str(REPO / "calibration"), "--runs", str(tmp_path),
                      "move", "--x", "5", "--json"])
    assert result.code == 0, result.stderr
    meta = read_recording(json.loads(result.stdout)["recording"], entities=()).meta
    doc = (REPO / "docs" / "RECORDING.md").read_text()
    section = doc.split("\n## `meta/run`\n", 1)[1].split("\n## ", 1)[0]
    assert [key for key in meta if f'"{key}"' not in section and f"`{key}`" not in section] == []


def test_two_runs_given_one_name_each_keep_their_recording(config, tmp_path):
    """Two terminals starting runs in the same second were both given <time>_scan.rrd (the
    name was free when each looked) and the later run's file replaced the other's: the name
    is claimed when the file is created, the second run takes <time>_scan_2.rrd."""
    path = tmp_path / "20261225T155814_scan.rrd"
    first, second = Recorder(path, "test"), Recorder(path, "test")
    run(FakePlatform(config), Script(3, joints=config.home_joints()), recorder=first)
    run(FakePlatform(config), Script(5, joints=config.home_joints()), recorder=second)
    assert (first.path, second.path) == (path, tmp_path / "20261225T155814_scan_2.rrd")
    assert [len(read_recording(r.path).joint_commands()) for r in (first, second)] == [3, 5]
