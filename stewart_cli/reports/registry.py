"""The registry: kind of run -> what it reports (headline, metrics, report section).

A kind's module exposes ``REPORT``, a :class:`KindReport`; :data:`MODULES` lists those modules
and they are imported the first time a kind is looked up, so `stewart --help` imports none of
them. A kind without a module still lists, replays and exports: it just has no headline and
no report section (the report says so).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stewart_cli.recording import Recording

MODULES = (
    "stewart_cli.reports.moves",
    "stewart_cli.reports.sweeps",
    "stewart_cli.reports.loads",
    "stewart_cli.reports.replays",
    "stewart_cli.reports.workspace",
    "stewart_cli.reports.collects",
    "stewart_cli.reports.rigid_calibration",
    "stewart_cli.reports.learned_ik",
    "stewart_cli.reports.traces",
    "stewart_cli.reports.disturbs",
    "stewart_cli.reports.balances",
)

Headline = dict[str, Any]  # a kind's figures of merit, named with units (JSON-able)


@dataclass(frozen=True)
class Section:
    """One part of report.md: markdown (tables, links to figures relative to the report
    folder) and the figure files it wrote there."""

    title: str
    markdown: str
    figures: tuple[Path, ...] = ()


@dataclass(frozen=True)
class KindReport:
    kinds: tuple[str, ...]  # the recordings' meta/run "kind" values this module reports
    title: str  # the report section's title
    # From meta/run and meta/result alone (what a listing reads): figures, or None if the run
    # has none (it failed before any, or was cut short).
    headline: Callable[[Mapping[str, Any], Mapping[str, Any] | None], Headline | None]
    describe: Callable[[Headline], str]  # the headline in a few words, units included
    # The replay summary's metrics: may read the entities listed in ``entities``.
    metrics: Callable[[Recording], dict[str, Any]]
    # Tables and figures from every recording of these kinds, written into the folder given.
    section: Callable[[Sequence[Recording], Path], Section]
    entities: tuple[str, ...] = field(default=())  # read for metrics and section besides meta
    # The metrics as a table for people (`stewart replay`): (title, columns, rows); None: none.
    table: Callable[[dict[str, Any]], tuple[str, list[str], list[list[Any]]] | None] | None = None


@cache
def _reports() -> dict[str, KindReport]:
    reports: dict[str, KindReport] = {}
    for name in MODULES:
        report: KindReport = importlib.import_module(name).REPORT
        for kind in report.kinds:
            if kind in reports:
                raise RuntimeError(f"kind {kind!r} is reported by two modules")
            reports[kind] = report
    return reports


def report_for(kind: str | None) -> KindReport | None:
    """The kind's report, or None for a kind no module reports."""
    return _reports().get(kind) if kind else None


def reported_kinds() -> tuple[str, ...]:
    return tuple(_reports())


def headline_of(meta: Mapping[str, Any], result: Mapping[str, Any] | None
                ) -> tuple[Headline | None, str]:
    """The run's headline and its text ('' when its kind has none)."""
    report = report_for(meta.get("kind"))
    if report is None:
        return None, ""
    figures = report.headline(meta, result)
    return figures, report.describe(figures) if figures is not None else ""
