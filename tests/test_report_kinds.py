"""`stewart runs`, `replay` and `report` for the workspace scan and the learned-IK evaluation:
short runs on the twin, their headlines, and report.md with the paper's tables beside them and
the figures it links."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clirun import assert_contract, stewart
from conftest import module_state_dir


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
    return {"folder": folder, "scan": scan, "ik_eval": evaluation,
            "scan_run": next(folder.glob("*_scan.rrd")), "ik_run": Path(evaluation["recording"])}


def test_runs_show_both_kinds_headlines(runs: dict) -> None:
    listed = {row["kind"]: row for row in ok(["--runs", str(runs["folder"]), "runs",
                                              "--json"])["runs"]}
    scan = listed["scan"]["headline"]
    assert scan["poses"] == 16 and scan["seen"] == runs["scan"]["seen"]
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
    assert metrics["source"] == "the recording's sample events" and metrics["poses"] == 16
    for axis, printed in runs["scan"]["workspace_bounds"].items():
        assert metrics["workspace_bounds"][axis]["min"] == pytest.approx(printed["min"],
                                                                         abs=1e-3)
