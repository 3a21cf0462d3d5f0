"""`stewart ik`, `stewart fk`, `stewart geometry`: the kinematics models, no backend needed.

`stewart ik` with pose flags answers through the chosen model; its subcommands (`ik train`,
`ik eval`: cli/learned_cmds.py) make and measure the learned ones.
"""

from __future__ import annotations

from typing import Annotated

import typer

from stewart_cli.cli import learned_cmds
from stewart_cli.cli.context import JsonFlag, NumbersCommand, emit, state, table
from stewart_cli.cli.pose_options import PITCH, ROLL, YAW, X, Y, Z, pose_from_flags
from stewart_cli.cli.units import number_argument
from stewart_cli.plausible import JOINT_LIMIT_DEG
from stewart_cli.wording import plural


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Joint angles for a pose through the IK model (--ik); `ik train` "
                        "and `ik eval` make and measure the learned models.")
    group.callback(invoke_without_command=True)(ik)
    learned_cmds.register_into(group)
    app.add_typer(group, name="ik")
    app.command("fk", cls=NumbersCommand)(fk)  # `stewart fk -10 20 ...`: -10 is an angle
    app.command("geometry")(geometry)


def ik(ctx: typer.Context, x: X = 0.0, y: Y = 0.0, z: Z = None, roll: ROLL = 0.0,
       pitch: PITCH = 0.0, yaw: YAW = 0.0, json: JsonFlag = False) -> None:
    """Joint angles (and strut lengths) for a pose through the IK model, or why it is
    unreachable (exit 3; with --json the object's status is "unreachable")."""
    import math

    if ctx.invoked_subcommand is not None:
        return
    from stewart_cli.errors import UnreachablePoseError

    session = state(ctx).session
    pose = pose_from_flags(session.config.home.z_mm, x, y, z, roll, pitch, yaw)
    solution = session.kinematics.ik(pose)
    data: dict[str, object] = {
        "status": solution.status,
        "pose": pose.to_mm_deg(),
        "joints_deg": None if solution.joints is None
        else [math.degrees(q) for q in solution.joints],
        "strut_lengths_mm": None if solution.lengths is None
        else [v * 1000.0 for v in solution.lengths],
    }
    if not solution.ok:
        data["reason"] = solution.reason

    def render(out) -> None:  # noqa: ANN001
        from stewart_cli.geometry import pose_text

        if not solution.ok:
            return  # the error line on stderr says why
        lengths = data["strut_lengths_mm"] or [None] * 6
        rows = [[i + 1, data["joints_deg"][i], lengths[i]] for i in range(6)]
        out.print(table(f"{session.kinematics.name} IK: {pose_text(data['pose'])}",
                        ["joint", "angle (deg)", "strut length (mm)"], rows))

    emit(json, data, render)
    if not solution.ok:
        raise UnreachablePoseError(f"pose unreachable: {solution.reason}")


def fk(
    ctx: typer.Context,
    joints: Annotated[list[float], number_argument(
        "Six joint angles J1..J6 (negative ones as they are: fk -10 20 ...).",
        -JOINT_LIMIT_DEG, JOINT_LIMIT_DEG, "deg", "J1..J6")],
    json: JsonFlag = False,
) -> None:
    """Plate pose for six joint angles (rigid FK, Newton from home). Joints outside the
    calibrated limits are named (the pose is the model's; the platform cannot go there); no
    rigid pose for these lengths is exit 3."""
    import math

    import numpy as np

    from stewart_cli.errors import UnreachablePoseError

    if len(joints) != 6:
        raise typer.BadParameter(f"needs exactly 6 joint angles in degrees (got {len(joints)})",
                                 param_hint="J1..J6")
    session = state(ctx).session
    config = session.config
    radians = np.radians(joints)
    outside = [i + 1 for i, q in enumerate(radians)
               if not config.joint_min <= q <= config.joint_max]
    solution = session.rigid.fk(radians)
    residual_mm = solution.residual_m * 1000.0 if math.isfinite(solution.residual_m) else None
    data: dict[str, object] = {
        "status": solution.status,
        "pose": solution.pose.to_mm_deg() if solution.converged else None,
        "iterations": solution.iterations,
        "residual_mm": residual_mm,
        "joints_outside_limits": outside,
    }
    if not solution.converged:
        data["reason"] = (
            "no rigid pose has these strut lengths" if residual_mm is None
            else f"no rigid pose has these strut lengths (closest misses by {residual_mm:.1f} mm)")

    def render(out) -> None:  # noqa: ANN001
        if not solution.converged:
            return  # the error line on stderr says why
        out.print(f"{solution.status} in {plural(solution.iterations, 'iteration')}")
        rows = [[k, v] for k, v in solution.pose.to_mm_deg().items()]
        out.print(table("rigid FK", ["axis", "value (mm | deg)"], rows))
        if outside:
            out.print(f"joints {', '.join(map(str, outside))} are outside the joint "
                      f"limits {config.limits.joint_min_deg:g}..{config.limits.joint_max_deg:g} "
                      "deg: the platform cannot be commanded there", style="yellow")

    emit(json, data, render)
    if not solution.converged:
        raise UnreachablePoseError(str(data["reason"]))


def geometry(ctx: typer.Context, json: JsonFlag = False) -> None:
    """Anchor points of the base and the plate, each in its own plate's frame (mm)."""
    config = state(ctx).session.config
    anchors = config.geometry.anchors()
    base = (anchors.base * 1000.0).tolist()
    plate = (anchors.plate * 1000.0).tolist()
    data = {"base_anchors_mm": base, "plate_anchors_mm": plate,
            "home": config.home.pose().to_mm_deg()}

    def render(out) -> None:  # noqa: ANN001
        rows = [[i + 1, *base[i][:2], *plate[i][:2]] for i in range(6)]
        out.print(table("anchors (z = 0 in each plate's frame)",
                        ["strut", "base x (mm)", "base y (mm)", "plate x (mm)", "plate y (mm)"],
                        rows))

    emit(json, data, render)
