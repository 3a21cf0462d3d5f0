"""`stewart calibrate camera` and `stewart calibrate extrinsics`: write calibration/camera.toml.

These join the `calibrate` group owned by ``calibrate_cmds``: that module calls
:func:`register_into` on its group.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from stewart_cli.cli.completion_hints import image_files
from stewart_cli.cli.confirm import (
    DECLINED,
    ForceFlag,
    YesFlag,
    confirm_write,
    require_confirmable,
)
from stewart_cli.cli.context import JsonFlag, UnitsCommand, console, emit, state, table
from stewart_cli.cli.units import number_option
from stewart_cli.plausible import MAX_BOARD_CORNERS, MIN_BOARD_CORNERS

if TYPE_CHECKING:
    from stewart_cli.perception.calibration import Intrinsics

PRODUCER = "stewart calibrate"
DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")  # OpenCV's order


def register_into(group: typer.Typer) -> None:
    group.command("camera", cls=UnitsCommand)(camera)
    group.command("extrinsics", cls=UnitsCommand)(extrinsics)


def camera(
    ctx: typer.Context,
    images: Annotated[list[Path], typer.Argument(metavar="IMAGE...", help="Checkerboard images "
                                                 "(at least 3 views).",
                                                 autocompletion=image_files)],
    board: Annotated[str, typer.Option(metavar="COLSxROWS", help="Inner corners (where four "
                                       f"squares meet), {MIN_BOARD_CORNERS}.."
                                       f"{MAX_BOARD_CORNERS} each way.")] = "9x6",
    square_mm: Annotated[float, number_option("--square-mm", help="Checkerboard square edge.",
                                              low=1.0, high=1000.0, unit="mm")] = 25.0,
    yes: YesFlag = False,
    force: ForceFlag = False,
    json: JsonFlag = False,
) -> None:
    """Intrinsics and distortion from checkerboard views (OpenCV calibrateCamera). Shows the
    old and new values and asks before writing (--yes: don't ask); refuses an implausible fit
    (RMS above 1 px, a field of view outside 20..150 deg, non-square pixels) unless --force,
    and a principal point off the image even with it (camera.toml could not be loaded)."""
    from stewart_cli.perception.calibration import calibrate_intrinsics
    from stewart_cli.perception.camera_config import load_camera_config

    inner_corners = _board(board)
    require_confirmable(_camera_file(ctx), yes)  # before the images are read and fitted
    size = load_camera_config(state(ctx).options.calibration_dir).image_size
    result = calibrate_intrinsics(images, inner_corners, square_mm / 1000.0, image_size=size)
    _write_intrinsics(ctx, result, images, yes, force, json)


def _write_intrinsics(ctx: typer.Context, result: Intrinsics, images: list[Path], yes: bool,
                      force: bool, as_json: bool) -> None:
    """The decision after a fit: sanity checks, before and after, confirmation, the write."""
    from stewart_cli.config import update_toml
    from stewart_cli.errors import ConfigError
    from stewart_cli.perception.camera_config import (
        fit_problems,
        load_camera_config,
        principal_point_off,
    )

    k = result.camera_matrix
    values = {"fx_px": float(k[0, 0]), "fy_px": float(k[1, 1]), "cx_px": float(k[0, 2]),
              "cy_px": float(k[1, 2])}
    config = load_camera_config(state(ctx).options.calibration_dir)
    problems = fit_problems(*values.values(), result.rms_px, *config.image_size)
    if (off := principal_point_off(values["cx_px"], values["cy_px"], *config.image_size)):
        raise ConfigError(f"implausible fit ({off}); nothing was written, even with --force: "
                          "camera.toml cannot hold a principal point off the image; check "
                          "--board, --square-mm and the images")
    if problems and not force:
        raise ConfigError(f"implausible fit ({'; '.join(problems)}); nothing was written: check "
                          "--board, --square-mm and the images, or write it anyway with --force")
    path = _camera_file(ctx)
    previous = {key: getattr(config.intrinsics, key) for key in values}
    data = {"file": str(path), **values, "distortion": result.dist_coeffs.tolist(),
            "reprojection_error_px": result.rms_px, "views": list(result.views),
            "skipped": [image for image, _ in result.skipped],
            "skipped_why": dict(result.skipped),
            "previous": previous, "problems": problems}
    if not as_json:
        rows = [[key, previous[key], value] for key, value in values.items()]
        rows += [[name, f"{old:.4g}", f"{new:.4g}"] for name, old, new in
                 zip(DISTORTION_NAMES, config.intrinsics.distortion, result.dist_coeffs,
                     strict=False)]
        old_rms = config.intrinsics.reprojection_error_px  # 0: the file's, never calibrated
        rows.append(["RMS (px)", old_rms or "none (not calibrated)", result.rms_px])
        console().print(table(f"intrinsics from {len(result.views)} of {len(images)} images",
                              ["value", "previous", "new"], rows))
        for why in dict.fromkeys(why for _, why in result.skipped):
            names = ", ".join(image for image, reason in result.skipped if reason == why)
            console().print(f"skipped ({why}): {names}")
        for problem in problems:
            console().print(f"written with --force although {problem}", style="yellow")
    if not confirm_write(path, yes):
        emit(as_json, {**data, "status": DECLINED, "written": False},
             lambda out: out.print("nothing written"))
        return
    updates = {("intrinsics", key): round(v, 4) for key, v in values.items()}
    # significant digits, not decimals: a tangential coefficient of 8.3e-06 is not 8e-06
    updates[("intrinsics", "distortion")] = [float(f"{v:.6g}") for v in result.dist_coeffs]
    updates[("intrinsics", "reprojection_error_px")] = round(result.rms_px, 4)
    update_toml(path, updates, f"{PRODUCER} camera ({len(result.views)} views)")
    state(ctx).session.calibration_written()
    emit(as_json, {**data, "written": True}, lambda out: out.print(f"written to {path}"))


def extrinsics(
    ctx: typer.Context,
    image: Annotated[Path, typer.Argument(metavar="IMAGE", help="A frame showing the base "
                                          "plate's tags.", autocompletion=image_files)],
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """The camera pose relative to the base, from the base tags in one frame. Shows the old and
    new pose and asks before writing (--yes: don't ask)."""
    from stewart_cli.config import update_toml
    from stewart_cli.perception.calibration import camera_extrinsics
    from stewart_cli.perception.camera_config import extrinsics_fields, load_camera_config
    from stewart_cli.perception.frames import read_frame, to_gray8

    path = _camera_file(ctx)
    require_confirmable(path, yes)  # before the frame is read and solved
    config = load_camera_config(state(ctx).options.calibration_dir)
    frame = read_frame(image, config)
    solved = camera_extrinsics(to_gray8(frame.image, str(image)), frame.config, str(image))
    fields = extrinsics_fields(solved.base_from_camera)
    previous = config.extrinsics.model_dump()
    data = {"file": str(path), **fields, "previous": previous, "tags": list(solved.tags),
            "rejected_tags": list(solved.rejected)}
    if not json:
        console().print(table("camera pose in the base frame", ["value", "previous", "new"],
                              [[key, previous[key], value] for key, value in fields.items()]))
        rejected = (f"; left out as outliers: {' '.join(map(str, solved.rejected))}"
                    if solved.rejected else "")
        console().print(f"from base tags {' '.join(map(str, solved.tags))}{rejected}")
    if not confirm_write(path, yes):
        emit(json, {**data, "status": DECLINED, "written": False},
             lambda out: out.print("nothing written"))
        return
    update_toml(path, {("extrinsics", k): v for k, v in fields.items()},
                f"{PRODUCER} extrinsics ({image.name})")
    state(ctx).session.calibration_written()
    scaled = "" if frame.scale is None else (f" ({frame.size[0]}x{frame.size[1]} px frame: "
                                             f"intrinsics scaled by {frame.scale:g})")
    emit(json, {**data, "intrinsics_scale": frame.scale, "written": True},
         lambda out: out.print(f"written to {path}{scaled}"))


def _camera_file(ctx: typer.Context) -> Path:
    from stewart_cli.perception.camera_config import CAMERA_FILE

    return state(ctx).options.calibration_dir / CAMERA_FILE


def _board(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        message = "write it as COLUMNSxROWS, e.g. 9x6"
        raise typer.BadParameter(message, param_hint="--board") from None
    if not MIN_BOARD_CORNERS <= min(cols, rows) <= max(cols, rows) <= MAX_BOARD_CORNERS:
        raise typer.BadParameter(f"{text}: the inner corners (where four squares meet) must be "
                                 f"at least {MIN_BOARD_CORNERS} and at most "
                                 f"{MAX_BOARD_CORNERS} each way, e.g. 9x6 for a board of 10x7 "
                                 "squares", param_hint="--board")
    return cols, rows
