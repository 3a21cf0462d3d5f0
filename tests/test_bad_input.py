"""What a new user typed (issue 8): each is one clean error line, a documented exit code, strict
JSON, and nothing moved."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.main import get_command

from stewart_cli.cli.app import app
from stewart_cli.jsonable import dumps
from stewart_cli.perception.calibration import Intrinsics

from clirun import assert_contract, stewart
from conftest import CALIBRATION


def run_checked(args: list[str]):  # noqa: ANN201 - clirun.Result
    result = stewart(args)
    assert_contract(result, args)
    return result


# ---------------------------------------------------------------- 1. finite numbers everywhere
@pytest.mark.parametrize(("args", "option"), [
    (["ik", "--x", "nan", "--json"], "--x"),
    (["ik", "--x", "1e308", "--json"], "--x"),
    (["ik", "--roll", "-inf", "--json"], "--roll"),
    (["--no-record", "move", "--yaw", "720", "--json"], "--yaw"),
    (["--no-record", "move", "--z", "inf", "--json"], "--z"),
    (["fk", "1e300", "1e300", "1e300", "1e300", "1e300", "1e300", "--json"], "J1..J6"),
    (["fk", "--json", "--", "nan", "0", "0", "0", "0", "0"], "J1..J6"),
    (["--seed", "-1", "status", "--json"], "--seed"),
    (["--seed", "4294967296", "status", "--json"], "--seed"),
])
def test_non_finite_and_absurd_numbers_are_usage_errors_naming_the_option(args, option):
    result = run_checked(args)
    assert result.code == 2 and option in result.stderr
    assert json.loads(result.stdout)["status"] == "error"


def test_json_writer_is_strict_and_rounds_by_one_policy():
    text = dumps({"a": math.nan, "b": [math.inf, 3.0000000000000004, -1e-12],
                  "c": np.float32(0.1), "d": np.array([1.23456789, 2e-7]), "e": 4000000,
                  "f": Path("x")}, significant=6)
    assert text == '{"a":null,"b":[null,3.0,0.0],"c":0.1,"d":[1.23457,2e-07],"e":4000000,' \
                   '"f":"x"}'
    assert dumps({"x": -math.inf}) == '{"x":null}'  # recordings: strict, full precision


def test_every_json_object_has_a_status_and_6_significant_digits():
    for args in (["geometry", "--json"], ["ik", "--x", "3", "--pitch", "1", "--json"],
                 ["config", "check", "--json"], ["status", "--json"],
                 ["fk", "135", "135", "135", "135", "135", "135", "--json"]):
        result = run_checked(args)
        data = json.loads(result.stdout)
        assert data["status"] in ("ok", "converged"), args
        for number in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", result.stdout):
            digits = number.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
            assert len(digits) <= 6, (args, number)


# ---------------------------------------------------------------- 2. calibration files
def test_a_binary_calibration_file_is_one_line(calibration_copy):
    (calibration_copy / "platform.toml").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    result = run_checked(["--calibration", str(calibration_copy), "ik", "--json"])
    assert result.code == 2 and "platform.toml: not a text file" in result.stderr


# ---------------------------------------------------------------- 4. tracebacks found
def test_absurd_twin_parameters_are_a_config_error_naming_the_files(calibration_copy):
    path = calibration_copy / "sim.toml"
    for old, new, field in (("mass_kg = 1.0", "mass_kg = 1e300", "plate.mass_kg"),
                            ("axial_stiffness_n_per_m = 2600.0", "axial_stiffness_n_per_m = 1e300",
                             "strut.axial_stiffness_n_per_m")):
        text = path.read_text()
        path.write_text(text.replace(old, new))
        result = run_checked(["--calibration", str(calibration_copy), "status"])
        # refused as the file is read (before the statics could overflow): one line, no warning
        assert result.code == 2 and result.stderr.count("\n") == 1, result.stderr
        assert "sim.toml:" in result.stderr and f": {field}: " in result.stderr, result.stderr
        path.write_text(text)


def test_fk_with_the_wrong_count_is_a_usage_error():
    result = run_checked(["fk", "1", "2", "3"])
    assert result.code == 2 and "exactly 6 joint angles" in result.stderr


def test_a_home_the_model_cannot_reach_is_refused_by_every_command(calibration_copy):
    path = calibration_copy / "platform.toml"
    path.write_text(path.read_text().replace("roll_deg = 0.0", "roll_deg = 90.0", 1))
    for args in (["config", "check"], ["--no-record", "move", "--x", "5"], ["status"]):
        result = run_checked(["--calibration", str(calibration_copy), *args])
        assert result.code == 2 and "[home] is not reachable" in result.stderr, args


# ---------------------------------------------------------------- 7. the smaller things
def test_unreachable_ik_is_an_error_line_and_still_a_json_object():
    human = run_checked(["ik", "--x", "200"])
    assert human.code == 3 and human.stdout == ""
    assert human.stderr.startswith("error: pose unreachable: joint 3 ")
    machine = run_checked(["ik", "--x", "200", "--json"])
    assert machine.code == 3 and machine.stderr == human.stderr
    assert json.loads(machine.stdout)["status"] == "unreachable"


def test_fk_takes_negative_angles_and_names_joints_outside_the_limits():
    result = run_checked(["fk", "-5", "5", "5", "5", "5", "-5", "--json"])
    data = json.loads(result.stdout)
    assert result.code == 0 and data["status"] == "converged"
    assert data["joints_outside_limits"] == [1, 6]
    human = run_checked(["fk", "-5", "5", "5", "5", "5", "-5"])
    assert "joints 1, 6 are outside the joint limits 0..270 deg" in human.stdout
    inside = json.loads(run_checked(["fk", *["135"] * 6, "--json"]).stdout)
    assert inside["joints_outside_limits"] == []


@pytest.mark.parametrize(("args", "message"), [
    (["sweep", "roll", "--amplitude-pct", "abc"],
     "Invalid value for '--amplitude-pct': must be a number (got 'abc')"),
    (["sweep", "roll", "--seconds", ""], "Invalid value for '--seconds': must be a number "
     "(got '')"),
    (["trace", "trajectories/hello_world.toml", "--trials", "2.5"],
     "Invalid value for '--trials': must be a whole number (got '2.5')"),
    (["fk", "1", "2", "3", "a", "5", "6"], "Invalid value for 'J1..J6': must be a number "
     "(got 'a')"),
])
def test_a_word_for_a_number_names_the_word_not_pydantics_parse(tmp_path, args, message):
    """Was "Input should be a valid number, unable to parse string as a number": pydantic's
    words (typer converts with it), and not the word that was typed."""
    result = run_checked(["--runs", str(tmp_path), *args])
    assert result.code == 2 and result.stderr.startswith(f"error: {message} (try 'stewart ")
    assert not list(tmp_path.glob("*.rrd"))


def test_a_mistyped_option_beside_negative_numbers_is_named_as_elsewhere(calibration_copy):
    """fk and gains set take negative numbers, so they let unknown options through; a typo was
    "unexpected extra argument(s)" or "J1..J6: ... unable to parse". Numbers still pass."""
    for args, typed, nearest in (
            (["fk", "0", "0", "0", "0", "0", "0", "--jsn"], "--jsn", "--json"),
            (["gains", "set", "ball.inner.kp", "0.1", "--sav"], "--sav", "--save")):
        result = run_checked(["--calibration", str(calibration_copy), *args])
        assert result.code == 2 and result.stderr.count("\n") == 1, result.stderr
        assert f"No such option: {typed} (Possible options: {nearest}" in result.stderr
    negative = run_checked(["--calibration", str(calibration_copy), "gains", "set",
                            "ball.inner.kp", "-0.1"])
    assert negative.code == 2 and "ball.inner.kp = -0.1: Input should be greater than 0" \
        in negative.stderr
    after = run_checked(["fk", "-5", "5", "5", "5", "5", "-5", "--", "-1e-3"])
    assert after.code == 2 and "No such option" not in after.stderr  # seven angles: a count


def test_empty_port_and_a_camera_on_the_sim_are_refused():
    empty = run_checked(["--port", "", "status"])
    assert empty.code == 2 and "--port" in empty.stderr
    camera = run_checked(["--camera", "0", "status"])
    assert camera.code == 2 and "--sim-camera" in camera.stderr


@pytest.mark.parametrize(("args", "option"), [
    (["move", "--x", "10", "--tolerance-mm", "1"], "--tolerance-mm"),
    (["move", "--settle", "2", "--iterations", "3"], "--iterations"),
    (["ik", "eval", "--poses", "1", "--tolerance-deg", "0.5"], "--tolerance-deg"),
])
def test_a_closed_loop_option_without_closed_loop_is_refused_not_ignored(tmp_path, args,
                                                                         option):
    """`move --tolerance-mm 1` ran an open-loop move (17 mm off on the twin) and said nothing
    of the tolerance it was given."""
    result = run_checked(["--runs", str(tmp_path), *args, "--json"])
    assert result.code == 2 and f"Invalid value for {option}: " in result.stderr
    assert "add --closed-loop" in result.stderr and not list(tmp_path.glob("*.rrd"))


def test_servo_ids_outside_the_configuration_are_refused_before_the_bus():
    for args in (["motors", "reboot", "254"], ["motors", "reboot", "3000"],
                 ["motors", "torque", "off", "--id", "0"], ["sim", "bus", "--missing", "9"]):
        result = run_checked(["--port", "/nonexistent/tty", *args])
        assert result.code == 2 and "its servos are ids 1, 2, 3, 4, 5, 6" in result.stderr, args


def test_version():
    result = run_checked(["--version"])
    assert result.code == 0 and re.fullmatch(r"stewart \d+\.\d+\.\d+\n", result.stdout)


TYPE_NAMES = re.compile(r"<(?:float|int|str|path|bool|list\[[a-z]+\])>")


def _leaves(command, path=()):  # noqa: ANN001, ANN202
    children = getattr(command, "commands", None)
    if not children:
        yield path
        return
    for name, child in children.items():
        yield from _leaves(child, (*path, name))


def test_help_shows_units_and_choices_not_python_types():
    for path in [(), *_leaves(get_command(app))]:
        result = stewart([*path, "--help"])
        assert result.code == 0, path
        assert not TYPE_NAMES.search(result.stdout), (path, TYPE_NAMES.findall(result.stdout))
    assert "--x MM" in stewart(["ik", "--help"]).stdout
    assert "J1..J6" in stewart(["fk", "--help"]).stdout
    assert "--backend sim|hardware" in stewart(["--help"]).stdout
    assert "-o, --output IMAGE" in stewart(["camera", "snapshot", "--help"]).stdout
    assert "--device DEVICE" in stewart(["camera", "snapshot", "--help"]).stdout
    assert "perceive [OPTIONS] {IMAGE}" in stewart(["perceive", "--help"]).stdout


# ------------------------------------------------------- 7. calibration writes are confirmed
def fake_fit(fx: float, rms: float, cx: float = 639.5):  # noqa: ANN201
    def fit(images, inner_corners, square, image_size=None) -> Intrinsics:  # noqa: ANN001
        return Intrinsics(np.array([[fx, 0.0, cx], [0.0, fx, 359.5], [0.0, 0.0, 1.0]]),
                          np.zeros(5), rms, ("a.png", "b.png", "c.png"))
    return fit


def test_an_implausible_camera_fit_is_refused_unless_forced(calibration_copy, monkeypatch):
    path = calibration_copy / "camera.toml"
    before = path.read_text()
    monkeypatch.setattr("stewart_cli.perception.calibration.calibrate_intrinsics",
                        fake_fit(65283.0, 3.8))
    args = ["--calibration", str(calibration_copy), "calibrate", "camera", "a.png", "--yes",
            "--json"]
    refused = run_checked(args)
    assert refused.code == 2 and "implausible fit" in refused.stderr
    assert "reprojection RMS 3.80 px" in refused.stderr and "--force" in refused.stderr
    assert path.read_text() == before
    forced = run_checked([*args, "--force"])
    data = json.loads(forced.stdout)
    assert forced.code == 0 and data["written"] and len(data["problems"]) >= 2
    assert "fx_px = 65283.0" in path.read_text()


def test_a_fit_camera_toml_cannot_hold_is_refused_even_when_forced(calibration_copy,
                                                                    monkeypatch):
    """--force wrote a principal point off the image, which camera.toml refuses to load:
    every later command then stopped on the file."""
    path = calibration_copy / "camera.toml"
    before = path.read_text()
    monkeypatch.setattr("stewart_cli.perception.calibration.calibrate_intrinsics",
                        fake_fit(1000.0, 0.3, cx=2000.0))
    forced = run_checked(["--calibration", str(calibration_copy), "calibrate", "camera",
                          "a.png", "--yes", "--force"])
    assert forced.code == 2 and "even with --force" in forced.stderr
    assert "principal point (2000.0, 359.5) px is outside" in forced.stderr
    assert path.read_text() == before
    assert run_checked(["--calibration", str(calibration_copy), "config", "check"]).code == 0


def test_a_plausible_fit_shows_before_and_after_and_needs_a_terminal_or_yes(calibration_copy,
                                                                            monkeypatch):
    path = calibration_copy / "camera.toml"
    before = path.read_text()
    fits: list[str] = []
    fit = fake_fit(910.0, 0.3)
    monkeypatch.setattr("stewart_cli.perception.calibration.calibrate_intrinsics",
                        lambda *a, **k: fits.append("fit") or fit(*a, **k))
    args = ["--calibration", str(calibration_copy), "calibrate", "camera", "a.png"]
    no_terminal = run_checked(args)
    assert no_terminal.code == 2 and "run it on a terminal to confirm, or pass --yes" in \
        no_terminal.stderr
    assert fits == [] and no_terminal.stdout == ""  # refused before fitting anything
    assert path.read_text() == before
    terminal = SimpleNamespace(stdin=SimpleNamespace(isatty=lambda: True))
    monkeypatch.setattr("stewart_cli.cli.confirm.sys", terminal)  # fit, show, then ask
    monkeypatch.setattr("typer.confirm", lambda *a, **k: False)
    declined = run_checked([*args, "--json"])
    assert fits == ["fit"] and json.loads(declined.stdout)["status"] == "declined"
    assert path.read_text() == before
    written = run_checked([*args, "--yes", "--json"])
    data = json.loads(written.stdout)
    assert data["previous"]["fx_px"] == 900.0 and data["fx_px"] == 910.0 and data["written"]


@pytest.mark.parametrize("command", [["camera", "missing.png"], ["extrinsics", "missing.png"]])
def test_camera_calibration_without_a_terminal_or_yes_refuses_before_reading(calibration_copy,
                                                                             command):
    args = ["--calibration", str(calibration_copy), "calibrate", *command]
    refused = run_checked(args)
    assert refused.code == 2 and "camera.toml: run it on a terminal" in refused.stderr


def test_calibrate_rigid_without_a_terminal_or_yes_refuses_before_it_moves(calibration_copy,
                                                                           tmp_path,
                                                                           monkeypatch):
    """The measured form moves the platform for minutes: without --yes and a terminal to
    confirm on, it is refused first, and leaves no run behind."""
    def measured(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("the platform was driven")

    monkeypatch.setattr("stewart_cli.experiments.rigid_calibration.calibrate_rigid", measured)
    runs = tmp_path / "runs"
    args = ["--calibration", str(calibration_copy), "--runs", str(runs), "calibrate", "rigid",
            "--poses", "20", "--rounds", "1", "--json"]
    refused = run_checked(args)
    assert refused.code == 2 and "this rewrites" in refused.stderr and "--yes" in refused.stderr
    assert json.loads(refused.stdout)["status"] == "error"
    assert not list(runs.glob("*.rrd"))


def _rigid_dataset(kind: str):  # noqa: ANN202 - PoseDataset
    """A bad dataset for `calibrate rigid`, from the shipped twin's statics."""
    import dataclasses

    from learned_data import static_samples

    if kind == "fewer than 30":
        return static_samples(20, 21)
    data = static_samples(60, 21)
    if kind == "one joint combination":
        return dataclasses.replace(data, commanded=np.repeat(data.commanded[:1], 60, axis=0),
                                   pose=np.repeat(data.pose[:1], 60, axis=0))
    if kind == "another calibration":
        return dataclasses.replace(data, meta=data.meta.model_copy(
            update={"calibration_hash": "0" * 16}))
    # the plate barely moves about the first pose: each strut's line is near flat, and flat
    # enough (3e-5) that its slope rounds to 0 where platform.toml keeps 5 decimals
    scale = {"a plate that barely moved": 1e-3, "slopes that round to zero": 3e-5}[kind]
    return dataclasses.replace(data, pose=data.pose[:1] + scale * (data.pose - data.pose[:1]))


