"""`stewart perceive IMAGE` and `stewart camera snapshot`: the perception pipeline on one frame."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.completion_hints import image_files
from stewart_cli.cli.context import JsonFlag, UnitsCommand, emit, state, table

if TYPE_CHECKING:
    import numpy as np

    from stewart_cli.perception.camera_config import CameraConfig
    from stewart_cli.perception.frames import FittedFrame
    from stewart_cli.perception.pipeline import FrameResult


def register(app: typer.Typer) -> None:
    app.command("perceive", cls=UnitsCommand)(perceive)
    group = typer.Typer(help="The camera: annotated snapshots.", no_args_is_help=True)
    group.command("snapshot")(snapshot)
    app.add_typer(group, name="camera")


def perceive(
    ctx: typer.Context,
    image: Annotated[Path, typer.Argument(metavar="IMAGE", show_default=False,
                                          autocompletion=image_files,
                                          help="A camera frame (PNG, JPEG, ...).")],
    json: JsonFlag = False,
) -> None:
    """Plate pose (mm, deg) and ball position (mm, plate frame) seen in one image."""
    from stewart_cli.perception.frames import read_frame

    frame = read_frame(image, _config(ctx))
    result = _process(frame)
    data = describe(result, frame)

    def render(out: Any) -> None:
        pose = data["plate_pose"]
        rows = [[k, v] for k, v in pose.items()] if pose else [["plate pose", "not seen"]]
        ball = data["ball_mm"]
        rows += [["ball x_mm", ball[0]], ["ball y_mm", ball[1]]] if ball else [["ball",
                                                                                "not seen"]]
        rows.append(["base tags", "seen" if data["base_seen"] else "not seen (camera pose "
                     "from calibration)"])
        rows.append(["tags", " ".join(str(i) for i in data["tag_ids"]) or "none"])
        if data["intrinsics_scale"] is not None:
            rows.append(["intrinsics", _scaled_note(frame)])
        out.print(table(str(image), ["quantity", "value (mm | deg)"], rows))

    emit(json, data, render)


def snapshot(
    ctx: typer.Context,
    output: Annotated[Path, typer.Option("-o", "--output", metavar="IMAGE",
                                         help="Where to write the image "
                                         "(.png, .jpg, .bmp, .tif).")],
    device: Annotated[Optional[str], typer.Option(  # noqa: UP045
        metavar="DEVICE",
        help="Camera device index or path, or recorded footage (default: the backend's "
             "camera: --camera on hardware, device 0 without it; on sim the twin's plate, "
             "rendered).")] = None,
    image: Annotated[Optional[Path], typer.Option(  # noqa: UP045
        metavar="IMAGE", help="Annotate this image instead of taking a frame.")] = None,
    raw: Annotated[Optional[Path], typer.Option(  # noqa: UP045
        metavar="IMAGE",
        help="Also save the unannotated frame here (for `stewart perceive`).")] = None,
    json: JsonFlag = False,
) -> None:
    """Save an annotated frame: tag outlines and ids, plate axes, ball circle."""
    from stewart_cli.perception.annotate import annotate
    from stewart_cli.perception.frames import fit_frame, read_frame
    from stewart_cli.platform.image_files import check_writable, write_image

    for path in (output, raw):  # before taking a frame: a bad name fails at once
        if path is not None:
            check_writable(path)
    for other, flag in ((raw, "--raw"), (image, "--image")):
        if other is not None and other.resolve() == output.resolve():
            raise typer.BadParameter(f"{output} is also the {flag} file: the annotated frame "
                                     "would replace it; give -o another name",
                                     param_hint="-o")
    config = _config(ctx)
    cli = state(ctx)
    if image is not None:
        frame, source = read_frame(image, config), str(image)
    elif device is not None or cli.session.backend_name != "sim":
        camera = device or cli.options.camera or "0"
        source = f"camera {camera}"
        frame = fit_frame(_grab(camera, config), config, source)
    else:
        source = "sim: rendered twin"
        frame = fit_frame(_render_twin(ctx, config), config, source)
    result = _process(frame)
    write_image(output, annotate(frame.image, result, frame.config))
    if raw is not None:
        write_image(raw, frame.image)
    data = {"file": str(output), "raw": str(raw) if raw else None, "source": source,
            **describe(result, frame)}

    def render(out: Any) -> None:
        note = f" ({_scaled_note(frame)})" if frame.scale is not None else ""
        out.print(f"{output}: annotated frame from {source}{note}")
        if raw is not None:
            out.print(f"{raw}: the same frame, unannotated")

    emit(json, data, render)


def describe(result: FrameResult, frame: FittedFrame) -> dict[str, Any]:
    """The result in edge units: what the CLI prints and scripts read. ``intrinsics_scale`` is
    set when the frame was not the calibrated size and the intrinsics were scaled to it."""
    pose = result.plate_pose
    ball = result.ball
    return {
        "status": "ok",
        "plate_pose": None if pose is None else {k: round(v, 4)
                                                 for k, v in pose.to_mm_deg().items()},
        "ball_mm": None if ball is None else [round(float(v) * 1000.0, 3) for v in ball.position],
        "base_seen": result.base_seen,
        "tag_ids": sorted(s.id for s in result.sightings),
        "image_px": list(frame.size),
        "intrinsics_scale": None if frame.scale is None else round(frame.scale, 6),
    }


def _scaled_note(frame: FittedFrame) -> str:
    width, height = frame.size
    scale = frame.scale or 1.0
    return (f"{width}x{height} px frame: intrinsics scaled by {scale:g} from the "
            f"{round(width / scale)}x{round(height / scale)} px calibration")


def _config(ctx: typer.Context) -> CameraConfig:
    from stewart_cli.perception.camera_config import load_camera_config

    return load_camera_config(state(ctx).options.calibration_dir)


def _process(frame: FittedFrame) -> FrameResult:
    from stewart_cli.perception.pipeline import Perception

    return Perception(frame.config).process(frame.image, 0.0)


def _grab(device: str, config: CameraConfig) -> np.ndarray:
    from stewart_cli.errors import BackendError
    from stewart_cli.platform.camera import FrameSource

    width, height = config.image_size
    with FrameSource(device, width, height, config.image.fps) as source:
        frame = source.read()
    if frame is None:
        raise BackendError(f"camera {device}: delivered no frame")
    return frame.image


def _render_twin(ctx: typer.Context, config: CameraConfig) -> np.ndarray:
    """The twin's plate as the camera would see it (ball at the centre of the plate)."""
    import numpy as np

    from stewart_cli.sim.render import Renderer, Scene

    session = state(ctx).session
    observed = session.platform.observe().plate_pose
    pose = observed if observed is not None else session.kinematics.home
    return Renderer(config).render(Scene(pose, np.zeros(2)), rng=np.random.default_rng(0))
