"""Bad calibration files give one line naming the file, line and field; nothing moves."""

import json
import re

import pytest

from stewart_cli.config import META_HISTORY, load_platform_config, update_toml
from stewart_cli.errors import ConfigError

from clirun import stewart


def edit(path, old, new):
    text = path.read_text()
    assert old in text
    # surrogateescape: "\udcff" in ``new`` becomes the byte 0xff, which is not UTF-8
    path.write_bytes(text.replace(old, new, 1).encode("utf-8", "surrogateescape"))


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("base_radius_mm = 87.5", "base_radius_mm = -3",
         r"platform\.toml:\d+: geometry\.base_radius_mm: .*greater than or equal to 10"),
        # a radius in metres or cm: the rigid model took it, home reachable
        ("base_radius_mm = 87.5", "base_radius_mm = 0.0875",
         r":\d+: geometry\.base_radius_mm: Input should be greater than or equal to 10"),
        ("plate_radius_mm = 76.0", "plate_radius_mm = 7.6",
         r":\d+: geometry\.plate_radius_mm: Input should be greater than or equal to 10"),
        ("base_radius_mm = 87.5", "base_radius_mm = \"wide\"",
         r":\d+: geometry\.base_radius_mm: .*valid number"),
        ("ids = [1, 2, 3, 4, 5, 6]", "ids = [1, 2, 3]", r":\d+: servos\.ids: .*at least 6"),
        ("ids = [1, 2, 3, 4, 5, 6]", "ids = [1, 1, 3, 4, 5, 6]",
         r"servos: ids must be six distinct"),
        ("joint_max_deg = 270.0", "joint_max_deg = -5.0",
         r"limits: joint_min_deg .* must be below"),
        ("z_mm = 276.5", "", r"home\.z_mm: required field is missing"),
        ("[struts]", "[struts]\nstiffness = 3", r":\d+: struts\.stiffness: unknown field"),
        ("[geometry]", "[geometry", r"platform\.toml:\d+: not valid TOML: .*; fix the syntax"),
        # values a servo cannot have, and NaN, which would silently disable a limit
        ("joint_min_deg = 0.0", "joint_min_deg = nan",
         r":\d+: limits\.joint_min_deg: Input should be a finite number"),
        ("mm_per_deg = [0.2892,", "mm_per_deg = [inf,",
         r":\d+: struts\.mm_per_deg\.0: Input should be a finite number"),
        ("baud_rate = 4000000", "baud_rate = 0",
         r":\d+: servos\.baud_rate: must be one of the XM430's rates: 9600, 57600"),
        ("baud_rate = 4000000", "baud_rate = -57600", r":\d+: servos\.baud_rate: must be one"),
        ("baud_rate = 4000000", "baud_rate = 250000", r":\d+: servos\.baud_rate: must be one"),
        ("ids = [1, 2, 3, 4, 5, 6]", "ids = [true, 2, 3, 4, 5, 6]",
         r":\d+: servos\.ids\.0: Input should be a valid integer \(got True\)"),
        ("zero_offset_ticks = [512,", "zero_offset_ticks = [5000,",
         r":\d+: servos: zero_offset_ticks must each be in 0\.\.4095 in operating mode 3"),
        ("zero_offset_ticks = [512,", "zero_offset_ticks = [-1,",
         r"zero_offset_ticks must each be in 0\.\.4095"),
        ("base_radius_mm = 87.5", "base_radius_mm = \"87.5\"",
         r":\d+: geometry\.base_radius_mm: Input should be a valid number"),
        ("yaw_deg = 0.0", "yaw_deg = 720.0",
         r":\d+: home\.yaw_deg: Input should be less than or equal to 180"),
        # no servo has a joint beyond +-256 turns; in extended position mode nothing else
        # would stop a goal there
        ("joint_max_deg = 270.0", "joint_max_deg = 1e30",
         r":\d+: limits\.joint_max_deg: Input should be less than or equal to 92160"),
        ("joint_min_deg = 0.0", "joint_min_deg = -1e9",
         r":\d+: limits\.joint_min_deg: Input should be greater than or equal to -92160"),
        ("max_speed_deg_s = 240.0", "max_speed_deg_s = 1e-300",
         r":\d+: limits\.max_speed_deg_s: Input should be greater than or equal to 1"),
        ('port = "/dev/ttyUSB0"', 'port = ""', r":\d+: servos\.port: is empty$"),
        # a list of the wrong length in words, not pydantic's "after validation, not 5"
        ("ids = [1, 2, 3, 4, 5, 6]", "ids = [1, 2, 3, 4, 5]",
         r":\d+: servos\.ids: has 5 items: needs at least 6 items \(got \[1, 2, 3, 4, 5\]\)$"),
        ("# Soft Stewart", "# \udcff Soft Stewart",
         r"platform\.toml:1: not UTF-8 text: byte 0xff at column 3; save the file as UTF-8 "
         r"\(TOML files are UTF-8\) or retype that character$"),
        # a newer file says so, as a trajectory file does, not only which number is allowed
        ("schema_version = 1", "schema_version = 9",
         r"platform\.toml:4: schema_version: this file was written for a newer stewart-cli "
         r"\(this one reads schema_version 1\); upgrade stewart-cli \(got 9\)"),
        ("schema_version = 1", "schema_version = 0",
         r"platform\.toml:4: schema_version: must be 1"),
        ("z_mm = 276.5", "zmm = 276.5",
         r":\d+: home\.zmm: unknown field \(did you mean 'z_mm'\?\)"),
    ],
)
def test_bad_calibration_is_one_line_naming_file_line_and_field(calibration_copy, old, new,
                                                                expected):
    path = calibration_copy / "platform.toml"
    edit(path, old, new)
    with pytest.raises(ConfigError) as info:
        load_platform_config(calibration_copy)
    assert "Traceback" not in str(info.value)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    assert re.search(expected, message), message
    result = stewart(["--calibration", str(calibration_copy), "move", "--x", "5"])
    assert result.code == 2 and "Traceback" not in result.stderr
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1


