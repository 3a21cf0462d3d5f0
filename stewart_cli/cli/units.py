"""Numbers on the command line: finite, within a range that makes physical sense, unit labelled.

Every numeric option and argument is declared through :func:`number_option` or
:func:`number_argument`, so ``nan``, ``inf`` and ``1e308`` are refused the same way everywhere:
a usage error (exit 2) naming the option, its unit and its range, before anything is opened or
moved. The help shows the unit and the range instead of a Python type.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import typer

SEED_MAX = 2**32 - 1  # numpy's seeds are unsigned 32-bit words


def in_range(low: float, high: float, unit: str = "") -> Callable[..., Any]:
    """A typer callback refusing non-finite values and values outside [low, high]."""
    of_unit = f" of {unit}" if unit else ""

    def check(ctx: typer.Context, param: typer.CallbackParam, value: Any) -> Any:
        values = value if isinstance(value, (list, tuple)) else [value]
        for index, item in enumerate(values):
            if item is None or _within(item, low, high):
                continue
            which = f"value {index + 1} " if len(values) > 1 else ""
            what = ("a whole number" if isinstance(item, int) else "a finite number") + of_unit
            raise typer.BadParameter(f"{which}must be {what} in {_span(low, high)} (got {item})")
        return value

    return check


_NOT_A = {"float_parsing": "a number", "int_parsing": "a whole number"}


def not_a_number(exc: Exception) -> str | None:
    """A word where a number belongs, said as the ranges are (``must be a number (got 'abc')``):
    typer converts numbers with pydantic, whose message ("Input should be a valid number,
    unable to parse string as a number") names neither the word nor what a number is. None
    for every other usage error."""
    from pydantic import ValidationError

    cause = exc.__cause__
    if not isinstance(cause, ValidationError):
        return None
    err = cause.errors()[0]
    if (what := _NOT_A.get(err["type"])) is None:
        return None
    index = next((p for p in reversed(err["loc"]) if isinstance(p, int)), None)
    which = f"value {index + 1} " if index is not None else ""
    return f"{which}must be {what} (got {err['input']!r})"


def _within(value: float, low: float, high: float) -> bool:
    if isinstance(value, float) and not math.isfinite(value):
        return False
    return low <= value <= high  # also an int too large for a float


def _span(low: float, high: float) -> str:
    def text(value: float) -> str:
        return str(value) if isinstance(value, int) else f"{value:g}"

    return f"{text(low)}..{text(high)}"


def _help(help_text: str, low: float, high: float, unit: str) -> str:
    return f"{help_text} [{_span(low, high)}{' ' + unit if unit else ''}]"


def number_option(*decls: str, help: str, low: float, high: float, unit: str = "",
                  metavar: str | None = None, **kwargs: Any) -> Any:
    """A ``typer.Option`` for a number in [low, high] of ``unit`` (default metavar: the unit)."""
    return typer.Option(*decls, help=_help(help, low, high, unit),
                        metavar=metavar or (unit.upper() if unit else "N"),
                        callback=in_range(low, high, unit), **kwargs)


def number_pair_option(*decls: str, help: str, low: float, high: float, unit: str,
                       metavar: str, **kwargs: Any) -> Any:
    """A ``typer.Option`` for two numbers (``tuple[float, float]``) in [low, high] of ``unit``.
    An option given one number takes the next word as its second (``--at 30 --duration 3``
    reads ``--duration`` as Y): a word that is no number says the option takes two."""

    def parse(text: str | float) -> float:
        try:
            return float(text)
        except ValueError:
            raise typer.BadParameter(f"takes two numbers {metavar} in {unit}; {text!r} is not a "
                                     "number") from None

    return number_option(*decls, help=help, low=low, high=high, unit=unit, metavar=metavar,
                         parser=parse, **kwargs)


def number_argument(help: str, low: float, high: float, unit: str, metavar: str,
                    **kwargs: Any) -> Any:
    """A ``typer.Argument`` for numbers in [low, high] of ``unit``."""
    return typer.Argument(help=_help(help, low, high, unit), metavar=metavar,
                          callback=in_range(low, high, unit), **kwargs)


def number_list(value: str, what: str, unit: str, low: float, high: float,
                example: str, option: str) -> list[float]:
    """A comma-separated list of finite numbers of ``unit`` in [low, high], as a usage error
    (naming the ``option`` it came from, ``what`` each item is, and an ``example``) if it is
    not one. The list is parsed in the command's body, where typer cannot tell which option
    failed, so the option is named here."""
    numbers = []
    for item in value.split(","):
        try:
            number = float(item)
        except ValueError:
            raise typer.BadParameter(f"expected {unit} values separated by commas, e.g. "
                                     f"{example} (got {item.strip()!r})",
                                     param_hint=option) from None
        if not _within(number, low, high):
            raise typer.BadParameter(f"each {what} must be a finite number of {unit} in "
                                     f"{_span(low, high)} (got {item.strip()})",
                                     param_hint=option)
        numbers.append(number)
    return numbers
