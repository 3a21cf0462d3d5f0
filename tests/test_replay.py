"""The replay library: run ids, dates, the reader's selective reads, the comparison, the replay
controller's schedule, the display check."""

from __future__ import annotations

import datetime as dt
import math
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.control.runner import Command, Tick, run
from stewart_cli.errors import ConfigError
from stewart_cli.recording import Recorder, TruncatedRecordingWarning, read_recording
from stewart_cli.replay.execute import Replay, difference, plan
from stewart_cli.replay.runs import list_runs, parse_since, resolve_run
from stewart_cli.replay.view import has_display

from runner_fakes import FakePlatform, Script


@pytest.fixture
def recorded(config, tmp_path: Path) -> Path:
    """A 3 s run on the fake platform: 300 commands, 90 joint states, a term."""
    path = tmp_path / "runs" / "20261215T100000_test.rrd"
    home = config.home_joints()

    def command(tick: Tick) -> Command:
        return Command(joints=home + 0.001 * tick.index, terms={"error_mm": 0.1 * tick.index},
                       done=tick.index >= 299)

    script = Script(300, dict.fromkeys(range(300), command))
    run(FakePlatform(config), script,
        recorder=Recorder(path, "test", {"started_utc": "2026-12-15T10:00:00+00:00"}))
    return path


def test_an_exact_name_wins_over_a_longer_name_it_prefixes(recorded: Path) -> None:
    folder = recorded.parent
    second = folder / "20261215T100000_test_2.rrd"
    shutil.copy(recorded, second)
    assert resolve_run(folder, "20261215T100000_test") == recorded
    assert resolve_run(folder, "20261215T100000_test.rrd") == recorded
    assert resolve_run(folder, "20261215T100000_test_") == second
    with pytest.raises(ConfigError, match="matches 2 runs") as caught:
        resolve_run(folder, "2026")
    assert caught.value.exit_code == 2
    (folder / "20261215T100000_test.view.rrd").write_bytes(b"RRF2")
    assert [e.id for e in list_runs(folder)] == [recorded.name, second.name]


def test_last_is_the_latest_start_not_the_latest_name(recorded: Path, config) -> None:
    later = recorded.parent / "00000000_renamed.rrd"  # sorts first by name, started later
    run(FakePlatform(config), Script(10, joints=config.home_joints()),
        recorder=Recorder(later, "test", {"started_utc": "2026-12-16T00:00:00+00:00"}))
    assert resolve_run(recorded.parent, "last") == later
    assert [e.id for e in list_runs(recorded.parent)] == [recorded.name, later.name]


def test_since_takes_dates_times_and_spans_back() -> None:
    now = dt.datetime(2026, 12, 15, 12, 0, tzinfo=dt.UTC)
    assert parse_since("2h", now) == dt.datetime(2026, 12, 15, 10, 0, tzinfo=dt.UTC)
    assert parse_since("7d", now) == dt.datetime(2026, 12, 8, 12, 0, tzinfo=dt.UTC)
    assert parse_since("2026-12-14", now) == dt.datetime(2026, 12, 14, tzinfo=dt.UTC)
    assert parse_since("2026-12-14T08:30+01:00", now) == dt.datetime(2026, 12, 14, 7, 30,
                                                                     tzinfo=dt.UTC)
    with pytest.raises(ValueError, match="30m, 2h, 7d"):
        parse_since("yesterday-ish", now)


def test_the_reader_reads_only_what_it_is_asked(recorded: Path) -> None:
    whole = read_recording(recorded)
    header = read_recording(recorded, entities=())
    assert header.meta == whole.meta and header.result == whole.result
    assert header.entities == {"meta/run", "meta/result"}
    with pytest.raises(KeyError, match="was not read"):
        header.joint_commands()
    part = read_recording(recorded, entities=["joints/commanded_deg", "controller"])
    assert np.array_equal(part.joint_commands().values, whole.joint_commands().values)
    assert set(part.terms()) == set(whole.terms()) != set()
    with pytest.raises(KeyError, match="was not read"):
        part.joint_states()
    with pytest.raises(KeyError, match="not an entity"):
        read_recording(recorded, entities=["joints/angles"])
    assert whole.store is not None and whole.store.recording_id == recorded.stem


