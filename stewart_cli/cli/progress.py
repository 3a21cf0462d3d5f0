"""The progress bar long commands show: rich, on stderr, with the time left; nothing with
``--json`` or when stderr is not a terminal (scripts and tests read clean output)."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

Update = Callable[..., None]  # update(completed=..., total=..., description=...)


@contextlib.contextmanager
def progress_bar(description: str, total: float, as_json: bool, unit: str
                 ) -> Iterator[Update]:
    """Yields ``update(**fields)`` for the one task (rich's ``Progress.update`` fields).
    ``unit`` labels the count (``platform s``, ``poses``, ``epochs``): 1234/1890 alone does
    not say whether it is seconds of the sweep or frequencies."""
    if as_json or not sys.stderr.isatty():
        yield lambda **_: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    # the description names what runs (a trajectory's segment): data, not markup
    columns = (TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
               TextColumn(unit), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=True) as progress:
        task = progress.add_task(description, total=total)
        yield lambda **fields: progress.update(task, **fields)
