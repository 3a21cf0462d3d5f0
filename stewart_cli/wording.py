"""How the operator is told things: counts in words ("1 trial", "2 trials"), and advice that
names a global option, which is given differently on a command line and in `stewart shell`.

The CLI's lines and the reports' headlines name how many of something there were, and "1 trials"
reads as a bug. Advice such as "pass --port PORT" is worded where the problem is found (the bus
driver, the calibration reader, the recorder), far below the CLI; but in the shell the global
options were fixed when it started, and such advice is the shell to start instead. The CLI says
which holds (:data:`SHELL_STARTED_WITH`) and every such advice goes through :func:`pass_global`
or :func:`drop_global`, so no message needs to know where it is printed.
"""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from contextvars import ContextVar

# While a line of `stewart shell` runs (set by cli.main.run): the global options the shell was
# started with, each with its value as typed (("--calibration", "lab"), ("--no-record",)).
# None outside the shell.
SHELL_STARTED_WITH: ContextVar[tuple[tuple[str, ...], ...] | None] = ContextVar(
    "stewart_shell_started_with", default=None)


def plural(count: int, noun: str, nouns: str | None = None) -> str:
    """``count`` and ``noun``, in the plural (``nouns``, or ``noun`` + s) unless it is 1."""
    return f"{count} {noun if count == 1 else nouns or noun + 's'}"


def pass_global(option: str, value: object = None) -> str:
    """Advice to give global ``option`` (with ``value``, e.g. ``PORT``, unless a flag):
    "pass --port PORT before the command"; in the shell, "exit and run 'stewart ... --port PORT
    shell'" with the other options it was started with."""
    words = (option, *([] if value is None else [str(value)]))
    started = SHELL_STARTED_WITH.get()
    if started is None:
        return f"pass {' '.join(shlex.quote(word) for word in words)} before the command"
    return shell_restart(started, add=[words])


def drop_global(option: str) -> str:
    """Advice to leave global ``option`` out: "drop --camera"; in the shell, the shell to start
    without it."""
    started = SHELL_STARTED_WITH.get()
    if started is None:
        return f"drop {option}"
    return shell_restart(started, drop=[option])


def shell_restart(started: Sequence[Sequence[str]], add: Sequence[Sequence[str]] = (),
                  drop: Sequence[str] = ()) -> str:
    """"exit and run 'stewart OPTIONS shell'": the options ``started`` (as the shell was
    started), less those ``add`` replaces or ``drop`` names, then ``add``. An option and its
    negation are one (``--record``, ``--no-record``)."""
    replaced = {_option_name(words[0]) for words in add} | {_option_name(o) for o in drop}
    kept = [words for words in started if _option_name(words[0]) not in replaced]
    shown = [shlex.quote(word) for words in (*kept, *add) for word in words]
    return f"exit and run '{' '.join(['stewart', *shown, 'shell'])}'"


def _option_name(word: str) -> str:
    """The option a word sets, whatever its form: ``--seed=3`` and ``--no-record`` are
    ``--seed`` and ``--record``."""
    name = word.split("=", 1)[0]
    return "--" + name.removeprefix("--no-") if name.startswith("--no-") else name
