"""Entry point: run one command line through the shared tree, turning errors into one line.

Both `stewart ...` and every line of `stewart shell` go through :func:`run`, so an unknown
command, a non-number where a number belongs, a bad calibration file or an unreachable pose
read the same in both: ``error: <what and where>`` on stderr (plus one JSON object on stdout
with ``--json``, unless the command already printed its own) and a documented exit code, never
a traceback. numpy's floating-point RuntimeWarnings are silenced here: a command either turns a
non-finite result into its one error line or into ``null`` in its JSON, and a warning on stderr
would be a second line. Anything else escaping a command is a bug: one ``error: internal
error`` line and exit 1 (``STEWART_DEBUG=1`` shows the traceback).
"""

from __future__ import annotations

import errno
import os
import sys
import traceback
import warnings
from pathlib import Path

import typer
from typer._click.exceptions import ClickException, NoArgsIsHelpError, NoSuchOption, UsageError

from stewart_cli import interrupts
from stewart_cli.cli.context import (
    EXIT_PIPE,
    INVOCATION,
    CliState,
    GlobalOptionError,
    Invocation,
    OutputClosed,
    json_line,
    json_printed,
    one_line,
    result_printed,
    run_recorders,
    stop_details,
)
from stewart_cli.cli.units import not_a_number
from stewart_cli.errors import StewartError
from stewart_cli.wording import SHELL_STARTED_WITH, shell_restart

EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
INTERRUPTED = "interrupted; the platform was halted"
INTERRUPTED_IDLE = "interrupted (nothing was moving)"
INTERRUPTED_FINISHED = "interrupted after the run had ended; its result was kept"


class Reported(Exception):  # noqa: N818 - not an error: how a command ends with its code
    """A command that has already said why it failed ends with its exit code and nothing more
    (`stewart shell < script` after the line that stopped it): not even the interruption's
    line, which an exit code of 130 would otherwise print as for a Ctrl-C typer swallowed."""

    def __init__(self, code: int):
        super().__init__(code)
        self.code = code


def run(args: list[str], cli: CliState | None = None, *, last: bool = False) -> int:
    """Run one command line; returns its exit code. ``cli`` is the REPL's open state; ``last``:
    the process exits after this command (see :func:`stewart_cli.interrupts.command`).

    A signal that arrived once the command's run had ended waited (the recording, the printed
    result and the figure are complete); the command then exits 130 all the same."""
    token = json_printed.set(False)
    printed, recorders = result_printed.set(False), run_recorders.set([])
    details = stop_details.set({})
    invocation = INVOCATION.set(Invocation(tuple(args), in_shell=cli is not None))
    started = SHELL_STARTED_WITH.set(cli.shell_started_with if cli is not None else None)
    try:
        with warnings.catch_warnings(), interrupts.command(last=last) as interrupted:
            warnings.simplefilter("ignore", RuntimeWarning)
            code = _run(args, cli)
            if code == 0 and interrupted():
                code = fail(args, INTERRUPTED_FINISHED, EXIT_INTERRUPTED)
            return code
    finally:
        INVOCATION.reset(invocation)
        SHELL_STARTED_WITH.reset(started)
        json_printed.reset(token)
        result_printed.reset(printed)
        run_recorders.reset(recorders)
        stop_details.reset(details)


