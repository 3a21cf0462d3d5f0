"""Resonant peaks of a Bode magnitude curve: the frequencies where the platform rings.

The paper reads resonant peaks off its sweeps (4, 6, 9 and 20 Hz) to choose a control frequency
that does not excite them. A peak here is a local maximum of the sampled magnitude that stands
at least ``prominence_db`` above the trend beside it, the trend being the higher of the lowest
points on either side before the curve climbs above the peak again (its topographic prominence):
a shoulder or the knee of a roll-off is not a peak however sharply the curve bends there, and a
small bump on a large resonance's flank counts only by its own height.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

PROMINENCE_DB = 1.0  # issue 12: each peak at least 1 dB above the trend beside it


@dataclass(frozen=True)
class Peak:
    freq_hz: float
    magnitude_db: float
    prominence_db: float  # above the trend beside it
    index: int  # of the sample in the curve


def resonant_peaks(frequency: np.ndarray, magnitude_db: np.ndarray,
                   prominence_db: float = PROMINENCE_DB) -> list[Peak]:
    """The peaks of a magnitude curve sampled at increasing ``frequency`` (Hz), lowest first."""
    from scipy.signal import find_peaks

    magnitude = np.asarray(magnitude_db, dtype=float)
    if not np.isfinite(magnitude).all():
        raise ValueError("magnitudes must be finite")
    found, properties = find_peaks(magnitude, prominence=prominence_db)
    return [Peak(float(frequency[i]), float(magnitude[i]), float(p), int(i))
            for i, p in zip(found, properties["prominences"], strict=True)]


def describe_resonances(resonances_hz: Sequence[float]) -> str:
    """The resonant peaks as people read them beside a Bode table."""
    if not resonances_hz:
        return f"none (no peak {PROMINENCE_DB:g} dB above the trend beside it)"
    return ", ".join(f"{f:.3f}" for f in resonances_hz) + " Hz"
