"""The closed loop's options, shared by `move --closed-loop` and `ik eval --closed-loop`."""

from __future__ import annotations

from typing import Annotated

import typer

from stewart_cli.cli.context import given
from stewart_cli.cli.units import number_option

TOLERANCE_MM = Annotated[float, number_option(
    "--tolerance-mm", low=0.01, high=100.0, unit="mm",
    help="Closed loop: done when x, y and z are within this of the target.")]
TOLERANCE_DEG = Annotated[float, number_option(
    "--tolerance-deg", low=0.001, high=45.0, unit="deg",
    help="Closed loop: done when roll, pitch and yaw are within this of the target.")]
ITERATIONS = Annotated[int, number_option(
    "--iterations", low=1, high=100, help="Closed loop: corrections at most.")]
SETTLE = Annotated[float, number_option(
    "--settle", low=0.5, high=60.0, unit="s",
    help="Closed loop: how long each iteration's joints are held before the camera's pose is "
    "taken (averaged over the last 0.5 s).")]
# parameter name -> flag, of every option above a command may take
FLAGS = {"tolerance_mm": "--tolerance-mm", "tolerance_deg": "--tolerance-deg",
         "iterations": "--iterations", "settle": "--settle"}


def refuse_without_closed_loop(ctx: typer.Context, closed_loop: bool) -> None:
    """A closed loop's option given without ``--closed-loop`` is a usage error naming it, not
    ignored: `move --tolerance-mm 1` reads as a move held to 1 mm, and the open-loop move it
    ran misses by the rigid model's 17 mm."""
    typed = [flag for name, flag in FLAGS.items() if given(ctx, name)]
    if typed and not closed_loop:
        raise typer.BadParameter("is the closed loop's: add --closed-loop, or drop "
                                 + " and ".join(typed), param_hint=typed[0])
