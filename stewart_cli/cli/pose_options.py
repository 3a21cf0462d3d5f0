"""The six pose flags shared by ik, move and friends (millimetres and degrees, labelled)."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

X = Annotated[float, typer.Option("--x", help="x in mm (plate centre in the base frame).")]
Y = Annotated[float, typer.Option("--y", help="y in mm.")]
Z = Annotated[
    Optional[float],  # noqa: UP045
    typer.Option("--z", help="z in mm above the base anchors. Default: the home height."),
]
ROLL = Annotated[float, typer.Option("--roll", help="roll in degrees (about base x).")]
PITCH = Annotated[float, typer.Option("--pitch", help="pitch in degrees (about base y).")]
YAW = Annotated[float, typer.Option("--yaw", help="yaw in degrees (about base z).")]


def pose_from_flags(home_z_mm: float, x: float, y: float, z: float | None, roll: float,
                    pitch: float, yaw: float):  # noqa: ANN201 - Pose imported lazily
    from stewart_cli.geometry import Pose

    return Pose.from_mm_deg(x, y, home_z_mm if z is None else z, roll, pitch, yaw)
