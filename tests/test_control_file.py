"""control.toml: loading into SI, its one-line errors, set_value by dotted path, saving with the
comments kept, and the Session's gains (overrides survive a calibration reload)."""

import datetime as dt
import math
import re
import tomllib

import pytest

from stewart_cli.config import line_of
from stewart_cli.control.control_file import (
    CONTROL_FILE,
    UNITS,
    changed,
    describe,
    file_values,
    load_control_config,
    save_control_config,
    set_value,
)
from stewart_cli.errors import ConfigError
from stewart_cli.session import Session, SessionOptions

from conftest import CALIBRATION

DEG = math.pi / 180.0


def test_the_shipped_file_in_si():
    config = load_control_config(CALIBRATION)
    assert config.rate_hz == 100.0 and config.usable_radius == pytest.approx(0.135)
    ball = config.for_object("ball")
    assert ball.outer.kp == 1.5  # 1/s either way
    assert ball.outer.output_limit == pytest.approx(0.150)  # 150 mm/s
    assert ball.inner.kp == pytest.approx(0.0286 * DEG * 1000.0)  # deg/(mm/s) -> rad/(m/s)
    assert ball.inner.output_limit == pytest.approx(8.0 * DEG)
    assert ball.max_tilt == pytest.approx(8.0 * DEG)
    assert ball.reached_tolerance == pytest.approx(0.003) and ball.lost_s > ball.hold_lost_s
    assert config.for_object("puck") is config.puck


def test_each_object_accelerates_as_it_does_per_slope():
    """Not a value of the file but the object's: a rolling ball takes 5/7 of gravity's pull,
    a sliding puck all of it; a moving set point's acceleration is fed forward through it."""
    config = load_control_config(CALIBRATION)
    assert config.ball.acceleration_per_slope == pytest.approx(5.0 / 7.0 * 9.81)
    assert config.puck.acceleration_per_slope == pytest.approx(9.81)


def test_every_value_is_commented_with_its_unit():
    text = (CALIBRATION / CONTROL_FILE).read_text()
    lines = text.splitlines()
    for path, unit in UNITS.items():
        number = line_of(text, tuple(path.split(".")))
        line = lines[number - 1]
        assert line.split("=")[0].strip() == path.split(".")[-1], (path, line)
        comment = line.partition("#")[2] or lines[number - 2]  # or on the line above
        assert unit in comment or (unit == "-" and "dimensionless" in comment), (path, line)


def replaced(tmp_path, old, new):
    folder = tmp_path / "cal"
    folder.mkdir()
    text = (CALIBRATION / CONTROL_FILE).read_text()
    assert old in text
    (folder / CONTROL_FILE).write_text(text.replace(old, new, 1))
    return folder, text.replace(old, new, 1)


BAD = [  # (old, new, field, problem)
    ("kp = 0.0286  # deg/(mm/s)", "kp = -0.05  # deg/(mm/s)", "ball.inner.kp",
     "Input should be greater than 0 (got -0.05)"),
    ("kp = 1.5  # 1/s", "kp = nan  # 1/s", "ball.outer.kp", "Input should be a finite number"),
    ("output_limit = 150.0", "output_limit = 0.0", "ball.outer.output_limit",
     "Input should be greater than 0 (got 0.0)"),
    ("deadband = 0.0  # mm:", "deadband = -1.0  # mm:", "ball.outer.deadband",
     "Input should be greater than or equal to 0 (got -1.0)"),
    ("kd = 0.0  # dimensionless", "kd = true  # dimensionless", "ball.outer.kd",
     "Input should be a valid number (got True)"),
    ("ki = 0.0  # 1/s^2", "ki = 0.0\nkj = 1.0  # 1/s^2", "ball.outer.kj",
     "unknown field (check the spelling) (got 1.0)"),
    ("max_tilt_deg = 8.0", "max_tilt_deg = 30.0", "ball.max_tilt_deg",
     "Input should be less than or equal to 15 (got 30.0)"),
    ("usable_radius_mm = 135.0", "usable_radius_mm = 150.0", "usable_radius_mm",
     "Input should be less than or equal to 140 (got 150.0)"),
    ("rate_hz = 100.0", "rate_hz = 0.0", "rate_hz", "Input should be greater than 0 (got 0.0)"),
    ("lost_s = 1.0", "lost_s = 0.1", "ball",
     "lost_s (0.1) must be above hold_lost_s (0.2): the plate holds, then levels, then stops"),
]


@pytest.mark.parametrize(("old", "new", "field", "problem"), BAD, ids=[b[2] for b in BAD])
def test_bad_values_are_one_line_file_line_field(tmp_path, old, new, field, problem):
    folder, text = replaced(tmp_path, old, new)
    with pytest.raises(ConfigError) as raised:
        load_control_config(folder)
    line = line_of(text, tuple(field.split(".")))
    assert line and str(raised.value).startswith(f"{folder / CONTROL_FILE}:{line}: {field}: ")
    assert problem in str(raised.value) and "\n" not in str(raised.value)


def test_missing_table_and_missing_file(tmp_path):
    text = (CALIBRATION / CONTROL_FILE).read_text()
    folder, _ = replaced(tmp_path, text[text.index("[puck.inner]"):], "")
    with pytest.raises(ConfigError, match=r"control.toml:\d+: puck.inner: required field is "
                       "missing$"):
        load_control_config(folder)
    (folder / CONTROL_FILE).unlink()
    with pytest.raises(ConfigError) as raised:
        load_control_config(folder)
    assert str(raised.value) == (
        f"{folder / CONTROL_FILE}: control calibration not found; run 'stewart init {folder}' "
        "to add the default control.toml (it keeps the files already there), or copy one into "
        "the folder")


