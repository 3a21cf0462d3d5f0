"""Tab completion for `stewart shell`, read off the command tree itself.

It completes prefixes, not only whole words: ``geo`` gives ``geometry``, ``move --ro`` gives
``--roll``, and ``move --x 5 --`` offers the options not yet on the line (``--y``, ``--z``, ...;
an option that may be repeated stays on offer). Imported only by the interactive shell, so
prompt_toolkit costs nothing at start-up.
"""

from __future__ import annotations

import shlex
from collections.abc import Iterable, Iterator

from prompt_toolkit.completion import CompleteEvent, Completer, Completion
from prompt_toolkit.document import Document
from prompt_toolkit.key_binding import KeyBindings, KeyPressEvent
from typer._click import Command

from stewart_cli.cli.shell_cmd import EXIT_WORDS, PROGRAM, SHELL_WORDS, line_commands


class CommandCompleter(Completer):
    def __init__(self, root: Command):
        self.root = root

    def get_completions(self, document: Document, complete_event: CompleteEvent
                        ) -> Iterator[Completion]:
        text = document.text_before_cursor
        try:
            words = shlex.split(text)
        except ValueError:  # an open quote: nothing sensible to offer
            return
        current = "" if not text or text[-1].isspace() else (words.pop() if words else "")
        for candidate in sorted(self.candidates(words)):
            if candidate.startswith(current):
                yield Completion(candidate, start_position=-len(current))

    def candidates(self, words: list[str]) -> Iterable[str]:
        """What may come next after the complete ``words`` of a line: never a global option
        (a line refuses them), nothing after ``exit`` or where an option's value goes."""
        if words[:1] == [PROGRAM]:
            words = words[1:]  # the line drops it too: 'stewart mo' completes as 'mo'
        if words[:1] and words[0] in EXIT_WORDS:
            return []
        first_word = not words
        command, rest = self.root, words[1:] if words[:1] == ["help"] else list(words)
        while rest and rest[0] in getattr(command, "commands", {}):
            command = command.commands[rest.pop(0)]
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