def test_line_number_points_at_the_field(calibration_copy):
    path = calibration_copy / "platform.toml"
    edit(path, "plate_radius_mm = 76.0", "plate_radius_mm = 0")
    with pytest.raises(ConfigError) as info:
        load_platform_config(calibration_copy)
    line = int(re.search(r"platform\.toml:(\d+):", str(info.value)).group(1))
    assert path.read_text().splitlines()[line - 1].startswith("plate_radius_mm = 0")


def test_missing_calibration_folder(tmp_path):
    result = stewart(["--calibration", str(tmp_path / "nowhere"), "ik", "--json"])
    assert result.code == 2
    assert f"nowhere: no calibration folder; run 'stewart init {tmp_path / 'nowhere'}'" in (
        result.stderr)
    assert '"status":"error"' in result.stdout


def test_a_byte_order_mark_is_read_past_and_kept_out_of_updates(calibration_copy):
    path = calibration_copy / "platform.toml"
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())  # what Notepad writes
    assert load_platform_config(calibration_copy).schema_version == 1
    update_toml(path, {("servos", "retries"): 3}, "test suite")
    assert not path.read_bytes().startswith(b"\xef\xbb\xbf")
    assert load_platform_config(calibration_copy).servos.retries == 3


def test_an_empty_calibration_file_says_it_is_empty(calibration_copy):
    path = calibration_copy / "platform.toml"
    path.write_text("")
    with pytest.raises(ConfigError, match=rf"^{path}: the file is empty, not a platform "
                       "calibration"):
        load_platform_config(calibration_copy)


def test_update_keeps_comments_and_stamps_meta(calibration_copy):
    path = calibration_copy / "platform.toml"
    update_toml(path, {("servos", "zero_offset_ticks"): [500, 3500, 500, 3500, 500, 3500]},
                "test suite")
    text = path.read_text()
    assert "# HSA handedness alternates within a pair" in text
    config = load_platform_config(calibration_copy)
    assert config.servos.zero_offset_ticks[0] == 500 and config.meta.produced_by == "test suite"


