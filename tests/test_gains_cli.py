"""`stewart gains show|set|save`: a shell session tuning and saving, and the refusals."""

import json
import tomllib

import pytest
from typer.testing import CliRunner

from stewart_cli.cli.context import CliState
from stewart_cli.cli.shell_cmd import run_line
from stewart_cli.control.control_file import CONTROL_FILE, UNITS, file_values
from stewart_cli.session import SessionOptions

from clirun import assert_contract, stewart, stewart_process
from conftest import REPO


def test_a_shell_session_sets_shows_and_saves_keeping_the_comments(calibration_copy):
    path = calibration_copy / CONTROL_FILE
    before = path.read_text()
    script = ("gains set ball.inner.kp 0.8 --json\ngains show --json\n"
              "gains show --object ball\ngains save --yes --json\ngains show --json\n")
    result = stewart_process(["--calibration", str(calibration_copy), "shell"], cwd=REPO,
                             stdin=script)
    assert result.code == 0, result.stderr
    set_, shown, saved, after = (json.loads(line) for line in result.stdout.splitlines()
                                 if line.startswith("{"))
    assert set_ == {"status": "ok", "path": "ball.inner.kp", "value": 0.8, "previous": 0.0286,
                    "unit": "deg/(mm/s)", "saved": False}
    assert shown["values"]["ball.inner.kp"] == 0.8 and shown["values"]["puck.inner.kp"] == 0.0124
    assert shown["unsaved"] == {"ball.inner.kp": {"file": 0.0286, "session": 0.8}}
    assert shown["units"] == UNITS and list(shown["values"]) == list(UNITS)
    assert "0.8*" in result.stdout and "not saved" in result.stdout  # the table marks it
    assert saved["saved"] is True
    assert saved["changes"] == {"ball.inner.kp": {"old": 0.0286, "new": 0.8}}
    assert after["unsaved"] == {} and after["values"]["ball.inner.kp"] == 0.8
    text = path.read_text()
    assert "kp = 0.8  # deg/(mm/s): proportional gain" in text
    assert 'produced_by = "stewart gains save: ball.inner.kp"' in text
    kept = [line for line in before.splitlines() if line.lstrip().startswith("#")]
    assert kept and all(line in text.splitlines() for line in kept)  # every comment line kept
    assert len(text.splitlines()) == len(before.splitlines()) + 1  # [meta] history
    # the values not saved still come from the tuning that wrote the file before
    old = tomllib.loads(text)["meta"]["history"]
    assert old == ["2026-12-24: ball: tuned on the twin (fast camera) with benchmarks/control.py;"
                   " puck: random search on the twin over camera latencies 1-3 frames and seeds"
                   " (docs/NOTES.md)"]


def test_gains_set_applies_to_the_sessions_next_run_only(calibration_copy):
    cli = CliState(SessionOptions(calibration_dir=calibration_copy))
    with CliRunner().isolation() as (out, err, *_):
        assert run_line(cli, "gains set puck.max_tilt_deg 6") == 0
        assert cli.session.control.puck.max_tilt == pytest.approx(0.10472, rel=1e-4)
        assert run_line(cli, "gains set puck.max_tilt_deg 99") == 2
        assert "puck.max_tilt_deg = 99.0: Input should be less than or equal to 15" in (
            err.getvalue().decode())
        assert cli.session.control.puck.max_tilt == pytest.approx(0.10472, rel=1e-4)
        assert run_line(cli, "gains save") == 2  # no terminal to ask on, no --yes
        assert "run it on a terminal to confirm, or pass --yes" in err.getvalue().decode()
        assert "changes to" not in out.getvalue().decode()  # refused before the table
    cli.close()
    assert "max_tilt_deg = 15.0" in (calibration_copy / CONTROL_FILE).read_text()


def test_gains_save_writes_what_the_session_set_and_keeps_what_another_process_wrote(
        calibration_copy):
    """A shell read control.toml; another process then wrote ball.inner.kp: the shell's save
    of ball.outer.kp must not put its stale ball.inner.kp back (it did, with --yes)."""
    path = calibration_copy / CONTROL_FILE
    cli = CliState(SessionOptions(calibration_dir=calibration_copy))
    with CliRunner().isolation() as (out, _err, *_):
        assert run_line(cli, "gains show --json") == 0
        text = path.read_text()
        path.write_text(text.replace("kp = 0.0286", "kp = 0.777", 1))
        assert run_line(cli, "gains set ball.outer.kp 0.5") == 0
        assert run_line(cli, "gains save --yes --json") == 0
        saved = json.loads(out.getvalue().decode().splitlines()[-1])
        assert file_values(cli.session.control)["ball.inner.kp"] == 0.777  # the file's now
    cli.close()
    written = tomllib.loads(path.read_text())
    assert written["ball"]["inner"]["kp"] == 0.777 and written["ball"]["outer"]["kp"] == 0.5
    assert saved["changes"] == {"ball.outer.kp": {"old": 1.5, "new": 0.5}}
    assert saved["kept_from_file"] == {"ball.inner.kp": {"file": 0.777, "session": 0.0286}}


