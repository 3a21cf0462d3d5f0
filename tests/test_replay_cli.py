"""`stewart runs`, `replay` and `report` from the command line: every kind of run on main
replays and reports; a twin run replayed on the twin reproduces itself; bad files and ids are
one-line errors."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from stewart_cli.config import update_toml
from stewart_cli.recording import Recorder, read_recording, schema, writer
from stewart_cli.recording.schema import SCHEMA_VERSION

from clirun import assert_contract, stewart, stewart_process
from conftest import CALIBRATION, REPO, module_state_dir

SERVO_TICK_DEG = 360.0 / 4096 + 1e-6  # one tick, as the recording rounds it (to 1e-7 deg)


def ok(args: list[str]) -> dict:
    result = stewart(args)
    data = assert_contract(result, args)
    assert result.code == 0, result.stderr
    return data


def fails(args: list[str], code: int, match: str) -> str:
    result = stewart(args)
    assert_contract(result, args)
    assert result.code == code, result.stderr
    assert match in result.stderr, result.stderr
    return result.stderr


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One run of each kind on main (move, home, demo; the demo with seed 7 and struts worn
    120 h), in one folder, flushed every tick (a run this quick would otherwise go to the file
    in one send at its end, and half of it would hold nothing to replay)."""
    folder = tmp_path_factory.mktemp("runs")
    with module_state_dir(tmp_path_factory), pytest.MonkeyPatch.context() as patch:
        patch.setattr(writer, "FLUSH_EVERY_S", 0.0)
        made = {"move": ok(["--runs", str(folder), "move", "--x", "10", "--roll", "3",
                            "--json"]),
                "home": ok(["--runs", str(folder), "home", "--json"]),
                "demo": ok(["--runs", str(folder), "--seed", "7", "--wear-hours", "120", "demo",
                            "--json"])}
    return {"folder": folder, **{kind: Path(data["recording"]) for kind, data in made.items()},
            "printed": made}


def test_runs_lists_every_run_with_its_headline(runs: dict) -> None:
    data = ok(["--runs", str(runs["folder"]), "runs", "--json"])
    listed = {row["kind"]: row for row in data["runs"]}
    assert set(listed) == {"move", "home", "demo"} and data["count"] == 3
    move, demo = listed["move"], listed["demo"]
    assert move["id"] == runs["move"].name and move["status"] == "done"
    assert move["backend"] == "sim" and move["command_line"].endswith("move --x 10 --roll 3 "
                                                                        "--json")
    error = runs["printed"]["move"]["error"]
    assert move["headline"]["max_pos_error_mm"] == pytest.approx(
        max(abs(error[a]) for a in ("x_mm", "y_mm", "z_mm")), abs=1e-4)
    worst = runs["printed"]["demo"]["worst_error"]
    assert demo["headline"]["max_rot_error_deg"] == pytest.approx(
        max(worst[a] for a in ("roll_deg", "pitch_deg", "yaw_deg")), abs=1e-4)
    assert demo["headline"]["moves"] == 10 and demo["duration_s"] > 5
    only = ok(["--runs", str(runs["folder"]), "runs", "--command", "demo", "--json"])
    assert [row["kind"] for row in only["runs"]] == ["demo"]
    assert ok(["--runs", str(runs["folder"]), "runs", "--since", "2h", "--json"])["count"] == 3
    assert ok(["--runs", str(runs["folder"]), "runs", "--since", "2999-01-01",
               "--json"])["count"] == 0
    fails(["--runs", str(runs["folder"]), "runs", "--since", "soon"], 2, "--since")
    text = stewart(["--runs", str(runs["folder"]), "runs"]).stdout
    assert runs["demo"].stem in text and "demo" in text
    absent = stewart(["--runs", str(runs["folder"] / "typo"), "runs"])
    assert absent.code == 0 and "the folder does not exist" in " ".join(absent.stdout.split())
    assert "does not exist" not in stewart(["--runs", str(runs["folder"]), "runs", "--since",
                                            "2999-01-01"]).stdout
    # a command no run is of (a typo, or a command that records nothing) names what they are
    typo = stewart(["--runs", str(runs["folder"]), "runs", "--command", "dmeo"])
    assert typo.code == 0
    assert "(no dmeo run; its runs are of: demo, home, move)" in " ".join(typo.stdout.split())
    later = stewart(["--runs", str(runs["folder"]), "runs", "--command", "demo", "--since",
                     "2999-01-01"])
    assert "its runs are of" not in later.stdout  # there are demos, only not since then


@pytest.mark.parametrize("kind", ["move", "home", "demo"])
def test_each_kind_replays_with_its_result_calibration_and_loop(runs: dict, kind: str) -> None:
    data = ok(["--runs", str(runs["folder"]), "replay", runs[kind].name, "--json"])
    recording = read_recording(runs[kind])
    assert data["id"] == runs[kind].name and data["run"]["kind"] == kind
    assert data["result"]["stopped_by"] == "done" and not data["truncated"]
    assert data["calibration"]["differs"] is False
    assert set(data["calibration"]["files"]) == {p.name for p in CALIBRATION.glob("*.toml")}
    assert data["loop"]["ticks"] == recording.result["loop"]["ticks"]
    assert data["rows"]["commands"] == len(recording.joint_commands())
    assert data["faults"] == []
    printed = runs["printed"][kind]
    moves = data["metrics"]["moves"]
    errors = [m["error"] for m in printed["moves"]] if kind == "demo" else [printed["error"]]
    assert [m["error"] for m in moves] == errors


