"""The interactive shell's history file, ``~/.stewart_history``, that never stops the shell.

prompt-toolkit's FileHistory raises when the file cannot be read or written (a HOME that does
not exist or is read-only, the name taken by a folder, a full disk): the exception reached
prompt-toolkit's own handler, which printed a traceback and "Press ENTER to continue..." on
every line (or, at start-up, left the shell waiting for ENTER). Here the history is then kept
for the session only, and the shell says so once. Imported only by the interactive shell.
"""

from __future__ import annotations

from collections.abc import Iterable

from prompt_toolkit.history import FileHistory


class ShellHistory(FileHistory):
    """A FileHistory that falls back to memory when its file fails; :meth:`take_problem`
    hands the reason to the shell once, to print between prompts (not while prompt-toolkit
    draws the line)."""

    def __init__(self, filename: str):
        super().__init__(filename)
        self.failed = False
        self._problem: str | None = None

    def load_history_strings(self) -> Iterable[str]:
        try:
            return super().load_history_strings()
        except OSError as exc:
            self._give_up("read", exc)
            return []

    def store_string(self, string: str) -> None:
        if self.failed:
            return  # the line is in memory already (History.append_string)
        try:
            super().store_string(string)
        except OSError as exc:
            self._give_up("written", exc)

    def _give_up(self, verb: str, exc: OSError) -> None:
        self.failed = True
        self._problem = (f"the shell history {self.filename} cannot be {verb} "
                         f"({exc.strerror or exc}): this session's lines are kept until it ends")

    def take_problem(self) -> str | None:
        """Why the file failed, the first time it is asked after the failure; else None."""
        problem, self._problem = self._problem, None
        return problem
