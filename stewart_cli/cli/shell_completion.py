"""Tab completion for `stewart shell`, read off the command tree itself.

It completes prefixes, not only whole words: ``geo`` gives ``geometry``, ``move --ro`` gives
``--roll``, and ``move --x 5 --`` offers the options not yet on the line (``--y``, ``--z``, ...;
an option that may be repeated stays on offer). Where a value goes it offers what the parameter
itself says it may be (its completion hint, :mod:`stewart_cli.cli.completion_hints`): ``sweep
r`` gives ``roll``, ``trace `` the trajectory files and folders, ``replay `` the runs. Imported
only by the interactive shell, so prompt_toolkit costs nothing at start-up.
"""

from __future__ import annotations

import shlex
from collections.abc import Iterable, Iterator

from prompt_toolkit.completion import CompleteEvent, Completer, Completion
from prompt_toolkit.document import Document
from prompt_toolkit.key_binding import KeyBindings, KeyPressEvent
from typer._click import Command, Parameter
from typer._click.exceptions import ClickException
from typer._click.shell_completion import _resolve_context, _resolve_incomplete

from stewart_cli.cli.context import CliState
from stewart_cli.cli.shell_cmd import EXIT_WORDS, PROGRAM, SHELL_WORDS, line_commands
from stewart_cli.errors import StewartError


class CommandCompleter(Completer):
    def __init__(self, root: Command, cli: CliState):
        self.root = root
        self.cli = cli  # what a hint may read: the runs folder of `replay RUN`

    def get_completions(self, document: Document, complete_event: CompleteEvent
                        ) -> Iterator[Completion]:
        text = document.text_before_cursor
        try:
            words = shlex.split(text)
        except ValueError:  # an open quote: nothing sensible to offer
            return
        current = "" if not text or text[-1].isspace() else (words.pop() if words else "")
        for candidate in sorted(self.candidates(words, current)):
            if candidate.startswith(current):  # a file name with a blank goes in quoted
                yield Completion(shlex.quote(candidate), start_position=-len(current),
                                 display=candidate)

    def candidates(self, words: list[str], current: str = "") -> Iterable[str]:
        """What may come next after the complete ``words`` of a line, ``current`` being typed:
        never a global option (a line refuses them), nothing after ``exit``; where a value
        goes, what its parameter's hint offers."""
        if words[:1] == [PROGRAM]:
            words = words[1:]  # the line drops it too: 'stewart mo' completes as 'mo'
        if words[:1] and words[0] in EXIT_WORDS:
            return []
        first_word = not words
        command, rest = self.root, words[1:] if words[:1] == ["help"] else list(words)
        while rest and rest[0] in getattr(command, "commands", {}):
            command = command.commands[rest.pop(0)]
        if words[:1] != ["help"] and (values := self.values(words, current)) is not None:
            return values
        children = getattr(command, "commands", None)
        offered: list[str] = []
        if children is not None:  # a group: its sub-commands, if nothing else was typed
            if not rest:
                names = line_commands(command)
                offered = [*names, *SHELL_WORDS] if first_word else names
            if command is self.root or not any(p.param_type_name == "option"
                                               for p in command.params):
                return offered  # and its options, when it runs as a command too (`ik --x 5`)
        if rest and takes_value(command, rest[-1]):
            return []  # `move --x `: a number goes here, not another option
        used = {word.split("=", 1)[0] for word in rest if word.startswith("-")}
        offered += ["--help"] if "--help" not in used else []
        for param in command.params:
            if param.param_type_name != "option":
                continue
            names = {*param.opts, *getattr(param, "secondary_opts", ())}
            if param.multiple or not used & names:
                offered += [name for name in names if name.startswith("--")]
        return offered


    def values(self, words: list[str], current: str) -> list[str] | None:
        """What the parameter whose value ``current`` is may be, as its completion hint says
        (``sweep r``: ``roll``; ``motors torque ``: ``on``, ``off``), found as click parses
        the line; None where no hint speaks (an option's name goes there, a sub-command, or a
        value nothing lists, such as a number)."""
        if current.startswith("-"):
            return None
        try:  # click's own resolution, private but vendored by typer: fixed by its version
            ctx = _resolve_context(self.root, {"obj": self.cli}, PROGRAM, list(words))
            param, typed = _resolve_incomplete(ctx, list(words), current)
            if not isinstance(param, Parameter):
                return None
            return [item.value for item in param.shell_complete(ctx, typed)] or None
        except (ClickException, StewartError):  # a line that does not parse offers nothing
            return []


def takes_value(command: Command, word: str) -> bool:
    """Whether ``word`` is an option of ``command`` whose value is the next word."""
    return any(param.param_type_name == "option" and word in param.opts
               and not getattr(param, "is_flag", False) and not getattr(param, "count", False)
               for param in command.params)


def tab_completes(completer: Completer) -> KeyBindings:
    """Tab inserts the one completion there is at once. prompt-toolkit's own Tab starts an
    asynchronous completion, which it drops while the completion started by the typing is still
    running: ``geo`` and Tab read in one go showed a menu of one ("geometry") and left ``geo``
    on the line. With several completions (or a menu already stepped through) it is prompt-
    toolkit's Tab: the common part, then the menu."""
    bindings = KeyBindings()

    @bindings.add("tab")
    def _complete(event: KeyPressEvent) -> None:
        buffer = event.current_buffer
        state = buffer.complete_state
        if state is None or state.current_completion is None:
            found = list(completer.get_completions(
                buffer.document, CompleteEvent(completion_requested=True)))
            if len(found) == 1:
                buffer.apply_completion(found[0])
                return
        if state is not None:
            buffer.complete_next()
        else:
            buffer.start_completion(insert_common_part=True)

    return bindings