def test_run_ids_are_names_prefixes_and_last(runs: dict) -> None:
    folder = str(runs["folder"])
    by_stem = ok(["--runs", folder, "replay", runs["demo"].stem, "--json"])
    assert by_stem["id"] == runs["demo"].name
    prefix = runs["demo"].name[: runs["demo"].name.index("_demo") + 3]
    assert ok(["--runs", folder, "replay", prefix, "--json"])["id"] == runs["demo"].name
    assert ok(["--runs", folder, "replay", "last", "--json"])["id"] == runs["demo"].name
    by_path = ok(["replay", str(runs["move"]), "--json"])
    assert by_path["id"] == runs["move"].name
    fails(["--runs", folder, "replay", "2", "--json"], 2, "matches 3 runs")
    fails(["--runs", folder, "replay", "19990101", "--json"], 2, "no run '19990101'")
    fails(["--runs", folder, "report", "nothing-like-it"], 2, "no run")


def test_a_twin_run_replayed_on_the_twin_reproduces_its_measured_joints(runs: dict,
                                                                        tmp_path: Path) -> None:
    """Same seed and wear (taken from the recording: 7, 120 h), same calibration: within one
    servo tick."""
    args = ["--runs", str(tmp_path), "replay", str(runs["demo"]), "--execute", "--json"]
    execute = ok(args)["execute"]
    assert execute["seed"] == 7 and execute["wear_hours"] == 120.0
    assert execute["backend"] == "sim" and not execute["approach"]
    recorded = read_recording(runs["demo"])
    assert execute["commands"] == execute["sent"] == len(recorded.joint_commands())
    joints = execute["joints"]
    assert joints["samples"] == len(recorded.joint_states().t)
    assert max(joints["max_deg"].values()) <= SERVO_TICK_DEG
    assert max(execute["pose"]["max"].values()) < 1e-6  # the same camera noise, too
    new = read_recording(execute["recording"])
    assert new.meta["kind"] == "replay" and new.meta["replay_of"] == runs["demo"].name
    assert new.meta["seed"] == 7 and new.meta["wear_hours"] == 120.0
    # the new recording's own measured joints, compared here independently of the controller
    a, b = recorded.joint_states(), new.joint_states()
    assert len(a.t) == len(b.t) and np.allclose(a.t, b.t, atol=1e-9)
    assert np.max(np.abs(a.angles - b.angles)) <= 2 * math.pi / 4096
    # and the replay run lists and replays as a kind of its own
    listed = ok(["--runs", str(tmp_path), "runs", "--json"])["runs"]
    assert listed[0]["kind"] == "replay" and listed[0]["headline"]["of"] == runs["demo"].name
    assert listed[0]["headline"]["max_joint_diff_deg"] <= SERVO_TICK_DEG


def test_another_seed_is_another_twin(runs: dict, tmp_path: Path) -> None:
    """--seed given on the command line replaces the recorded one (the seed matters)."""
    execute = ok(["--runs", str(tmp_path), "--seed", "8", "replay", str(runs["demo"]),
                  "--execute", "--json"])["execute"]
    assert execute["seed"] == 8
    assert max(execute["pose"]["max"].values()) > 1e-3


def test_a_replay_from_elsewhere_moves_to_the_recorded_start_first(tmp_path: Path) -> None:
    """A move recorded in a shell after another move starts away from home: the replay on a
    fresh twin approaches its start, then ends where the recording ended."""
    script = "move --z 290\nmove --x 15 --json\n"
    result = stewart(["--runs", str(tmp_path / "runs"), "shell"], stdin=script)
    assert result.code == 0, result.stderr
    second = sorted((tmp_path / "runs").glob("*_move*.rrd"))[-1]
    execute = ok(["--runs", str(tmp_path / "replays"), "replay", str(second), "--execute",
                  "--json"])["execute"]
    assert execute["approach"] is True
    recorded = read_recording(second).joint_states().angles[-1]
    replayed = read_recording(execute["recording"]).joint_states().angles[-1]
    assert np.max(np.abs(np.degrees(recorded - replayed))) < 0.5


def test_replay_checks_every_command_and_the_speed_before_anything_moves(
        runs: dict, tmp_path: Path, calibration_copy: Path) -> None:
    update_toml(calibration_copy / "platform.toml", {("limits", "joint_max_deg"): 200.0},
                "tests")
    folder = tmp_path / "replays"
    fails(["--calibration", str(calibration_copy), "--runs", str(folder), "replay",
           str(runs["demo"]), "--execute"], 3, "outside [0.0, 200.0] deg; nothing was sent")
    fails(["--runs", str(folder), "replay", str(runs["demo"]), "--execute", "--speed", "2"], 3,
          "above the calibrated")
    assert not folder.exists() or not list(folder.glob("*.rrd"))
    fails(["replay", str(runs["demo"]), "--speed", "0.5"], 2, "only applies to --execute")
    fails(["replay", str(runs["demo"]), "--execute", "--backend", "hardware"], 2, "--yes")
    fails(["replay", str(runs["demo"]), "--execute", "--speed", "9"], 2, "--speed")
    changed = ok(["--calibration", str(calibration_copy), "replay", str(runs["demo"]),
                  "--json"])["calibration"]
    assert changed["differs"] and changed["files"]["platform.toml"] == "changed"
    assert changed["files"]["sim.toml"] == "same"
    # the export holds the calibration the run recorded: replay with it, as it was
    ok(["replay", str(runs["demo"]), "--export", "csv", str(tmp_path / "export")])
    recorded = tmp_path / "export" / "calibration"
    again = ok(["--calibration", str(recorded), "replay", str(runs["demo"]), "--json"])
    assert again["calibration"]["differs"] is False