def _run(args: list[str], cli: CliState | None) -> int:
    try:  # a Ctrl-C during the imports is an interruption like any other, not a traceback
        from typer.main import get_command

        from stewart_cli.cli.app import app

        if cli is None and args[:1] == ["help"]:  # `stewart help [COMMAND]`, the shell's word
            from stewart_cli.cli.shell_cmd import help_request

            if (args := help_request(args, in_shell=False)) is None:
                return 0
        command = get_command(app)
        code = command.main(args, prog_name="stewart", standalone_mode=False, obj=cli)
        if code == EXIT_INTERRUPTED:  # typer turns KeyboardInterrupt into a silent Exit(130)
            return fail(args, _interrupted(), EXIT_INTERRUPTED)
        return code if isinstance(code, int) else 0
    except SystemExit as exc:
        from typer._click.utils import PacifyFlushWrapper

        # typer's exit when stdout's pipe closed under an echo, or rich's under a table
        if isinstance(sys.stdout, PacifyFlushWrapper) or isinstance(exc, OutputClosed):
            return EXIT_PIPE  # the reader chose to stop reading: not a bug, nothing to say
        raise
    except Reported as exc:
        return exc.code
    except NoArgsIsHelpError as exc:
        typer.echo(exc.ctx.get_help() if exc.ctx else str(exc))
        return 0
    except UsageError as exc:
        if message := _global_option_misplaced(exc):
            return fail(args, message, EXIT_USAGE)
        exc.message = not_a_number(exc) or exc.message
        hint = (f" (try '{_help_for(exc.ctx.command_path, cli is not None)}')"
                if exc.ctx and not isinstance(exc, GlobalOptionError) else "")
        return fail(args, f"{exc.format_message()}{hint}", EXIT_USAGE)
    except ClickException as exc:
        return fail(args, exc.format_message(), exc.exit_code)
    except StewartError as exc:
        return fail(args, str(exc), exc.exit_code)
    except typer.Abort:
        return fail(args, "aborted", EXIT_INTERRUPTED)
    except KeyboardInterrupt:
        return fail(args, _interrupted(), EXIT_INTERRUPTED)
    except OSError as exc:
        if exc.errno == errno.EIO:  # the terminal went away (SIGHUP): nothing can be printed
            return EXIT_INTERRUPTED
        return _internal_error(args, exc)
    except Exception as exc:  # the last line of defence against a traceback
        return _internal_error(args, exc)


def _help_for(command_path: str, in_shell: bool) -> str:
    """The help to try after a usage error: in the shell a line drops ``stewart``, and the
    shell's own list of commands is ``help`` (``stewart --help`` shows the global options,
    which a line refuses, and ``shell``)."""
    if not in_shell:
        return f"{command_path} --help"
    command = command_path.removeprefix("stewart").strip()
    return f"{command} --help" if command else "help"


def _internal_error(args: list[str], exc: Exception) -> int:
    if os.environ.get("STEWART_DEBUG"):
        traceback.print_exception(exc)
    return fail(args, f"internal error (a bug; please report it with the command line): "
                 f"{type(exc).__name__}: {exc}", EXIT_INTERNAL)


def _interrupted() -> str:
    """The interruption's error: the platform halted if a run was moving it, else no more."""
    return INTERRUPTED if interrupts.moved() else INTERRUPTED_IDLE


def _global_option_misplaced(exc: UsageError) -> str | None:
    """For a global option given after the command (`trace FILE --no-record`, as --help's
    "none with --no-record" reads): where it goes instead of "No such option"."""
    if not (isinstance(exc, NoSuchOption) and exc.ctx and exc.ctx.parent):
        return None
    option = exc.option_name
    param = next((p for p in exc.ctx.find_root().command.params
                  if option in (*p.opts, *getattr(p, "secondary_opts", ()))), None)
    if param is None or option in ("--help", "-h", "--version"):
        return None
    value = [] if getattr(param, "is_flag", False) else [param.metavar or "VALUE"]
    if (started := SHELL_STARTED_WITH.get()) is not None:
        return (f"{option} is a global option, set when the shell starts for every line: "
                f"{shell_restart(started, add=[[option, *value]])}")
    command = exc.ctx.command_path.removeprefix("stewart ")
    return (f"{option} is a global option: give it before the command: "
            f"'stewart {' '.join([option, *value])} {command} ...'")


def fail(args: list[str], message: str, code: int) -> int:
    """Say why ``args`` failed: one ``error:`` line, and with ``--json`` its JSON object unless
    the command printed its own; returns ``code``. A shell line refused before it runs says so
    here too, so a script reads every failure the same way."""
    message = one_line(message)  # whatever the source
    recording = _untold_recording()
    typer.echo(f"error: {message}" + (f"; its recording: {recording}" if recording else ""),
               err=True)
    if "--json" in args and not json_printed.get():  # Ctrl-C's as a run's own result says it
        status = "interrupted" if code == EXIT_INTERRUPTED else "error"
        typer.echo(json_line({"status": status, "error": message, **(stop_details.get() or {}),
                              **({"recording": str(recording)} if recording else {})}))
    return code


def _untold_recording() -> Path | None:
    """The recording of a run stopped before it printed anything (Ctrl-C, the e-stop, a fault
    in a move or demo): the operator replays it from here; a result printed so far names its
    own."""
    if result_printed.get():
        return None
    begun = [r.path for r in run_recorders.get() or () if r.began]
    return begun[-1] if begun else None


def main() -> None:
    sys.exit(run(sys.argv[1:], last=True))
