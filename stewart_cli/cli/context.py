"""What every command shares: the Session (opened lazily) and how results are printed.

With ``--json`` a command prints exactly one compact JSON object on one line of stdout, so a
script (or a REPL script) reads JSON Lines; otherwise it prints rich tables for people. The
object always has a ``"status"`` (``"ok"`` unless the command documents its own), is strict JSON
(a non-finite number is ``null``) and its floats have 6 significant digits
(:mod:`stewart_cli.jsonable`). Only typer and the standard library are imported at module level:
``stewart --help`` stays fast.
"""

from __future__ import annotations

from collections.abc import Callable
from contextvars import ContextVar
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from typer._click.exceptions import UsageError
from typer.core import TyperCommand

from stewart_cli.jsonable import CLI_SIGNIFICANT_DIGITS, dumps
from stewart_cli.wording import drop_global, pass_global

if TYPE_CHECKING:
    from rich.console import Console

    from stewart_cli.session import Session, SessionOptions

JsonFlag = Annotated[bool, typer.Option("--json", help="Print one JSON object on one line.")]


@dataclass(frozen=True)
class Invocation:
    """The command line being run (for recordings): ``stewart ARGV``, or a shell line."""

    argv: tuple[str, ...] = ()
    in_shell: bool = False


INVOCATION: ContextVar[Invocation] = ContextVar("stewart_invocation")  # set by main.run


# Global options that set up the twin, and why the hardware has no use for them: given with
# --backend hardware they are refused rather than silently ignored.
TWIN_ONLY = {
    "--wear-hours": "real struts wear as they are used",
    "--realtime": "the real platform always runs at wall-clock speed",
    "--sim-camera": "the real platform's camera is --camera SOURCE",
}


class GlobalOptionError(UsageError):
    """A usage error whose fix is in the global options, not the command's: ``--camera`` on
    the twin, a twin-only flag on the hardware, a hardware session without a camera. Its
    message ends with what to change (:func:`pass_global`, :func:`drop_global`: in the shell,
    the shell to start), so the dispatcher adds no "(try 'COMMAND --help')": that help lists
    the command's options, none of which is the fix."""


@dataclass
class CliState:
    """The root context object: options from the global flags and the lazily opened Session."""

    options: SessionOptions
    runs_dir: Path = Path("runs")
    record: bool = True
    camera_from_env: bool = False  # --camera came from STEWART_CAMERA, not the command line
    in_script: bool = False  # `stewart shell` runs lines from stdin: no Ctrl-C ends a line
    # the global options `stewart shell` was started with, as typed (advice that names one
    # says which shell to start instead: wording.SHELL_STARTED_WITH)
    shell_started_with: tuple[tuple[str, ...], ...] = ()
    twin_flags: tuple[str, ...] = ()  # the TWIN_ONLY options given, refused on hardware
    _session: Session | None = field(default=None, repr=False)

    @property
    def session(self) -> Session:
        if self._session is None:
            from stewart_cli.session import Session

            session = Session(self.options)
            if self.options.camera is not None and session.backend_name == "sim":
                given, drop = (("STEWART_CAMERA", "unset STEWART_CAMERA") if self.camera_from_env
                               else ("--camera", drop_global("--camera")))
                raise GlobalOptionError(
                    f"Invalid value for {given}: is for the hardware backend; the twin's camera "
                    f"is --sim-camera fast|render: {drop}, or "
                    f"{pass_global('--backend', 'hardware')}")
            if self.twin_flags and session.backend_name == "hardware":
                flag = self.twin_flags[0]
                raise GlobalOptionError(f"Invalid value for {flag}: is the twin's: "
                                        f"{TWIN_ONLY[flag]}; {drop_global(flag)}, or "
                                        f"{pass_global('--backend', 'sim')}")
            self._session = session
        return self._session

    @property
    def opened_session(self) -> Session | None:
        """The Session if a command has opened it (its port and backend resolved), else None:
        asking must not open one."""
        return self._session

    def require_camera(self, what: str) -> None:
        """Refuse ``what``, a command that measures the plate or steers the ball by the camera,
        on a hardware session without one, before anything moves: it would drive the robot
        through the whole run and measure nothing (a sweep then failed on its empty
        response, a closed loop reported the plate never seen, a trace levelled the plate and
        stopped on a ball never seen)."""
        if self.session.has_camera:
            return
        raise GlobalOptionError(f"{what} needs the camera (it measures the plate or steers "
                                f"the ball by it), and this hardware session has none: "
                                f"{pass_global('--camera', 'SOURCE')} (a camera index, device "
                                "or recorded footage); nothing moved")

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None


class UnitsCommand(TyperCommand):
    """A command whose help shows each argument's metavar (its unit or choices, e.g. ``J1..J6``,
    ``on|off``) where typer would print a Python type such as ``<list[float]>``. Options need
    no help from here: typer shows an option's metavar when it has one."""

    def format_options(self, ctx: typer.Context, formatter: Any) -> None:
        arguments = [(param.metavar, record[1]) for param in self.get_params(ctx)
                     if param.param_type_name == "argument" and param.metavar
                     and (record := param.get_help_record(ctx))]
        if arguments:
            with formatter.section("Arguments"):
                formatter.write_dl(arguments)
        options = [record for param in self.get_params(ctx)
                   if param.param_type_name == "option" and (record := param.get_help_record(ctx))]
        if options:
            with formatter.section("Options"):
                formatter.write_dl(options)


