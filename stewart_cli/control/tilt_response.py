"""How far the plate really tilts for a commanded tilt, learned from the camera while a loop runs.

The soft plate tilts by only about half of what the rigid IK commands (the struts bend as well as
stretch), and by how much depends on the rigid model's calibration, the payload and the struts'
wear: `stewart calibrate rigid`'s map on the twin tilts it 1.25 times as far as the paper's
defaults. A puck loop tuned at one of those gains loses its accuracy at 0.8 or 1.25 times it
and the puck at 1.5 times (docs/NOTES.md). The camera measures the plate's roll and pitch from
its tags in every frame, so the cascade asks for the tilt the plate should have and this module
turns it into the command that gives it: per axis, ``measured = gain * commanded + offset``,
fitted over the last ``window_s`` of the run and pulled toward the configured prior gain while
the commands have varied too little to tell (a level plate says nothing about a gain).

The command paired with a measurement is the one in effect ``lag_s`` before the frame's capture
(the servos' dead time, the struts' rise and the camera's 4-frame average: the twin's step
response is half way at 65 ms), so the plate's lag does not look like a smaller gain; both are
low-passed (``FILTER_S``) before the fit, so its ringing does not either. A gain read low would
raise the loop gain, swing the tilt more and read lower still.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

FILTER_S = 0.1  # s: first-order low-pass on the paired command and measurement
HISTORY_S = 0.5  # s: commands kept for pairing beyond the lag (the camera's latency is < 0.1 s)
PRIOR_TILT = math.radians(0.5)  # rad: the prior weighs as much as this much spread of commands
GAIN_RANGE = (0.5, 2.0)  # the fitted gain stays within these factors of the prior


@dataclass(frozen=True, slots=True)
class AxisResponse:
    """One axis's fit: ``measured = gain * commanded + offset`` (rad)."""

    gain: float
    offset: float  # rad

    def command_for(self, desired: float) -> float:
        return (desired - self.offset) / self.gain


class _AxisFit:
    """Exponentially weighted least squares of the filtered measurement on the filtered command,
    with a ridge toward the prior gain."""

    def __init__(self, prior_gain: float, window_s: float, rate_hz: float):
        self.prior_gain = prior_gain
        self.window_s = window_s
        self.ridge = PRIOR_TILT ** 2 * window_s * rate_hz
        self.gain_range = (GAIN_RANGE[0] * prior_gain, GAIN_RANGE[1] * prior_gain)
        self.sums = [0.0] * 5  # weight, command, measured, command^2, command * measured
        self.run_sums = [0.0] * 5  # the same, never forgotten
        self.filtered: tuple[float, float] | None = None
        self.response = AxisResponse(prior_gain, 0.0)

    def update(self, dt: float, command: float, measured: float) -> None:
        if self.filtered is None:
            self.filtered = (command, measured)
        else:
            a = dt / (FILTER_S + dt)
            fc, fm = self.filtered
            self.filtered = (fc + a * (command - fc), fm + a * (measured - fm))
        c, m = self.filtered
        keep = math.exp(-dt / self.window_s)
        w, sc, sm, scc, scm = self.sums
        self.sums = [w * keep + 1.0, sc * keep + c, sm * keep + m, scc * keep + c * c,
                     scm * keep + c * m]
        w, sc, sm, scc, scm = self.run_sums
        self.run_sums = [w + 1.0, sc + c, sm + m, scc + c * c, scm + c * m]
        self.response = self._solve(self.sums)

    @property
    def run_response(self) -> AxisResponse:
        """The fit over the whole run, nothing forgotten: what the plate did on average (the
        windowed fit returns to the prior wherever the plate rests level, as at a run's end)."""
        return self._solve(self.run_sums)

    def _solve(self, sums: list[float]) -> AxisResponse:
        w, sc, sm, scc, scm = sums
        a11, a12, a22 = scc + self.ridge, sc, w
        b1, b2 = scm + self.ridge * self.prior_gain, sm
        det = a11 * a22 - a12 * a12
        gain = (b1 * a22 - a12 * b2) / det
        gain = min(max(gain, self.gain_range[0]), self.gain_range[1])
        return AxisResponse(gain, (b2 - a12 * gain) / a22)


class TiltResponse:
    """The plate's roll and pitch response, fitted from ``(stamp, measured)`` frames against the
    commands recorded with :meth:`commanded`."""

    def __init__(self, prior_gain: float, window_s: float, lag_s: float,
                 rate_hz: float = 45.0):
        self.lag_s = lag_s
        self._history_s = lag_s + HISTORY_S
        self._axes = (_AxisFit(prior_gain, window_s, rate_hz),
                      _AxisFit(prior_gain, window_s, rate_hz))
        self._commands: deque[tuple[float, float, float]] = deque()
        self._last_stamp: float | None = None

    @property
    def roll(self) -> AxisResponse:
        return self._axes[0].response

    @property
    def pitch(self) -> AxisResponse:
        return self._axes[1].response

    def commanded(self, t: float, roll: float, pitch: float) -> None:
        """The tilt commanded from ``t`` on (rad)."""
        self._commands.append((t, roll, pitch))
        while len(self._commands) > 1 and self._commands[1][0] <= t - self._history_s:
            self._commands.popleft()

    def measured(self, stamp: float, roll: float, pitch: float) -> None:
        """A frame captured at ``stamp`` saw the plate at (roll, pitch) rad."""
        command = self._command_at(stamp - self.lag_s)
        if command is None or (self._last_stamp is not None and stamp <= self._last_stamp):
            return
        dt = 0.0 if self._last_stamp is None else stamp - self._last_stamp
        self._last_stamp = stamp
        self._axes[0].update(dt, command[0], roll)
        self._axes[1].update(dt, command[1], pitch)

    @property
    def fitted(self) -> bool:
        """Whether any frame was paired with a command (a run interrupted before its first
        frame has no fit: the sums are empty and cannot be solved)."""
        return self._last_stamp is not None

    def terms(self) -> dict[str, float]:
        """The fit as it stands (the last ``window_s``): recorded with the controller's terms."""
        return _described(self.roll, self.pitch)

    def summary(self) -> dict[str, float]:
        """The whole run's fit, as an operator reads it (and sets ``plate_tilt_gain`` from)."""
        roll, pitch = (axis.run_response for axis in self._axes)
        return {"prior_gain": self._axes[0].prior_gain, **_described(roll, pitch)}

    def command_for(self, roll: float, pitch: float) -> tuple[float, float]:
        """The command (rad) that tilts the plate to (roll, pitch)."""
        return self.roll.command_for(roll), self.pitch.command_for(pitch)

    def _command_at(self, stamp: float) -> tuple[float, float] | None:
        chosen = None
        for t, roll, pitch in self._commands:
            if t > stamp:
                break
            chosen = (roll, pitch)
        return chosen


def _described(roll: AxisResponse, pitch: AxisResponse) -> dict[str, float]:
    return {"roll_gain": roll.gain, "pitch_gain": pitch.gain,
            "roll_offset_deg": math.degrees(roll.offset),
            "pitch_offset_deg": math.degrees(pitch.offset)}
