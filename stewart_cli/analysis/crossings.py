"""Where a sampled Bode curve crosses a level, and the phase made continuous across frequencies.

Sweep frequencies are log-spaced, so between two of them the curve is interpolated linearly in
log frequency, the axis it is plotted and read on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

BANDWIDTH_DB = -3.0
PHASE_CROSSING_DEG = -180.0


LAG_STEP_MAX_DEG = 270.0  # the most the phase is taken to fall between neighbouring frequencies
LEAD_STEP_MAX_DEG = 90.0  # ... and to rise: LAG + LEAD is one turn, so the choice is unique


def unwrap_phase(phase: np.ndarray) -> np.ndarray:
    """Phase (rad) continuous across increasing frequencies, the lowest one in [-pi, pi).

    A sweep starts well below the platform's dynamics, where the phase is near 0; from there the
    unwrapping follows the lag as it grows. Between neighbouring frequencies the phase is taken
    to fall by less than three quarters of a turn or to rise by less than a quarter: the
    platform is a low-pass structure behind delays, whose lag grows with frequency, and only an
    antiresonance between two modes gives some of it back. So a coarse sweep whose lag grows by
    more than half a turn between two frequencies (a 6-point sweep to 20 Hz: ~230 deg) keeps
    its lag rather than turning into a lead (:func:`steep_lag_steps` names such steps).
    """
    wrapped = (np.asarray(phase, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
    if wrapped.size < 2:
        return wrapped
    lead = math.radians(LEAD_STEP_MAX_DEG)
    steps = (np.diff(wrapped) + (2.0 * np.pi - lead)) % (2.0 * np.pi) - (2.0 * np.pi - lead)
    return np.concatenate([wrapped[:1], wrapped[0] + np.cumsum(steps)])


def steep_lag_steps(frequency: np.ndarray, phase_deg: np.ndarray
                    ) -> list[tuple[float, float, float]]:
    """``(from Hz, to Hz, step deg)`` of every step of the unwrapped phase that falls by more
    than half a turn: there the sweep is too coarse to tell the lag from a lead of the rest of
    the turn, and :func:`unwrap_phase` took the lag."""
    steps = np.diff(np.asarray(phase_deg, dtype=float))
    return [(float(frequency[i]), float(frequency[i + 1]), float(steps[i]))
            for i in np.flatnonzero(steps < -180.0)]


def bandwidth(frequency: np.ndarray, magnitude_db: np.ndarray) -> float | None:
    """The frequency above which the magnitude stays below -3 dB: the last downward crossing.

    Resonances above the first roll-off can lift the magnitude back over -3 dB; the bandwidth is
    where it leaves for good. None when the last frequency is still at or above -3 dB, or when
    no frequency reaches it.
    """
    above = np.flatnonzero(magnitude_db >= BANDWIDTH_DB)
    if above.size == 0 or above[-1] == len(magnitude_db) - 1:
        return None
    i = int(above[-1])
    return _log_interpolate(frequency[i:i + 2], magnitude_db[i:i + 2], BANDWIDTH_DB)


def below_throughout(magnitude_db: np.ndarray) -> bool:
    """Whether the magnitude is below -3 dB at every frequency of the sweep. Then
    :func:`bandwidth` is None too, but not because the response holds up beyond the sweep: it
    was down before the sweep began, so any bandwidth lies below the lowest frequency (a
    platform that barely follows the axis, or a gain error of the IK)."""
    return not bool(np.any(np.asarray(magnitude_db) >= BANDWIDTH_DB))


def describe_bandwidth(bandwidth_hz: float | None, freq_hz: Sequence[float] | np.ndarray,
                       magnitude_db: Sequence[float] | np.ndarray) -> str:
    """The bandwidth as an operator reads it, telling apart the two ways it can be missing."""
    if bandwidth_hz is not None:
        return f"{bandwidth_hz:.3f} Hz"
    if below_throughout(np.asarray(magnitude_db)):
        return f"below -3 dB from the lowest frequency ({freq_hz[0]:.3g} Hz)"
    return "not reached in the sweep"


def phase_crossing(frequency: np.ndarray, phase_deg: np.ndarray) -> float | None:
    """The first frequency where the unwrapped phase falls below -180 deg.

    None if it never does, or if it starts below (no crossing inside the sweep). The first, not
    the last: from there on a feedback loop around the platform can turn
    unstable, whatever the phase does at higher frequencies.
    """
    below = np.flatnonzero(phase_deg < PHASE_CROSSING_DEG)
    if below.size == 0 or below[0] == 0:
        return None
    i = int(below[0])
    return _log_interpolate(frequency[i - 1:i + 1], phase_deg[i - 1:i + 1], PHASE_CROSSING_DEG)


def _log_interpolate(frequency: np.ndarray, value: np.ndarray, level: float) -> float:
    """The frequency between two samples where the value reaches ``level``."""
    log_f = np.log(frequency)
    share = (level - value[0]) / (value[1] - value[0])
    return float(np.exp(log_f[0] + share * (log_f[1] - log_f[0])))
