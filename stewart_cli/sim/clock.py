"""Simulated time: sleeping advances the physics instead of waiting.

A 7-minute letter trace on the twin takes seconds this way, and it is bit-for-bit repeatable for
a given seed. With ``realtime`` the clock also waits for the wall clock, so a live viewer or the
emulated servo bus sees the twin move at the speed the real platform would.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class SimClock:
    def __init__(self, advance: Callable[[float], None], realtime: bool = False):
        self._advance = advance
        self._t = 0.0
        self.realtime = realtime
        self._wall_start = time.perf_counter()

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t <= self._t:
            return
        if self.realtime:
            delay = t - (time.perf_counter() - self._wall_start)
            if delay > 0:
                time.sleep(delay)
        try:
            self._advance(t)
        finally:
            self._t = t  # a fault raised after the physics reached t leaves the clock there
