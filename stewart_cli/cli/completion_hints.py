"""What a parameter's value may be, attached to the parameter itself (typer's
``autocompletion``) for Tab in `stewart shell`.

The completer (:mod:`stewart_cli.cli.shell_completion`) holds no list of its own: it asks the
parameter whose value is being typed. A choice's completions and its metavar come from the one
tuple the command checks the value against (:func:`choices`); a file's from the suffixes its
reader takes, imported only when Tab is pressed: every command module imports this for
``stewart --help``, which stays fast (standard library and typer only).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import typer  # a hint's annotations are read at run time, by typer


def choices(values: Sequence[str]) -> dict[str, Any]:
    """``typer.Option``/``typer.Argument`` keywords for a value that is one of ``values``: the
    metavar that says so (``roll|pitch|yaw``) and Tab's completions, from that one tuple."""
    return {"metavar": "|".join(values), "autocompletion": lambda: list(values)}


def paths(typed: str, suffixes: Sequence[str] = ()) -> list[str]:
    """The folders (with their ``/``, to go on into) and the files with one of ``suffixes``
    (any, if none) whose path starts with ``typed``, as typed (relative or absolute).
    Hidden entries only once a ``.`` is typed; an unreadable folder offers nothing."""
    name = typed.rpartition("/")[2]
    folder = typed[:len(typed) - len(name)]
    wanted = tuple(suffix.lower() for suffix in suffixes)
    found: list[str] = []
    try:
        for entry in sorted(Path(folder or ".").iterdir()):
            if not entry.name.startswith(name) or (entry.name.startswith(".")
                                                   and not name.startswith(".")):
                continue
            if entry.is_dir():
                found.append(f"{folder}{entry.name}/")
            elif not wanted or entry.name.lower().endswith(wanted):
                found.append(folder + entry.name)
    except OSError:
        return []
    return found


def trajectory_files(incomplete: str) -> list[str]:
    """A trajectory file (``trajectories/*.toml``): the TOML files and folders."""
    return paths(incomplete, (".toml",))


def image_files(incomplete: str) -> list[str]:
    """An image file: those the image reader takes (PNG, JPEG, BMP, TIFF) and folders."""
    from stewart_cli.platform.image_files import IMAGE_SUFFIXES

    return paths(incomplete, IMAGE_SUFFIXES)


def sweep_files(incomplete: str) -> list[str]:
    """A sweep for ``bode``: the file types it reads (.csv, .rrd) and folders."""
    from stewart_cli.analysis.sources import READERS

    return paths(incomplete, tuple(READERS))


def runs(ctx: typer.Context, incomplete: str) -> list[str]:
    """A run: ``last`` and the recordings of the runs folder (``--runs``) by name, or, once a
    path is being typed (a ``/``), recordings and folders anywhere."""
    from stewart_cli.cli.context import state
    from stewart_cli.replay.runs import LAST, RECORDING_SUFFIX, run_files

    if "/" in incomplete:
        return paths(incomplete, (RECORDING_SUFFIX,))
    return [LAST, *(path.name for path in run_files(state(ctx).runs_dir))]
