"""What the benchmarks share: a call's wall time, the machine's phase, and the end of every
run: the figures against their targets (a target is ("<=" or ">=", bound)), notes, and last the
figures as one JSON line for scripts. Imported by the benchmark scripts beside it."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping

# The loop the notes quote (`python3 -c "s=0<newline>for i in range(20000000): s+=i"`), run as
# that command runs it, on module globals (in a function, on locals, it takes a third less).
PHASE_LOOP = "s = 0\nfor i in range(20_000_000):\n    s += i\n"


def machine_loop_s() -> float:
    """Wall seconds of the notes' pure-Python loop of 2e7 additions: the shared machine's
    phase, which moves wall-time figures by up to 3x from minute to minute (1.16 to 3.8 s seen
    on 2026-12-25 on this 2-core machine). Printed beside such figures, so a reader can tell
    the code's speed from the machine's."""
    start = time.perf_counter()
    exec(PHASE_LOOP, {})  # a constant, timed as the quoted command runs
    return time.perf_counter() - start


def timed(call: Callable[[], object]) -> float:
    """Wall seconds of one call."""
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def print_results(figures: Mapping[str, object], targets: Mapping[str, tuple[str, float]],
                  notes: tuple[str, ...] = ()) -> None:
    """One line per target (the figure, its bound, whether it was met), the notes, then the
    figures as the last line, JSON."""
    print(f"{'figure':24s}{'value':>14s}   target")
    for key, (op, bound) in targets.items():
        value = figures[key]
        met = value <= bound if op == "<=" else value >= bound
        print(f"{key:24s}{value:>14,.6g}   {op} {bound:g}  {'ok' if met else 'MISSED'}")
    for note in notes:
        print(note)
    print(json.dumps(figures))
