"""The ball's published position and velocity: the paper's 4-sample moving average.

One implementation for everything that reports the ball: the real pipeline
(:class:`~stewart_cli.perception.pipeline.Perception`) and the twin's fast camera model
(:class:`~stewart_cli.sim.fast_observation.FastObservation`), so a controller tuned on the twin
sees the same smoothing, lag and velocity estimate as on the hardware. No OpenCV here: the twin
must not pay cv2's import. Samples are Python floats: per frame this is a handful of additions,
cheaper than numpy's per-call overhead on arrays this small.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class BallFilter:
    """The moving average over the last ``window`` frames, and the velocity: the slope of the
    least-squares line through the same samples (the velocity at the window's mean time, the
    same instant the average stands for).

    A frame without the ball empties the window: the published value is never older than the
    last frame that saw the ball, and never mixes positions from before a gap.
    """

    def __init__(self, window: int = 4):
        if window < 1:
            raise ValueError(f"the moving-average window must hold at least one sample "
                             f"(got {window})")
        self._samples: deque[tuple[float, float, float]] = deque(maxlen=window)

    def add(self, stamp: float, position: np.ndarray | tuple[float, float] | None) -> None:
        """One frame: the ball's (x, y) in metres, or None when the frame did not see it."""
        if position is None:
            self._samples.clear()
        else:
            self._samples.append((float(stamp), float(position[0]), float(position[1])))

    def clear(self) -> None:
        """Forget every sample (a gap in the frames)."""
        self._samples.clear()

    def position(self) -> np.ndarray | None:
        """(2,) m, the mean of the window; None while it is empty."""
        n = len(self._samples)
        if n == 0:
            return None
        return np.array([sum(s[1] for s in self._samples) / n,
                         sum(s[2] for s in self._samples) / n])

    def velocity(self) -> np.ndarray | None:
        """(2,) m/s, the slope of the line through the window; needs two distinct stamps."""
        n = len(self._samples)
        if n < 2:
            return None
        t_mean = sum(s[0] for s in self._samples) / n
        x_mean = sum(s[1] for s in self._samples) / n
        y_mean = sum(s[2] for s in self._samples) / n
        tt = sx = sy = 0.0
        for t, x, y in self._samples:
            dt = t - t_mean
            tt += dt * dt
            sx += dt * (x - x_mean)
            sy += dt * (y - y_mean)
        if tt <= 0.0:
            return None
        return np.array([sx / tt, sy / tt])