def test_gains_save_with_nothing_set_takes_up_what_another_process_wrote(calibration_copy):
    """With nothing set in the session, `gains save` said "the session's gains are the file's"
    while the session still held the value another process had since replaced."""
    path = calibration_copy / CONTROL_FILE
    cli = CliState(SessionOptions(calibration_dir=calibration_copy))
    with CliRunner().isolation() as (out, _err, *_):
        assert run_line(cli, "gains set ball.outer.kp 0.5") == 0
        assert run_line(cli, "gains set ball.outer.kp 1.5") == 0  # back to the file's
        path.write_text(path.read_text().replace("kp = 0.0286", "kp = 0.777", 1))
        assert run_line(cli, "gains save --yes") == 0
        said = " ".join(out.getvalue().decode().split())
        assert "nothing to save" in said and "kept the file's ball.inner.kp" in said
        assert file_values(cli.session.control)["ball.inner.kp"] == 0.777
    cli.close()


def test_outside_the_shell_set_needs_save(calibration_copy):
    path = calibration_copy / CONTROL_FILE
    before = path.read_text()
    args = ["--calibration", str(calibration_copy), "gains", "set", "ball.inner.kp", "0.8",
            "--json"]
    refused = stewart(args)
    assert_contract(refused, args)
    assert refused.code == 2 and refused.stderr == (
        "error: gains set changes the session's gains, and this command's session ends with "
        f"it: run it in 'stewart shell', or add --save to write {path} (try 'stewart gains set "
        "--help')\n")
    assert path.read_text() == before
    args = [*args, "--save", "--yes"]
    written = stewart(args)
    data = assert_contract(written, args)
    assert written.code == 0 and data["saved"] is True and data["value"] == 0.8
    assert "kp = 0.8  # deg/(mm/s)" in path.read_text()
    nothing = stewart(["--calibration", str(calibration_copy), "gains", "save", "--json"])
    assert nothing.code == 0 and json.loads(nothing.stdout)["saved"] is False


def test_saving_says_what_it_kept_and_stamped(calibration_copy):
    args = ["--calibration", str(calibration_copy), "gains", "set", "ball.inner.kp", "0.06",
            "--save", "--yes"]
    result = stewart(args)
    assert result.code == 0, result.stderr
    assert ("(comments kept, [meta] stamped, the earlier stamp kept in [meta] history)"
            in " ".join(result.stdout.split()))


@pytest.mark.parametrize(("args", "message"), [
    (["gains", "set", "ball.inner.kq", "1"], "error: ball.inner.kq: no such gain or limit; "
     "the names are {ball|puck}.{outer|inner}.{kp|"),
    (["gains", "set", "ball.inner.kp", "nan", "--save"],
     "error: ball.inner.kp = nan: Input should be a finite number (got nan)"),
    (["gains", "set", "ball.inner.kp", "--save", "--", "-1"],
     "error: ball.inner.kp = -1.0: Input should be greater than 0 (got -1.0)"),
    # typed as an operator would, without '--': the value's range, not "No such option: -1"
    (["gains", "set", "puck.plate_tilt_gain", "-0.5", "--save"],
     "error: puck.plate_tilt_gain = -0.5: Input should be greater than or equal to 0"),
    # a ball off the plate stops the run: never, with a lost_s of 1e9
    (["gains", "set", "ball.lost_s", "1e9", "--save"],
     "error: ball.lost_s = 1000000000.0: Input should be less than or equal to 60"),
    (["gains", "set", "ball.inner.kp", "fast"], "error: Invalid value for 'VALUE': must be a "
     "number (got 'fast')"),
    (["gains", "show", "--object", "cube"], "error: Invalid value for '--object': choose one of "
     "ball, puck (got 'cube')"),
])
def test_bad_paths_and_values_are_one_line_usage_errors(calibration_copy, args, message):
    full = ["--calibration", str(calibration_copy), *args[:2], "--json", *args[2:]]
    result = stewart(full)
    assert_contract(result, full)
    assert result.code == 2 and result.stderr.startswith(message), result.stderr


def test_show_one_object_and_a_folder_without_control_toml(calibration_copy):
    args = ["--calibration", str(calibration_copy), "gains", "show", "--object", "puck", "--json"]
    data = assert_contract(stewart(args), args)
    assert all(not p.startswith("ball.") for p in data["values"])
    assert {"rate_hz", "puck.inner.kp"} <= set(data["values"])
    (calibration_copy / CONTROL_FILE).unlink()
    result = stewart(args)
    assert_contract(result, args)
    assert result.code == 2 and f"run 'stewart init {calibration_copy}'" in result.stderr


def test_config_check_validates_control_toml(calibration_copy):
    path = calibration_copy / CONTROL_FILE
    path.write_text(path.read_text().replace("rate_hz = 100.0", "rate_hz = -100.0"))
    args = ["--calibration", str(calibration_copy), "config", "check", "--json"]
    result = stewart(args)
    assert_contract(result, args)
    line = next(n for n, text in enumerate(path.read_text().splitlines(), 1)
                if text.startswith("rate_hz = -100.0"))
    assert result.code == 2 and result.stderr.startswith(f"error: {path}:{line}: rate_hz: Input "
                                                         "should be greater than 0")
