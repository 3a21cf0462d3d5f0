"""`stewart shell`: a REPL over the same command tree, with one Session kept open.

Interactive on a terminal (prompt-toolkit: history, completion of commands and options, Ctrl-C
cancels the running command and keeps the shell, Ctrl-D exits). Given a FILE, or with stdin not a
terminal, it runs the lines as a script: each command is echoed to stderr (stdout stays JSON
Lines with --json) and the first failing command stops the script with its exit code. A line may
start with ``stewart``, as the commands in the README and the help do: the word is dropped.

Leaving (``exit``, ``quit``, Ctrl-D, a script's end) while gains set with ``gains set`` are not
saved says which, and that ``gains save`` keeps them; on a terminal the first attempt only
warns and the next one leaves, a script (no one to ask) leaves as before.

Global options (``--backend``, ``--seed``, ``--no-record``, ...) belong to the shell's start,
``stewart --backend hardware shell``: they hold for every line. Typed on a line they are
refused, with the command that sets them, rather than silently ignored; one that says what the
shell already runs with (a command pasted from an error's advice, ``stewart --port PORT estop
--reset``) is dropped and the line runs.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer
from typer._click.core import ParameterSource
from typer._click.exceptions import UsageError
from typer.core import TyperGroup

from stewart_cli import interrupts
from stewart_cli.cli.context import (
    INVOCATION,
    CliState,
    Invocation,
    UnitsCommand,
    json_line,
    state,
)
from stewart_cli.cli.gains_cmds import unsaved_warning
from stewart_cli.errors import ConfigError, StewartError, refuse_directory
from stewart_cli.wording import shell_restart

if TYPE_CHECKING:
    from stewart_cli.session import Session

HISTORY_FILE = Path.home() / ".stewart_history"
PROMPT = "stewart> "
EXIT_WORDS = ("exit", "quit")
SHELL_WORDS = ("help", *EXIT_WORDS)  # the shell's own words beside the commands
NOT_IN_SHELL = ("shell",)  # commands a line refuses
PROGRAM = "stewart"  # a line's leading program name is dropped: the shell already is stewart


def register(app: typer.Typer) -> None:
    app.command("shell", cls=UnitsCommand)(shell)


def shell(
    ctx: typer.Context,
    script: Annotated[
        Optional[Path],  # noqa: UP045 - typer needs Optional at runtime on 3.11
        typer.Argument(metavar="FILE", show_default=False,
                       help="A script to run: one command a line, '#' comments; it stops at the "
                       "first failing line. Default: stdin when it is not a terminal.")] = None,
) -> None:
    """Interactive shell (or run a script, FILE or stdin) over the same commands."""
    from stewart_cli.cli.main import Reported

    cli = state(ctx)
    cli.shell_started_with = tuple(
        tuple(words) for words in leading_global_options(list(INVOCATION.get(Invocation()).argv)))
    if script is None and sys.stdin.isatty():
        code = interactive(cli)
    else:
        lines = sys.stdin if script is None else read_script(script).splitlines()
        code = run_script(cli, lines, script)
        if warning := unsaved_warning(cli):  # no one to ask: said, and the script ends
            typer.echo(f"warning: {warning}", err=True)
    if code:
        raise Reported(code)  # the line that stopped the script said why


def run_line(cli: CliState, line: str) -> int | None:
    """Run one REPL line; None means the line asked to leave the shell."""
    from stewart_cli.cli.main import EXIT_USAGE, fail, run

    try:
        args = shlex.split(line, comments=True)
    except ValueError as exc:  # its words as split on blanks: whether it asked for --json
        return fail(line.split(), f"cannot parse the line: {exc}", EXIT_USAGE)
    if args[:1] == [PROGRAM]:
        args = args[1:]  # a command pasted from the README or a terminal: 'stewart move ...'
    if not args:
        return 0
    if args[0] in EXIT_WORDS:
        return None
    if args[0] == "help" and (args := help_request(args, in_shell=True)) is None:
        return 0
    given = leading_global_options(args)
    if not all(holds(cli, words) for words in given):
        return fail(args, "global options are set when the shell starts, for every line: "
                    f"{shell_restart(cli.shell_started_with, add=given)}", EXIT_USAGE)
    return run(args[sum(map(len, given)):], cli)


def help_request(args: list[str], in_shell: bool) -> list[str] | None:
    """A line that starts with ``help`` (the shell's word; ``stewart help`` outside it, as a
    new user types it): ``help --json`` prints the commands, ``help`` alone in the shell its
    own listing (None: done); otherwise the command line that prints the help asked for,
    ``COMMAND... --help`` (``stewart --help`` for ``stewart help``)."""
    if args == ["help", "--json"]:
        typer.echo(json_line({"status": "ok", "commands": [
            {"name": name, "help": text} for name, text in line_help(in_shell=in_shell).items()]}))
        return None
    if args == ["help"] and in_shell:
        typer.echo(shell_help())
        return None
    return [*args[1:], "--help"]


def line_help(limit: int = 1000, in_shell: bool = True) -> dict[str, str]:
    """The commands a shell line may give (every command, outside the shell), sorted, each
    with its one-line help (cut to ``limit`` characters): what ``help`` lists, and ``help
    --json`` as a script reads it."""
    from typer.main import get_command

    from stewart_cli.cli.app import app

    root = get_command(app)
    names = line_commands(root) if in_shell else [
        name for name, command in root.commands.items() if not command.hidden]
    return {name: root.commands[name].get_short_help_str(limit=limit) for name in sorted(names)}


def shell_help() -> str:
    """What ``help`` alone says in the shell: the commands a line may give, one line each,
    and where the global options go. Not ``stewart --help``, whose global options and
    ``shell`` are refused on a line."""
    width = max(map(len, line_help()))
    lines = [f"  {name.ljust(width)}  {text}"
             for name, text in line_help(limit=74 - width).items()]
    return "\n".join(["Commands ('help COMMAND' for its options):", *lines,
                      "Global options (--backend, --calibration, --seed, --no-record, ...) are "
                      "set when the shell starts, for every line: stewart --backend hardware "
                      "shell. 'exit', 'quit' or Ctrl-D leave the shell."])


def line_commands(group: TyperGroup) -> list[str]:
    """The commands of ``group`` a shell line may give: the visible ones, less those a line
    refuses (`shell`). Its help, its completion and its "Did you mean" all offer these."""
    return [name for name, command in group.commands.items()
            if not command.hidden and name not in NOT_IN_SHELL]


def leading_global_options(args: list[str]) -> list[list[str]]:
    """The global options a shell line starts with, each with its value; ``--help`` and
    ``--version`` are not settings and run as they do outside the shell."""
    from typer.main import get_command

    from stewart_cli.cli.app import app

    options = {name: param for param in get_command(app).params
               if param.param_type_name == "option"
               for name in (*param.opts, *getattr(param, "secondary_opts", ()))}
    given: list[list[str]] = []
    rest = list(args)
    while rest and (param := options.get(rest[0].split("=", 1)[0])) is not None:
        if param.name == "version":
            break
        word = rest.pop(0)
        takes_value = not getattr(param, "is_flag", False) and "=" not in word
        given.append([word, *([rest.pop(0)] if takes_value and rest else [])])
    return given


def holds(cli: CliState, words: list[str]) -> bool:
    """Whether a line's global option (``words``: the option and its value) says what the
    shell already runs with: a command pasted from an error's advice or another terminal
    (``stewart --port /dev/ttyUSB1 estop --reset``, which a fault on that port prints) then
    runs as it reads, where exiting to start the same shell again would change nothing."""
    from typer.main import get_command

    from stewart_cli.cli.app import app

    try:
        ctx = get_command(app).make_context(PROGRAM, list(words), resilient_parsing=True)
    except UsageError:
        return False
    name = next((name for name in ctx.params
                 if ctx.get_parameter_source(name) == ParameterSource.COMMANDLINE), None)
    return name is not None and ctx.params[name] in shell_values(cli).get(name, ())


def shell_values(cli: CliState) -> dict[str, tuple[object, ...]]:
    """What the shell runs with, by global option: as given when it started and, for the
    backend and the port left to the calibration, as its session resolves them, before any
    line has used it too (advice pasted from another terminal is often the first line)."""
    options = cli.options
    session = resolved_session(cli)
    return {
        "backend": (options.backend, *([session.backend_name] if session else [])),
        "port": (options.port, *([session.port] if session else [])),
        "calibration": (options.calibration_dir,), "seed": (options.seed,),
        "realtime": (options.realtime,), "camera": (options.camera,),
        "sim_camera": (options.sim_camera,), "ik": (options.ik,),
        "wear_hours": (options.wear_hours,), "runs": (cli.runs_dir,), "record": (cli.record,),
    }


def resolved_session(cli: CliState) -> Session | None:
    """The shell's Session with its backend and port read from the calibration (nothing is
    connected), or None when they cannot be (a calibration that does not load, --camera on the
    twin): the line then runs, or is refused, as before, and its command says what is wrong."""
    try:
        session = cli.session
        session.backend_name, session.port  # noqa: B018 - read the calibration, or raise here
    except (StewartError, UsageError):
        return None
    return session


def read_script(path: Path) -> str:
    """A script file's text, or the one-line error that says why it cannot be run."""
    from stewart_cli.config import not_utf8

    refuse_directory(path, "a script (a text file, one command a line)")
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: script not found") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(not_utf8(path, exc, "script", "a text file, one command a line",
                                   why="")) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the script: {exc.strerror or exc}") from None