@pytest.mark.parametrize(("kind", "says"), [
    ("fewer than 30", "20 samples with a measured pose; at least 30 are needed"),
    ("one joint combination", "joint 1 spans 0.0 deg"),
    ("another calibration", "collected with calibration 0000000000000000"),
    ("a plate that barely moved", "the fitted map cannot command [home]"),
    ("slopes that round to zero", "does not lengthen as its joint turns"),
])
def test_calibrate_rigid_refuses_a_dataset_it_cannot_fit_and_writes_nothing(
        calibration_copy, tmp_path, kind, says):
    """The last two wrote a strut map the session then refused ("[home] is not reachable" for
    every command after, `config check` included), or ended in an internal error (the rounded
    slope failed platform.toml's validation)."""
    from learned_data import write

    data = write(tmp_path / "bad.parquet", _rigid_dataset(kind))
    before = (calibration_copy / "platform.toml").read_text()
    result = run_checked(["--calibration", str(calibration_copy), "calibrate", "rigid",
                          str(data), "--yes"])
    assert result.code == 2 and result.stderr.startswith(f"error: {data}: ")
    assert says in result.stderr
    assert (calibration_copy / "platform.toml").read_text() == before


def test_the_shipped_calibration_is_a_plausible_fit():
    from stewart_cli.perception.camera_config import fit_problems, load_camera_config

    config = load_camera_config(CALIBRATION)
    i = config.intrinsics
    assert fit_problems(i.fx_px, i.fy_px, i.cx_px, i.cy_px, 0.3, *config.image_size) == []
