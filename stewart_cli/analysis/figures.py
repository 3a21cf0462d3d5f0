"""The paper's Bode figure: magnitude and phase against log frequency, crossings marked.

One line per axis (roll, pitch, yaw) or source, in the same colour on both panels; a vertical
bar at each line's -3 dB crossing (magnitude panel) and -180 deg crossing (phase panel), as in
the paper's figure, over dotted -3 dB and -180 deg reference lines. Frequencies a sweep
knew to be speed-limited (the servos' speed limit, not the plate, answered there) are hollow
markers, so the curve past them is not read as the plate's roll-off; resonant peaks have a
triangle just above them (the frequencies the paper reads off its sweeps). Drawn on an Agg
canvas, no pyplot: no display needed and no global figure state in a long-lived shell.
matplotlib is imported when a figure is drawn, never before.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from stewart_cli.analysis.bode import BodeResult
from stewart_cli.analysis.crossings import BANDWIDTH_DB, PHASE_CROSSING_DEG

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SPEED_LIMITED = "speed-limited"  # the legend entry of the hollow markers
PEAK_MARK_DB = 1.0  # a resonance's triangle sits this far above its point


def plot_bode(results: Mapping[str, BodeResult], path: Path,
              speed_limited: Mapping[str, Sequence[float]] | None = None) -> None:
    """Write the figure as PNG; an unwritable path raises the OSError from writing it.
    ``speed_limited``: per result's name, the frequencies (Hz) to mark as speed-limited."""
    bode_figure(results, speed_limited).savefig(path, format="png", dpi=120)


def bode_figure(results: Mapping[str, BodeResult],
                speed_limited: Mapping[str, Sequence[float]] | None = None) -> Figure:
    """The figure itself, on its own canvas (what :func:`plot_bode` writes)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    figure = Figure(figsize=(7.0, 6.0), layout="constrained")
    FigureCanvasAgg(figure)
    magnitude, phase = figure.subplots(2, 1, sharex=True)
    for index, (name, result) in enumerate(results.items()):
        colour = f"C{index % 10}"  # matplotlib's default cycle, same colour on both panels
        magnitude.semilogx(result.freq_hz, result.magnitude_db, "o-", ms=3, color=colour,
                           label=name)
        phase.semilogx(result.freq_hz, result.phase_deg, "o-", ms=3, color=colour, label=name)
        limited = np.isin(np.round(result.freq_hz, 9),
                          np.round((speed_limited or {}).get(name, ()), 9))
        if limited.any():
            for axes, values in ((magnitude, result.magnitude_db), (phase, result.phase_deg)):
                axes.semilogx(np.asarray(result.freq_hz)[limited], np.asarray(values)[limited],
                              "o", ms=7, mfc="white", mec=colour, mew=1.5,
                              label=SPEED_LIMITED if len(results) == 1
                              else f"{name}: {SPEED_LIMITED}")
        if result.resonances_hz:
            peaks = np.isin(result.freq_hz, result.resonances_hz)
            listed = ", ".join(f"{f:.1f}" for f in result.resonances_hz)
            noun = "peak" if len(result.resonances_hz) == 1 else "peaks"
            magnitude.semilogx(np.asarray(result.freq_hz)[peaks],
                               np.asarray(result.magnitude_db)[peaks] + PEAK_MARK_DB, "v",
                               ms=6, color=colour, label=f"{name}: {noun} {listed} Hz")
        for axes, crossing in ((magnitude, result.bandwidth_hz), (phase, result.phase180_hz)):
            if crossing is not None:
                axes.axvline(crossing, color=colour, lw=1.2, ls="--",
                             label=f"{name}: {crossing:.1f} Hz")
    magnitude.axhline(BANDWIDTH_DB, color="0.4", lw=0.8, ls=":", label="-3 dB")
    phase.axhline(PHASE_CROSSING_DEG, color="0.4", lw=0.8, ls=":", label="-180 deg")
    methods = sorted({r.method for r in results.values()})
    latencies = sorted({r.latency_s * 1e3 for r in results.values()})
    magnitude.set_title(f"Frequency response (method {', '.join(methods)}; latency "
                        f"{', '.join(f'{ms:g}' for ms in latencies)} ms removed)")
    magnitude.set_ylabel("magnitude (dB)")
    phase.set_ylabel("phase (deg)")
    phase.set_xlabel("frequency (Hz)")
    # frequencies as people say them (0.1, 0.2, 0.5, 1, 2, 5, 10, 20 Hz), not powers of ten
    phase.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    phase.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    phase.xaxis.set_minor_formatter(NullFormatter())
    for axes in (magnitude, phase):
        axes.grid(True, which="both", alpha=0.3)
        axes.legend(loc="best", fontsize="small")
    return figure

