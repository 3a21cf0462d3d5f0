"""The ``--plot PNG`` option of every command that draws a figure (bode, trace, disturb).

One rule for all of them: the figure is a PNG file whose name ends in ``.png``, in a folder
that exists and can be written; anything else is a usage error naming ``--plot``, raised while
the command line is parsed, so a trial that runs for minutes is never lost to a figure path
found bad after it. The name is kept as given (matplotlib adds no suffix to a ``.png`` name),
so the path printed and put in the JSON is the file written.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

from stewart_cli.errors import ImageFileError

FLAG = "--plot"
SUFFIX = ".png"


def check_plot_path(value: Path | None) -> Path | None:
    """Refuse a figure path that cannot be written, before anything is opened or moved (a
    typer callback: the usage error names the option)."""
    if value is None:
        return None
    if value.is_dir():
        raise typer.BadParameter(f"{value}: is a folder; cannot write the figure there, give a "
                                 f"file name ending in {SUFFIX}")
    if value.suffix.lower() != SUFFIX:
        raise typer.BadParameter(f"{value}: the figure is written as PNG; use a {SUFFIX} name")
    folder = value.parent
    if not folder.is_dir():
        raise typer.BadParameter(f"{value}: {folder} is not an existing folder")
    if not os.access(folder, os.W_OK | os.X_OK) or (value.exists()
                                                    and not os.access(value, os.W_OK)):
        raise typer.BadParameter(f"{value}: cannot write the figure there (permission denied)")
    return value


def plot_option(help: str) -> Any:
    """The ``--plot PNG`` option, checked by :func:`check_plot_path`."""
    return typer.Option(FLAG, metavar="PNG", callback=check_plot_path, help=help)


def write_figure(draw: Callable[[Path], object], path: Path, given: bool = True) -> None:
    """``draw(path)``; an OS error writing it (the folder removed since the check, a full disk)
    becomes one error line naming the file, and ``--plot`` when the path was ``given`` there
    (not for a figure the command names itself, beside its recording)."""
    try:
        draw(path)
    except OSError as exc:
        where = f"{FLAG} {path}" if given else str(path)
        raise ImageFileError(f"{where}: cannot write the figure: {exc.strerror or exc}") from None
