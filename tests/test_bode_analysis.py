"""The frequency-response analysis against analytic plants whose Bode curves are known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import find_peaks

from stewart_cli.analysis.bode import bode
from stewart_cli.analysis.crossings import (
    bandwidth,
    describe_bandwidth,
    phase_crossing,
    unwrap_phase,
)
from stewart_cli.analysis.figures import bode_figure, plot_bode
from stewart_cli.analysis.peaks import resonant_peaks
from stewart_cli.analysis.sweep import Sweep, SweepBlock, find_defect
from stewart_cli.analysis.sweep_csv import load_sweep_csv, write_sweep_csv
from stewart_cli.analysis.synthetic import PAPER_FREQUENCIES_HZ as FREQUENCIES
from stewart_cli.analysis.synthetic import (
    Sampling,
    analytic_bode,
    delay,
    modes,
    sample_sweep,
    second_order,
)
from stewart_cli.errors import ConfigError

LATENCY = 0.008
PAPER_RANGE = FREQUENCIES <= 15.0
TWO_MODES = modes([(0.6, 4.0, 0.15), (0.4, 20.0, 0.1)], dead_time=0.005)


def sweep_of(response, seed: int = 0, **sampling) -> Sweep:
    return sample_sweep("plant", response, FREQUENCIES, Sampling(**sampling), seed=seed)


def test_fit_recovers_a_pure_delay():
    result = bode(sweep_of(delay(0.03)), "fit", LATENCY)
    np.testing.assert_allclose(result.magnitude_db, 0.0, atol=0.1)
    np.testing.assert_allclose(result.phase_deg, -360.0 * FREQUENCIES * 0.03, atol=1.0)
    assert result.bandwidth_hz is None  # 0 dB all the way
    assert result.phase180_hz == pytest.approx(1.0 / (2 * 0.03), abs=0.2)


def test_fit_recovers_a_second_order_system_and_its_bandwidth():
    natural, damping = 12.0, 0.4
    result = bode(sweep_of(second_order(natural, damping)), "fit", LATENCY)
    r = FREQUENCIES / natural
    exact = 1.0 / (1.0 - r**2 + 2j * damping * r)
    np.testing.assert_allclose(result.magnitude_db, 20 * np.log10(np.abs(exact)), atol=0.1)
    np.testing.assert_allclose(result.phase_deg, np.degrees(np.unwrap(np.angle(exact))), atol=1.0)
    # closed form of a second-order low-pass's -3 dB frequency
    z2 = damping**2
    closed = natural * math.sqrt(1 - 2 * z2 + math.sqrt(4 * z2**2 - 4 * z2 + 2))
    assert closed == pytest.approx(16.495, abs=1e-3)
    assert result.bandwidth_hz == pytest.approx(closed, abs=0.3)
    assert result.phase180_hz is None  # tends to -180 deg, never passes it


def test_bumps_within_the_gains_noise_are_not_resonances():
    """A sine of 2 % of the default amplitude through the same noise: the flat curve of a pure
    delay picks up 1-2 dB bumps that the peak finder alone calls resonances, the two modes'
    real peaks still stand out."""
    faint = {"amplitude": 0.02, "noise": 0.02}
    flat = bode(sweep_of(delay(0.01), **faint), "fit", LATENCY)
    bumps = resonant_peaks(flat.freq_hz, flat.magnitude_db)
    assert bumps and flat.resonances_hz == ()
    assert [p.freq_hz for p in flat.noise_peaks] == [p.freq_hz for p in bumps]
    assert all(0.3 < p.stderr_db < 1.0 for p in flat.noise_peaks)
    assert sum("within the gain's noise" in note for note in flat.notes) == len(bumps)
    ringing = bode(sweep_of(TWO_MODES, **faint), "fit", LATENCY)
    np.testing.assert_allclose(ringing.resonances_hz, [4.0, 20.0], rtol=0.25)
    assert bode(sweep_of(delay(0.01)), "fit", LATENCY).noise_peaks == ()


def test_two_resonances_bandwidth_is_the_last_downward_crossing():
    result = bode(sweep_of(TWO_MODES), "fit", LATENCY)
    truth = analytic_bode(TWO_MODES, FREQUENCIES)
    np.testing.assert_allclose(result.magnitude_db, truth.magnitude_db, atol=0.2)
    np.testing.assert_allclose(result.phase_deg, truth.phase_deg, atol=1.0)
    # peaks near 4 and 20 Hz; between them the magnitude dips far below -3 dB and the second
    # resonance lifts it back above: the bandwidth is past the second one
    peaks = FREQUENCIES[find_peaks(result.magnitude_db)[0]]
    np.testing.assert_allclose(peaks, [4.0, 20.0], rtol=0.25)
    np.testing.assert_allclose(result.resonances_hz, peaks)  # both stand well above the trend
    between = result.magnitude_db[(FREQUENCIES > 5) & (FREQUENCIES < 15)]
    assert between.max() < -3 and between.min() < -10
    assert result.bandwidth_hz > 20.0
    assert result.bandwidth_hz == pytest.approx(truth.bandwidth_hz, abs=0.1)
    assert result.phase180_hz == pytest.approx(truth.phase180_hz, abs=0.1)


def test_the_latency_is_taken_out_of_the_phase():
    sweep = sweep_of(second_order(12.0, 0.4), latency=0.02)
    truth = analytic_bode(second_order(12.0, 0.4), FREQUENCIES)
    corrected = bode(sweep, "fit", 0.02)
    raw = bode(sweep, "fit", 0.0)
    np.testing.assert_allclose(corrected.phase_deg, truth.phase_deg, atol=1.0)
    np.testing.assert_allclose(raw.phase_deg, truth.phase_deg - 360 * FREQUENCIES * 0.02,
                               atol=1.0)
    assert raw.phase180_hz is not None and corrected.phase180_hz is None


@pytest.mark.parametrize("plant", [delay(0.03), second_order(12.0, 0.4), TWO_MODES],
                         ids=["delay", "second-order", "two-resonances"])
def test_paper_method_matches_the_plant_up_to_15_hz(plant):
    result = bode(sweep_of(plant), "paper", LATENCY)
    truth = analytic_bode(plant, FREQUENCIES, normalise=True)
    errors_db = np.abs(result.magnitude_db - truth.magnitude_db)[PAPER_RANGE]
    errors_deg = np.abs(result.phase_deg - truth.phase_deg)[PAPER_RANGE]
    assert errors_db.max() < 1.0 and errors_deg.max() < 10.0


def test_paper_method_normalises_to_the_lowest_frequency_and_misses_peaks_at_30_hz():
    plant = second_order(12.0, 0.4)
    sweep = sweep_of(plant)
    doubled = Sweep(sweep.name, tuple(SweepBlock(b.frequency, b.t, b.command, 2 * b.response)
                                      for b in sweep.blocks))
    fit, fit_doubled = bode(sweep, "fit"), bode(doubled, "fit")
    paper, paper_doubled = bode(sweep, "paper"), bode(doubled, "paper")
    np.testing.assert_allclose(fit_doubled.magnitude_db - fit.magnitude_db, 20 * math.log10(2),
                               atol=1e-9)
    np.testing.assert_allclose(paper_doubled.magnitude_db, paper.magnitude_db, atol=1e-9)
    assert paper.magnitude_db[0] == 0.0
    # 3.3 samples per period: the rolling extremes miss the crests, the fit does not
    truth = analytic_bode(plant, FREQUENCIES).magnitude_db[-1]
    assert abs(paper.magnitude_db[-1] - truth) > 0.5
    assert abs(fit.magnitude_db[-1] - truth) < 0.1


def test_noise_free_fit_is_exact():
    result = bode(sweep_of(TWO_MODES, noise=0.0), "fit", LATENCY)
    truth = analytic_bode(TWO_MODES, FREQUENCIES)
    np.testing.assert_allclose(result.magnitude_db, truth.magnitude_db, atol=1e-6)
    np.testing.assert_allclose(result.phase_deg, truth.phase_deg, atol=1e-5)


def test_bandwidth_interpolates_in_log_frequency():
    f = np.array([1.0, 10.0, 100.0])
    assert bandwidth(f, np.array([0.0, -6.0, -12.0])) == pytest.approx(math.sqrt(10.0))
    # down, back up, down again: the last downward crossing counts
    f = np.array([1.0, 2.0, 4.0, 8.0])
    assert bandwidth(f, np.array([0.0, -5.0, 1.0, -7.0])) == pytest.approx(2 ** 2.5)
    assert bandwidth(f, np.array([0.0, -5.0, -1.0, -2.0])) is None  # still above at the end
    assert bandwidth(f, np.array([-4.0, -5.0, -6.0, -7.0])) is None  # never reaches -3 dB


def test_a_missing_bandwidth_says_which_way_it_is_missing():
    f = [0.5, 1.0, 2.0, 4.0]
    assert describe_bandwidth(None, f, [-4.0, -5.0, -6.0, -7.0]) == (
        "below -3 dB from the lowest frequency (0.5 Hz)")
    assert describe_bandwidth(None, f, [0.0, -5.0, -1.0, -2.0]) == "not reached in the sweep"
    assert describe_bandwidth(2.0, f, [0.0, -1.0, -4.0, -6.0]) == "2.000 Hz"


def test_a_block_of_one_sample_is_one_sample():
    block = SweepBlock(20.0, np.array([0.0]), np.array([1.0]), np.array([1.0]))
    assert "the 20 Hz block has 1 sample; at least" in find_defect(block).problem


def test_phase_crossing_is_the_first_below_minus_180():
    f = np.array([1.0, 2.0, 4.0, 8.0])
    assert phase_crossing(f, np.array([0.0, -170.0, -190.0, -170.0])) == pytest.approx(2 ** 1.5)
    assert phase_crossing(f, np.array([0.0, -90.0, -179.0, -180.0])) is None


def test_unwrap_starts_near_zero_and_follows_the_lag():
    f = np.geomspace(0.1, 30.0, 30)
    lag = -2 * np.pi * f * 0.04
    wrapped = np.angle(np.exp(1j * lag)) + 4 * np.pi  # any branch
    np.testing.assert_allclose(unwrap_phase(wrapped), lag, atol=1e-12)


def test_a_coarse_sweep_keeps_a_lag_of_more_than_half_a_turn_between_neighbours():
    """6 frequencies to 20 Hz behind 60 ms: the lag grows 226 deg from 9.6 to 20 Hz, which the
    nearest branch turned into a 134 deg lead (a phase of +/-0 at 20 Hz, no -180 crossing)."""
    coarse = np.geomspace(0.5, 20.0, 6)
    result = bode(sample_sweep("plant", delay(0.06), coarse, Sampling(), seed=0), "fit",
                  LATENCY)
    np.testing.assert_allclose(result.phase_deg, -360.0 * coarse * 0.06, atol=1.0)
    assert result.phase180_hz is not None and 4.6 < result.phase180_hz < 9.6
    (note,) = result.notes
    assert "from 9.56 to 20 Hz, more than half a turn" in note and "taken as lag" in note


def test_unwrap_gives_back_at_most_a_quarter_turn_between_neighbours():
    steps = np.radians([0.0, -200.0, 80.0, 100.0, -260.0])
    np.testing.assert_allclose(np.degrees(unwrap_phase(np.cumsum(steps))),
                               np.cumsum([0.0, -200.0, 80.0, -260.0, -260.0]), atol=1e-9)


def test_a_csv_with_time_in_milliseconds_says_t_s_is_in_seconds(tmp_path):
    """Time stamps written in ms read as one sample every 10 s: the Nyquist error says so."""
    sweep = sample_sweep("roll", second_order(12.0, 0.4), np.array([0.5, 2.0]), Sampling())
    path = tmp_path / "ms.csv"
    write_sweep_csv(sweep, path)
    header, *rows = path.read_text().splitlines()
    rows = [",".join([f, str(float(t) * 1e3), *rest]) for f, t, *rest in
            (r.split(",") for r in rows)]
    path.write_text("\n".join([header, *rows]) + "\n")
    with pytest.raises(ConfigError, match=r"t_s is in seconds"):
        load_sweep_csv(path)


def test_a_csv_sample_not_measured_is_left_out_as_the_error_says(tmp_path):
    """A NaN response (the sensor missed it) is refused, saying to leave the row out; the file
    without it (a gap in the time stamps) gives the same curve."""
    sweep = sample_sweep("roll", second_order(12.0, 0.4), np.array([0.5, 2.0]), Sampling())
    path = tmp_path / "roll.csv"
    write_sweep_csv(sweep, path)
    header, *rows = path.read_text().splitlines()
    gap = [*rows[:40], *rows[45:]]
    path.write_text("\n".join([header, *rows[:40], rows[40].rsplit(",", 1)[0] + ",nan",
                               *rows[41:]]) + "\n")
    with pytest.raises(ConfigError, match=r":42: response: not a finite number .*leave out"):
        load_sweep_csv(path)
    path.write_text("\n".join([header, *gap]) + "\n")
    np.testing.assert_allclose(bode(load_sweep_csv(path)).magnitude_db,
                               bode(sweep).magnitude_db, atol=0.05)


def test_csv_round_trip_sorts_blocks_and_ignores_extra_columns(tmp_path):
    sweep = sample_sweep("roll", second_order(12.0, 0.4), np.array([0.5, 2.0, 8.0]), Sampling())
    path = tmp_path / "roll.csv"
    write_sweep_csv(sweep, path)
    header, *rows = path.read_text().splitlines()
    # blocks in descending frequency and an extra column: the same sweep
    blocks = [[r for r in rows if r.startswith(f"{f},")] for f in (8.0, 2.0, 0.5)]
    shuffled = tmp_path / "shuffled.csv"
    shuffled.write_text("\n".join([header + ",note", *(r + ",x" for b in blocks for r in b)]))
    for loaded in (load_sweep_csv(path), load_sweep_csv(shuffled)):
        np.testing.assert_array_equal(loaded.frequencies, [0.5, 2.0, 8.0])
        assert len(loaded.blocks[0].t) == len(sweep.blocks[0].t)
        for ours, theirs in zip(loaded.blocks, sweep.blocks, strict=True):
            np.testing.assert_array_equal(ours.t, theirs.t)
            np.testing.assert_array_equal(ours.command, theirs.command)
            np.testing.assert_array_equal(ours.response, theirs.response)
    assert load_sweep_csv(path).name == "roll"


def test_a_shoulder_or_a_bump_under_1_db_is_not_a_resonance():
    """A well-damped plant rolls off without a peak; a 0.6 dB ripple is not one either."""
    assert bode(sweep_of(second_order(12.0, 0.7)), "fit", LATENCY).resonances_hz == ()
    frequency = np.geomspace(1.0, 30.0, 20)
    ripple = -0.02 * frequency + 0.3 * np.sin(frequency)  # 0.6 dB peak to trough
    assert resonant_peaks(frequency, ripple) == []
    assert [round(p.freq_hz, 2) for p in resonant_peaks(frequency, 2.0 * np.sin(frequency))]


def test_summary_rounds_every_number_to_three_decimals():
    summary = bode(sweep_of(second_order(12.0, 0.4)), "fit", LATENCY).summary()
    assert set(summary) == {"freq_hz", "magnitude_db", "phase_deg", "bandwidth_hz",
                            "phase180_hz", "method", "latency_ms", "resonances_hz"}
    numbers = [*summary["freq_hz"], *summary["magnitude_db"], *summary["phase_deg"],
               summary["bandwidth_hz"], summary["latency_ms"]]
    assert all(round(v, 3) == v for v in numbers)
    assert summary["phase180_hz"] is None and summary["latency_ms"] == 8.0


def test_sweep_needs_two_increasing_frequencies():
    block = SweepBlock(1.0, np.arange(10.0), np.zeros(10), np.zeros(10))
    with pytest.raises(ValueError):
        Sweep("one", (block,))
    with pytest.raises(ValueError):
        Sweep("twice", (block, block))


def test_figure_is_a_png(tmp_path):
    results = {name: bode(sweep_of(plant), "fit", LATENCY)
               for name, plant in (("roll", second_order(12.0, 0.4)), ("pitch", TWO_MODES))}
    path = tmp_path / "bode.png"
    plot_bode(results, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000
    # what people read off it: the peaks marked and named, frequencies as numbers (not 10^1)
    figure = bode_figure(results)
    magnitude, phase = figure.axes
    labels = [text.get_text() for text in magnitude.get_legend().get_texts()]
    assert "roll: peak 9.2 Hz" in labels and "pitch: peaks 3.4, 20.2 Hz" in labels
    figure.canvas.draw()
    ticks = [label.get_text() for label in phase.get_xticklabels() if label.get_visible()]
    assert {"0.1", "0.2", "0.5", "1", "2", "5", "10", "20"} <= set(ticks)
