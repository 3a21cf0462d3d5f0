"""Asking before a command rewrites a calibration file.

Calibration commands show the values before and after, then ask on a terminal; ``--yes``
writes without asking (scripts). With no terminal to ask on and no ``--yes`` they refuse, so a
script never rewrites a calibration by accident. Declining writes nothing and is not an error
(exit 0, JSON status ``"declined"``).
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


def confirm_write(path: Path, yes: bool) -> bool:
    """True to go ahead and write ``path``; False if the operator declined."""
    if yes:
        return True
    if not sys.stdin.isatty():
        raise typer.BadParameter(f"this rewrites {path}: run it on a terminal to confirm, or "
                                 "pass --yes", param_hint="--yes")
    from stewart_cli.interrupts import operator_prompt

    with operator_prompt():  # asked after the run: Ctrl-C here is the operator's answer
        return typer.confirm(f"write these values to {path}?", default=False, err=True)
