"""`stewart perceive IMAGE` and `stewart camera snapshot`: the perception pipeline on one frame."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from stewart_cli.cli.context import JsonFlag, emit, state, table

if TYPE_CHECKING:
    import numpy as np

    from stewart_cli.perception.camera_config import CameraConfig
    from stewart_cli.perception.pipeline import FrameResult


def register(app: typer.Typer) -> None:
    app.command("perceive")(perceive)
    group = typer.Typer(help="The camera: annotated snapshots.", no_args_is_help=True)
    group.command("snapshot")(snapshot)
    app.add_typer(group, name="camera")


def perceive(
    ctx: typer.Context,
    image: Annotated[Path, typer.Argument(help="A camera frame (PNG, JPEG, ...).")],
    json: JsonFlag = False,
) -> None:
    """Plate pose (mm, deg) and ball position (mm, plate frame) seen in one image."""
    from stewart_cli.perception.calibration import read_gray

    config = _config(ctx)
    result = _process(read_gray(image), config)
    data = describe(result)

    def render(out: Any) -> None:
        pose = data["plate_pose"]
        rows = [[k, v] for k, v in pose.items()] if pose else [["plate pose", "not seen"]]
        ball = data["ball_mm"]
        rows += [["ball x_mm", ball[0]], ["ball y_mm", ball[1]]] if ball else [["ball",
                                                                                "not seen"]]
        rows.append(["base tags", "seen" if data["base_seen"] else "not seen (camera pose "
                     "from calibration)"])
        rows.append(["tags", " ".join(str(i) for i in data["tag_ids"]) or "none"])
        out.print(table(str(image), ["quantity", "value (mm | deg)"], rows))

    emit(json, data, render)


def snapshot(
    ctx: typer.Context,
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write the PNG.")],
    device: Annotated[Optional[str], typer.Option(  # noqa: UP045
        help="Camera device index or path (default: the backend's camera).")] = None,
    image: Annotated[Optional[Path], typer.Option(  # noqa: UP045
        help="Annotate this image instead of taking a frame.")] = None,
    raw: Annotated[Optional[Path], typer.Option(  # noqa: UP045
        help="Also save the unannotated frame here (for `stewart perceive`).")] = None,
    json: JsonFlag = False,
) -> None:
    """Save an annotated frame: tag outlines and ids, plate axes, ball circle."""
    import cv2

    from stewart_cli.errors import StewartError
    from stewart_cli.perception.annotate import annotate
    from stewart_cli.perception.calibration import read_gray

    config = _config(ctx)
    if image is not None:
        frame, source = cv2.imread(str(image), cv2.IMREAD_COLOR), str(image)
        if frame is None:
            read_gray(image)  # raises the one-line error naming the file
    elif device is not None or state(ctx).session.backend_name != "sim":
        frame, source = _grab(device if device is not None else "0", config)
    else:
        frame, source = _render_twin(ctx, config), "sim: rendered twin"
    result = _process(frame, config)
    for path, picture in ((output, annotate(frame, result, config)), (raw, frame)):
        if path is not None and not cv2.imwrite(str(path), picture):
            raise StewartError(f"{path}: cannot write the image (does the folder exist?)")
    data = {"file": str(output), "raw": str(raw) if raw else None, "source": source,
            **describe(result)}
    emit(json, data, lambda out: out.print(f"{output}: annotated frame from {source}"))


def describe(result: FrameResult) -> dict[str, Any]:
    """The result in edge units: what the CLI prints and scripts read."""
    pose = result.plate_pose
    ball = result.ball
    return {
        "plate_pose": None if pose is None else {k: round(v, 4)
                                                 for k, v in pose.to_mm_deg().items()},
        "ball_mm": None if ball is None else [round(float(v) * 1000.0, 3) for v in ball.position],
        "base_seen": result.base_seen,
        "tag_ids": sorted(s.id for s in result.sightings),
    }


def _config(ctx: typer.Context) -> CameraConfig:
    from stewart_cli.perception.camera_config import load_camera_config

    return load_camera_config(state(ctx).options.calibration_dir)


def _process(frame: np.ndarray, config: CameraConfig) -> FrameResult:
    from stewart_cli.perception.pipeline import Perception

    return Perception(config).process(frame, 0.0)


def _grab(device: str, config: CameraConfig) -> tuple[np.ndarray, str]:
    from stewart_cli.errors import BackendError
    from stewart_cli.platform.camera import FrameSource

    width, height = config.image_size
    with FrameSource(device, width, height, config.image.fps) as source:
        frame = source.read()
    if frame is None:
        raise BackendError(f"camera {device}: delivered no frame")
    return frame.image, f"camera {device}"


def _render_twin(ctx: typer.Context, config: CameraConfig) -> np.ndarray:
    """The twin's plate as the camera would see it (ball at the centre of the plate)."""
    import numpy as np

    from stewart_cli.sim.render import Renderer, Scene

    session = state(ctx).session
    observed = session.platform.observe().plate_pose
    pose = observed if observed is not None else session.kinematics.home
    return Renderer(config).render(Scene(pose, np.zeros(2)), rng=np.random.default_rng(0))
