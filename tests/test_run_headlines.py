"""`stewart runs`, `replay` and `report` for a balance and a closed-loop move: both had an empty
headline column; each now has its own through the registry (and `move --closed-loop` ends with
the commanded, reached and error table plain `move` prints)."""

from __future__ import annotations

from pathlib import Path

import pytest

from clirun import assert_contract, stewart
from conftest import CALIBRATION, module_state_dir


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    folder = tmp_path_factory.mktemp("runs")
    options = ["--backend", "sim", "--calibration", str(CALIBRATION), "--runs", str(folder)]
    with module_state_dir(tmp_path_factory):
        balance = stewart([*options, "balance", "--at", "10", "0", "--duration", "1", "--yes",
                           "--json"])
        assert balance.code == 0, balance.stderr
        loop = stewart([*options, "move", "--x", "20", "--pitch", "5", "--closed-loop",
                        "--iterations", "1", "--settle", "0.5"])
        assert loop.code == 0, loop.stderr
    return {"options": options, "folder": folder, "loop_stdout": loop.stdout,
            "balance": next(folder.glob("*_balance.rrd")),
            "move": next(folder.glob("*_move.rrd"))}


def listed(runs: dict) -> dict[str, dict]:
    argv = [*runs["options"], "runs", "--json"]
    return {row["kind"]: row for row in assert_contract(stewart(argv), argv)["runs"]}


def test_a_balance_run_has_a_headline(runs: dict) -> None:
    row = listed(runs)["balance"]
    head = row["headline"]
    assert head["object"] == "ball" and head["at_mm"] == [10.0, 0.0] and head["radius_mm"] == 0
    assert head["rms_mm"] > 0 and head["settled"] is True
    assert row["headline_text"] == (f"ball: hold at (10, 0) mm, {head['duration_s']:.1f} s, "
                                    f"RMS error {head['rms_mm']:.2f} mm, settled")


def test_a_closed_loop_move_has_its_own_headline(runs: dict) -> None:
    row = listed(runs)["move"]
    head = row["headline"]
    assert head["closed_loop"] and head["corrections"] == 1 and head["converged"] is False
    assert head["target"]["x_mm"] == 20.0 and head["max_pos_error_mm"] > 0.5
    assert row["headline_text"].startswith(
        "closed loop to (20, 0, 276.5) mm, (0, 5, 0) deg: final error ")
    assert " deg (largest axis), 1 correction" in row["headline_text"]  # not a distance
    assert row["headline_text"].endswith(", 1 correction, not converged (stopped: iterations)")


@pytest.mark.parametrize("kind", ["balance", "move"])
def test_replay_and_report_show_the_headline_runs_lists(runs: dict, kind: str,
                                                        tmp_path: Path) -> None:
    text = listed(runs)[kind]["headline_text"]
    replay = stewart([*runs["options"], "replay", str(runs[kind])])
    assert replay.code == 0 and f"headline: {text}" in " ".join(replay.stdout.split())
    report = stewart([*runs["options"], "report", str(runs[kind]), "--out", str(tmp_path)])
    assert report.code == 0, report.stderr
    markdown = (tmp_path / "report.md").read_text()
    assert f"| {text} |" in markdown and "no report section" not in markdown


def test_the_closed_loop_ends_with_the_commanded_reached_and_error_table(runs: dict) -> None:
    out = runs["loop_stdout"]
    assert "closed-loop move: after 1 correction" in out
    for column in ("commanded (mm|deg)", "reached (mm|deg)", "error (mm|deg)"):
        assert column in out
    pitch = next(line for line in out.splitlines() if "pitch_deg" in line)
    assert "5.000" in pitch  # the target's pitch, beside where it got to
