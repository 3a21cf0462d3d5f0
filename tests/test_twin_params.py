"""calibration/sim.toml is the twin's documentation: it holds every parameter, each with its
source written beside it, and the defaults in params.py are exactly its values."""

from __future__ import annotations

import re
import tomllib

from test_twin_support import CALIBRATION

from stewart_cli.sim.params import SIM_FILE, SimConfig, load_sim_config

KEY = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=")
SECTION = re.compile(r"^\s*\[([^\]]+)\]")


def sim_text() -> str:
    return (CALIBRATION / SIM_FILE).read_text(encoding="utf-8")


def uncommented_keys(text: str) -> list[str]:
    """Keys with neither an inline comment nor a comment block above their group of keys."""
    missing, section, covered = [], "", False
    for line in text.splitlines():
        if match := SECTION.match(line):
            section, covered = match.group(1), "#" in line
            continue
        stripped = line.strip()
        if stripped.startswith("#"):
            covered = True
        elif not stripped:
            covered = False
        elif match := KEY.match(line):
            if "#" not in line and not covered:
                missing.append(f"{section}.{match.group(1)}")
    return missing


def test_shipped_sim_toml_equals_the_defaults():
    assert load_sim_config(CALIBRATION / SIM_FILE) == SimConfig()


def test_the_shipped_file_sets_every_parameter():
    """Every parameter but the optional overrides (default None), which the file shows as
    comments with the values they were measured with."""
    text = sim_text()
    data = tomllib.loads(text)
    for name, field in SimConfig.model_fields.items():
        section = field.annotation.model_fields
        required = {key for key, value in section.items() if value.default is not None}
        assert set(data[name]) == required, f"[{name}] keys differ from params.py"
        for key in set(section) - required:
            assert f"\n# {key} = " in text, f"[{name}] {key}: not shown in a comment"


def test_every_parameter_says_where_it_comes_from():
    assert uncommented_keys(sim_text()) == []


def test_the_comment_check_can_fail():
    assert uncommented_keys("[strut]\n# sourced\na = 1\n\nb = 2\nc = 3  # cited\n") == ["strut.b"]