def test_each_update_keeps_the_stamp_it_replaces_in_a_bounded_history(calibration_copy):
    path = calibration_copy / "platform.toml"
    first = load_platform_config(calibration_copy).meta
    for k in range(META_HISTORY + 5):
        update_toml(path, {("servos", "zero_offset_ticks"): [k] * 6}, f"write {k}")
    meta = load_platform_config(calibration_copy).meta
    assert meta.produced_by == f"write {META_HISTORY + 4}"
    assert len(meta.history) == META_HISTORY
    assert meta.history[-1].endswith(f": write {META_HISTORY + 3}")
    assert f"{first.created}: {first.produced_by}" not in meta.history  # the oldest drop out


def test_an_update_of_a_file_broken_since_it_was_loaded_names_it_and_writes_nothing(
        calibration_copy):
    """A shell session loaded the file, then an editor left it unparsable: the calibration
    command's write says where, as loading would, and leaves the operator's text alone."""
    path = calibration_copy / "platform.toml"
    edit(path, "[geometry]", "[geometry")
    broken = path.read_bytes()
    with pytest.raises(ConfigError, match=rf"^{path}:\d+: not valid TOML: "):
        update_toml(path, {("servos", "retries"): 3}, "test suite")
    assert path.read_bytes() == broken


def test_a_calibration_write_that_fails_is_one_line_and_keeps_the_file(calibration_copy):
    """A folder that takes no new file (read-only, full, or here the temporary's name taken by
    a folder) is a usage error naming the file, exit 2, and the file is as it was."""
    path = calibration_copy / "control.toml"
    before = path.read_bytes()
    (calibration_copy / "control.toml.tmp").mkdir()
    result = stewart(["--calibration", str(calibration_copy), "gains", "set", "ball.inner.kp",
                      "0.03", "--save", "--yes"])
    assert result.code == 2, result.stderr
    assert result.stderr.startswith(f"error: {path}: cannot write it (") and (
        result.stderr.count("\n") == 1), result.stderr
    assert path.read_bytes() == before


def test_an_update_of_a_symlinked_file_rewrites_the_file_it_points_to(calibration_copy,
                                                                       tmp_path):
    shared = tmp_path / "shared.toml"
    path = calibration_copy / "platform.toml"
    path.replace(shared)
    path.symlink_to(shared)
    update_toml(path, {("servos", "retries"): 3}, "test suite")
    assert path.is_symlink() and path.resolve() == shared
    assert load_platform_config(calibration_copy).servos.retries == 3


def test_config_check_validates_every_calibration_file(calibration_copy):
    ok = stewart(["--calibration", str(calibration_copy), "config", "check", "--json"])
    assert ok.code == 0 and ('"files":["platform.toml","camera.toml","sim.toml",'
                             '"control.toml"]') in ok.stdout
    for name, old, new in (("camera.toml", "[image]", "[image]\nwidth = -1"),
                           ("sim.toml", "[servo]", "[servo]\nbogus = 1"),
                           ("control.toml", "[ball.inner]", "[ball.inner]\nbogus = 1")):
        path = calibration_copy / name
        original = path.read_text()
        edit(path, old, new)
        result = stewart(["--calibration", str(calibration_copy), "config", "check"])
        assert result.code == 2 and f"{name}:" in result.stderr, result.stderr
        assert result.stderr.count("\n") == 1
        path.write_text(original)


def test_config_check_names_a_folder_with_brackets_as_it_is(calibration_copy):
    """A folder named 'lab[bold]' was printed as 'lab': its name read as markup."""
    folder = calibration_copy.rename(calibration_copy.with_name("lab[bold]"))
    result = stewart(["--calibration", str(folder), "config", "check"])
    assert result.code == 0 and f"ok:{folder}:" in "".join(result.stdout.split())  # wrapped


