"""`stewart bode`: JSON shape, tables, the figure, and one-line errors for every bad input."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stewart_cli.analysis.sweep_csv import write_sweep_csv
from stewart_cli.analysis.synthetic import (
    Sampling,
    analytic_bode,
    modes,
    sample_sweep,
    second_order,
)

from clirun import stewart

FREQUENCIES = np.geomspace(0.5, 30.0, 16)
SAMPLING = Sampling(min_duration=3.0)
ROLL = second_order(12.0, 0.4)
PITCH = modes([(0.6, 4.0, 0.15), (0.4, 20.0, 0.1)], dead_time=0.005)
KEYS = {"freq_hz", "magnitude_db", "phase_deg", "bandwidth_hz", "phase180_hz", "method",
        "latency_ms", "resonances_hz"}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("sweeps")
    paths = {}
    for name, plant in (("roll", ROLL), ("pitch", PITCH)):
        paths[name] = folder / f"{name}.csv"
        write_sweep_csv(sample_sweep(name, plant, FREQUENCIES, SAMPLING), paths[name])
    return paths


def one_json(result) -> dict:
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1, result.stdout
    return json.loads(lines[0])


def test_one_source_json_has_the_curve_and_its_crossings(sweeps):
    result = stewart(["bode", str(sweeps["roll"]), "--latency-ms", "8", "--json"])
    data = one_json(result)
    assert result.code == 0 and result.stderr == ""
    assert set(data) == KEYS | {"status", "figure", "notes"}
    assert data["status"] == "ok" and data["figure"] is None
    assert data["method"] == "fit" and data["latency_ms"] == 8.0
    truth = analytic_bode(ROLL, FREQUENCIES)
    np.testing.assert_allclose(data["freq_hz"], FREQUENCIES, atol=5e-4)
    np.testing.assert_allclose(data["magnitude_db"], truth.magnitude_db, atol=0.1)
    np.testing.assert_allclose(data["phase_deg"], truth.phase_deg, atol=1.0)
    assert data["bandwidth_hz"] == pytest.approx(truth.bandwidth_hz, abs=0.1)
    assert data["phase180_hz"] is None


def test_several_sources_are_axes_named_by_stem_on_one_figure(sweeps, tmp_path):
    figure = tmp_path / "bode.png"
    result = stewart(["bode", str(sweeps["roll"]), str(sweeps["pitch"]), "--method", "paper",
                      "--latency-ms", "8", "--plot", str(figure), "--json"])
    data = one_json(result)
    assert result.code == 0
    assert set(data) == {"status", "axes", "figure", "skipped"} and data["figure"] == str(figure)
    assert data["skipped"] == []
    assert list(data["axes"]) == ["roll", "pitch"]
    for name, plant in (("roll", ROLL), ("pitch", PITCH)):
        axis = data["axes"][name]
        assert set(axis) == KEYS | {"notes"} and axis["method"] == "paper"
        truth = analytic_bode(plant, FREQUENCIES, normalise=True)
        low = FREQUENCIES <= 15.0
        np.testing.assert_allclose(np.array(axis["magnitude_db"])[low], truth.magnitude_db[low],
                                   atol=1.0)
        np.testing.assert_allclose(np.array(axis["phase_deg"])[low], truth.phase_deg[low],
                                   atol=10.0)
    assert data["axes"]["pitch"]["phase180_hz"] == pytest.approx(
        analytic_bode(PITCH, FREQUENCIES).phase180_hz, abs=0.5)
    assert figure.read_bytes()[:8] == PNG


def test_table_for_people(sweeps):
    result = stewart(["bode", str(sweeps["roll"]), str(sweeps["pitch"]), "--latency-ms", "8"])
    assert result.code == 0
    for label in ("frequency (Hz)", "magnitude (dB)", "phase (deg)", "roll: bandwidth (-3 dB)",
                  "pitch: bandwidth (-3 dB)", "roll: phase -180 deg: not reached in the sweep"):
        assert label in result.stdout
    assert f"{FREQUENCIES[-1]:.3f}" in result.stdout
    # the paper reads its resonances off the curve: the roll's second order (damping 0.4)
    # peaks near 12 sqrt(1 - 2 0.4^2) = 9.8 Hz, the pitch's two modes near 4 and 20 Hz
    assert re.search(r"roll: resonant peaks: (9|10)\.\d{3} Hz\n", result.stdout)
    assert re.search(r"pitch: resonant peaks: 3\.\d{3}, 17\.\d{3} Hz\n", result.stdout)


def test_the_library_is_imported_only_when_the_command_runs():
    code = ("import sys, stewart_cli.cli.app; "
            "print(sorted(m for m in ('numpy', 'scipy', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def sine_rows(frequency: float, seconds: float, rate: float = 100.0) -> list[str]:
    t = np.arange(round(seconds * rate)) / rate
    x = np.sin(2 * np.pi * frequency * t)
    return [f"{frequency},{a},{b},{0.5 * b}" for a, b in zip(t, x, strict=True)]


HEADER = "freq_hz,t_s,command,response"
GOOD = [HEADER, *sine_rows(1.0, 3.0), *sine_rows(2.0, 3.0)]  # lines 2-301 and 302-601


def edited(changes: dict[int, str]) -> str:
    """GOOD with some 1-based lines replaced (an empty string deletes the line)."""
    lines = [changes.get(number, line) for number, line in enumerate(GOOD, start=1)]
    return "\n".join(line for line in lines if line) + "\n"


def _swap_times(line_a: int, line_b: int) -> dict[int, str]:
    a, b = GOOD[line_a - 1].split(","), GOOD[line_b - 1].split(",")
    a[1], b[1] = b[1], a[1]
    return {line_a: ",".join(a), line_b: ",".join(b)}


DEFECTS = {
    "missing column": (edited({1: "freq_hz,t_s,command"}), 1, "response"),
    "non-numeric": (edited({5: "1,0.03,abc,0.1"}), 5, "command"),
    "NaN": (edited({7: "1,0.05,0.3,nan"}), 7, "response"),
    "infinite": (edited({8: "1,inf,0.3,0.1"}), 8, "t_s"),
    "missing value": (edited({9: "1,0.07,0.4"}), 9, "response"),
    "empty file": ("", 1, "(file)"),
    "header only": (HEADER + "\n", 2, "(file)"),
    "single frequency": ("\n".join(GOOD[:301]) + "\n", 2, "freq_hz"),
    "few samples": ("\n".join(GOOD[:306]) + "\n", 302, "t_s"),
    "time backwards": (edited(_swap_times(350, 351)), 351, "t_s"),
    "frequency back again": (edited({601: "1,3.0,0,0"}), 601, "freq_hz"),
    "negative frequency": (edited({302: GOOD[301].replace("2.0,", "-2.0,", 1)}), 302, "freq_hz"),
    "shorter than a period": ("\n".join([HEADER, *sine_rows(0.2, 3.0), *sine_rows(2.0, 3.0)])
                              + "\n", 301, "t_s"),
    "constant command": (edited({n: f"2.0,{(n - 302) / 100},0.5,0.1"
                                 for n in range(302, 602)}), 302, "command"),
}


@pytest.mark.parametrize("name", list(DEFECTS))
def test_each_csv_defect_is_one_line_naming_file_line_and_column(tmp_path, name):
    text, line, column = DEFECTS[name]
    path = tmp_path / "sweep.csv"
    path.write_text(text, encoding="utf-8")
    result = stewart(["bode", str(path)])
    assert result.code == 2
    assert len(result.stderr.splitlines()) == 1
    assert result.stderr.startswith(f"error: {path}:{line}: {column}: "), result.stderr


@pytest.mark.parametrize("data, line", [(f"{HEADER}\n1,0,0,\xff\n".encode("latin-1"), 2),
                                        (b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 3)],
                         ids=["latin-1", "binary"])
def test_bytes_that_are_not_utf8_text_are_one_line(tmp_path, data, line):
    path = tmp_path / "sweep.csv"
    path.write_bytes(data)
    result = stewart(["bode", str(path), "--json"])
    assert result.code == 2 and len(result.stderr.splitlines()) == 1
    assert result.stderr.startswith(f"error: {path}:{line}: (file): ")
    assert one_json(result)["status"] == "error"


def test_the_good_file_itself_is_accepted(tmp_path):
    path = tmp_path / "sweep.csv"
    path.write_text(edited({}))
    data = one_json(stewart(["bode", str(path), "--json"]))
    np.testing.assert_allclose(data["magnitude_db"], 20 * math.log10(0.5), atol=1e-3)
    np.testing.assert_allclose(data["phase_deg"], 0.0, atol=1e-3)


@pytest.mark.parametrize("args, option", [
    (["--latency-ms", "-1"], "--latency-ms"),
    (["--latency-ms", "nan"], "--latency-ms"),
    (["--latency-ms", "inf"], "--latency-ms"),
    (["--method", "fft"], "--method"),
    (["--plot", "figure.jpg"], "--plot"),
    (["--plot", "no/such/folder/figure.png"], "--plot"),
])
def test_bad_options_are_usage_errors_naming_the_option(sweeps, args, option):
    result = stewart(["bode", str(sweeps["roll"]), *args])
    assert result.code == 2 and len(result.stderr.splitlines()) == 1
    assert option in result.stderr


def test_unwritable_figure_and_clashing_names_are_one_line(sweeps, tmp_path):
    folder = tmp_path / "taken.png"
    folder.mkdir()
    result = stewart(["bode", str(sweeps["roll"]), "--plot", str(folder)])
    assert result.code == 2 and "--plot" in result.stderr and "cannot write" in result.stderr
    under_a_file = stewart(["bode", str(sweeps["roll"]), "--plot",
                            str(sweeps["roll"] / "figure.png")])
    assert under_a_file.code == 2 and "not an existing folder" in under_a_file.stderr
    twice = stewart(["bode", str(sweeps["roll"]), str(sweeps["roll"])])
    assert twice.code == 2 and twice.stderr == f"error: {sweeps['roll']}: given twice; give " \
        "each source once\n"


def test_missing_file_and_unknown_type(tmp_path):
    missing = stewart(["bode", str(tmp_path / "none.csv")])
    assert missing.code == 2 and "not found" in missing.stderr
    other = tmp_path / "sweep.txt"
    other.write_text(edited({}))
    unknown = stewart(["bode", str(other)])
    assert unknown.code == 2 and "readable: .csv" in unknown.stderr
    for folder in (tmp_path, tmp_path / "looks_like.rrd"):  # a folder, whatever its name
        folder.mkdir(exist_ok=True)
        result = stewart(["bode", str(folder)])
        assert (result.code, result.stderr) == (2, f"error: {folder}: is a directory; give a "
                                                "sweep recording (.rrd) or a sweep CSV file "
                                                "(.csv)\n")


# ------------------------------------------------------------------ below -3 dB throughout
@pytest.fixture(scope="module")
def low(tmp_path_factory) -> Path:
    """A response 20 dB down at every frequency: the gain is low, nothing rolls off."""
    path = tmp_path_factory.mktemp("low") / "low.csv"
    def flat(f: np.ndarray) -> np.ndarray:
        return np.full(np.shape(f), 0.1, dtype=complex)

    write_sweep_csv(sample_sweep("low", flat, FREQUENCIES, SAMPLING), path)
    return path


def test_a_response_below_minus_3_db_throughout_says_so_rather_than_not_reached(low):
    data = one_json(stewart(["bode", str(low), "--json"]))
    assert data["bandwidth_hz"] is None  # the format: null, and a note says why
    assert any(note.startswith("below -3 dB from the lowest frequency (0.5 Hz") for note in
               data["notes"])
    text = " ".join(stewart(["bode", str(low)]).stdout.split())
    assert "low: bandwidth (-3 dB): below -3 dB from the lowest frequency (0.5 Hz)" in text
    assert "not reached" not in text.split("phase -180")[0]


def test_a_response_above_minus_3_db_past_the_sweep_has_no_such_note(sweeps):
    data = one_json(stewart(["bode", str(sweeps["pitch"]), "--json"]))
    assert not any("below -3 dB" in note for note in data["notes"])


# ------------------------------------------------------------------ several sources
def test_of_several_sources_one_without_two_frequencies_is_skipped_with_a_note(sweeps,
                                                                               tmp_path):
    stub = tmp_path / "stub.csv"
    stub.write_text(edited({}).split("\n")[0] + "\n")  # the header only: a logger that died
    argv = ["bode", str(sweeps["roll"]), str(stub), "--json"]
    result = stewart(argv)
    data = one_json(result)
    assert result.code == 0 and list(data["axes"]) == ["roll"]
    assert data["skipped"] == [{"source": str(stub),
                                "reason": f"{stub}:2: (file): no data rows after the header"}]
    assert result.stderr == f"skipped {stub}:2: (file): no data rows after the header\n"
    text = stewart(argv[:-1])
    assert text.code == 0 and text.stderr.startswith(f"skipped {stub}:2:")
    alone = stewart(["bode", str(stub)])  # one source: still the error
    assert alone.code == 2 and alone.stderr.startswith(f"error: {stub}:2: (file): no data rows")
    missing = stewart(["bode", str(sweeps["roll"]), str(tmp_path / "missing.csv")])
    assert missing.code == 2 and "not found" in missing.stderr  # a wrong file is not skipped


def test_when_every_source_is_skipped_it_is_one_error(tmp_path):
    stubs = [tmp_path / "a.csv", tmp_path / "b.csv"]
    for stub in stubs:
        stub.write_text(edited({}).split("\n")[0] + "\n")
    result = stewart(["bode", *map(str, stubs)])
    assert result.code == 2 and result.stderr.startswith(
        "error: none of the 2 sources can be analysed: ") and result.stderr.count("\n") == 1
