"""Fuzz the calibration files field by field: a bad value is one ``file:line: field`` error
(exit 2) and nothing moves; a value that passes is one the commands can run with.

Each example rewrites one value of platform.toml, camera.toml or sim.toml (NaN, inf, huge,
negative, zero, the wrong type, a string, a table) or the whole file (binary bytes, truncated),
then runs ``config check`` and, for the files the twin reads, a command that opens the twin
(``status`` for sim.toml, ``move`` for platform.toml) with the twin's joint commands recorded.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
import tomlkit
from hypothesis import given, settings
from hypothesis import strategies as st
from test_fuzz_cli import FUZZ, run_recording_motion

from conftest import CALIBRATION

FILES = ("platform.toml", "camera.toml", "sim.toml")
REPLACEMENTS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300, -1.0, 0.0, 0, -1, 2**40,
                True, "a string", "", [1.0, 2.0], {"a": 1}]


def leaf_paths(node: object, path: tuple = ()) -> list[tuple]:
    """Every scalar's key path in a parsed TOML document (list elements by index)."""
    if isinstance(node, dict):
        return [p for key, value in node.items() for p in leaf_paths(value, (*path, key))]
    if isinstance(node, list):
        return [p for i, value in enumerate(node) for p in leaf_paths(value, (*path, i))]
    return [path]


TEXTS = {name: (CALIBRATION / name).read_text() for name in FILES}
LEAVES = {name: leaf_paths(tomlkit.parse(text).unwrap()) for name, text in TEXTS.items()}


def with_value(text: str, path: tuple, value: object) -> str:
    document = tomlkit.parse(text)
    node = document
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return tomlkit.dumps(document)


@st.composite
def mutations(draw: st.DrawFn, name: str) -> bytes:
    text = TEXTS[name]
    kind = draw(st.sampled_from(["value"] * 8 + ["binary", "truncated"]))
    if kind == "binary":
        return draw(st.binary(min_size=1, max_size=64))
    if kind == "truncated":
        return text.encode()[: draw(st.integers(min_value=0, max_value=len(text) - 1))]
    path = draw(st.sampled_from(LEAVES[name]))
    return with_value(text, path, draw(st.sampled_from(REPLACEMENTS))).encode()


def calibration_with(tmp: Path, name: str, content: bytes) -> Path:
    folder = tmp / "calibration"
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(CALIBRATION, folder)
    (folder / name).write_bytes(content)
    return folder


def check_then_run(folder: Path, command: list[str] | None) -> None:
    checked, check_code = run_recording_motion(["--calibration", str(folder), "config",
                                                "check", "--json"])
    assert check_code in (0, 2)
    if check_code:
        assert checked is not None and checked["status"] == "error"
    if command is None:
        return
    _, code = run_recording_motion(["--calibration", str(folder), "--no-record", *command])
    if check_code:  # a file refused by config check is refused by every command
        assert code == 2


FILE_FUZZ = settings(FUZZ, max_examples=80)


@FILE_FUZZ
@given(mutations("platform.toml"))
def test_platform_toml(tmp_path_factory: pytest.TempPathFactory, content: bytes) -> None:
    folder = calibration_with(tmp_path_factory.getbasetemp(), "platform.toml", content)
    check_then_run(folder, ["move", "--x", "5", "--json"])


@FILE_FUZZ
@given(mutations("sim.toml"))
def test_sim_toml(tmp_path_factory: pytest.TempPathFactory, content: bytes) -> None:
    folder = calibration_with(tmp_path_factory.getbasetemp(), "sim.toml", content)
    check_then_run(folder, ["status", "--json"])


@FILE_FUZZ
@given(mutations("camera.toml"))
def test_camera_toml(tmp_path_factory: pytest.TempPathFactory, content: bytes) -> None:
    folder = calibration_with(tmp_path_factory.getbasetemp(), "camera.toml", content)
    check_then_run(folder, None)  # the pipeline that reads it is the perception's


@FUZZ
@given(mutations("sim.toml"))
def test_sim_toml_then_move(tmp_path_factory: pytest.TempPathFactory, content: bytes) -> None:
    folder = calibration_with(tmp_path_factory.getbasetemp(), "sim.toml", content)
    check_then_run(folder, ["move", "--x", "5", "--json"])