def test_config_check_warns_of_a_lens_no_camera_has(calibration_copy):
    """A focal length typed in mm (3.6, a 179 deg lens) reads as a valid file; the check says
    what `calibrate camera` would have refused, and still exits 0 (a file written with --force
    is the operator's choice)."""
    args = ["--calibration", str(calibration_copy), "config", "check", "--json"]
    assert json.loads(stewart(args).stdout)["warnings"] == []
    edit(calibration_copy / "camera.toml", "fx_px = 900.0", "fx_px = 3.6")
    result = stewart(args)
    assert result.code == 0, result.stderr
    warnings = json.loads(result.stdout)["warnings"]
    assert len(warnings) == 2 and all(w.startswith("camera.toml: ") for w in warnings)
    assert "fx 3.6 px gives a 179.4 deg field of view" in warnings[0]
    assert all(w.endswith("run `stewart calibrate camera` again") for w in warnings)
    shown = stewart(args[:-1])
    assert shown.code == 0 and "warning: camera.toml: fx 3.6 px" in shown.stdout


@pytest.mark.parametrize(
    ("name", "old", "new", "expected"),
    [
        ("camera.toml", "distortion = [-0.05,", "distortion = [nan,",
         r"camera\.toml:\d+: intrinsics\.distortion\.0: Input should be a finite number"),
        ("camera.toml", "size_mm = 40.0", "size_mm = inf",
         r"camera\.toml:\d+: tags\.0\.size_mm: Input should be a finite number"),
        ("camera.toml", "cx_px = 639.5", "cx_px = 5000.0",
         r"camera\.toml: intrinsics: the principal point \(5000\.0, 359\.5\) px "
         r"is outside the 1280x720 image"),
        ("camera.toml", "fps = 90", "fps = nan", r"camera\.toml:\d+: image\.fps: .*finite"),
        # huge values: the renderer's 47 TiB frame, pthread_create aborting the process
        ("camera.toml", "width_px = 1280", "width_px = 1000000000",
         r"camera\.toml:\d+: image\.width_px: Input should be less than or equal to 16384"),
        ("camera.toml", "fps = 90", "fps = 1e-9",
         r"camera\.toml:\d+: image\.fps: Input should be greater than or equal to 1"),
        ("camera.toml", "nthreads = 1 ", "nthreads = 100000 ",
         r"camera\.toml:\d+: detector\.nthreads: Input should be less than or equal to 64"),
        ("sim.toml", "mass_kg = 1.0 ", "mass_kg = nan ",
         r"sim\.toml:\d+: plate\.mass_kg: Input should be a finite number"),
        ("sim.toml", "ticks_per_rev = 4096", "ticks_per_rev = 4096.5",
         r"sim\.toml:\d+: servo\.ticks_per_rev: Input should be a valid integer"),
        ("camera.toml", "schema_version = 1", "schema_version = 2",
         r"camera\.toml:4: schema_version: this file was written for a newer stewart-cli"),
    ],
)
def test_camera_and_twin_files_refuse_what_a_lens_or_servo_cannot_have(calibration_copy, name,
                                                                       old, new, expected):
    edit(calibration_copy / name, old, new)
    result = stewart(["--calibration", str(calibration_copy), "config", "check"])
    assert result.code == 2 and result.stderr.count("\n") == 1, result.stderr
    assert re.search(expected, result.stderr), result.stderr


def test_config_show_prints_toml_that_reads_back_and_json(calibration_copy):
    import json
    import tomllib

    args = ["--calibration", str(calibration_copy), "config", "show"]
    shown = stewart(args)
    assert shown.code == 0, shown.stderr
    assert shown.stdout.startswith(f"# {calibration_copy / 'platform.toml'}\n")
    as_toml = tomllib.loads(shown.stdout)  # not a Python dict's repr, and no line wrapped
    as_json = json.loads(stewart([*args, "--json"]).stdout)
    assert as_json.pop("status") == "ok"
    assert as_toml == as_json == load_platform_config(calibration_copy).model_dump()
