"""sweep: the paper's frequency sweep of one rotation axis (`stewart sweep`), reported as its
Bode curve: magnitude and phase per frequency, the -3 dB bandwidth and the -180 deg crossing,
all axes on one figure as in the paper.

The analysis is the one `stewart bode` runs on a sweep recording (fit method, no latency
removed: :func:`stewart_cli.analysis.sweep_recording.load_sweep_recording`, then
:func:`stewart_cli.analysis.bode.bode`), and the figure is its
:func:`stewart_cli.analysis.figures.plot_bode`. The headline, read from the run's result alone
for `stewart runs`, says what was swept; the bandwidth needs the rows, so it is in the replay
summary and the report.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stewart_cli.errors import ConfigError
from stewart_cli.recording import Recording
from stewart_cli.reports import markdown
from stewart_cli.reports.registry import Headline, KindReport, Section

if TYPE_CHECKING:
    from stewart_cli.analysis.bode import BodeResult
    from stewart_cli.analysis.sweep import Sweep

FIGURE = "bode.png"
NOT_REACHED = "not reached"


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    summary = (result or {}).get("result")
    if not isinstance(summary, dict) or "axis" not in summary:
        return None
    frequencies = summary.get("frequencies_hz") or []
    return {"axis": summary["axis"], "completed": summary.get("completed"),
            "total": summary.get("total"),
            "lowest_hz": min(frequencies) if frequencies else None,
            "highest_hz": max(frequencies) if frequencies else None,
            "amplitude_deg": summary.get("amplitude_deg"),
            "speed_limited_from_hz": summary.get("speed_limited_from_hz")}


def describe(figures: Headline) -> str:
    text = f"{figures['axis']}: {figures['completed']}/{figures['total']} frequencies"
    if figures["lowest_hz"] is not None:
        text += f", {figures['lowest_hz']:.3g}-{figures['highest_hz']:.3g} Hz"
    if figures["speed_limited_from_hz"] is not None:
        text += f", speed-limited from {figures['speed_limited_from_hz']:.3g} Hz"
    return text


def analyse(path: Path) -> list[tuple[Sweep, BodeResult]]:
    """`stewart bode` on the recording: each swept axis and its Bode result."""
    from stewart_cli.analysis.bode import bode
    from stewart_cli.analysis.sweep_recording import load_sweep_recording

    return [(sweep, bode(sweep)) for sweep in load_sweep_recording(path)]


def metrics(recording: Recording) -> dict[str, Any]:
    from stewart_cli.analysis.bode import summarise

    figures = headline(recording.meta, recording.result)
    try:
        analysed = analyse(recording.path)
    except ConfigError as exc:  # too little to analyse: say why, the summary still shows
        return {"headline": figures, "bode": None, "bode_error": _why(exc, recording.path)}
    return {"headline": figures,
            "bode": {sweep.name: summarise(sweep, result) for sweep, result in analysed}}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    """The first swept axis's Bode curve, its crossings in the title."""
    if not figures.get("bode"):
        return None
    from stewart_cli.analysis.crossings import describe_bandwidth

    axis, bode = next(iter(figures["bode"].items()))
    bandwidth = describe_bandwidth(bode["bandwidth_hz"], bode["freq_hz"], bode["magnitude_db"])
    return (f"{axis} (fit method): bandwidth (-3 dB) {bandwidth}, phase "
            f"-180 deg {_hz(bode['phase180_hz'])}",
            ["frequency (Hz)", "magnitude (dB)", "phase (deg)"],
            [list(row) for row in zip(bode["freq_hz"], bode["magnitude_db"], bode["phase_deg"],
                                      strict=True)])


def section(recordings: Sequence[Recording], out: Path) -> Section:
    from stewart_cli.analysis.bode import notes, speed_limited
    from stewart_cli.analysis.crossings import describe_bandwidth
    from stewart_cli.analysis.figures import plot_bode
    from stewart_cli.analysis.peaks import describe_resonances
    from stewart_cli.analysis.sources import named_apart

    analysed: list[tuple[Recording, Sweep, BodeResult]] = []
    problems = []
    for recording in recordings:
        try:
            analysed += [(recording, *pair) for pair in analyse(recording.path)]
        except ConfigError as exc:
            problems.append(f"- {recording.path.name}: {_why(exc, recording.path)}")
    # one axis swept in two runs: each named by its run, as `stewart bode` names them
    named = named_apart([(r.path, s) for r, s, _ in analysed])
    results: dict[str, BodeResult] = {}
    rows, curves = [], []
    for sweep, (recording, _, result) in zip(named, analysed, strict=True):
        name = sweep.name
        results[name] = result
        rows.append([name, recording.path.name,
                     describe_bandwidth(result.bandwidth_hz, result.freq_hz,
                                        result.magnitude_db),
                     _hz(result.phase180_hz), describe_resonances(result.resonances_hz),
                     len(result.freq_hz),
                     "; ".join(notes(sweep, result))])
        curves.append(f"**{name}** ({recording.path.name}):\n\n" + markdown.table(
            ["frequency (Hz)", "magnitude (dB)", "phase (deg)"],
            [[float(f), float(m), float(p)] for f, m, p in
             zip(result.freq_hz, result.magnitude_db, result.phase_deg, strict=True)], 3))
    blocks = ["The frequency response of each swept axis, commanded pose against the camera's "
              "measured pose (fit method, no latency removed; `stewart bode RUN --method "
              "paper --latency-ms 8` gives the paper's procedure)."]
    figures: tuple[Path, ...] = ()
    if results:
        blocks.append(markdown.table(["axis", "run", "bandwidth (-3 dB)", "phase -180 deg",
                                      "resonant peaks", "frequencies", "notes"], rows))
        plot_bode(results, out / FIGURE, speed_limited(named))
        figures = (out / FIGURE,)
        blocks.append(markdown.figure(FIGURE, "Bode plot: magnitude and phase of every swept "
                                      "axis, crossings marked"))
        blocks += curves
    if problems:
        blocks.append("Not analysed:\n\n" + "\n".join(problems))
    return Section(REPORT.title, "\n\n".join(blocks), figures)


def _why(exc: ConfigError, path: Path) -> str:
    return str(exc).removeprefix(f"{path}: ")


def _hz(value: float | None) -> str:
    return NOT_REACHED if value is None else f"{value:.3f} Hz"


REPORT = KindReport(
    kinds=("sweep",),
    title="Frequency response (Bode)",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    table=table,
)
