"""`stewart bode SOURCE...`: the frequency response of recorded sweeps (table, JSON, figure).

No backend is opened: the command reads sweep files, the analysis library does the work, and
this module only parses options and prints. numpy, scipy and matplotlib are imported inside the
command so `stewart --help` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.completion_hints import sweep_files
from stewart_cli.cli.context import JsonFlag, UnitsCommand, emit, table
from stewart_cli.cli.figure_option import plot_option, write_figure
from stewart_cli.cli.units import number_option

if TYPE_CHECKING:
    from collections.abc import Sequence

    from stewart_cli.analysis.bode import BodeResult

COLUMNS = ["frequency (Hz)", "magnitude (dB)", "phase (deg)"]


def register(app: typer.Typer) -> None:
    app.command("bode", cls=UnitsCommand)(bode)


def bode(
    sources: Annotated[list[Path], typer.Argument(
        help="Sweep files: recordings of 'stewart sweep' (.rrd: the commanded against the "
             "camera-measured axis), or CSV with columns freq_hz,t_s,command,response (one "
             "block of rows per frequency, time in s, command and response in one unit). "
             "Several files are several axes on one figure, named by the recording's axis or "
             "the CSV's file stem, and by the run where one axis comes twice; of several, a "
             "file with nothing to analyse (an interrupted sweep) is skipped with a note.",
        metavar="SOURCE", autocompletion=sweep_files,
        show_default=False)],
    latency_ms: Annotated[float, number_option(
        "--latency-ms", low=0.0, high=1000.0, unit="ms",
        help="Command plus measurement latency of the set-up, taken out of the phase "
             "(the paper's ROS2 set-up: about 8 ms).")] = 0.0,
    method: Annotated[str, typer.Option(
        metavar="fit|paper",
        help="fit: least-squares sine fit at each frequency on the real time stamps, gain = "
             "response / command amplitude (accurate to 30 Hz at 100 Hz sampling). paper: the "
             "paper's procedure, rolling one-wavelength min/max of the response normalised to "
             "the lowest frequency and the cross-correlation lag; rolling min/max needs many "
             "samples per period, accurate up to about 15 Hz at 100 Hz sampling.")] = "fit",
    plot: Annotated[Optional[Path], plot_option(  # noqa: UP045 - typer needs Optional
        help="Write the Bode figure (magnitude and phase, crossings marked) to this PNG "
             "file.")] = None,
    json: JsonFlag = False,
) -> None:
    """Frequency response of sweeps: magnitude (dB), phase (deg), -3 dB and -180 deg crossings.
    Of several sources, one with nothing to analyse (an interrupted sweep) is skipped with a
    note; two sweeps of one axis are both shown, named by their run."""
    from stewart_cli.analysis.bode import METHODS, speed_limited, summarise
    from stewart_cli.analysis.bode import bode as analyse
    from stewart_cli.analysis.sources import read_sources

    if method not in METHODS:
        raise typer.BadParameter(f"choose one of {', '.join(METHODS)} (got {method!r})",
                                 param_hint="--method")
    read = read_sources(sources)
    for skipped in read.skipped:
        note(f"skipped {skipped.reason}", json)
    results = {sweep.name: analyse(sweep, method, latency_ms / 1e3) for sweep in read.sweeps}
    if plot is not None:
        draw(results, plot, given=True, speed_limited=speed_limited(read.sweeps))
    summaries = {sweep.name: summarise(sweep, results[sweep.name]) for sweep in read.sweeps}
    figure = None if plot is None else str(plot)
    if len(sources) == 1 and len(summaries) == 1:
        data: dict[str, Any] = {"status": "ok", **next(iter(summaries.values())),
                                "figure": figure}
    else:
        data = {"status": "ok", "axes": summaries, "figure": figure,
                "skipped": [s.summary() for s in read.skipped]}

    def render(out: Any) -> None:
        for name, summary in summaries.items():
            render_bode(out, name, summary)
        if figure is not None:
            out.print(f"figure: {figure}")

    emit(json, data, render)


def note(text: str, as_json: bool) -> None:
    """One line on stderr beside the result: yellow for people, plain beside JSON."""
    if as_json:
        typer.echo(text, err=True)
        return
    from rich.console import Console
    from rich.text import Text

    Console(stderr=True, highlight=False, soft_wrap=True).print(Text(text, style="yellow"))


def render_bode(out: Any, name: str, summary: dict[str, Any]) -> None:
    """One axis's table, crossings and notes (:func:`~stewart_cli.analysis.bode.summarise`)."""
    from stewart_cli.analysis.crossings import describe_bandwidth
    from stewart_cli.analysis.peaks import describe_resonances

    rows = [list(row) for row in zip(summary["freq_hz"], summary["magnitude_db"],
                                     summary["phase_deg"], strict=True)]
    out.print(table(f"{name}: method {summary['method']}, latency {summary['latency_ms']:g} ms "
                    "removed", COLUMNS, rows))
    bandwidth = describe_bandwidth(summary["bandwidth_hz"], summary["freq_hz"],
                                   summary["magnitude_db"])
    out.print(f"{name}: bandwidth (-3 dB): {bandwidth}")
    out.print(f"{name}: phase -180 deg: {_hz(summary['phase180_hz'])}")
    out.print(f"{name}: resonant peaks: {describe_resonances(summary['resonances_hz'])}")
    for note in summary.get("notes", ()):
        out.print(f"{name}: {note}", style="yellow")


def draw(results: dict[str, BodeResult], path: Path, given: bool = False,
         speed_limited: dict[str, Sequence[float]] | None = None) -> None:
    """The Bode figure as PNG; an unwritable path is one error line naming it (and --plot
    when ``given`` there; `stewart sweep` names its figure itself), marking the frequencies a
    sweep's recording says are ``speed_limited``."""
    from stewart_cli.analysis.figures import plot_bode

    write_figure(lambda figure: plot_bode(results, figure, speed_limited), path, given)


def _hz(value: float | None) -> str:
    return "not reached in the sweep" if value is None else f"{value:.3f} Hz"
