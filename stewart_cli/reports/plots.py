"""Figures any kind of run can show, drawn from its recording: the joints commanded against the
joints measured. On an Agg canvas (no pyplot, no display); matplotlib is imported when a figure
is drawn."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from stewart_cli.recording import Recording


def new_figure(width_in: float, height_in: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def joint_tracking(recording: Recording, path: Path, title: str) -> bool:
    """Commanded (dashed, held between commands) and measured (solid) joint angles against
    time, one colour per joint; False (nothing written) if the run has fewer than two of
    each (a file cut short after its first tick: one point draws no line, an empty figure)."""
    commands = recording.joint_commands()
    states = recording.joint_states()
    if len(commands) < 2 and len(states.t) < 2:
        return False
    start = float(recording.result["started_s"]) if recording.result else 0.0
    figure = new_figure(8.0, 4.0)
    axes = figure.subplots()
    for joint in range(6):
        colour = f"C{joint}"
        if len(commands):
            axes.step(commands.t - start, np.degrees(commands.values[:, joint]), where="post",
                      color=colour, ls="--", lw=0.9)
        if len(states.t):
            axes.plot(states.t - start, np.degrees(states.angles[:, joint]), color=colour,
                      lw=1.2, label=f"joint {joint + 1}")
    axes.set_xlabel("time since the run started (s)")
    axes.set_ylabel("joint angle (deg)")
    axes.set_title(f"{title}: commanded (dashed) and measured (solid)")
    axes.grid(True, alpha=0.3)
    axes.legend(loc="best", fontsize="small", ncols=3)
    figure.savefig(path, format="png", dpi=110)
    return True
