"""Ctrl-C and SIGTERM: they stop the platform while it moves, never the finishing of a run.

Why: an interrupted run's recording must still be closed with its ``meta/result``, the result
so far printed, and a run that had already finished must keep its result, figure and printout.
A KeyboardInterrupt raised wherever Python happens to be when the signal lands can abandon any
of that: writing ``meta/result`` or rerun's flush of the file (the recording then reads as
truncated), drawing the figure or printing the table (a finished run then prints nothing but
``error: interrupted``), or a RecordingStream's ``__del__`` (a traceback on stderr). So, in the
main thread (the only one Python delivers signals to):

* **Moving** (the control runner's loop, :meth:`RunScope.moving`): the first SIGINT raises
  KeyboardInterrupt, the first SIGTERM :class:`Terminated`; the runner halts the platform. The
  handler leaves the moving state as it raises, so whatever follows is finishing.
* **Finishing**: from the moment a run ends (the controller's ``done``, or the interruption,
  e-stop or fault that stopped it) the halt, the recording's result and close, and in a
  command (:func:`command`, the CLI's scope of one command line) everything up to the end of
  the command (the printed result, the figure, the dataset) complete: a signal is noted, not
  raised. The command then exits 130 (unless it failed otherwise); the next run of the same
  command does not start (:meth:`RunScope.moving` raises the noted signal before anything
  moves); a question to the operator (:func:`operator_prompt`) raises it before asking, and
  Ctrl-C at the question is the answer.
  Outside a command (a library caller of the runner) finishing ends with the run, and a noted
  signal is raised then, unless the run is raising something already.

These handlers are installed only when a run begins, and never over someone else's SIGINT
handler (a REPL, a test runner) or a signal the process was started with ignored. Outside a
run, in a command line, SIGTERM and SIGHUP raise :class:`Terminated` wherever Python is, as
Ctrl-C raises KeyboardInterrupt: nothing moves there, and a command stopped that way (``timeout
60 stewart ik train ...``, a closed ssh session) still says "interrupted", prints its JSON line
and exits 130, its clean-up run, instead of dying mid-line; :func:`terminated` then tells the
shell to end too.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

log = logging.getLogger(__name__)

# SIGHUP: the operator's terminal or ssh session went away mid-run; without it the process
# died with the platform tilted where the last goal left it and the recording cut short
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """SIGTERM (or SIGHUP), handled like Ctrl-C: the platform halts and the recording says so;
    its message is the signal's name."""


class _State:
    """The process's one signal policy (module-level: signal handlers are per process)."""

    def __init__(self) -> None:
        self.previous: dict[int, Any] = {}  # the handlers replaced (empty: none installed)
        self.raising = False  # moving: the next signal raises
        self.pending: int | None = None  # the first signal noted while finishing
        self.commands = 0  # open command scopes
        self.runs = 0  # open run scopes
        self.moved = False  # a run of the present command has started moving
        self.terminated = False  # a SIGTERM or SIGHUP has been raised: the process must end
        self.stops: dict[int, Any] = {}  # the handlers the command-line policy replaced


_state = _State()


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _exception(signum: int) -> KeyboardInterrupt:
    if signum == signal.SIGINT:
        return KeyboardInterrupt()
    _state.terminated = True
    return Terminated(signal.Signals(signum).name)


def _stop(signum: int, frame: FrameType | None) -> None:
    """SIGTERM or SIGHUP outside a run: the command stops as for Ctrl-C (its clean-up runs, it
    says "interrupted" and exits 130, its JSON line printed) instead of dying mid-line."""
    raise _exception(signum)


def terminated() -> bool:
    """Whether the present command line was stopped by SIGTERM or SIGHUP, which end the
    process (a shell that outlived a line's Ctrl-C must not outlive those)."""
    return _state.terminated


def _handle(signum: int, frame: FrameType | None) -> None:
    if _state.raising:
        _state.raising = False  # what follows (halt, result, close) must not be cut short
        raise _exception(signum)
    if _state.pending is None:
        _state.pending = signum
    log.info("signal %d while a run is finishing: acted on once it has finished", signum)