def test_a_truncated_file_read_selectively_still_warns(recorded: Path, tmp_path: Path) -> None:
    data = recorded.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.warns(TruncatedRecordingWarning):
        partial = read_recording(cut, entities=["joints/commanded_deg"])
    commands = partial.joint_commands().values
    assert partial.truncated and partial.result is None and len(commands) > 0
    assert np.array_equal(commands, read_recording(recorded).joint_commands().values[
        :len(commands)])
    with pytest.raises(KeyError, match="was not read"):
        partial.joint_states()


def test_the_difference_is_new_minus_recorded_at_the_recorded_times() -> None:
    recorded_t = np.array([0.0, 0.5, 1.0, 1.5, 5.0])  # the last is after the new run
    recorded = np.column_stack([recorded_t * 2.0, np.zeros(5)])
    new_t = np.array([1.0, 0.0, 2.0])  # any order
    new = np.column_stack([new_t * 2.0 + 1.0, new_t])  # offset by 1 and a ramp
    found = difference(recorded_t, recorded, new_t, new, ("a", "b"))
    assert found is not None and found.samples == 4
    assert np.allclose(found.rms, [1.0, math.sqrt(np.mean(np.array([0, .5, 1, 1.5]) ** 2))])
    assert np.allclose(found.max, [1.0, 1.5])
    assert difference(recorded_t, recorded, np.array([9.0]), new[:1], ("a", "b")) is None


def test_the_replay_sends_each_command_on_its_tick_scaled_by_speed(recorded: Path,
                                                                   config) -> None:
    recording = read_recording(recorded)
    commands = recording.joint_commands()
    fast = plan(recording, config, speed=2.0)
    assert np.array_equal(fast.due, np.rint(commands.tick / 2.0))
    assert fast.end == round(recording.result["ended_s"] * 100.0 / 2.0)
    platform = FakePlatform(config)
    controller = Replay(fast)
    run(platform, controller)
    result = controller.result
    # two recorded commands fall due in each replay tick: the later one is sent
    assert result.sent == len(np.unique(fast.due)) and result.skipped == 300 - result.sent
    assert result.commands == 300


def test_the_display_check() -> None:
    import sys

    assert not has_display({"CI": "true", "DISPLAY": ":0"})
    if sys.platform.startswith("linux"):
        assert has_display({"DISPLAY": ":0"}) and has_display({"WAYLAND_DISPLAY": "wayland-0"})
        assert not has_display({})


@pytest.mark.parametrize(("script", "why"), [
    ("exit 1", "the viewer ended at once (exit 1)"), ("sleep 5", None)])
def test_a_viewer_that_ends_at_once_with_an_error_is_not_said_to_be_open(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, script: str, why: str | None) -> None:
    """`replay --view` with a DISPLAY and no X server behind it said 'opened in the rerun
    viewer': rerun had ended at once (exit 1, 'Failed to open connection to X server')."""
    from stewart_cli.replay import view

    viewer = tmp_path / "rerun"
    viewer.write_text(f"#!/bin/sh\n{script}\n")
    viewer.chmod(0o755)
    monkeypatch.setattr(shutil, "which", lambda name: str(viewer))
    files = view.ViewFiles(tmp_path / "a.rrd", tmp_path / "a.rbl", tmp_path / "a.view.rrd")
    assert view.open_viewer(files, wait_s=1.0) == why


def test_listing_a_folder_with_a_killed_run_warns_nothing(recorded: Path) -> None:
    data = recorded.read_bytes()
    (recorded.parent / "killed.rrd").write_bytes(data[: len(data) // 2])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        entries = list_runs(recorded.parent)
    assert {e.id: e.status for e in entries} == {recorded.name: "done", "killed.rrd": "truncated"}
