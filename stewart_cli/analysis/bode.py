"""The frequency response of a sweep: one entry point, two methods, one result.

:func:`bode` takes a :class:`Sweep` (from a CSV file, a recording or a test's analytic plant),
so the analysis never depends on where the data came from. The result holds the Bode curve in
the units it is read in (Hz, dB, deg, each in the field's name) and the two figures operators
quote from it: the -3 dB bandwidth and the -180 deg crossing, and the resonant peaks (the paper
reads 4, 6, 9 and 20 Hz off its sweeps to choose a control frequency that does not excite them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from stewart_cli.analysis import paper_method, sine_fit
from stewart_cli.analysis.crossings import (
    bandwidth,
    below_throughout,
    phase_crossing,
    steep_lag_steps,
    unwrap_phase,
)
from stewart_cli.analysis.peaks import resonant_peaks
from stewart_cli.analysis.sweep import Sweep

Method = Callable[[Sweep, float], tuple[np.ndarray, np.ndarray]]
METHODS: dict[str, Method] = {
    "fit": sine_fit.frequency_response,
    "paper": paper_method.frequency_response,
}
DECIMALS = 3


NOISE_STDERRS = 4.0  # a resonance stands this many standard errors of a difference above


@dataclass(frozen=True)
class NoisePeak:
    """A bump of the curve that its neighbours' noise could make: not counted as a resonance."""

    freq_hz: float
    prominence_db: float
    stderr_db: float  # the largest standard error of the gain at the bump and beside it


@dataclass(frozen=True)
class BodeResult:
    """A Bode curve and its crossings (None: not reached within the sweep)."""

    freq_hz: np.ndarray
    magnitude_db: np.ndarray
    phase_deg: np.ndarray
    bandwidth_hz: float | None
    phase180_hz: float | None
    method: str
    latency_s: float
    resonances_hz: tuple[float, ...] = ()  # peaks >= 1 dB above the trend beside them
    noise_peaks: tuple[NoisePeak, ...] = ()  # peaks no larger than the gain's noise there

    def summary(self) -> dict[str, Any]:
        """JSON-ready, every number rounded to the same :data:`DECIMALS` (of Hz, dB, deg, ms)."""
        return {
            "freq_hz": _rounded(self.freq_hz),
            "magnitude_db": _rounded(self.magnitude_db),
            "phase_deg": _rounded(self.phase_deg),
            "bandwidth_hz": _rounded(self.bandwidth_hz),
            "phase180_hz": _rounded(self.phase180_hz),
            "method": self.method,
            "latency_ms": _rounded(self.latency_s * 1e3),
            "resonances_hz": [_rounded(f) for f in self.resonances_hz],
        }

    @property
    def notes(self) -> tuple[str, ...]:
        """What the curve's numbers alone do not say: a null bandwidth because the response is
        under -3 dB everywhere, not because it holds up past the sweep; a phase step so large
        that the sweep cannot tell its lag from a lead (taken as lag)."""
        notes = [f"the phase falls {-step:.0f} deg from {low:.3g} to {high:.3g} Hz, more than "
                 "half a turn: taken as lag (a lead of the rest of the turn fits the samples "
                 "too); sweep more frequencies between them to be sure"
                 for low, high, step in steep_lag_steps(self.freq_hz, self.phase_deg)]
        if below_throughout(self.magnitude_db):
            notes.append(f"below -3 dB from the lowest frequency ({self.freq_hz[0]:.3g} Hz: "
                         f"{self.magnitude_db[0]:.1f} dB): no -3 dB crossing, so no bandwidth "
                         "is given; the gain is low from the start, not above -3 dB past the "
                         "sweep")
        notes.extend(f"a {peak.prominence_db:.1f} dB bump at {peak.freq_hz:.3g} Hz is within the "
                     f"gain's noise there (standard error {peak.stderr_db:.2f} dB): not counted "
                     "as a resonance; a larger --amplitude-pct or longer --seconds tells"
                     for peak in self.noise_peaks)
        return tuple(notes)

def summarise(sweep: Sweep, result: BodeResult) -> dict[str, Any]:
    """The JSON summary of one analysed sweep: the curve and crossings, and every note (the
    reader's on the source, the analysis's on the curve, the servos' speed limit's on the
    -3 dB crossing)."""
    return {**result.summary(), "notes": notes(sweep, result)}


def notes(sweep: Sweep, result: BodeResult) -> list[str]:
    """Every note on one analysed sweep, as :func:`summarise` lists them."""
    speed = None if sweep.demand is None else sweep.demand.bandwidth_note(result.bandwidth_hz)
    return [*sweep.notes, *result.notes, *([speed] if speed else [])]


def speed_limited(sweeps: Iterable[Sweep]) -> dict[str, tuple[float, ...]]:
    """Per sweep's name, the frequencies its figure marks as speed-limited."""
    return {sweep.name: sweep.demand.limited_hz for sweep in sweeps if sweep.demand}


def bode(sweep: Sweep, method: str = "fit", latency: float = 0.0) -> BodeResult:
    """Gain and phase per frequency with ``method`` (a :data:`METHODS` name), crossings included.

    ``latency`` (s) is the command plus measurement delay of the set-up, taken out of the phase
    so the curve describes the platform rather than the network in front of it.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
    if not (math.isfinite(latency) and latency >= 0.0):
        raise ValueError(f"latency must be finite and >= 0 s (got {latency!r})")
    gain, phase = METHODS[method](sweep, latency)
    frequency = sweep.frequencies
    magnitude_db = 20.0 * np.log10(gain)
    phase_deg = np.degrees(unwrap_phase(phase))
    resonances, noise = _heard_peaks(frequency, magnitude_db, sine_fit.gain_stderr_db(sweep))
    return BodeResult(frequency, magnitude_db, phase_deg, bandwidth(frequency, magnitude_db),
                      phase_crossing(frequency, phase_deg), method, latency, resonances, noise)


def _heard_peaks(frequency: np.ndarray, magnitude_db: np.ndarray, stderr_db: np.ndarray
                 ) -> tuple[tuple[float, ...], tuple[NoisePeak, ...]]:
    """The resonant peaks that stand above the noise (frequencies), and those that do not: a
    bump counts when its prominence is at least :data:`NOISE_STDERRS` standard errors of the
    difference between two gains, taken at the noisiest of the bump and its neighbours (at a
    tiny amplitude the camera's noise alone draws 1-2 dB bumps)."""
    resonances, noise = [], []
    for peak in resonant_peaks(frequency, magnitude_db):
        i = peak.index
        stderr = float(np.max(stderr_db[max(i - 1, 0):i + 2]))
        if peak.prominence_db >= NOISE_STDERRS * math.sqrt(2.0) * stderr:
            resonances.append(peak.freq_hz)
        else:
            noise.append(NoisePeak(peak.freq_hz, peak.prominence_db, stderr))
    return tuple(resonances), tuple(noise)


def _rounded(value: np.ndarray | float | None) -> list[float] | float | None:
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        return np.round(value, DECIMALS).tolist()
    return round(float(value), DECIMALS)
