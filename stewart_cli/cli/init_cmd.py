"""`stewart init [DIR]`: write a complete default calibration folder to start from."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from stewart_cli.cli.context import JsonFlag, UnitsCommand, emit, state


def register(app: typer.Typer) -> None:
    app.command("init", cls=UnitsCommand)(init)


def init(
    ctx: typer.Context,
    folder: Annotated[
        Optional[Path],  # noqa: UP045 - typer needs Optional at runtime on 3.11
        typer.Argument(metavar="DIR", show_default=False,
                       help="Folder to write. Default: --calibration (calibration).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing files.")] = False,
    json: JsonFlag = False,
) -> None:
    """Write the default calibration (platform.toml, camera.toml, sim.toml, control.toml, with
    comments, and the learned and residual IK models, learned_ik.npz and residual_ik.npz) into
    DIR; without --force it keeps the files already there and writes only the missing ones."""
    from stewart_cli.config import DEFAULT_CALIBRATION_DIR
    from stewart_cli.data import CALIBRATION_FILES, write_default_calibration

    folder = folder or state(ctx).options.calibration_dir
    written = write_default_calibration(folder, force)
    names = [p.name for p in written]
    kept = [name for name in CALIBRATION_FILES if name not in names]
    data = {"status": "ok", "folder": str(folder), "files": names, "kept": kept}
    option = "" if folder == DEFAULT_CALIBRATION_DIR else f" --calibration {folder}"
    emit(json, data, lambda out: out.print(
        f"wrote {', '.join(names)} in {folder}"
        + (f" (kept {', '.join(kept)})" if kept else "")
        + f"; try 'stewart{option} demo', then run the calibrate commands on a real platform"))
