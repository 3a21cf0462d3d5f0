"""Asking before a command rewrites a calibration file.

Calibration commands show the values before and after, then ask on a terminal; ``--yes``
writes without asking (scripts). With no terminal to ask on and no ``--yes`` they refuse, so a
script never rewrites a calibration by accident; and they refuse before they measure
(:func:`require_confirmable`), so a script that forgot ``--yes`` does not move the platform,
read the servos or fit images for a result it can only throw away. Declining writes nothing and
is not an error (exit 0, JSON status ``"declined"``).

The "before" (previous) values a command shows are the file's as it reads it when it writes,
with the file's own loader (``load_platform_config``, ``load_camera_config``), never the
Session's: in `stewart shell` the session loaded them when first used, and an editor or another
process may have rewritten the file since; the table must show what the write replaces. After
writing, :meth:`~stewart_cli.session.Session.calibration_written` closes the session's platform
and forgets its calibration, so the next command opens them from the new file.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

YesFlag = Annotated[bool, typer.Option("--yes", "-y", help="Write without asking (scripts).")]
ForceFlag = Annotated[bool, typer.Option(
    "--force", help="Write even a result that fails the sanity checks.")]
DECLINED = "declined"


def yes_needed(why: str) -> Exception:
    """The usage error of a command that must ask the operator and has no terminal to ask on:
    ``--yes`` was not given, so it is not "an invalid value for --yes"."""
    from typer._click.exceptions import UsageError

    return UsageError(f"--yes needed: {why}")


def require_confirmable(path: Path, yes: bool) -> None:
    """Refuse now, before any measuring, if writing ``path`` could not be confirmed later:
    no ``--yes`` and no terminal to ask on."""
    if not yes and not sys.stdin.isatty():
        raise yes_needed(f"this rewrites {path}: run it on a terminal to confirm, or pass --yes")


def confirm_write(path: Path, yes: bool) -> bool:
    """True to go ahead and write ``path``; False if the operator declined. The command has
    called :func:`require_confirmable` before measuring; this checks again (a caller that did
    not still refuses rather than hangs) and asks."""
    from stewart_cli.interrupts import operator_prompt

    require_confirmable(path, yes)
    if yes:
        return True
    with operator_prompt():  # asked after the run: Ctrl-C here is the operator's answer
        return typer.confirm(f"write these values to {path}?", default=False, err=True)
