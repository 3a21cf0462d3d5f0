"""The data of a frequency sweep, whatever produced it (a CSV file, a sweep recording).

A sweep is one block of samples per excitation frequency: real time stamps (they jitter on a
loaded machine, so the analysis never assumes a uniform rate), the command and the response in
the same unit. Readers build blocks and ask :func:`find_defect` whether the analysis can use
them; it answers with a sample index so each reader can name the place in its own terms
(a CSV line, a recording's time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stewart_cli.analysis.speed_demand import JointSpeedDemand
from stewart_cli.errors import ConfigError

# Four parameters per fitted signal (offset, drift, cosine, sine) and a margin for noise.
MIN_SAMPLES = 8


@dataclass(frozen=True)
class SweepBlock:
    """The samples of one excitation frequency (Hz); ``t`` in s, strictly increasing."""

    frequency: float
    t: np.ndarray
    command: np.ndarray
    response: np.ndarray

    @property
    def omega(self) -> float:
        """Angular frequency (rad/s)."""
        return 2.0 * np.pi * self.frequency

    @property
    def sample_period(self) -> float:
        """The typical interval between samples (s): the median, robust to jitter and gaps."""
        return float(np.median(np.diff(self.t)))


@dataclass(frozen=True)
class Sweep:
    """A named sweep (the name labels its axis in tables and plots); blocks by frequency.
    ``notes`` are what a reader left out or noticed on the way (an incomplete block of a
    truncated recording, frequencies its samples cannot resolve), for the operator to read;
    ``demand``, when the source says, what the command asked of the servos' speed."""

    name: str
    blocks: tuple[SweepBlock, ...]
    notes: tuple[str, ...] = ()
    demand: JointSpeedDemand | None = None

    def __post_init__(self) -> None:
        if len(self.blocks) < 2 or np.any(np.diff(self.frequencies) <= 0):
            raise ValueError("a sweep needs two or more blocks in increasing frequency")

    @property
    def frequencies(self) -> np.ndarray:
        return np.array([block.frequency for block in self.blocks])


class UnanalysableSweep(ConfigError):
    """A source that holds fewer than two analysable frequency blocks: a sweep interrupted
    before its second block ended, or a file without data. Given with other sources, `stewart
    bode` skips it with a note rather than failing the sources that can be analysed."""


@dataclass(frozen=True)
class Defect:
    """Why a block cannot be analysed: the sample it concerns, the column, the problem."""

    index: int
    column: str
    problem: str


def find_defect(block: SweepBlock) -> Defect | None:
    """The first reason the analysis would give a wrong or undefined answer for this block."""
    t = block.t
    if len(t) < MIN_SAMPLES:
        samples = "sample" if len(t) == 1 else "samples"
        return Defect(0, "t_s", f"the {block.frequency:g} Hz block has {len(t)} {samples}; "
                                f"at least {MIN_SAMPLES} are needed")
    steps = np.diff(t)
    if (bad := np.flatnonzero(steps <= 0)).size:
        i = int(bad[0]) + 1
        return Defect(i, "t_s", f"time goes backwards or repeats within the {block.frequency:g} "
                                f"Hz block ({t[i]:g} s after {t[i - 1]:g} s)")
    nyquist = 0.5 / block.sample_period
    if block.frequency >= nyquist:
        return Defect(0, "freq_hz", f"{block.frequency:g} Hz is not below the Nyquist frequency "
                                    f"of its samples ({nyquist:.3g} Hz: one every "
                                    f"{block.sample_period:.3g} s; t_s is in seconds)")
    period = 1.0 / block.frequency
    if t[-1] - t[0] < period:
        return Defect(len(t) - 1, "t_s", f"the {block.frequency:g} Hz block spans "
                                         f"{t[-1] - t[0]:.3g} s, less than one period "
                                         f"({period:.3g} s)")
    for column, values in (("command", block.command), ("response", block.response)):
        if np.ptp(values) == 0:
            return Defect(0, column, f"constant over the {block.frequency:g} Hz block: "
                                     "no sine to measure")
    return None
