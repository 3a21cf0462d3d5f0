"""What a sweep asks of its servos, and what that says about its -3 dB crossing.

A sine of amplitude A at f asks a joint for up to 2 pi f A: above the servos' calibrated speed
the response is their speed limit, not the plate's dynamics (at the paper's 10 % of the roll
range, its 16 Hz asks for about 1500 deg/s; an XM430-W350 turns about 276). The sweep's check
computes the demand before anything moves, its recording keeps it in the result, and every
reader of the sweep (`stewart sweep`, `stewart bode`, the report) says the same thing from it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

PAPER_ROLL_BANDWIDTH_HZ = 16.0  # the paper's open-loop roll bandwidth at its sweep protocol


@dataclass(frozen=True)
class JointSpeedDemand:
    """Per block the peak joint speed its command asks (rad/s), and the calibrated limit."""

    frequencies_hz: tuple[float, ...]
    peak_joint_speed: tuple[float, ...]  # rad/s per block
    max_speed: float  # rad/s, the calibrated joint speed limit

    @property
    def limited_hz(self) -> tuple[float, ...]:
        """The frequencies asking a joint for more than the limit: the text's warning and the
        figure's hollow markers both come from this one list."""
        return tuple(f for f, s in zip(self.frequencies_hz, self.peak_joint_speed, strict=True)
                     if s > self.max_speed)

    @property
    def limited_from_hz(self) -> float | None:
        """The lowest speed-limited frequency (None: none is), where the warning starts."""
        over = self.limited_hz
        return over[0] if over else None

    def bandwidth_note(self, bandwidth_hz: float | None) -> str | None:
        """What to say beside a -3 dB crossing that falls where the servos' speed answers
        (the paper's 10 % amplitude: about 5 Hz on the twin): it is the servos' bandwidth at
        this amplitude, not the plate's, and the paper's 16 Hz would ask more than they turn.
        The speed a sine asks grows with its frequency, so it is scaled from the first block."""
        limited = self.limited_from_hz
        if bandwidth_hz is None or limited is None or bandwidth_hz < limited:
            return None
        per_hz = self.peak_joint_speed[0] / self.frequencies_hz[0]
        return (f"the -3 dB crossing at {bandwidth_hz:.3g} Hz is past {limited:.3g} Hz, where "
                "the servos' speed limit answers: it is their bandwidth at this amplitude, not "
                f"the plate's; the paper's {PAPER_ROLL_BANDWIDTH_HZ:g} Hz would ask a joint "
                f"for about {math.degrees(per_hz * PAPER_ROLL_BANDWIDTH_HZ):.0f} deg/s (the "
                f"calibrated limit: {math.degrees(self.max_speed):.0f}); a smaller "
                "--amplitude-pct measures the plate")

    def summary(self) -> dict[str, Any]:
        return {"peak_joint_speed_deg_s": [math.degrees(s) for s in self.peak_joint_speed],
                "max_joint_speed_deg_s": math.degrees(self.max_speed),
                "speed_limited_hz": list(self.limited_hz),
                "speed_limited_from_hz": self.limited_from_hz}

    @classmethod
    def from_summary(cls, summary: Mapping[str, Any]) -> JointSpeedDemand | None:
        """The demand a sweep's recorded result holds (:meth:`summary` beside the plan's
        frequencies); None for a result without it (a recording cut before its result)."""
        speeds, limit = summary.get("peak_joint_speed_deg_s"), summary.get("max_joint_speed_deg_s")
        frequencies = summary.get("frequencies_hz") or []
        if not speeds or limit is None or len(frequencies) != len(speeds):
            return None
        return cls(tuple(float(f) for f in frequencies),
                   tuple(math.radians(s) for s in speeds), math.radians(limit))