def test_replay_at_half_speed_takes_twice_as_long(runs: dict, tmp_path: Path) -> None:
    execute = ok(["--runs", str(tmp_path), "replay", str(runs["move"]), "--execute", "--speed",
                  "0.5", "--json"])["execute"]
    recorded = read_recording(runs["move"]).result
    new = read_recording(execute["recording"]).result
    duration = recorded["ended_s"] - recorded["started_s"]
    assert new["ended_s"] - new["started_s"] == pytest.approx(2 * duration, abs=0.011)
    assert execute["speed"] == 0.5 and execute["sent"] == execute["commands"]


def test_export_writes_every_timeline_with_units(runs: dict, tmp_path: Path) -> None:
    recording = read_recording(runs["demo"])
    for fmt in ("csv", "parquet"):
        data = ok(["replay", str(runs["demo"]), "--export", fmt, str(tmp_path / fmt), "--json"])
        names = {str(Path(f).relative_to(tmp_path / fmt)) for f in data["export"]["files"]}
        assert {f"{t}.{fmt}" for t in ("commands", "commanded_poses", "ticks", "joint_states",
                                       "observations", "plate_frames", "events")} | {
            "run.json"} | {
            f"calibration/{p.name}" for p in CALIBRATION.glob("*.toml")} == names
        read = pacsv.read_csv if fmt == "csv" else pq.read_table
        commands = read(tmp_path / fmt / f"commands.{fmt}")
        assert commands.column_names == ["t_s", "tick", *(f"j{i}_deg" for i in range(1, 7))]
        assert np.allclose(commands.column("j3_deg").to_numpy(),
                           np.degrees(recording.joint_commands().values[:, 2]))
        states = read(tmp_path / fmt / f"joint_states.{fmt}")
        assert "velocity_j1_deg_s" in states.column_names
        assert "current_j6_a" in states.column_names
        assert np.allclose(states.column("angle_j2_deg").to_numpy(),
                           np.degrees(recording.joint_states().angles[:, 1]))
        observations = read(tmp_path / fmt / f"observations.{fmt}")
        assert observations.num_rows == len(recording.observations().t)
        assert "plate_z_mm" in observations.column_names
        assert "ball_vx_mm_s" in observations.column_names
        # Every frame's plate pose: twice the published observations' rate (90 Hz, 45 Hz).
        frames = read(tmp_path / fmt / f"plate_frames.{fmt}")
        assert frames.column_names == ["t_s", *schema.POSE_COLUMNS]
        assert frames.num_rows == pytest.approx(2 * observations.num_rows, abs=2)
        ticks = read(tmp_path / fmt / f"ticks.{fmt}")
        assert ticks.num_rows == recording.result["loop"]["ticks"]
        assert "lateness_ms" in ticks.column_names
        run = json.loads((tmp_path / fmt / "run.json").read_text())
        assert run["meta"] == recording.meta and run["result"] == recording.result
        assert run["truncated"] is False
    fails(["replay", str(runs["demo"]), "--export", "xlsx", str(tmp_path)], 2, "csv, parquet")


def test_export_never_mixes_with_what_its_folder_holds(runs: dict, tmp_path: Path) -> None:
    """A second export into the same folder would leave the first run's tables beside the
    second's (a move has no table a demo's ball filled): refused unless --force, which removes
    only what the earlier export wrote."""
    out = tmp_path / "tables"
    ok(["replay", str(runs["demo"]), "--export", "csv", str(out)])
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    fails(["replay", str(runs["move"]), "--export", "csv", str(out)], 2, "pass --force")
    demo = read_recording(runs["demo"]).meta
    assert json.loads((out / "run.json").read_text())["meta"] == demo
    data = ok(["replay", str(runs["move"]), "--export", "parquet", str(out), "--force",
               "--json"])
    assert not list(out.glob("*.csv"))
    assert {p.name for p in out.iterdir()} == {
        Path(f).relative_to(out).parts[0] for f in data["export"]["files"]} | {"notes.txt"}
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "run.json").read_text())["meta"] == read_recording(runs["move"]).meta
    other = tmp_path / "other"
    other.mkdir()
    (other / "x.csv").write_text("1\n", encoding="utf-8")
    fails(["replay", str(runs["move"]), "--export", "csv", str(other), "--force"], 2,
          "not an export")
    assert (other / "x.csv").read_text() == "1\n"
    fails(["replay", str(runs["move"]), "--force"], 2, "--force only applies to --export")


