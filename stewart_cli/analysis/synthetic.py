"""Analytic plants sampled like the platform: sweeps whose Bode curve is known exactly.

The reference data for tests and benchmarks of the analysis. A plant is its frequency response
``H(f)`` (complex, f in Hz); :func:`sample_sweep` records its steady-state answer to each sine the
way the platform's loop does (nominal rate, jittered sample times, measurement noise, a
command-plus-measurement latency), and :func:`analytic_bode` gives the curve and crossings the
analysis should find.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stewart_cli.analysis.bode import BodeResult
from stewart_cli.analysis.crossings import bandwidth, phase_crossing
from stewart_cli.analysis.sweep import Sweep, SweepBlock

Response = Callable[[np.ndarray], np.ndarray]
PAPER_FREQUENCIES_HZ = np.geomspace(0.1, 30.0, 30)  # the paper's sweep, what the references use


def delay(seconds: float) -> Response:
    """A pure delay: 0 dB everywhere, phase -360 f T deg."""
    return lambda f: np.exp(-2j * np.pi * f * seconds)


def second_order(natural: float, damping: float) -> Response:
    """Unit-gain second-order low-pass, natural frequency in Hz."""
    w = 2.0 * np.pi * natural

    def response(f: np.ndarray) -> np.ndarray:
        s = 2j * np.pi * f
        return w * w / (s * s + 2.0 * damping * w * s + w * w)

    return response


def modes(shares: list[tuple[float, float, float]], dead_time: float = 0.0) -> Response:
    """A sum of second-order modes ``(share, natural Hz, damping)`` behind a dead time (s).

    Modes of one structure add, so between two resonances the response can dip and recover:
    the case where the -3 dB bandwidth must be the last downward crossing, not the first.
    """
    parts = [(share, second_order(natural, damping)) for share, natural, damping in shares]
    lag = delay(dead_time)
    return lambda f: lag(f) * sum(share * part(f) for share, part in parts)


@dataclass(frozen=True)
class Sampling:
    """How the platform records a sweep (SI units; noise in the command's unit)."""

    rate: float = 100.0
    jitter: float = 0.002
    noise: float = 0.01
    latency: float = 0.008
    amplitude: float = 1.0
    offset: float = 0.5
    min_periods: float = 3.0
    min_duration: float = 5.0
    gap: float = 3.0


def sample_sweep(name: str, response: Response, frequencies: np.ndarray, sampling: Sampling,
                 seed: int = 0) -> Sweep:
    """One block per frequency: max(min_periods, min_duration) long, sample times jittered
    uniformly by up to +-jitter, the response seen ``latency`` late and with Gaussian noise."""
    rng = np.random.default_rng(seed)
    dc_gain = float(np.real(response(np.array([0.0]))[0]))
    blocks, start = [], 0.0
    for frequency in frequencies:
        count = round(max(sampling.min_periods / frequency, sampling.min_duration) * sampling.rate)
        t = start + np.arange(count) / sampling.rate
        t += rng.uniform(-sampling.jitter, sampling.jitter, count)
        h = response(np.array([frequency]))[0]
        wt = 2.0 * np.pi * frequency * (t - start)
        command = sampling.offset + sampling.amplitude * np.sin(wt)
        seen = wt - 2.0 * np.pi * frequency * sampling.latency + np.angle(h)
        output = (sampling.offset * dc_gain + sampling.amplitude * abs(h) * np.sin(seen)
                  + rng.normal(0.0, sampling.noise, count))
        blocks.append(SweepBlock(float(frequency), t, command, output))
        start = t[-1] + sampling.gap
    return Sweep(name, tuple(blocks))


def analytic_bode(response: Response, frequencies: np.ndarray, dense: int = 20_000,
                  normalise: bool = False) -> BodeResult:
    """The exact curve at ``frequencies`` and the crossings found from those samples.

    The phase is unwrapped on a dense grid, so it is the true continuous phase even where the
    sweep's own points are too far apart to unwrap. ``normalise`` divides by the lowest
    frequency's gain, as the paper's method does.
    """
    grid = np.geomspace(frequencies[0], frequencies[-1], dense)
    phase_deg = np.degrees(np.interp(frequencies, grid, np.unwrap(np.angle(response(grid)))))
    gain = np.abs(response(frequencies))
    magnitude_db = 20.0 * np.log10(gain / gain[0] if normalise else gain)
    return BodeResult(frequencies, magnitude_db, phase_deg, bandwidth(frequencies, magnitude_db),
                      phase_crossing(frequencies, phase_deg), "analytic", 0.0)
