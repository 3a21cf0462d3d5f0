"""Exact discretisation of the twin's small linear systems (the servo loops, the linearised plate).

Between events the servos and the plate are linear, so each 1 ms physics step is the exact
zero-order-hold map of its continuous system; the compiled chunk loops (``servo._run_chunk``,
``plant._run_plate``) step those maps over a chunk of up to MAX_CHUNK steps (REST_CHUNK at rest).

The matrix exponential is a scaled-and-squared Taylor series in plain matrix products: SciPy's
``expm`` goes through threaded LAPACK calls that cost milliseconds on a busy two-core machine,
a hundred times the arithmetic of these small matrices.
"""

from __future__ import annotations

import numpy as np

TAYLOR_ORDER = 12
MAX_CHUNK = 20  # physics steps per chunk at most (a chunk ends at every control tick)
# Steps per chunk once the servos have finished their profiles and stand still and the plate
# has stopped ringing (a raster hold's last second or two): the hysteresis, the servos' load
# torque and the trust-region test are updated once per chunk, and at rest they do not move.
# 100 ms left a raster hold's rest pose as close to a 5 ms-chunk twin as 20 ms chunks do
# (docs/NOTES.md, "Longer chunks at rest"); 200 ms did not.
REST_CHUNK = 100


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt: float, scale: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (A, B) of dx/dt = a x + b u with u held over each step of ``dt``: the blocks
    (e^(a dt), integral of e^(a s) ds b) of exp([[a, b], [0, 0]] dt), relative error ~1e-12.

    A scaled-and-squared Taylor series on the two blocks alone: the powers of the augmented
    matrix are [[a^k, a^(k-1) b], [0, 0]], so each term and each squaring is one product of
    the state rows (ns x (ns + nu)) instead of the whole augmented square.

    ``scale`` (powers of two, one per state) runs the series in the coordinates x / scale:
    a second-order system's rates scaled by about its highest frequency bring the norm that
    sets the squarings from ~50 to ~0.4 (the plate: 8 squarings to 1), and scaling by powers
    of two is exact, so the result is the same up to rounding."""
    if scale is not None:
        a_scaled, b_scaled = a * (scale / scale[:, None]), b / scale[:, None]
        phi, gamma = zero_order_hold(a_scaled, b_scaled, dt)
        return phi * (scale[:, None] / scale), gamma * scale[:, None]
    ns = len(a)
    rows = np.hstack([a, b]) * dt  # the augmented matrix's non-zero rows
    norm = float(np.abs(rows).sum(axis=1).max())
    squarings = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    rows /= 2.0**squarings
    term = np.eye(ns)  # a^(k-1) / (k-1)!, scaled
    result = np.hstack([np.eye(ns), np.zeros_like(b)])  # [e^a | integral] so far
    for k in range(1, TAYLOR_ORDER + 1):
        step = term.dot(rows) / k  # [a^k / k! | a^(k-1) b / k!]
        result += step
        term = step[:, :ns]
    for _ in range(squarings):  # [[P, G], [0, I]]^2 = [[P^2, P G + G], [0, I]]
        squared = result[:, :ns].dot(result)
        squared[:, ns:] += result[:, ns:]
        result = squared
    return result[:, :ns], result[:, ns:]


def rate_scale(acceleration_by_position: np.ndarray) -> np.ndarray:
    """``scale`` for zero_order_hold of a second-order system (positions, then rates): the
    rates scaled by the power of two nearest the square root of the stiffness term's norm
    (about the highest natural frequency, rad/s)."""
    n = len(acceleration_by_position)
    stiffest = float(np.abs(acceleration_by_position).sum(axis=1).max())
    rates = 2.0 ** round(0.5 * np.log2(stiffest)) if stiffest > 0.0 else 1.0
    return np.concatenate([np.ones(n), np.full(n, rates)])