def test_view_without_a_display_says_how_to_open_it(runs: dict, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from rerun.chunk import RrdReader

    copy = tmp_path / runs["demo"].name
    shutil.copy(runs["demo"], copy)
    monkeypatch.setenv("CI", "1")
    data = ok(["replay", str(copy), "--view", "--json"])["view"]
    assert data["opened"] is False
    blueprint, scene = Path(data["blueprint"]), Path(data["scene"])
    assert data["command"] == f"rerun {copy} {scene} {blueprint}"
    assert blueprint.parent == scene.parent == tmp_path
    (entry,) = RrdReader(str(blueprint)).blueprints()
    assert entry.application_id == "stewart_cli"
    (store,) = RrdReader(str(scene)).recordings()
    assert store.recording_id == copy.stem  # the viewer shows both files as one recording
    text = stewart(["replay", str(copy), "--view"])
    assert text.code == 0 and f"no display here: open it with rerun {copy}" in " ".join(
        text.stdout.split())
    assert [row["id"] for row in ok(["--runs", str(tmp_path), "runs", "--json"])["runs"]] == [
        copy.name]  # the scene is no run


def test_report_has_a_section_per_kind_with_tables_and_figures(runs: dict,
                                                               tmp_path: Path) -> None:
    out = tmp_path / "report"
    data = ok(["--runs", str(runs["folder"]), "report", runs["move"].name, runs["home"].name,
               runs["demo"].name, "--out", str(out), "--json"])
    assert data["report"] == str(out / "report.md")
    assert data["sections"] == ["Moves: commanded against reached"]
    assert data["unreported"] == {}
    for figure in data["figures"]:
        assert Path(figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (out / "report.md").read_text()
    for path in runs["move"], runs["home"], runs["demo"]:
        assert path.name in text
    assert "](moves_error.png)" in text and "mean abs error" in text
    z_error = runs["printed"]["move"]["error"]["z_mm"]
    assert f"| {z_error:.2f} |" in text  # the move's own error, as the command printed it


def test_a_replay_run_reports_its_comparison(runs: dict, tmp_path: Path) -> None:
    replayed = ok(["--runs", str(tmp_path / "runs"), "replay", str(runs["home"]), "--execute",
                   "--json"])["execute"]
    data = ok(["report", replayed["recording"], str(runs["home"]), "--out",
               str(tmp_path / "out"), "--json"])
    assert data["sections"] == ["Replays: recorded against replayed",
                                "Moves: commanded against reached"]
    text = (tmp_path / "out" / "report.md").read_text()
    assert f"replay of {runs['home'].name} on the sim backend" in text


def test_a_kind_without_a_section_is_listed_not_invented(runs: dict, tmp_path: Path) -> None:
    path = tmp_path / "custom.rrd"
    recorder = Recorder(path, "custom", {"command_line": "python my_experiment.py"})
    recorder.begin()
    recorder.set_result(stopped_by="done", started_s=0.0, ended_s=1.0)
    recorder.close()
    data = ok(["report", str(path), str(runs["move"]), "--out", str(tmp_path / "out"),
               "--json"])
    assert data["unreported"] == {"custom": ["custom.rrd"]}
    assert "no report section for it yet" in (tmp_path / "out" / "report.md").read_text()
    summary = ok(["replay", str(path), "--json"])
    assert summary["metrics"] is None and summary["run"]["kind"] == "custom"


def test_a_truncated_recording_replays_what_it_holds_with_one_warning(
        runs: dict, tmp_path: Path) -> None:
    data = runs["demo"].read_bytes()
    cut = tmp_path / "cut_demo.rrd"
    cut.write_bytes(data[: len(data) // 2])
    args = ["replay", str(cut), "--json"]
    result = stewart(args)
    summary = assert_contract(result, args)
    assert result.code == 0
    assert result.stderr.startswith("warning: ") and result.stderr.count("\n") == 1
    assert "stops mid-write" in result.stderr
    assert summary["truncated"] is True and summary["result"]["stopped_by"] is None
    assert summary["faults"] == []  # cut short is how it stopped, not a platform fault
    assert summary["loop"]["from_rows"] is True and summary["loop"]["ticks"] > 0
    finished = summary["metrics"]["moves"]  # the parts its events say finished
    assert 0 < len(finished) < 10
    assert [m["error"] for m in finished] == [m["error"] for m in
                                              runs["printed"]["demo"]["moves"][:len(finished)]]
    listed = ok(["--runs", str(tmp_path), "runs", "--json"])["runs"]
    assert listed[0]["status"] == "truncated"
    report = stewart(["report", str(cut), "--out", str(tmp_path / "out")])
    assert report.code == 0 and report.stderr.count("warning: ") == 1
    ok(["replay", str(cut), "--export", "csv", str(tmp_path / "tables"), "--json"])
    exported = json.loads((tmp_path / "tables" / "run.json").read_text())
    assert exported["truncated"] is True and exported["result"] is None
    execute = ok(["--runs", str(tmp_path / "runs"), "replay", str(cut), "--execute",
                  "--json"])["execute"]
    assert max(execute["joints"]["max_deg"].values()) <= SERVO_TICK_DEG


def test_files_that_are_not_recordings_are_one_line_errors(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.rrd"
    garbage.write_bytes(b"RRF2" + bytes(range(256)) * 8)  # rrd magic, then nonsense
    text = tmp_path / "notes.rrd"
    text.write_text("not a recording\n")
    for path in (garbage, text):
        for command in (["replay", str(path)], ["replay", str(path), "--json"],
                        ["report", str(path)], ["replay", str(path), "--execute"]):
            fails(command, 2, str(path))
    listed = ok(["--runs", str(tmp_path), "runs", "--json"])["runs"]
    assert [row["status"] for row in listed] == ["unreadable", "unreadable"]
    assert all(row["error"] for row in listed)
    future = tmp_path / "future.rrd"
    recorder = Recorder(future, "demo", {"schema_version": SCHEMA_VERSION + 1})
    recorder.begin()
    recorder.close()
    fails(["replay", str(future)], 2, "newer than this stewart-cli reads")
    fails(["--runs", str(tmp_path / "none"), "replay", "last"], 2, "no runs in")
    fails(["--runs", str(garbage), "runs"], 2, "is a file")


@pytest.fixture
def emulated_hardware(tmp_path: Path) -> Iterator[tuple[Path, str]]:
    """`stewart sim bus` (the twin's servos behind Protocol 2.0 on a pty) in its own process,
    and a calibration for it (the SDK's default 16 ms latency timer: the emulator shares the
    machine's two cores with the SDK's busy-poll). Yields (calibration, port)."""
    folder = tmp_path / "hardware_calibration"
    folder.mkdir()
    shutil.copy(CALIBRATION / "platform.toml", folder / "platform.toml")
    update_toml(folder / "platform.toml", {("servos", "latency_timer_ms"): 16}, "tests")
    process = subprocess.Popen([sys.executable, "-m", "stewart_cli", "--calibration",
                                str(folder), "sim", "bus", "--json"], stdout=subprocess.PIPE,
                               text=True)
    try:
        line = process.stdout.readline() if process.stdout else ""
        yield folder, json.loads(line)["port"]
    finally:
        process.terminate()
        process.wait(timeout=5)


def test_a_hardware_run_replays_on_the_twin_and_a_twin_run_on_the_hardware(
        emulated_hardware: tuple[Path, str], tmp_path: Path) -> None:
    calibration, port = emulated_hardware
    hardware = ["--calibration", str(calibration), "--backend", "hardware", "--port", port]
    moved = stewart_process([*hardware, "--runs", str(tmp_path / "hw"), "move", "--x", "8",
                             "--pitch", "4", "--json"], cwd=tmp_path)
    assert moved.code == 0, moved.stderr
    recording = json.loads(moved.stdout)["recording"]
    # no camera on this hardware: the report says so, not that the camera missed the plate
    ok(["report", recording, "--out", str(tmp_path / "report"), "--json"])
    text = (tmp_path / "report" / "report.md").read_text()
    assert "the run had no camera" in text and "did not see the plate" not in text
    # the documented use: a hardware run replayed on the twin (the default backend)
    on_twin = ok(["--calibration", str(calibration), "--runs", str(tmp_path / "twin"),
                  "replay", recording, "--execute", "--json"])
    assert on_twin["run"]["backend"] == "hardware" and on_twin["execute"]["backend"] == "sim"
    joints = on_twin["execute"]["joints"]
    recorded_samples = len(read_recording(recording).joint_states().t)
    assert recorded_samples - 2 <= joints["samples"] <= recorded_samples  # within the new span
    # The emulator's servos are the twin's, so both end where they were sent; on the way the
    # hardware backend's samples lag (stamped when read, its present position refreshed at
    # 30 Hz, the bus's latency), and the comparison shows it.
    assert _final_difference_deg(recording, on_twin["execute"]["recording"]) < 0.3
    assert max(joints["max_deg"].values()) > 1.0
    assert on_twin["execute"]["pose"] is None  # no camera on this hardware: nothing to compare
    # and back: the twin's replay driven on the (emulated) hardware, with --yes
    twin_run = on_twin["execute"]["recording"]
    args = [*hardware, "--runs", str(tmp_path / "hw2"), "replay", twin_run, "--execute",
            "--backend", "hardware", "--yes", "--json"]
    on_hardware = stewart_process(args, cwd=tmp_path)
    assert on_hardware.code == 0, on_hardware.stderr
    execute = json.loads(on_hardware.stdout)["execute"]
    assert execute["backend"] == "hardware" and execute["sent"] > 0
    assert execute["seed"] is None and execute["wear_hours"] is None  # the twin's, not its
    # on the wall clock a stall skips ticks: the latest command due is sent, the others counted
    assert execute["sent"] + execute["skipped"] == execute["commands"]
    assert _final_difference_deg(twin_run, execute["recording"]) < 0.3


def _final_difference_deg(a: str, b: str) -> float:
    ends = [read_recording(path).joint_states().angles[-1] for path in (a, b)]
    return float(np.max(np.abs(np.degrees(ends[0] - ends[1]))))


@pytest.fixture(scope="module")
def characterisation(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Quick runs of the characterisation kinds on main: a sweep, a speed test, a load test."""
    folder = tmp_path_factory.mktemp("characterise")
    runs = ["--runs", str(folder)]
    with module_state_dir(tmp_path_factory):
        printed = {
            "sweep": ok([*runs, "sweep", "roll", "--freqs", "1:4:3", "--seconds", "2", "--gap",
                         "0.5", "--json"]),
            "speed_test": ok([*runs, "speed-test", "--payload", "1", "--json"]),
            "load_test": ok([*runs, "load-test", "--payloads", "0,2", "--poses", "3", "--hold",
                             "0.5", "--json"]),
        }
    return {"folder": folder, "printed": printed}


def test_a_sweep_replays_and_reports_the_bode_that_stewart_bode_gives(
        characterisation: dict, tmp_path: Path) -> None:
    path = characterisation["printed"]["sweep"]["recording"]
    bode = ok(["bode", path, "--json"])  # the characterisation's own analysis
    summary = ok(["replay", path, "--json"])
    assert summary["metrics"]["headline"]["axis"] == "roll"
    assert summary["metrics"]["headline"]["completed"] == 3
    replayed = summary["metrics"]["bode"]["roll"]
    assert replayed["bandwidth_hz"] == bode["bandwidth_hz"]
    assert replayed["magnitude_db"] == bode["magnitude_db"]
    data = ok(["report", path, "--out", str(tmp_path), "--json"])
    assert data["sections"] == ["Frequency response (Bode)"]
    assert Path(data["figures"][0]).read_bytes()[:4] == b"\x89PNG"
    text = (tmp_path / "report.md").read_text()
    if bode["bandwidth_hz"] is not None:
        assert f"{bode['bandwidth_hz']:.3f} Hz" in text
    assert f"| {bode['magnitude_db'][0]:.3f} |" in text


def test_load_and_speed_tests_list_replay_and_report(characterisation: dict,
                                                     tmp_path: Path) -> None:
    folder = characterisation["folder"]
    listed = ok(["--runs", str(folder), "runs", "--json"])["runs"]
    by_kind: dict[str, list[dict]] = {}
    for row in listed:
        by_kind.setdefault(row["kind"], []).append(row)
    assert len(by_kind["load_test"]) == len(by_kind["speed_test"]) == 2
    speed = characterisation["printed"]["speed_test"]["trials"]
    assert [r["headline"]["top_speed_m_s"] for r in by_kind["speed_test"]] == pytest.approx(
        [t["top_speed_m_s"] for t in speed], abs=1e-6)
    loads = characterisation["printed"]["load_test"]["payloads"]
    paths = [row["path"] for row in by_kind["load_test"] + by_kind["speed_test"]]
    ok(["report", *paths, "--out", str(tmp_path / "out")])
    text = (tmp_path / "out" / "report.md").read_text()
    assert "## Load and speed" in text
    loaded = next(t for t in loads if t["payload_kg"] == 2.0)
    section = text.split("## Load and speed", 1)[1]
    row = next(line for line in section.splitlines() if Path(loaded["recording"]).name in line)
    assert f"| {loaded['sag_mm']:.3f} |" in row  # the sag the command itself computed
    summary = ok(["replay", loaded["recording"], "--json"])
    assert summary["metrics"]["headline"]["usable_fraction"] == loaded["usable_fraction"]


def test_a_load_trial_replays_with_its_sag_and_usable_share(characterisation: dict) -> None:
    """`replay` of a trial showed only its top speeds: the sag (which the trial's result did
    not hold: the command computed it after every trial) and the usable share were missing."""
    trials = characterisation["printed"]["load_test"]["payloads"]
    for printed in trials:
        summary = ok(["replay", printed["recording"], "--json"])
        assert summary["metrics"]["trial"]["sag_mm"] == printed["sag_mm"]
        assert summary["metrics"]["headline"]["sag_mm"] == printed["sag_mm"]
    loaded = next(t for t in trials if t["payload_kg"] == 2.0)
    text = stewart(["replay", loaded["recording"]]).stdout
    assert f"sag {loaded['sag_mm']:.2f} mm" in text  # the headline
    rows = {line.split("\u2502")[1].strip(): line.split("\u2502")[2].strip()
            for line in text.splitlines() if line.count("\u2502") == 3}
    assert rows["sag (mm)"] == f"{loaded['sag_mm']:.3f}"
    low, high = loaded["usable_interval95"]
    assert rows["usable share (95 % interval)"] == (
        f"{100 * loaded['usable_fraction']:.0f} % ({100 * low:.0f}-{100 * high:.0f} %)")
    assert rows["raster poses visited"] == "3/3"
    assert float(rows["top_speed_m_s"]) == pytest.approx(loaded["top_speed_m_s"], abs=1e-3)


def test_a_loaded_run_replays_on_a_twin_carrying_its_payload(characterisation: dict,
                                                             tmp_path: Path) -> None:
    loaded = next(t for t in characterisation["printed"]["load_test"]["payloads"]
                  if t["payload_kg"] == 2.0)
    execute = ok(["--runs", str(tmp_path), "replay", loaded["recording"], "--execute",
                  "--json"])["execute"]
    assert execute["payload_kg"] == 2.0
    assert read_recording(execute["recording"]).meta["payload_kg"] == 2.0
    # an earlier trial ran first in the recorded process, so the twin's history differs: close,
    # not identical (a single tick is 0.088 deg), and the replay says why
    assert max(execute["joints"]["max_deg"].values()) < 1.0
    assert execute["note"].startswith("trial 2 of 2: the recorded twin had run the trials")
    # the report says it too, beside the differences it explains (it showed them bare)
    ok(["report", execute["recording"], "--out", str(tmp_path / "report"), "--json"])
    assert "Note: trial 2 of 2: the recorded twin" in (tmp_path / "report" / "report.md"
                                                       ).read_text()


def test_the_first_trial_of_a_load_test_replays_exactly(characterisation: dict,
                                                        tmp_path: Path) -> None:
    """The check before the trials asks the twin's statics, so the unloaded trial ran on the
    twin a fresh one with its seed is: its replay reproduces it to a servo tick."""
    unloaded = next(t for t in characterisation["printed"]["load_test"]["payloads"]
                    if t["payload_kg"] == 0.0)
    execute = ok(["--runs", str(tmp_path), "replay", unloaded["recording"], "--execute",
                  "--json"])["execute"]
    assert execute["note"] is None and not execute["approach"]
    assert max(execute["joints"]["max_deg"].values()) <= SERVO_TICK_DEG
    # the plate too: a check that ran the twin under each payload left it 0.45-0.58 mm away
    assert max(v for k, v in execute["pose"]["max"].items() if k.endswith("_mm")) < 0.2


def test_an_estopped_demo_counts_moves_done_of_moves_planned_everywhere(tmp_path):
    """`runs` read the sequence's total (3/10 moves), `replay` and `report` counted the moves
    they had (3/3): one function now gives the headline to all three."""
    from stewart_cli.reports.moves import describe, figures_of

    axes = ("x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg")
    move = {"target": dict.fromkeys(axes, 0.0), "reached": dict.fromkeys(axes, 0.0),
            "error": {**dict.fromkeys(axes, 0.1), "x_mm": 2.0}, "failure": None,
            "duration_s": 0.5}
    path = tmp_path / "20261215T100000_demo.rrd"
    meta = {"started_utc": "2026-12-15T10:00:00+00:00", "backend": "sim", "rate_hz": 100.0}
    with Recorder(path, "demo", meta) as recorder:
        recorder.begin()
        for part in range(3):
            recorder.event(0.5 * part, part, {"event": "part_done", "part": part,
                                              "result": move})
        recorder.set_result(stopped_by="estop", stop_reason="operator e-stop", started_s=0.0,
                            ended_s=1.5,
                            result={"parts": [move] * 3, "completed": 3, "total": 10})
    runs = ok(["--runs", str(tmp_path), "runs", "--json"])["runs"]
    replayed = ok(["--runs", str(tmp_path), "replay", "last", "--json"])
    assert runs[0]["headline_text"] == describe(replayed["metrics"]["headline"])
    assert runs[0]["headline_text"].endswith("(3/10 moves)")
    for shown in (["replay", "last"], ["report", "last", "--out", str(tmp_path / "report")]):
        result = stewart(["--runs", str(tmp_path), *shown])
        assert result.code == 0 and "(3/10 moves)" in result.stdout + (
            (tmp_path / "report" / "report.md").read_text() if shown[0] == "report" else "")
    # cut short before its result: the moves done, and no made-up total
    assert describe(figures_of([move] * 3, None)).endswith("(3 moves done; the run was cut "
                                                           "short)")


def test_a_result_without_its_start_and_end_replays_without_a_duration(tmp_path):
    path = tmp_path / "20261215T100000_move.rrd"
    with Recorder(path, "move", {"started_utc": "2026-12-15T10:00:00+00:00"}) as recorder:
        recorder.begin()
        recorder.set_result(stopped_by="error", stop_reason="BackendError: no port")
    result = stewart(["--runs", str(tmp_path), "replay", "last"])
    assert result.code == 0, result.stderr
    assert "stopped by error: BackendError: no port\n" in result.stdout


@pytest.mark.parametrize(("stopped_by", "reason", "fault"), [
    ("interrupted", "Ctrl-C (SIGINT)", False), ("terminated", "SIGTERM", False),
    ("estop", "operator e-stop", False),
    ("fault", "joint 3 missed its goal by 4.0 deg", True)])
def test_an_interruption_is_the_stop_reason_and_only_a_platform_fault_is_a_fault(
        tmp_path: Path, stopped_by: str, reason: str, fault: bool) -> None:
    """Ctrl-C was listed under "faults:" as well as in the stop line; the platform did nothing
    wrong, so only a PlatformFault (stopped_by fault) and servo error bits are faults."""
    path = tmp_path / "20261215T100000_move.rrd"
    with Recorder(path, "move", {"started_utc": "2026-12-15T10:00:00+00:00"}) as recorder:
        recorder.begin()
        recorder.set_result(stopped_by=stopped_by, stop_reason=reason, started_s=0.0,
                            ended_s=1.0)
    summary = ok(["--runs", str(tmp_path), "replay", "last", "--json"])
    assert summary["result"]["stopped_by"] == stopped_by
    assert summary["faults"] == ([f"stopped by {stopped_by}: {reason}"] if fault else [])
    text = stewart(["--runs", str(tmp_path), "replay", "last"]).stdout
    assert f"stopped by {stopped_by}: {reason} after 1.00 s\n" in text
    assert ("faults: none\n" in text) is not fault


def test_the_global_hardware_backend_does_not_silently_replay_on_the_twin(runs: dict) -> None:
    """`stewart --backend hardware --port P replay RUN --execute --yes` replayed on the twin
    (the replay's own --backend decides, and says sim by default) and said so only in passing:
    the operator meant the robot. Refused, naming the flag that chooses it."""
    err = fails(["--backend", "hardware", "--port", "/dev/nope", "replay", str(runs["move"]),
                 "--execute", "--yes", "--json"], 2, "the global --backend hardware does not "
                "choose where a replay runs")
    assert "--backend hardware --yes" in err


def test_replay_says_the_seed_and_ik_a_shell_line_ran_with(tmp_path: Path) -> None:
    folder = tmp_path / "runs"
    shell = stewart(["--runs", str(folder), "--seed", "7", "--ik", "learned", "shell"],
                    stdin="move --x 5\n")
    assert shell.code == 0, shell.stderr
    text = stewart(["--runs", str(folder), "replay", "last"]).stdout
    assert "move on the sim backend, seed 7, --ik learned, started" in " ".join(text.split())
    assert "command: stewart move --x 5 (a line of stewart shell)" in text
    report = stewart(["--runs", str(folder), "report", "last", "--out", str(tmp_path / "r")])
    assert report.code == 0, report.stderr
    markdown = (tmp_path / "r" / "report.md").read_text()
    row = "| `stewart move --x 5` (a line of stewart shell) | sim backend, seed 7, --ik learned |"
    assert row in markdown


def test_a_demo_with_no_move_finished_reports_that_not_an_unseen_plate(tmp_path: Path) -> None:
    """A demo recording cut short before its first move's result reported an empty moves table
    and 'Errors: not measured (the camera did not see the plate)': the camera was not why."""
    path = tmp_path / "20261225T000000_demo.rrd"
    recorder = Recorder(path, "demo", {"command_line": "stewart demo"})
    recorder.begin()
    recorder.set_result(stopped_by="error", stop_reason="refused", started_s=0.0, ended_s=0.0)
    recorder.close()
    ok(["report", str(path), "--out", str(tmp_path / "out"), "--json"])
    text = (tmp_path / "out" / "report.md").read_text()
    assert "Moves: none finished in what 20261225T000000_demo.rrd holds" in text
    assert "did not see the plate" not in text and "| run | move |" not in text


def test_a_replays_summary_shows_the_pose_difference_as_well_as_the_joints() -> None:
    """`stewart replay REPLAY_RUN` showed only the joints' table; its headline and the report
    gave the plate pose's difference too."""
    from stewart_cli.geometry import POSE_FIELDS_MM_DEG
    from stewart_cli.reports.replays import table

    joints = {"rms_deg": dict.fromkeys(schema.JOINT_NAMES, 0.01),
              "max_deg": dict.fromkeys(schema.JOINT_NAMES, 0.088)}
    pose = {"rms": dict.fromkeys(POSE_FIELDS_MM_DEG, 0.1),
            "max": dict.fromkeys(POSE_FIELDS_MM_DEG, 0.3)}
    shown = table({"replay": {"joints": joints, "pose": pose}})
    assert shown is not None
    title, _, rows = shown
    assert [row[0] for row in rows] == [f"{j}_deg" for j in schema.JOINT_NAMES] + list(
        POSE_FIELDS_MM_DEG)
    assert rows[-1][1:] == [0.1, 0.3] and "plate pose" in title
    assert table({"replay": {"joints": None, "pose": None}}) is None


def test_a_replay_stopped_mid_run_prints_its_comparison_so_far_and_its_recording(
        runs: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C during `replay --execute` printed only 'error: interrupted': not how far it got
    nor where its recording (kept, `stopped_by: interrupted`) was; with --json, no result."""
    from stewart_cli.replay.execute import Replay

    step = Replay.step

    def interrupted(self: Replay, tick: Any) -> Any:
        if self._first is not None and tick.index - self._first == 200:
            raise KeyboardInterrupt
        return step(self, tick)

    monkeypatch.setattr(Replay, "step", interrupted)
    args = ["--runs", str(tmp_path / "runs"), "replay", str(runs["demo"]), "--execute",
            "--json"]
    result = stewart(args)
    data = json.loads(result.stdout)  # one line: the comparison so far
    assert result.code == 130 and result.stdout.count("\n") == 1
    assert data["status"] == "interrupted" and data["execute"]["stopped"] == "interrupted"
    execute = data["execute"]
    assert 0 < execute["sent"] < execute["commands"]
    assert max(execute["joints"]["max_deg"].values()) <= SERVO_TICK_DEG
    assert read_recording(execute["recording"]).result["stopped_by"] == "interrupted"
    text = stewart(args[:-1])
    assert text.code == 130 and "stopped early (interrupted)" in " ".join(text.stdout.split())
    assert "recording: " in text.stdout and text.stderr.startswith("error: interrupted")


def test_a_recording_cut_short_after_one_tick_gets_no_empty_joints_figure(tmp_path: Path) -> None:
    """`report` on a demo file cut after its first tick drew a joints figure with axes and a
    legend but no line (one sample each)."""
    from types import SimpleNamespace

    from stewart_cli.recording.reader import Series
    from stewart_cli.reports.plots import joint_tracking

    one = np.full((1, 6), 2.35)
    recording = SimpleNamespace(
        joint_commands=lambda: Series(np.zeros(1), one),
        joint_states=lambda: SimpleNamespace(t=np.zeros(1), angles=one), result=None)
    assert not joint_tracking(recording, tmp_path / "joints.png", "cut")  # type: ignore[arg-type]
    assert not (tmp_path / "joints.png").exists()


def test_two_reports_in_one_second_get_a_folder_each(runs: dict, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Two `stewart report` without --out in the same second wrote one reports/<time>/: the
    second's report.md replaced the first's, and both printed the same path."""
    import datetime as dt

    from stewart_cli.reports import build

    monkeypatch.chdir(tmp_path)
    now = dt.datetime(2026, 12, 25, 9, 0, 0, tzinfo=dt.UTC)
    assert [build.claim_default_folder(now).name for _ in range(2)] == [
        "20261225T090000", "20261225T090000-2"]
    monkeypatch.setattr(build, "default_folder",
                        lambda now=None: build.DEFAULT_REPORTS_DIR / "same")
    first = ok(["report", str(runs["move"]), "--json"])["report"]
    second = ok(["report", str(runs["home"]), "--json"])["report"]
    assert first != second and Path(second).parent.name == "same-2"
    assert runs["move"].name in Path(first).read_text()
    assert runs["home"].name in Path(second).read_text()


@pytest.mark.skipif(shutil.which("git") is None or not (REPO / ".git").exists(),
                    reason="not a git checkout")
def test_what_runs_and_reports_write_by_default_in_a_checkout_is_ignored_by_git() -> None:
    """The README's `stewart report $(stewart runs ...)`, run in the checkout, left its
    reports/<UTC time>/ untracked beside the sources: runs/ was ignored, reports/ was not.
    The package's own stewart_cli/reports/ stays tracked."""
    from stewart_cli.recording.writer import DEFAULT_RUNS_DIR
    from stewart_cli.reports.build import DEFAULT_REPORTS_DIR

    written = [DEFAULT_RUNS_DIR / "20261225T090000_demo.rrd",
               DEFAULT_REPORTS_DIR / "20261225T090000" / "report.md",
               DEFAULT_REPORTS_DIR / "20261225T090000" / "moves_error.png"]
    source = Path("stewart_cli") / "reports" / "a_new_kind.py"
    check = subprocess.run(["git", "check-ignore", "--no-index", *map(str, [*written, source])],
                           cwd=REPO, capture_output=True, text=True)
    assert check.stdout.split() == [str(path) for path in written], check.stderr
