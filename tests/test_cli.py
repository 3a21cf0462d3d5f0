"""The command line as a script would use it: one JSON object per command, clear failures."""

import json
import math
import subprocess
import sys

from clirun import stewart, stewart_process
from conftest import REPO


def one_json(result):
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1, result.stdout
    return json.loads(lines[0])


def test_ik_json_has_the_documented_keys():
    data = one_json(stewart(["ik", "--x", "10", "--roll", "3", "--json"]))
    assert data["status"] == "ok" and "reason" not in data
    assert len(data["joints_deg"]) == 6 and len(data["strut_lengths_mm"]) == 6
    assert all(0 <= q <= 270 for q in data["joints_deg"])


def test_ik_table_names_the_pose_it_solved_for():
    result = stewart(["ik", "--x", "10", "--roll", "3"])
    assert result.code == 0
    assert "rigid IK: (10, 0, 276.5) mm, (3, 0, 0) deg" in result.stdout


def test_unreachable_ik_exits_non_zero_with_reason():
    result = stewart(["ik", "--x", "200", "--json"])
    data = one_json(result)
    assert result.code == 3 and data["status"] == "unreachable" and "joint" in data["reason"]


def test_fk_of_ik_round_trips():
    ik = one_json(stewart(["ik", "--x", "8", "--y", "-4", "--z", "280", "--yaw", "5", "--json"]))
    fk = one_json(stewart(["fk", *map(str, ik["joints_deg"]), "--json"]))
    assert fk["status"] == "converged"
    # the JSON's 6 significant digits round each joint by up to 5e-4 deg (a servo tick is
    # 0.088 deg); the near-vertical struts amplify that into the pose by a few times
    assert math.isclose(fk["pose"]["x_mm"], 8, abs_tol=1e-2)
    assert math.isclose(fk["pose"]["yaw_deg"], 5, abs_tol=1e-3)


def test_fk_of_lengths_no_platform_meets_reports_no_pose():
    result = stewart(["fk", "0", "0", "0", "270", "270", "270", "--json"])
    data = one_json(result)
    assert result.code == 3 and data["status"] == "did_not_converge" and data["pose"] is None
    assert "no rigid pose has these strut lengths" in data["reason"]


def test_fk_needs_six_angles():
    result = stewart(["fk", "1", "2", "3"])
    assert result.code == 2 and "exactly 6 joint angles" in result.stderr


def test_geometry_json_has_six_anchors_per_plate():
    data = one_json(stewart(["geometry", "--json"]))
    for key, radius in (("base_anchors_mm", 87.5), ("plate_anchors_mm", 76.0)):
        assert len(data[key]) == 6
        assert all(math.isclose(math.hypot(p[0], p[1]), radius, abs_tol=1e-3) for p in data[key])


def test_move_reports_commanded_reached_and_error(tmp_path):
    home = one_json(stewart(["--no-record", "move", "--json"]))["reached"]
    result = stewart(["--runs", str(tmp_path), "move", "--x", "10", "--pitch", "4", "--json"])
    data = one_json(result)
    assert result.code == 0 and data["target"]["x_mm"] == 10
    reached, error = data["reached"], data["error"]
    for key, target in data["target"].items():  # error is reached - commanded, per axis
        assert math.isclose(error[key], reached[key] - target, abs_tol=1e-3)
    # the soft twin moves the commanded way, with the rigid model's error (paper: ~15 mm, 3 deg)
    assert reached["x_mm"] > home["x_mm"] + 2 and reached["pitch_deg"] > home["pitch_deg"] + 1
    assert abs(error["x_mm"]) < 25 and abs(error["pitch_deg"]) < 5
    # the servos' own measurement: each joint settles close to its goal
    assert all(abs(a - b) < 1.0 for a, b in zip(data["joints_reached_deg"], data["joints_deg"],
                                                strict=True))
    assert data["recording"].endswith(".rrd")


def test_unreachable_move_moves_nothing_and_records_nothing(tmp_path):
    result = stewart(["--runs", str(tmp_path), "move", "--z", "400"])
    assert result.code == 3 and "nothing moved" in result.stderr
    assert not list(tmp_path.glob("*.rrd"))


def test_non_number_and_unknown_command_are_one_line_usage_errors():
    for args in (["ik", "--x", "abc"], ["lift"], ["ik", "--wobble", "1"]):
        result = stewart(args)
        assert result.code == 2 and result.stderr.startswith("error: ")
        assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr


def test_status_and_estop_in_one_session():
    script = "status --json\nestop --json\nstatus --json\nestop --reset --json\nstatus --json\n"
    result = stewart_process(["--no-record", "shell"], cwd=REPO, stdin=script)
    assert result.code == 0, result.stderr
    before, stop, stopped, reset, after = (json.loads(line) for line in result.stdout.splitlines())
    assert before["backend"] == "sim" and before["estop"] is None
    assert len(before["joints_deg"]) == 6 and before["plate_pose"] is not None
    assert stop["estop"].startswith("operator e-stop (pid ") and stop["torque"] == "off"
    assert stopped["estop"] == stop["estop"]  # the same session still has it latched
    assert reset["estop"] is None and after["estop"] is None


HEAVY_MODULES = ("numpy", "scipy", "rerun", "cv2", "torch", "matplotlib", "pydantic",
                 "prompt_toolkit")


def test_console_script_help_lists_every_command_and_imports_nothing_heavy():
    from typer.main import get_command

    from stewart_cli.cli.app import app

    probe = ("import sys\nfrom stewart_cli.cli.main import run\ncode = run(['--help'])\n"
             f"print('HEAVY', [m for m in {HEAVY_MODULES!r} if m in sys.modules])\n"
             "sys.exit(code)\n")
    result = subprocess.run([sys.executable, "-c", probe], cwd=REPO, capture_output=True,
                            text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    help_text, heavy = result.stdout.rsplit("HEAVY ", 1)
    assert heavy.strip() == "[]"
    for command in get_command(app).commands:
        assert f"\n  {command} " in help_text, command


def test_a_reader_that_stops_reading_is_not_a_bug() -> None:
    """`stewart runs | head -2`: the pipe closes under the output; the exit is the shell's 141
    (128 + SIGPIPE), with nothing on stderr, not 1 (which says "a bug")."""
    import subprocess
    import sys

    process = subprocess.Popen([sys.executable, "-m", "stewart_cli", "ik", "--x", "10", "--json"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()
    err = process.stderr.read()
    assert process.wait(timeout=60) == 141 and err == b""


def test_a_reader_that_stops_reading_a_table_is_not_a_bug() -> None:
    """`stewart geometry | head -1`: rich, not typer, meets the closed pipe under a table; the
    exit is still the shell's 141 with nothing on stderr, not rich's 1 (which says "a bug")."""
    import subprocess
    import sys

    process = subprocess.Popen([sys.executable, "-m", "stewart_cli", "geometry"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()
    err = process.stderr.read()
    assert process.wait(timeout=60) == 141 and err == b""


def test_a_global_option_after_the_command_says_where_it_goes(tmp_path):
    """`trace FILE --no-record` (trace --help: "none with --no-record") said only "No such
    option: --no-record"; now it says the option is a global one and where it goes."""
    result = stewart(["move", "--x", "5", "--no-record"])
    assert (result.code, result.stderr) == (2, "error: --no-record is a global option: give it "
                                               "before the command: 'stewart --no-record move "
                                               "...'\n")
    result = stewart(["--runs", str(tmp_path), "shell"], stdin="gains show --seed 3\n")
    assert result.code == 2 and ("error: --seed is a global option, set when the shell starts "
                                 f"for every line: exit and run 'stewart --runs {tmp_path} "
                                 "--seed N shell'"
                                 in result.stderr)
    assert "No such option: --bogus" in stewart(["move", "--bogus"]).stderr


def test_a_terminal_gone_mid_command_exits_130_not_as_a_bug(monkeypatch):
    """SIGHUP stops a run as SIGTERM does; printing its result to the closed terminal then
    failed with EIO, reported as an internal error (exit 1, the code of a bug)."""
    import errno

    from stewart_cli.kinematics.rigid import RigidKinematics

    def hung_up(*args: object) -> None:
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(RigidKinematics, "ik", hung_up)
    result = stewart(["ik", "--x", "3"])
    assert (result.code, result.stderr) == (130, "")
    monkeypatch.setattr(RigidKinematics, "ik", lambda *a: open("/nonexistent/x"))  # noqa: SIM115
    assert "internal error" in stewart(["ik", "--x", "3"]).stderr  # other OSErrors: a bug


def test_paths_with_brackets_print_as_written(tmp_path):
    """Output read data as rich markup: a runs folder 'r[/]x' ended `home` in a MarkupError
    (exit 1) and one named 'r[bold]' printed as 'r'."""
    for name in ("r[/]x", "r[bold]"):
        runs = tmp_path / name
        moved = stewart(["--runs", str(runs), "home"])
        assert moved.code == 0, moved.stderr
        (recording,) = runs.glob("*.rrd")
        assert f"recording:{recording}" in "".join(moved.stdout.split())  # wrapped or not
        listed = stewart(["--runs", str(runs), "runs"])
        assert listed.code == 0 and str(runs) in "".join(listed.stdout.split())