def test_a_file_from_before_the_tilt_filter_and_friction_loads_without_them(tmp_path):
    """control.toml written by an earlier `stewart init` has no tilt_filter_s and no friction
    feed-forward: no filter, no feed-forward."""
    text = (CALIBRATION / CONTROL_FILE).read_text()
    folder = tmp_path / "calibration"
    folder.mkdir()
    optional = r"^(tilt_filter_s|friction_\w+) = .*\n"
    (folder / CONTROL_FILE).write_text(re.sub(optional, "", text, flags=re.M))
    assert not re.search(optional, (folder / CONTROL_FILE).read_text(), flags=re.M)
    control = load_control_config(folder)
    for obj in (control.ball, control.puck):
        assert obj.tilt_filter_s == 0.0
        assert obj.friction_static == 0.0 and obj.friction_kinetic == 0.0


@pytest.mark.parametrize("path", list(UNITS))
def test_set_value_round_trips_every_path_in_file_units(path):
    config = load_control_config(CALIBRATION)
    updated = set_value(config, path, 0.8)
    assert file_values(updated)[path] == 0.8
    assert changed(updated, config) == {path: (file_values(config)[path], 0.8)}
    assert file_values(config)[path] != 0.8  # the original is untouched


def test_set_value_refuses_unknown_paths_and_bad_values():
    config = load_control_config(CALIBRATION)
    with pytest.raises(ConfigError) as raised:
        set_value(config, "ball.inner.kq", 1.0)
    message = str(raised.value)
    assert message.startswith("ball.inner.kq: no such gain or limit; the names are {ball|puck}."
                              "{outer|inner}.{kp|ki|kd|derivative_filter_s|output_limit|"
                              "deadband}, {ball|puck}.{max_tilt_deg|")
    assert message.endswith("rate_hz, usable_radius_mm")
    for path in ("meta.notes", "ball", "ball.inner", "kp"):
        with pytest.raises(ConfigError, match="no such gain or limit"):
            set_value(config, path, 1.0)
    with pytest.raises(ConfigError, match=r"^ball.inner.kp = -1.0: Input should be greater "
                       r"than 0 \(got -1.0\)$"):
        set_value(config, "ball.inner.kp", -1.0)
    with pytest.raises(ConfigError, match=r"^puck.inner.kp = nan: Input should be a finite"):
        set_value(config, "puck.inner.kp", float("nan"))
    with pytest.raises(ConfigError, match=r"^puck.hold_lost_s = 2.0 \(puck\): lost_s \(1.0\) "
                       "must be above hold_lost_s"):
        set_value(config, "puck.hold_lost_s", 2.0)


def test_save_writes_only_the_changes_keeping_comments_and_stamps_meta(tmp_path):
    path = tmp_path / CONTROL_FILE
    before = re.sub(r'created = "[^"]*"', 'created = "2000-01-01"',
                    (CALIBRATION / CONTROL_FILE).read_text())
    path.write_text(before)
    config = set_value(set_value(load_control_config(tmp_path), "ball.inner.kp", 0.8),
                       "puck.max_tilt_deg", 6.5)
    written = save_control_config(path, config, "a test",
                                  {"ball.inner.kp", "puck.max_tilt_deg"})
    assert written == ["ball.inner.kp", "puck.max_tilt_deg"]
    assert file_values(load_control_config(tmp_path)) == file_values(config)
    old_lines, new_lines = before.splitlines(), path.read_text().splitlines()
    history = [line for line in new_lines if line.startswith("history = ")]
    produced_by = tomllib.loads(before)["meta"]["produced_by"]
    assert history == [f'history = ["2000-01-01: {produced_by}"]']  # where the rest came from
    new_lines.remove(history[0])
    assert len(old_lines) == len(new_lines)
    differ = [(a, b) for a, b in zip(old_lines, new_lines, strict=True) if a != b]
    assert [b for _, b in differ] == [
        f'created = "{dt.date.today().isoformat()}"',
        'produced_by = "a test"',
        "kp = 0.8  # deg/(mm/s): proportional gain",
        "max_tilt_deg = 6.5  # deg: limit on the commanded roll and pitch"]


def test_describe_lists_every_value_in_file_units_and_order():
    rows = describe(load_control_config(CALIBRATION))
    assert [r.path for r in rows] == list(UNITS)
    assert (rows[0].path, rows[0].value, rows[0].unit) == ("rate_hz", 100.0, "Hz")
    inner_kp = next(r for r in rows if r.path == "ball.inner.kp")
    assert (inner_kp.value, inner_kp.unit) == (0.0286, "deg/(mm/s)")


def test_session_gains_overrides_survive_a_calibration_reload(calibration_copy):
    session = Session(SessionOptions(calibration_dir=calibration_copy))
    path = calibration_copy / CONTROL_FILE
    path.write_text(path.read_text().replace("rate_hz = 100.0", "rate_hz = 50.0"))
    assert session.control.rate_hz == 50.0 and not session.control_overridden
    path.write_text(path.read_text().replace("rate_hz = 50.0", "rate_hz = 60.0"))
    session.reload_calibration()
    assert session.control.rate_hz == 60.0  # not overridden: read again
    session.set_gains(set_value(session.control, "ball.inner.kp", 0.8), "ball.inner.kp")
    session.reload_calibration()  # e.g. after `calibrate camera` rewrote camera.toml
    assert file_values(session.control)["ball.inner.kp"] == 0.8 and session.control_overridden
    session.reload_control()
    assert file_values(session.control)["ball.inner.kp"] == 0.0286
    assert not session.control_overridden
