"""Run the `stewart` command line in-process (fast) or as a real subprocess (end to end)."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from typer.testing import CliRunner

from stewart_cli.cli.main import run


@dataclass
class Result:
    code: int
    stdout: str
    stderr: str


def stewart(args: list[str], stdin: str | None = None) -> Result:
    """In-process, through the same dispatcher as the console script."""
    with CliRunner().isolation(input=stdin) as (out, err, *_):
        code = run(args)
        return Result(code, out.getvalue().decode(), err.getvalue().decode())


def stewart_process(args: list[str], cwd: Path, stdin: str | None = None,
                    timeout: float = 120.0) -> Result:
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1"}
    proc = subprocess.run([sys.executable, "-m", "stewart_cli", *args], cwd=cwd, input=stdin,
                          capture_output=True, text=True, timeout=timeout, env=env)
    return Result(proc.returncode, proc.stdout, proc.stderr)
