"""`stewart runs`, `replay` and `report` for the workspace scan and the learned-IK evaluation:
short runs on the twin, their headlines, and report.md with the paper's tables beside them and
the figures it links."""

from __future__ import annotations

import re
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.cli import calibrate_rigid_cmd
from stewart_cli.experiments import collect
from stewart_cli.reports.collects import span

from clirun import assert_contract, stewart
from conftest import CALIBRATION, module_state_dir


def ok(args: list[str]) -> dict:
    result = stewart(args)
    data = assert_contract(result, args)
    assert result.code == 0, result.stderr
    return data


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    folder = tmp_path_factory.mktemp("runs")
    options = ["--runs", str(folder)]
    with module_state_dir(tmp_path_factory):
        scan = ok([*options, "scan", "--limit", "16", "--hold", "0.5", "--out",
                   str(folder / "scan.parquet"), "--json"])
        evaluation = ok([*options, "ik", "eval", "--poses", "5", "--hold", "0.5", "--json"])
        collected = ok([*options, "collect", "--random", "3", "--hold", "0.5", "--json"])
    return {"folder": folder, "scan": scan, "ik_eval": evaluation, "collect": collected,
            "scan_run": next(folder.glob("*_scan.rrd")), "ik_run": Path(evaluation["recording"]),
            "collect_run": next(folder.glob("*_collect.rrd"))}


def test_runs_show_both_kinds_headlines(runs: dict) -> None:
    listed = {row["kind"]: row for row in ok(["--runs", str(runs["folder"]), "runs",
                                              "--json"])["runs"]}
    scan = listed["scan"]["headline"]
    assert scan["visits"] == 16 and scan["seen"] == runs["scan"]["seen"]
    assert (scan["planned"], scan["samples_before"], scan["resumes"]) == (16, 0, None)
    assert scan["goal_misses"] == runs["scan"]["goal_misses"]
    evaluation = listed["ik_eval"]["headline"]
    printed = runs["ik_eval"]
    assert evaluation["poses"] == 5 and evaluation["model"] == "learned"
    assert evaluation["model_mm"] == pytest.approx(
        np.mean([printed["learned"][a] for a in ("x_mm", "y_mm", "z_mm")]), abs=1e-4)
    assert evaluation["rigid_deg"] == pytest.approx(
        np.mean([printed["rigid"][a] for a in ("roll_deg", "pitch_deg", "yaw_deg")]), abs=1e-4)
    text = stewart(["--runs", str(runs["folder"]), "runs"]).stdout
    assert "16 raster poses" in text and "vs rigid" in text


def test_a_collect_run_has_a_headline_and_a_section(runs: dict, tmp_path: Path) -> None:
    """`runs` and `replay` showed nothing for a collect run: it is a collection like the scan,
    with the same headline (samples of those planned, off their goals, the dataset)."""
    printed = runs["collect"]
    listed = {row["kind"]: row for row in ok(["--runs", str(runs["folder"]), "runs",
                                              "--json"])["runs"]}["collect"]
    assert listed["headline"] == {"visits": 3, "planned": 3, "samples_before": 0,
                                  "resumes": None, "seen": printed["seen"],
                                  "goal_misses": printed["new_goal_misses"],
                                  "dataset": printed["dataset"]}
    text = " ".join(stewart(["--runs", str(runs["folder"]), "replay",
                             str(runs["collect_run"])]).stdout.split())
    assert (f"headline: 3 random samples (1-3 of 3 planned), {printed['seen']} seen"
            in text) and f"into {printed['dataset']}" in text
    assert listed["headline_text"] in text
    data = ok(["report", str(runs["collect_run"]), "--out", str(tmp_path), "--json"])
    assert data["sections"] == ["Collected samples"] and data["unreported"] == {}
    row = next(line for line in (tmp_path / "report.md").read_text().splitlines()
               if line.startswith(f"| {runs['collect_run'].name} | 3 |"))
    assert "| 1-3 of 3 planned |" in row and row.endswith(f"| {printed['dataset']} |")


def test_replay_summaries_hold_the_tables_the_commands_printed(runs: dict) -> None:
    scan = ok(["replay", str(runs["scan_run"]), "--json"])["metrics"]
    assert scan["workspace_bounds"] == runs["scan"]["workspace_bounds"]
    assert scan["correlation"] == runs["scan"]["correlation"]
    evaluation = ok(["replay", str(runs["ik_run"]), "--json"])["metrics"]["evaluation"]
    assert evaluation["learned"] == runs["ik_eval"]["learned"]
    assert evaluation["improvement_pct"] == runs["ik_eval"]["improvement_pct"]


