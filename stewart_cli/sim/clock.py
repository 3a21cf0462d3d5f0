"""Simulated time: sleeping advances the physics instead of waiting.

A 7-minute letter trace on the twin takes seconds this way, and it is bit-for-bit repeatable for
a given seed. With ``realtime`` the clock also waits for the wall clock, so a live viewer or the
emulated servo bus sees the twin move at the speed the real platform would.

Real time is kept from an anchor (a wall time and the simulated time it corresponds to), not
from the clock's creation: when nothing asked for simulated time for a while (the operator at
the shell's prompt) the wall clock runs ahead, and catching up would simulate that idle time in
one burst. So when the clock finds itself more than :data:`MAX_LAG_S` behind, it re-anchors at
the present instead: idle wall time is never simulated, and a loaded machine that cannot keep
up runs the twin slower than real time rather than in bursts.

An advance cut short (Ctrl-C or SIGTERM inside a 600 s raster hold, a few hundred chunks in)
leaves the clock where the physics got to (``reached``), not at the time it was asked for: the
run's recorded end, the next command's start and the samples' delivery all go by this clock.
"""

from __future__ import annotations

import time
from collections.abc import Callable

MAX_LAG_S = 0.1  # behind the wall clock by more than this: re-anchor instead of catching up


class SimClock:
    def __init__(self, advance: Callable[[float], None], realtime: bool = False,
                 wall: Callable[[], float] = time.perf_counter,
                 wait: Callable[[float], None] = time.sleep,
                 reached: Callable[[float], float] = lambda t: t):
        """``reached(t)``: the simulated time the physics got to on its way to ``t`` (``t``
        once it got there)."""
        self._advance = advance
        self._reached = reached
        self._t = 0.0
        self.realtime = realtime
        self._wall = wall
        self._wait = wait
        self._anchor = (wall(), 0.0)  # (wall time, simulated time) that correspond

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t <= self._t:
            return
        if self.realtime:
            wall_anchor, sim_anchor = self._anchor
            now = self._wall()
            delay = (t - sim_anchor) - (now - wall_anchor)
            if delay > 0:
                self._wait(delay)
            elif delay < -MAX_LAG_S:
                self._anchor = (now, t)
        try:
            self._advance(t)
        finally:
            # A fault raised after the physics reached t leaves the clock at t; an interruption
            # before, where the physics got to.
            self._t = max(self._t, self._reached(t))
