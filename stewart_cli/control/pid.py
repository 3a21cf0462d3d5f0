"""One PID loop, updated at the measurement's own stamps.

The camera publishes the ball at 45 Hz while the control loop ticks at 100 Hz, and frames are
late or missing now and then: the loop is updated once per new measurement with the time since
the previous one (a variable ``dt``), never on a repeated sample, which would read as a zero
derivative followed by a spike.

- The derivative acts on the measurement, not the error, so a set point that jumps (the next
  waypoint) gives no derivative kick; it is low-passed by a first-order filter
  (``derivative_filter_s``) because the measurement's noise is what the derivative amplifies.
- Anti-windup by conditional integration: while the output is clamped at ``output_limit``, the
  integral only moves in the direction that brings it back inside, so a long saturation (a
  ball far from its set point) leaves no stored integral to overshoot with.
- Deadband: errors within ``+-deadband`` count as zero and larger ones are measured from the
  band's edge, so the output stays continuous (a puck resting 0.5 mm off its waypoint does not
  make the loop hunt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from stewart_cli.control.gains import PidGains


@dataclass(frozen=True, slots=True)
class PidTerms:
    """One update's output and its parts (``output`` is their clamped sum)."""

    output: float
    p: float
    i: float
    d: float
    error: float  # after the deadband


ZERO_TERMS = PidTerms(0.0, 0.0, 0.0, 0.0, 0.0)


def apply_deadband(error: float, deadband: float) -> float:
    if deadband <= 0.0:
        return error
    if abs(error) <= deadband:
        return 0.0
    return error - math.copysign(deadband, error)


class Pid:
    """``update(setpoint, measurement, t)``: a new measurement taken at ``t`` (s)."""

    def __init__(self, gains: PidGains):
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        """Forget the integral and the derivative's history (a new trial, a lost ball)."""
        self.integral = 0.0  # in the output's unit (ki already applied)
        self._derivative = 0.0  # filtered d(measurement)/dt
        self._last_measurement: float | None = None
        self._last_t: float | None = None
        self.terms = ZERO_TERMS

    def update(self, setpoint: float, measurement: float, t: float) -> PidTerms:
        """The output for a measurement taken at ``t``; a measurement not newer than the last
        one changes nothing and returns the last terms."""
        g = self.gains
        if self._last_t is not None and t <= self._last_t:
            return self.terms
        error = apply_deadband(setpoint - measurement, g.deadband)
        dt = 0.0 if self._last_t is None else t - self._last_t
        if dt > 0.0 and self._last_measurement is not None:
            raw = (measurement - self._last_measurement) / dt
            alpha = dt / (g.derivative_filter_s + dt)
            self._derivative += alpha * (raw - self._derivative)
        self._last_t, self._last_measurement = t, measurement
        p = g.kp * error
        d = -g.kd * self._derivative
        unclamped = p + self.integral + d
        limit = g.output_limit
        if dt > 0.0 and g.ki != 0.0:
            step = g.ki * error * dt
            saturated_high = unclamped >= limit and step > 0.0
            saturated_low = unclamped <= -limit and step < 0.0
            if not (saturated_high or saturated_low):
                self.integral = min(max(self.integral + step, -limit), limit)
        output = min(max(p + self.integral + d, -limit), limit)
        self.terms = PidTerms(output, p, self.integral, d, error)
        return self.terms
