"""What the benchmarks share: a call's wall time, and the figures printed against their
targets (a target is ("<=" or ">=", bound)). Imported by the benchmark scripts beside it."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping


def timed(call: Callable[[], object]) -> float:
    """Wall seconds of one call."""
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def print_targets(figures: Mapping[str, float], targets: Mapping[str, tuple[str, float]]
                  ) -> None:
    """One line per target: the figure, its bound, and whether it was met."""
    print(f"{'figure':24s}{'value':>14s}   target")
    for key, (op, bound) in targets.items():
        value = figures[key]
        met = value <= bound if op == "<=" else value >= bound
        print(f"{key:24s}{value:>14,.6g}   {op} {bound:g}  {'ok' if met else 'MISSED'}")