class NumbersCommand(UnitsCommand):
    """A command whose arguments are numbers that may be negative (`stewart fk -10 20 ...`,
    `gains set ball.inner.kp -0.1`): click reads ``-10`` as an option, so unknown options are let
    through to the arguments, and a mistyped option that is not a number is refused here as
    click refuses one elsewhere (``No such option: --sav (Possible options: --save)``), not
    reported as an extra argument or a number that does not parse."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["context_settings"] = {**(kwargs.get("context_settings") or {}),
                                      "ignore_unknown_options": True}
        super().__init__(*args, **kwargs)

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:
        from difflib import get_close_matches

        from typer._click.exceptions import NoSuchOption

        known = [name for param in self.get_params(ctx) if param.param_type_name == "option"
                 for name in (*param.opts, *param.secondary_opts)]
        for arg in args:
            if arg == "--":
                break
            name = arg.split("=", 1)[0]
            if arg.startswith("-") and name not in known and not _is_number(arg):
                long = [option for option in known if option.startswith("--")]
                raise NoSuchOption(name, possibilities=get_close_matches(name, long), ctx=ctx)
        return super().parse_args(ctx, args)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def state(ctx: typer.Context) -> CliState:
    return ctx.find_root().obj


def given(ctx: typer.Context, name: str) -> bool:
    """Whether parameter ``name`` of ``ctx``'s command was given (on the command line, or from
    the environment), not left at its default: an option that only means something beside
    another is refused when given alone, and messages name only what was typed."""
    from typer._click.core import ParameterSource

    return ctx.get_parameter_source(name) not in (None, ParameterSource.DEFAULT)


EXIT_PIPE = 141  # 128 + SIGPIPE: what a shell reports for a command whose reader went away


class OutputClosed(SystemExit):
    """Stdout's reader went away (`| head -1`) while a table or text was printed: the exit is
    the shell's 141 with nothing more said, not rich's ``SystemExit(1)``, which reads as a bug."""

    def __init__(self) -> None:
        super().__init__(EXIT_PIPE)


def console() -> Console:
    from rich.console import Console

    class _Console(Console):
        def on_broken_pipe(self) -> None:
            try:
                super().on_broken_pipe()  # quiet from now on, stdout onto /dev/null
            except SystemExit:
                raise OutputClosed() from None

    out = _Console(highlight=False, markup=False)  # data as written; styles as Text
    if not out.is_terminal:
        out.width = UNWRAPPED_WIDTH
    return out


# The width of output that is not a terminal (a pipe, a file, a script): its lines and tables
# as long as what they hold, never wrapped to a terminal's width (rich takes 80, or the width of
# the terminal the pipe starts in), so a path, run id or number is one token to grep or copy.
UNWRAPPED_WIDTH = 100_000


# Set when the running command has printed its JSON object: an error raised after that (an
# unreachable pose, a missing servo) adds its line on stderr but no second object on stdout.
json_printed: ContextVar[bool] = ContextVar("json_printed", default=False)
# Set when it has printed its result either way (a stopped sweep's or trace's result so far
# names its recordings itself).
result_printed: ContextVar[bool] = ContextVar("result_printed", default=False)
# The recordings the running command opened (motion_cmds.recorder_for): a run stopped before
# it printed anything (Ctrl-C, the e-stop, a fault) names its recording in its error line.
run_recorders: ContextVar[list[Any] | None] = ContextVar("run_recorders", default=None)
# What a command stopped before its result leaves behind beside its recording (a collection's
# dataset and the command that continues it): its error's JSON object carries them, for a
# script that cannot read them off stderr.
stop_details: ContextVar[dict[str, Any] | None] = ContextVar("stop_details", default=None)


def emit(as_json: bool, data: dict[str, Any], render: Callable[[Console], None]) -> None:
    """Print a command's result: one JSON line, or the human rendering."""
    result_printed.set(True)
    if as_json:
        typer.echo(json_line({"status": "ok", **data}))
        json_printed.set(True)
    else:
        render(console())


def one_line(message: str) -> str:
    """An error message as its one ``error:`` line says it (and a result's JSON beside it)."""
    return " ".join(message.split())


def json_line(data: dict[str, Any]) -> str:
    return dumps(data, CLI_SIGNIFICANT_DIGITS)


def table(title: str, columns: list[str], rows: list[list[Any]]) -> Any:
    """A rich table whose title and cells are data, printed as they are (the console reads
    no markup: a segment named ``C[/]`` stopped a command with MarkupError); a cell that is
    styled on purpose is a rich ``Text``. Nothing is cut with an ellipsis: a narrow terminal
    folds a long path or run id onto more lines, output that is not a terminal is as wide as
    it needs (:func:`console`). The title is a line of its own above the table, not rich's
    table title, which is folded to the table's width (``changes to /a/long/pa`` over
    ``th/control.toml`` above a two-column table)."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    t = Table()
    for name in columns:
        t.add_column(name, justify="right" if "(" in name else "left", overflow="fold")
    for row in rows:
        t.add_row(*(v if isinstance(v, Text) else fmt(v) for v in row))
    return Group(Text(title, style="table.title"), t) if title else t


def fmt(value: Any) -> str:
    """A table cell: floats to 3 decimals, never "-0.000" (a rounding residue, not a sign)."""
    if isinstance(value, float):
        text = f"{value:.3f}"
        return text[1:] if text.startswith("-") and not float(text) else text
    return "-" if value is None else str(value)
