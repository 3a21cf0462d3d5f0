"""Trajectory files: the schema, its one-line errors, segment selection, reachability, and the
shipped letters (trajectories/make_letters.py's output, within the issue's rules)."""

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.control.trajectory import Segment, Trajectory
from stewart_cli.control.trajectory_file import (
    check_reachable,
    load_trajectory,
    scale_warnings,
    segment_line,
    select_segments,
    step_warnings,
    summarize,
)
from stewart_cli.errors import ConfigError, UnreachablePoseError

from clirun import assert_contract, stewart
from conftest import CALIBRATION, REPO

TRAJECTORIES = REPO / "trajectories"
BASE = """\
schema_version = 1
name = "T"
object = "ball"
units = "mm"
frame = "plate"
dwell_s = 2.0

[[segments]]
name = "A"
waypoints = [[0.0, 0.0], [10.0, 0.0]]

[[segments]]
name = "B"
waypoints = [
    [0.0, 0.0], [10.0, 0.0],
    [20.0, 0.0], [30.0, 5.0],
]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "t.toml"
    path.write_text(text, encoding="utf-8")
    return path


def variant(old: str, new: str) -> str:
    assert old in BASE
    return BASE.replace(old, new, 1)


def test_loads_into_si_with_per_segment_dwell(tmp_path):
    text = variant('name = "B"\n', 'name = "B"\ndwell_s = 5.0\n').replace('"mm"', '"cm"')
    loaded = load_trajectory(write(tmp_path, text))
    assert (loaded.name, loaded.object, loaded.source) == ("T", "ball", tmp_path / "t.toml")
    assert [s.name for s in loaded.segments] == ["A", "B"]
    assert [s.dwell_s for s in loaded.segments] == [2.0, 5.0]
    np.testing.assert_allclose(loaded.segments[1].waypoints[3], [0.30, 0.05])  # cm -> m
    assert loaded.segments[0].waypoints.shape == (2, 2)


CASES = [  # (old, new, exit code, expected message after "error: FILE")
    # TOML syntax: the line where the edit went wrong, not only tomllib's position (a missing
    # ']' was reported "at end of document", or at the next [[segments]], with no line)
    ("[30.0, 5.0],\n]", "[30.0, 5.0],\n", 2,
     ":14: not valid TOML: Invalid value; the file ends before this statement does (a ']', "
     "'}' or quote missing?)"),
    ("[10.0, 0.0]]", "[10.0, 0.0]", 2, ":10: not valid TOML: Unclosed array; close it with ']'"),
    ("[10.0, 0.0]]", "[10.0 0.0]]", 2, ":10: not valid TOML: Unclosed array; at column 32: "
     "separate its items with ',' or close it with ']'"),
    # a key after a multi-line waypoints array: its own line, not the segment's header (the
    # array's "[20.0, 0.0]," lines were taken for the next table)
    ('    [20.0, 0.0], [30.0, 5.0],\n]\n', '    [20.0, 0.0], [30.0, 5.0],\n]\ndwell_s = -1\n', 2,
     ":18: segment 2 ('B') dwell_s: Input should be greater than or equal to 0.1 (got -1)"),
    # a header field written at the end of the file: it lands in the last segment
    ('    [20.0, 0.0], [30.0, 5.0],\n]\n', '    [20.0, 0.0], [30.0, 5.0],\n]\nunits = "cm"\n', 2,
     ":18: segment 2 ('B') units: a top-level field, not a segment's: move it above the first "
     "[[segments]] (every key below a [[segments]] header belongs to that segment)"),
    # the header's dwell written after the segments: it lands in the last one, which has it
    ('    [20.0, 0.0], [30.0, 5.0],\n]\n', '    [20.0, 0.0], [30.0, 5.0],\n]\ndwell_s = 1.0\n'
     'dwell_s = 3.0\n', 2, ":19: not valid TOML: Cannot overwrite a value; this key is already set "
     "in its table: keep one (a key below a [table] or [[table]] header belongs to that table)"),
    ('name = "A"', 'name = "A', 2, ":9: not valid TOML: Illegal character '\\n'; fix the syntax "
     "at column 10"),
    ("schema_version = 1", "schema_version = 2", 2,
     ":1: schema_version: this file was written for a newer stewart-cli (this one reads "
     "schema_version 1); upgrade stewart-cli (got 2)"),
    ("schema_version = 1", "schema_version = 0", 2, ":1: schema_version: must be 1 (got 0)"),
    ("schema_version = 1", 'schema_version = "1"', 2,
     ":1: schema_version: Input should be a valid integer (got '1')"),
    ("[20.0, 0.0]", "[nan, 0.0]", 2,
     ":16: segment 2 ('B') waypoint 3: must be [x, y]: two finite numbers (got [nan, 0.0])"),
    ("[30.0, 5.0]", '"up"', 2, ":16: segment 2 ('B') waypoint 4: must be [x, y]: two numbers "
     "(got 'up')"),
    ("[30.0, 5.0]", '[30.0, "5"]', 2, ":16: segment 2 ('B') waypoint 4: must be [x, y]: two "
     "numbers (got [30.0, '5'])"),
    ("[10.0, 0.0],\n", "[10.0, 0.0, 1.0],\n", 2, ":15: segment 2 ('B') waypoint 2: must be "
     "[x, y]: two numbers (got [10.0, 0.0, 1.0])"),
    ("[[0.0, 0.0], [10.0", "[[true, 0.0], [10.0", 2, ":10: segment 1 ('A') waypoint 1: must be "
     "[x, y]: two numbers (got [True, 0.0])"),
    # an empty list or name: what to write, not pydantic's "List should have at least 1 item
    # after validation, not 0"
    ("[[0.0, 0.0], [10.0, 0.0]]", "[]", 2, ":10: segment 1 ('A') waypoints: is empty; give it "
     "at least one [x, y] in the file's units, or delete the segment (its [[segments]] header, "
     "name and waypoints)"),
    (BASE[BASE.index("[[segments]]"):], "segments = []\n", 2,
     ":8: segments: is empty; write a [[segments]] table with its name and waypoints "
     "(trajectories/README.md) in its place"),
    ('name = "B"', 'name = ""', 2,
     ":13: segment 2 name: is empty; give it a name (what --segment NAME selects)"),
    ('name = "T"', 'name = ""', 2,
     ":2: name: is empty; give it a name (what the recording calls the trajectory)"),
    (BASE[BASE.index("[[segments]]"):], "", 2, ": segments: required field is missing; add a "
     "[[segments]] table with its name and waypoints (trajectories/README.md)"),
    ('name = "T"\n', 'name = "T"\ncolour = "red"\n', 2,
     ":3: colour: unknown field (check the spelling) (got 'red')"),
    ('name = "B"\n', 'name = "B"\nspeed = 3.0\n', 2,
     ":14: segment 2 ('B') speed: unknown field (check the spelling) (got 3.0)"),
    ('units = "mm"', 'units = "inch"', 2, ":4: units: Input should be 'mm', 'cm' or 'm' "
     "(got 'inch')"),
    ('frame = "plate"', 'frame = "base"', 2, ":5: frame: Input should be 'plate' (got 'base')"),
    ('object = "ball"', 'object = "cube"', 2,
     ":3: object: Input should be 'ball' or 'puck' (got 'cube')"),
    ("dwell_s = 2.0", "dwell_s = 0", 2,
     ":6: dwell_s: Input should be greater than or equal to 0.1 (got 0)"),
    # --dwell's range: a nanosecond traces nothing, a billion seconds is a typo
    ("dwell_s = 2.0", "dwell_s = 1e-9", 2,
     ":6: dwell_s: Input should be greater than or equal to 0.1 (got 1e-09)"),
    ("dwell_s = 2.0", "dwell_s = 1e9", 2,
     ":6: dwell_s: Input should be less than or equal to 600 (got 1000000000.0)"),
    ('name = "A"\n', 'name = "A"\ndwell_s = 601.0\n', 2,
     ":10: segment 1 ('A') dwell_s: Input should be less than or equal to 600 (got 601.0)"),
    ("dwell_s = 2.0", "dwell_s = inf", 2, ":6: dwell_s: Input should be a finite number "
     "(got inf)"),
    ('name = "A"\n', 'name = "A"\ndwell_s = -1.0\n', 2,
     ":10: segment 1 ('A') dwell_s: Input should be greater than or equal to 0.1 (got -1.0)"),
    ('name = "T"\n', "", 2, ": name: required field is missing; add it above the first "
     "[[segments]] (the fields: trajectories/README.md)"),
    ('name = "A"\n', "", 2, ":8: segment 1 name: required field is missing; "
     "add it below this segment's [[segments]] header"),
    # a misspelt required key: the unknown key the operator typed, not the missing one
    ('name = "A"\n', 'nme = "A"\n', 2,
     ":9: segment 1 nme: unknown field (did you mean 'name'?) (got 'A')"),
    ('name = "T"\n', 'nam = "T"\n', 2, ":2: nam: unknown field (did you mean 'name'?) (got 'T')"),
    ("[30.0, 5.0]", "[130.0, 60.0]", 3,
     ":16: segment 2 ('B') waypoint 4 at (130.0, 60.0) mm is 143.2 mm from the plate centre, "
     "beyond the usable radius of 135.0 mm (control.toml usable_radius_mm); nothing moved"),
]


@pytest.mark.parametrize(("old", "new", "code", "message"), CASES,
                         ids=[c[3][:40] for c in CASES])
def test_bad_file_is_one_line_naming_file_line_and_field(tmp_path, old, new, code, message):
    path = write(tmp_path, variant(old, new))
    args = ["--calibration", str(CALIBRATION), "config", "check", "--trajectory", str(path)]
    result = stewart(args)
    assert_contract(result, args)
    assert (result.code, result.stderr) == (code, f"error: {path}{message}\n")


def test_not_toml_not_text_and_missing_files(tmp_path):
    broken = write(tmp_path, BASE.replace('name = "T"', 'name = '))
    with pytest.raises(ConfigError, match=rf"^{broken}:2: not valid TOML: "):
        load_trajectory(broken)
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"schema_version = 1\n\xff\xfe\x00")
    with pytest.raises(ConfigError, match=rf"^{binary}: not a text file: binary data \(a NUL "
                       r"byte\); give a trajectory file \(a \.toml file\)$"):
        load_trajectory(binary)
    with pytest.raises(ConfigError, match=rf"^{tmp_path / 'none.toml'}: trajectory file not "
                       r"found \(check the path; trajectories/ holds the shipped ones\)$"):
        load_trajectory(tmp_path / "none.toml")
    with pytest.raises(ConfigError, match=rf"^{tmp_path}: is a directory; give a trajectory "
                       r"file \(a \.toml file\)$"):
        load_trajectory(tmp_path)


@pytest.mark.parametrize("mark", [b"", b"\xef\xbb\xbf"], ids=["plain", "byte-order mark"])
def test_text_not_in_utf8_is_named_by_line_and_column_not_byte_offset(tmp_path, mark):
    """A Latin-1 e-acute (an editor's "Western" encoding) in a segment's name: the line and
    column an editor goes to, as a syntax error gives, not the byte offset (was "byte 97")."""
    latin = tmp_path / "latin.toml"
    latin.write_bytes(mark + variant('name = "B"', 'name = "caf\u00e9"').encode("latin-1"))
    with pytest.raises(ConfigError) as info:
        load_trajectory(latin)
    assert str(info.value) == (f"{latin}:13: not UTF-8 text: byte 0xe9 at column 12; save the "
                               "file as UTF-8 (TOML files are UTF-8) or retype that character")


def test_a_byte_order_mark_is_read_past_and_an_empty_file_says_so(tmp_path):
    marked = tmp_path / "bom.toml"
    marked.write_bytes(b"\xef\xbb\xbf" + BASE.encode())  # what Notepad writes
    assert load_trajectory(marked).name == "T"
    marked.write_bytes(b"\xef\xbb\xbf" + variant("[20.0, 0.0]", "[nan, 0.0]").encode())
    with pytest.raises(ConfigError, match=r"bom\.toml:16: segment 2 \('B'\) waypoint 3"):
        load_trajectory(marked)  # the lines are still counted from the file's first
    empty = write(tmp_path, "")
    with pytest.raises(ConfigError, match=rf"^{empty}: the file is empty, not a trajectory "
                       r"file \(check the path; trajectories/ holds the shipped ones\)$"):
        load_trajectory(empty)
    comments = write(tmp_path, "# to do\n")
    with pytest.raises(ConfigError, match=r": the file is empty \(only comments\), not a"):
        load_trajectory(comments)


def test_the_files_dwell_has_the_range_of_the_dwell_option():
    from typer.main import get_command

    from stewart_cli.cli.app import app
    from stewart_cli.plausible import DWELL_MAX_S, DWELL_MIN_S

    trace = get_command(app).commands["trace"]  # type: ignore[attr-defined]
    option = next(p for p in trace.params if p.name == "dwell")
    assert f"[{DWELL_MIN_S:g}..{DWELL_MAX_S:g} s]" in option.help


def test_unreachable_in_other_units_names_position_in_mm(tmp_path):
    path = write(tmp_path, BASE.replace('"mm"', '"cm"'))  # segment B's [20.0, 0.0] is 20 cm
    with pytest.raises(UnreachablePoseError) as raised:
        check_reachable(load_trajectory(path), 0.135)
    assert str(raised.value).startswith(f"{path}:16: segment 2 ('B') waypoint 3 at "
                                        "(200.0, 0.0) mm is 200.0 mm from the plate centre")
    assert raised.value.exit_code == 3


def test_waypoints_in_a_smaller_unit_than_the_file_says_are_named(tmp_path):
    """mm written under units = "m": 10 m off the plate, and the error says what to change."""
    path = write(tmp_path, BASE.replace('"mm"', '"m"'))
    with pytest.raises(UnreachablePoseError) as raised:
        check_reachable(load_trajectory(path), 0.135)
    assert str(raised.value).endswith("nothing moved (units = 'm': if the numbers are in mm, "
                                      "write units = 'mm')")
    far = write(tmp_path, BASE.replace("[30.0, 5.0]", "[300.0, 5.0]"))  # off the plate in mm
    with pytest.raises(UnreachablePoseError, match="nothing moved$"):
        check_reachable(load_trajectory(far), 0.135)


def test_a_picked_segment_off_the_plate_is_named_by_its_place_in_the_file(tmp_path):
    """With --segment B the check counted segments of the selection: 'segment 1', and the line
    of segment A's waypoint."""
    path = write(tmp_path, BASE.replace("[30.0, 5.0]", "[300.0, 5.0]"))
    with pytest.raises(UnreachablePoseError, match=rf"^{path}:16: segment 2 \('B'\) waypoint 4"):
        check_reachable(select_segments(load_trajectory(path), ["B"]), 0.135)


def test_a_segment_smaller_than_the_object_can_trace_is_warned_with_the_likely_unit(tmp_path):
    """Metres written under units = "mm" traced a dot at the centre without a word."""
    metres = BASE.replace("[10.0, 0.0]", "[0.01, 0.0]").replace("[20.0, 0.0]", "[0.02, 0.0]")
    metres = metres.replace("[30.0, 5.0]", "[0.03, 0.005]")
    loaded = load_trajectory(write(tmp_path, metres))
    warnings = scale_warnings(loaded)
    assert warnings == [
        f"{tmp_path / 't.toml'}:8: segment 'A': its 2 waypoints lie within 0.01 mm, less than the "
        "object can be placed (units = 'mm'); if the numbers are in m, write units = 'm'",
        f"{tmp_path / 't.toml'}:12: segment 'B': its 4 waypoints lie within 0.03 mm, less than "
        "the object can be placed (units = 'mm'); if the numbers are in m, write units = 'm'"]
    assert scale_warnings(select_segments(loaded, ["B"])) == warnings[1:]
    checked = stewart(["config", "check", "--trajectory", str(tmp_path / "t.toml"), "--json"])
    assert checked.code == 0 and json.loads(checked.stdout)["trajectory"]["warnings"] == warnings
    assert scale_warnings(load_trajectory(write(tmp_path, BASE))) == []
    assert scale_warnings(load_trajectory(TRAJECTORIES / "hello_world.toml")) == []


def test_a_step_too_long_for_the_dwell_is_warned_with_the_dwell_it_needs(tmp_path):
    """A 200 mm step in an 8 s dwell traced the puck at 4.8 cm2 (0.011 with a 10 s dwell)
    without a word: the puck had not settled when the scored last quarter began."""
    long = BASE.replace('object = "ball"', 'object = "puck"').replace("dwell_s = 2.0",
                                                                     "dwell_s = 8.0")
    long = long.replace("[20.0, 0.0], [30.0, 5.0]", "[-100.0, 0.0], [100.0, 0.0]")
    path = write(tmp_path, long)
    loaded = load_trajectory(path)
    warning = (f"{path}:16: segment 2 ('B') waypoint 4 is 200 mm from the one before: at the "
               "puck's top speed of 60 mm/s (control.toml puck.outer.output_limit) "
               "it has not settled when the scored last 25% of the 8 s dwell begins, and the MSE "
               "counts its approach; put waypoints between, or give the segment dwell_s = 10 or "
               "more")
    assert step_warnings(loaded, "puck", 0.06) == [warning]
    assert step_warnings(loaded, "puck", 0.09) == []  # a faster loop arrives in time
    checked = stewart(["--calibration", str(CALIBRATION), "config", "check", "--trajectory",
                       str(path), "--json"])
    assert checked.code == 0 and json.loads(checked.stdout)["trajectory"]["warnings"] == [warning]
    hello = load_trajectory(TRAJECTORIES / "hello_world.toml")
    assert step_warnings(hello, "puck", 0.06) == []


def test_reachability_of_a_built_trajectory_has_no_file():
    far = Trajectory("built", "puck", (Segment("x", np.array([[0.0, 0.0], [0.2, 0.0]]), 1.0),))
    with pytest.raises(UnreachablePoseError, match=r"^trajectory 'built': segment 1 \('x'\) "
                       r"waypoint 2 at \(200\.0, 0\.0\) mm is 200\.0 mm"):
        check_reachable(far, 0.135)
    check_reachable(far, 0.2)  # on the limit is allowed


def test_select_segments_keeps_repeated_names_in_file_order():
    hello = load_trajectory(TRAJECTORIES / "hello_world.toml")
    picked = select_segments(hello, ["O", "L"])
    assert [s.name for s in picked.segments] == ["L", "L", "O", "O", "L"]
    assert picked.source == hello.source and picked.name == hello.name
    assert select_segments(hello, []) is hello
    with pytest.raises(ConfigError) as raised:
        select_segments(hello, ["L", "Q"])
    assert str(raised.value) == (f"{TRAJECTORIES / 'hello_world.toml'}: no segment named 'Q'; "
                                 "it has H, E, L, O, W, R, D")


def test_unknown_segment_option_is_a_usage_error_naming_the_names(tmp_path):
    path = write(tmp_path, BASE)
    args = ["--calibration", str(CALIBRATION), "config", "check", "--trajectory", str(path),
            "--segment", "B", "--segment", "C", "--json"]
    result = stewart(args)
    assert_contract(result, args)
    assert result.code == 2
    assert result.stderr == f"error: {path}: no segment named 'C'; it has A, B\n"


def test_config_check_summarizes_a_trajectory():
    path = TRAJECTORIES / "hello_world.toml"
    args = ["--calibration", str(CALIBRATION), "config", "check", "--trajectory", str(path),
            "--segment", "H", "--json"]
    result = stewart(args)
    data = assert_contract(result, args)
    assert result.code == 0 and "control.toml" in data["files"]
    summary = data["trajectory"]
    assert [s["name"] for s in summary["segments"]] == ["H"]
    (h,) = summary["segments"]
    assert h["duration_s"] == h["waypoints"] * 8.0 == summary["duration_s"]
    assert summary["usable_radius_mm"] == 135.0
    assert math.isclose(h["max_radius_mm"], math.hypot(60.0, 110.0), rel_tol=1e-5)
    human = stewart(["--calibration", str(CALIBRATION), "config", "check", "--trajectory",
                     str(path)])
    assert human.code == 0 and "10 segments" in " ".join(human.stdout.split())
    one = stewart(["--calibration", str(CALIBRATION), "config", "check", "--trajectory",
                   str(path), "--segment", "E"])  # 35 waypoints, 8 s each
    assert "1 segment (E 35 waypoints)" in " ".join(one.stdout.split())
    assert "one trial 4.7 min at its dwell" in " ".join(one.stdout.split())
    square = stewart(["--calibration", str(CALIBRATION), "config", "check", "--trajectory",
                      str(TRAJECTORIES / "square.toml")])  # 8 waypoints, 3 s each: not "0.4 min"
    assert "one trial 24 s at its dwell" in " ".join(square.stdout.split())


def test_segment_line_finds_items_across_lines_strings_and_comments():
    text = ('[[segments]]\nname = "a#["\nwaypoints = [ # [not, this]\n  [1, 2], "x[",\n'
            '  [3, 4]]\n[[segments]]\nwaypoints = [[5, 6]]\n')
    assert [segment_line(text, 0, "waypoints", i) for i in range(3)] == [4, 4, 5]
    assert segment_line(text, 1, "waypoints", 0) == 7
    assert segment_line(text, 1) == 6 and segment_line(text, 2) is None
    assert segment_line(text, 1, "name") == 6  # not in the segment: its header


# --- the shipped files -------------------------------------------------------------------


def make_letters():
    spec = importlib.util.spec_from_file_location("make_letters", TRAJECTORIES / "make_letters.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_letters", module)  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_shipped_files_are_what_the_script_writes():
    for name, text in make_letters().files().items():
        assert (TRAJECTORIES / name).read_text(encoding="utf-8") == text, (
            f"{name}: run python trajectories/make_letters.py")


def test_hello_world_header_is_the_issues():
    head = (TRAJECTORIES / "hello_world.toml").read_text().split("[[segments]]")[0]
    for line in ['schema_version = 1', 'name = "HELLO WORLD"',
                 'object = "puck"      # "ball" or "puck"', 'units = "mm"         # waypoint units',
                 'frame = "plate"      # top plate frame: origin at the plate centre, x, y in its '
                 'surface', 'dwell_s = 8.0        # time at each waypoint before the next']:
        assert line in head


@pytest.mark.parametrize("file", ["hello_world.toml", "more_letters.toml"])
def test_every_letter_is_22_cm_high_centred_reachable_and_evenly_spaced(file):
    letters = load_trajectory(TRAJECTORIES / file)
    check_reachable(letters, 0.135)
    for segment in letters.segments:
        mm = segment.waypoints * 1000.0
        where = f"{file} {segment.name}"
        assert 24 <= len(mm) <= 44, where
        assert np.ptp(mm[:, 1]) == pytest.approx(220.0, abs=0.15), where
        assert np.ptp(mm[:, 0]) <= 130.0, where
        centre = (mm.min(axis=0) + mm.max(axis=0)) / 2.0
        np.testing.assert_allclose(centre, 0.0, atol=0.1, err_msg=where)
        # corners within 128 mm: a puck overshooting one stays inside the tracker's 140 mm
        assert np.linalg.norm(mm, axis=1).max() <= 128.0, where
        steps = np.linalg.norm(np.diff(mm, axis=0), axis=1)  # one continuous path: no jumps
        assert steps.min() >= 14.0 and steps.max() <= 25.0, (where, steps.min(), steps.max())
        assert segment.dwell_s == 8.0


def test_the_shipped_trajectories_are_the_issues():
    hello = load_trajectory(TRAJECTORIES / "hello_world.toml")
    assert (hello.name, hello.object) == ("HELLO WORLD", "puck")
    assert "".join(s.name for s in hello.segments) == "HELLOWORLD"
    more = load_trajectory(TRAJECTORIES / "more_letters.toml")
    assert not {s.name for s in more.segments} & set("HELLOWORLD")
    square = load_trajectory(TRAJECTORIES / "square.toml")
    (side,) = square.segments
    assert square.object == "ball" and len(side.waypoints) == 8
    assert np.ptp(side.waypoints, axis=0) == pytest.approx([0.1, 0.1])
    rows = summarize(square)
    assert rows[0].duration_s == 8 * side.dwell_s
    assert json.dumps(rows[0].max_radius)  # a plain float


def test_names_with_brackets_are_printed_as_written_not_read_as_markup(tmp_path):
    """A segment named 'C[/]' stopped config check, trace (after its run) and replay with an
    internal error (rich's MarkupError), and one named '[red]C' printed as 'C'."""
    path = write(tmp_path, variant('name = "A"', 'name = "C[/]"').replace(
        'name = "B"', 'name = "[red]C"').replace("dwell_s = 2.0", "dwell_s = 0.1"))
    runs = ["--calibration", str(CALIBRATION), "--runs", str(tmp_path / "runs")]
    for args in (["config", "check", "--trajectory", str(path)], ["trace", str(path)],
                 ["replay", "last"]):
        result = stewart([*runs, *args])
        assert_contract(result, args)
        assert result.code == 0, (args, result.stdout)
        assert "C[/]" in result.stdout and "[red]C" in result.stdout, (args, result.stdout)
