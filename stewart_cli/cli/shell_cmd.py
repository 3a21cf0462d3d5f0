"""`stewart shell`: a REPL over the same command tree, with one Session kept open.

Interactive on a terminal (prompt-toolkit: history, completion of commands and options, Ctrl-C
cancels the running command and keeps the shell, Ctrl-D exits). With stdin not a terminal it runs
the lines as a script: each command is echoed to stderr (stdout stays JSON Lines with --json) and
the first failing command stops the script with its exit code.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from stewart_cli.cli.context import CliState, state

HISTORY_FILE = Path.home() / ".stewart_history"
PROMPT = "stewart> "
EXIT_WORDS = {"exit", "quit"}


def register(app: typer.Typer) -> None:
    app.command("shell")(shell)


def shell(ctx: typer.Context) -> None:
    """Interactive shell (or run a script from stdin) over the same commands."""
    cli = state(ctx)
    code = interactive(cli) if sys.stdin.isatty() else run_script(cli, sys.stdin)
    if code:
        raise typer.Exit(code)


def run_line(cli: CliState, line: str) -> int | None:
    """Run one REPL line; None means the line asked to leave the shell."""
    from stewart_cli.cli.main import EXIT_USAGE, run

    try:
        args = shlex.split(line, comments=True)
    except ValueError as exc:
        typer.echo(f"error: cannot parse the line: {exc}", err=True)
        return EXIT_USAGE
    if not args:
        return 0
    if args[0] in EXIT_WORDS:
        return None
    if args[0] == "help":
        args = [*args[1:], "--help"]
    if args[0] == "shell":
        typer.echo("error: already in the shell", err=True)
        return EXIT_USAGE
    return run(args, cli)


def run_script(cli: CliState, lines) -> int:  # noqa: ANN001 - any iterable of str
    for number, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        typer.echo(f"{PROMPT}{line}", err=True)
        code = run_line(cli, line)
        if code is None:
            return 0
        if code:
            typer.echo(f"error: script stopped at line {number} (exit {code})", err=True)
            return code
    return 0


def interactive(cli: CliState) -> int:
    from prompt_toolkit import PromptSession
    from prompt_toolkit.history import FileHistory

    session: PromptSession[str] = PromptSession(
        history=FileHistory(str(HISTORY_FILE)), completer=command_completer()
    )
    typer.echo("stewart shell: 'help' lists commands, Ctrl-C cancels, Ctrl-D exits.")
    while True:
        try:
            line = session.prompt(PROMPT)
        except KeyboardInterrupt:
            continue
        except EOFError:
            return 0
        if run_line(cli, line) is None:
            return 0


def command_completer():  # noqa: ANN201 - prompt_toolkit imported lazily
    """Completion of command names, sub-commands and options, from the command tree itself."""
    from prompt_toolkit.completion import NestedCompleter
    from typer.main import get_command

    from stewart_cli.cli.app import app

    def tree(command) -> dict:  # noqa: ANN001
        children = getattr(command, "commands", None)
        if children:
            return {name: tree(child) for name, child in children.items()}
        options = {opt: None for param in command.params for opt in getattr(param, "opts", [])
                   if opt.startswith("-")}
        return {**options, "--help": None}

    nested = tree(get_command(app))
    nested.update({"help": None, "exit": None, "quit": None})
    nested.pop("shell", None)
    return NestedCompleter.from_nested_dict(nested)