def _install() -> None:
    """Route SIGINT and SIGTERM to :func:`_handle` (once), unless someone else has them."""
    if _state.previous:
        return
    for signum in SIGNALS:
        current = signal.getsignal(signum)
        if current is signal.SIG_IGN:
            continue  # a process started with the signal ignored keeps ignoring it
        if signum == signal.SIGINT and current is not signal.default_int_handler:
            continue  # someone else handles Ctrl-C (a REPL, a test runner): leave it
        _state.previous[signum] = current
        signal.signal(signum, _handle)


def _release(*, ignore_sigint: bool = False) -> None:
    """Back to the handlers found; with ``ignore_sigint``, SIGINT is ignored from now on
    instead (swapped directly from :func:`_handle`, so no Ctrl-C in between can raise)."""
    previous, _state.previous = _state.previous, {}
    _state.raising = False
    _state.pending = None
    if ignore_sigint and _in_main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum, handler in previous.items():
        if not (ignore_sigint and signum == signal.SIGINT):
            signal.signal(signum, handler)


def _raise_pending() -> None:
    """Raise a signal noted while finishing (it is acted on now: forgotten)."""
    if _state.pending is not None:
        signum, _state.pending = _state.pending, None
        raise _exception(signum)


@contextlib.contextmanager
def command(*, last: bool = False) -> Iterator[Callable[[], bool]]:
    """One command line (the CLI dispatcher's scope): finishing, once a run has ended, lasts to
    the end of the command. Yields a function telling whether a signal was noted (the
    command's exit code should then say it was interrupted). ``last``: the process exits after
    it, so SIGINT is ignored from the command's end on (a Ctrl-C then has nothing left to stop
    and would only interrupt the interpreter's teardown). A scope nested in another (a line of
    ``stewart shell``) owns the handlers installed during it: each line starts afresh."""
    if not _in_main_thread():
        yield lambda: False
        return
    owner = not _state.previous  # the handlers installed during this scope are its to release
    if owner:
        _state.moved = False
    outermost = _state.commands == 0
    if outermost:
        _state.terminated = False
        for signum in SIGNALS[1:]:  # SIGINT is already KeyboardInterrupt
            if signal.getsignal(signum) is signal.SIG_DFL:
                _state.stops[signum] = signal.signal(signum, _stop)
    _state.commands += 1
    try:
        yield lambda: _state.pending is not None
    finally:
        _state.commands -= 1
        if owner:
            _release(ignore_sigint=last)
        if outermost:
            stops, _state.stops = _state.stops, {}
            for signum, handler in stops.items():
                signal.signal(signum, handler)


def moved() -> bool:
    """Whether a run of the present command has started moving the platform (an interruption
    then halted it; before, there was nothing to halt)."""
    return _state.moved


class RunScope:
    """One run of the control loop, start to end (the runner's): installs the handlers; at
    its end, outside a command, restores them and raises a signal noted meanwhile."""

    def __enter__(self) -> RunScope:
        self.active = _in_main_thread()
        if self.active:
            _install()
            _state.runs += 1
        return self

    def moving(self) -> None:
        """The loop is about to start: the next signal raises, and one noted since an earlier
        run of the command finished raises now, before anything moves."""
        if self.active and _state.previous:
            _raise_pending()
            _state.raising = True
            _state.moved = True

    def finishing(self) -> None:
        """The run has ended (done, or stopped): signals are noted from here on."""
        if self.active:
            _state.raising = False

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: object) -> None:
        if not self.active:
            return
        _state.raising = False
        _state.runs -= 1
        if _state.commands or _state.runs:
            return  # the command's end (or an outer run) decides
        pending = _state.pending
        _release()
        if pending is not None and exc is None:
            raise _exception(pending)


@contextlib.contextmanager
def operator_prompt() -> Iterator[None]:
    """A question to the operator while a command is finishing a run (ready for the next
    payload? write these values?): Ctrl-C is an answer there, so it raises as usual; one
    pressed just before the question raises at once."""
    if not (_in_main_thread() and _state.previous) or _state.raising:
        yield
        return
    _raise_pending()
    _state.raising = True
    try:
        yield
    finally:
        _state.raising = False