def run_script(cli: CliState, lines, name: Path | None = None) -> int:  # noqa: ANN001
    """Run ``lines`` (any iterable of str) as a script, named ``name`` in the line that stops
    it (a file; stdin has none)."""
    cli.in_script = True
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        typer.echo(f"{PROMPT}{line}", err=True)
        code = run_line(cli, line)
        if code is None:
            return 0
        if code:
            where = f"{name}:{number}" if name else f"line {number}"
            typer.echo(f"error: script stopped at {where} (exit {code})", err=True)
            return code
    return 0


def interactive(cli: CliState) -> int:
    from prompt_toolkit import PromptSession

    from stewart_cli.cli.main import INTERRUPTED_IDLE
    from stewart_cli.cli.shell_completion import tab_completes
    from stewart_cli.cli.shell_history import ShellHistory

    completer = command_completer(cli)
    history = ShellHistory(str(HISTORY_FILE))
    session: PromptSession[str] = PromptSession(
        history=history, completer=completer, key_bindings=tab_completes(completer))
    typer.echo("stewart shell: 'help' lists commands, Ctrl-C cancels, Ctrl-D exits.")
    warned: str | None = None  # the unsaved gains the last attempt to leave was warned of
    while True:
        try:
            line = session.prompt(PROMPT)
        except KeyboardInterrupt:
            if interrupts.terminated():  # SIGTERM or SIGHUP at the prompt: the shell ends
                raise
            continue
        except EOFError:
            line = EXIT_WORDS[0]  # Ctrl-D leaves as 'exit' does
        if problem := history.take_problem():
            typer.echo(f"warning: {problem}", err=True)
        try:
            code = run_line(cli, line)
        except KeyboardInterrupt:
            # the shell's own work around the command (reading the line, the tree's first
            # build): the command's scope takes a Ctrl-C from the moment it starts, and halts
            # what moves; this one, just after Enter, ended the shell
            if interrupts.terminated():
                raise
            typer.echo(f"error: {INTERRUPTED_IDLE}", err=True)
            continue
        if code is None:
            if (warned := kept_open_by(cli, warned)) is None:
                return 0
            continue
        if interrupts.terminated():  # a line stopped by SIGTERM: it said so; the shell ends
            return code


def kept_open_by(cli: CliState, warned: str | None) -> str | None:
    """Asked to leave: the warning of gains set and not saved that keeps the shell open once,
    printed with how to leave anyway; None to leave now (nothing to lose, or the operator was
    just warned of these very gains and asked to leave again)."""
    warning = unsaved_warning(cli)
    if warning is None or warning == warned:
        return None
    typer.echo(f"warning: {warning}; 'exit' or Ctrl-D again leaves without saving", err=True)
    return warning


def command_completer(cli: CliState):  # noqa: ANN201 - prompt_toolkit imported lazily
    """Completion of command names, sub-commands, options and the values their parameters'
    hints offer (``cli``: the shell's state, such as its runs folder), from the command tree
    itself."""
    from typer.main import get_command

    from stewart_cli.cli.app import app
    from stewart_cli.cli.shell_completion import CommandCompleter

    return CommandCompleter(get_command(app), cli)