def test_the_report_has_the_workspace_and_ik_tables_and_figures(runs: dict,
                                                                tmp_path: Path) -> None:
    data = ok(["report", str(runs["scan_run"]), str(runs["ik_run"]), "--out", str(tmp_path),
               "--json"])
    assert data["sections"] == ["Workspace (raster scan)", "Learned IK against rigid"]
    assert len(data["figures"]) == 2
    for figure in data["figures"]:
        assert Path(figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (tmp_path / "report.md").read_text()
    workspace = text.split("## Workspace (raster scan)", 1)[1].split("## Learned IK", 1)[0]
    assert f"]({runs['scan_run'].stem}_workspace.png)" in workspace
    bounds = runs["scan"]["workspace_bounds"]
    z_row = next(line for line in workspace.splitlines() if line.startswith("| z_mm |"))
    assert z_row.startswith(f"| z_mm | {bounds['z_mm']['min']:.1f} | "
                            f"{bounds['z_mm']['max']:.1f} |")
    assert z_row.endswith("| 237.0 | 316.0 | 79.0 |")  # the paper's Workspace Limits
    correlation = runs["scan"]["correlation"]
    pitch_row = next(line for line in workspace.splitlines() if line.startswith("| pitch |"))
    assert pitch_row.startswith(f"| pitch | {correlation['pitch']['x']:.2f} |")
    learned = text.split("## Learned IK against rigid", 1)[1]
    assert f"]({runs['ik_run'].stem}_ik_error.png)" in learned
    refused = re.search(r"\((\d+) (targets?) refused", learned)  # "1 targets refused", once
    assert refused and (refused.group(2) == "target") == (refused.group(1) == "1")
    printed = runs["ik_eval"]
    x_row = next(line for line in learned.splitlines() if line.startswith("| x |"))
    assert x_row == (f"| x | {printed['learned']['x_mm']:.2f} | {printed['rigid']['x_mm']:.2f} "
                     f"| {printed['improvement_pct']['x']:.2f} | 4.00 | 13.00 | 72.00 | mm |")


def test_without_its_dataset_the_scan_reports_its_recorded_samples(runs: dict,
                                                                   tmp_path: Path) -> None:
    dataset = runs["folder"] / "scan.parquet"
    moved = dataset.rename(tmp_path / "elsewhere.parquet")
    try:
        metrics = ok(["replay", str(runs["scan_run"]), "--json"])["metrics"]
    finally:
        moved.rename(dataset)
    assert metrics["source"] == "from the recording's sample events (this run's)"
    assert metrics["poses"] == 16
    for axis, printed in runs["scan"]["workspace_bounds"].items():
        assert metrics["workspace_bounds"][axis]["min"] == pytest.approx(printed["min"],
                                                                         abs=1e-3)


@pytest.fixture(scope="module")
def resumed(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A scan of 12 poses interrupted (Ctrl-C) once its 5th sample is in the dataset, and the
    run that resumed it."""
    folder = tmp_path_factory.mktemp("resumed")
    dataset = folder / "scan.parquet"
    add = collect._DatasetFile.add

    def add_then_ctrl_c(self: collect._DatasetFile, *args: object) -> None:
        add(self, *args)
        if len(self.rows) == 5:
            signal.raise_signal(signal.SIGINT)

    with module_state_dir(tmp_path_factory), pytest.MonkeyPatch.context() as patch:
        patch.setattr(collect._DatasetFile, "add", add_then_ctrl_c)
        cut = stewart(["--runs", str(folder), "scan", "--limit", "12", "--hold", "0.5",
                       "--out", str(dataset)])
        patch.undo()
        ok(["--runs", str(folder), "scan", "--resume", str(dataset), "--json"])
    assert cut.code == 130, cut.stderr
    first, second = sorted(folder.glob("*_scan*.rrd"))
    return {"folder": folder, "dataset": dataset, "cut": first, "resume": second}


def test_an_interrupted_scan_and_its_resume_are_two_stages_of_one_dataset(
        resumed: dict, tmp_path: Path) -> None:
    """`replay` of an interrupted scan was titled with what its dataset held after the resume
    (over 12 poses) while its headline said 5, and `report` showed the two runs as the same 12
    poses twice: each now counts the dataset as it left it, and the resume says what it
    continued."""
    cut, again = (ok(["replay", str(resumed[run]), "--json"]) for run in ("cut", "resume"))
    assert cut["result"]["stopped_by"] == "interrupted" and cut["faults"] == []
    first, second = cut["metrics"], again["metrics"]
    assert first["headline"]["visits"] == 5 and span(first["headline"]) == "1-5 of 12 planned"
    assert first["poses"] == first["headline"]["seen"]
    assert span(second["headline"]) == (f"6-12 of 12 planned, resuming {resumed['cut'].name}")
    assert second["poses"] == first["headline"]["seen"] + second["headline"]["seen"]
    assert stewart(["replay", str(resumed["cut"])]).stdout.count(
        f"workspace limits over {first['poses']} poses") == 1
    ok(["report", str(resumed["cut"]), str(resumed["resume"]), "--out", str(tmp_path),
        "--json"])
    text = " ".join((tmp_path / "report.md").read_text().split())
    source = f"from dataset {resumed['dataset']} as the run left it"
    assert f"**{resumed['cut'].name}**: {first['poses']} poses, {source}." in text
    assert (f"**{resumed['resume'].name}**: {second['poses']} poses, {source} (6-12 of 12 "
            f"planned, resuming {resumed['cut'].name}).") in text


@pytest.fixture(scope="module")
def rigid(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Two quick rigid calibrations on the twin: one written (--yes), one the operator
    declined (the question answered no)."""
    folder = tmp_path_factory.mktemp("rigid")
    calibration = folder / "calibration"
    shutil.copytree(CALIBRATION, calibration)
    args = ["--calibration", str(calibration), "--runs", str(folder / "runs"), "calibrate",
            "rigid", "--poses", "10", "--rounds", "1", "--yes", "--json"]
    with module_state_dir(tmp_path_factory), pytest.MonkeyPatch.context() as patch:
        written = ok(args)
        patch.setattr(calibrate_rigid_cmd, "confirm_write", lambda path, yes: False)
        declined = ok(args)
    assert (written["written"], declined["written"]) == (True, False)
    return {"folder": folder / "runs", "written": written, "declined": declined}


def test_a_rigid_calibration_has_a_headline_and_a_section(rigid: dict, tmp_path: Path) -> None:
    """`runs` and `replay` showed nothing for calibrate_rigid: its headline is the fitted
    model's home error, at home and after moves, the map's slopes and whether it was
    written (which the command decides after the run: its recording is kept open for it)."""
    listed = ok(["--runs", str(rigid["folder"]), "runs", "--json"])["runs"]
    assert [row["kind"] for row in listed] == ["calibrate_rigid"] * 2
    for row, printed in zip(listed, (rigid["written"], rigid["declined"]), strict=True):
        assert row["id"] == Path(printed["recording"]).name and row["status"] == "done"
        figures = row["headline"]
        assert figures["home_error_mm"] == printed["home_error_mm"]
        assert figures["home_after_moves_mm"] == printed["home_after_moves_mm"]
        assert figures["home_after_moves_deg"] == printed["home_after_moves_deg"]
        assert figures["mm_per_deg"] == printed["mm_per_deg"]
        assert figures["written"] is printed["written"] and figures["file"] == printed["file"]
    slopes = rigid["written"]["mm_per_deg"]
    assert listed[0]["headline_text"] == (
        f"home {rigid['written']['home_error_mm']:.2f} mm / "
        f"{rigid['written']['home_error_deg']:.2f} deg, after moves up to "
        f"{rigid['written']['home_after_moves_mm']:.2f} mm / "
        f"{rigid['written']['home_after_moves_deg']:.2f} deg; {min(slopes):.3f}-"
        f"{max(slopes):.3f} mm/deg; written to {rigid['written']['file']}")
    assert listed[1]["headline_text"].endswith("; not written (declined)")
    replayed = stewart(["--runs", str(rigid["folder"]), "replay", listed[0]["id"]])
    assert not replayed.stderr  # the recording kept open for the answer is complete
    text = " ".join(replayed.stdout.split())
    assert f"headline: {listed[0]['headline_text']}" in text
    assert "strut map, round 1" in text
    data = ok(["report", *(row["path"] for row in listed), "--out", str(tmp_path), "--json"])
    assert data["sections"] == ["Rigid model calibration"]
    report = (tmp_path / "report.md").read_text()
    assert f"| written to {rigid['written']['file']} |" in report
    assert "| not written (declined) |" in report


def test_a_scan_too_small_for_point_clouds_says_why_it_has_none(tmp_path: Path) -> None:
    """`report` on `scan --limit 4`: the section's intro promised point clouds and none came,
    with no word why (a hull needs five poses)."""
    folder = tmp_path / "runs"
    ok(["--runs", str(folder), "scan", "--limit", "4", "--hold", "0.5", "--json"])
    data = ok(["report", str(next(folder.glob("*_scan.rrd"))), "--out", str(tmp_path / "out"),
               "--json"])
    text = (tmp_path / "out" / "report.md").read_text()
    assert not any(f.endswith("_workspace.png") for f in data["figures"])
    assert "No point clouds for" in text and "4 poses, fewer than the 5" in text


def test_a_model_retrained_in_place_since_a_run_is_told_by_replay_and_report(
        calibration_copy: Path, tmp_path: Path) -> None:
    """`ik train` rewrites the calibration folder's learned_ik.npz in place: replay said
    "calibration: the same" for a run made through the old model, and the report named only
    its path, which now holds another model. The run records the model's SHA-256."""
    import hashlib

    model = calibration_copy / "learned_ik.npz"
    sha = hashlib.sha256(model.read_bytes()).hexdigest()
    options = ["--calibration", str(calibration_copy), "--runs", str(tmp_path / "runs")]
    evaluation = Path(ok([*options, "ik", "eval", "--poses", "1", "--hold", "0.5",
                          "--json"])["recording"])
    move = Path(ok([*options, "--ik", "learned", "move", "--x", "3", "--json"])["recording"])
    for run in (evaluation, move):
        files = ok([*options, "replay", str(run), "--json"])["calibration"]["files"]
        assert files["learned_ik.npz"] == "same"
    model.write_bytes((calibration_copy / "residual_ik.npz").read_bytes())  # retrained
    for run in (evaluation, move):
        calibration = ok([*options, "replay", str(run), "--json"])["calibration"]
        assert calibration["differs"] and calibration["files"]["learned_ik.npz"] == "changed"
        text = " ".join(stewart([*options, "replay", str(run)]).stdout.split())
        assert "learned_ik.npz changed" in text
    ok(["report", str(evaluation), "--out", str(tmp_path / "report"), "--json"])
    report = (tmp_path / "report" / "report.md").read_text()
    assert f"model {model} with SHA-256 {sha[:16]}" in report


KILL_AFTER_SAMPLES = """
import os, signal, sys
from stewart_cli.cli.main import run
from stewart_cli.recording.writer import Recorder

event, samples = Recorder.event, []


def event_then_kill_9(self, t, tick, data):
    # SIGKILL once the recording holds its {count}th sample: no close, no meta/result, and the
    # dataset not saved (it saves every 50 samples)
    event(self, t, tick, data)
    samples.append(data.get("event") == "sample")
    if sum(samples) == {count}:
        self.flush()
        self._rec.flush(timeout_sec=5.0)
        os.kill(os.getpid(), signal.SIGKILL)


Recorder.event = event_then_kill_9
sys.exit(run(sys.argv[1:]))
"""


@pytest.mark.parametrize("kind", ["collect", "scan"])
def test_a_run_killed_outright_reports_the_samples_its_recording_holds(
        kind: str, tmp_path: Path) -> None:
    """A SIGKILLed scan reported its recorded samples but a SIGKILLed collect none ("No result
    (cut short)" under an empty table): collect's row now counts its sample events too."""
    import subprocess
    import sys

    script = tmp_path / "kill.py"
    script.write_text(KILL_AFTER_SAMPLES.replace("{count}", "4"))
    folder = tmp_path / "runs"
    size = ["--random", "20"] if kind == "collect" else ["--limit", "20"]
    killed = subprocess.run([sys.executable, str(script), "--runs", str(folder), kind, *size,
                             "--hold", "0.5", "--out", str(tmp_path / "d.parquet")],
                            capture_output=True, text=True, timeout=300)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert not (tmp_path / "d.parquet").exists()
    run = next(folder.glob(f"*_{kind}.rrd"))
    stewart(["report", str(run), "--out", str(tmp_path / "report")])
    section = (tmp_path / "report" / "report.md").read_text().split("\n## ", 1)[1]
    if kind == "collect":
        assert f"| {run.name} | 4 | 1-4 of 20 planned | 4 | " in section
        assert (f"No result (cut short): {run.name}; counted from what each recording holds."
                in section)
    else:
        assert f"**{run.name}**: 4 poses, from the recording's sample events" in section
