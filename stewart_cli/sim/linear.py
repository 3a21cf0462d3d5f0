"""Exact discretisation of small linear systems, run over a chunk of steps.

The servos and the plate are linear between events, so a chunk of n fixed steps is
``states = free @ s0 + forced @ inputs``: two matrix products instead of n Python-level steps.
Building the stacked matrices costs about as much as 30 single steps, so a system steps one
step at a time for its first few chunks and stacks itself only once it has proved long-lived
(the servos' system lives forever, the plate's until its next re-linearisation).

The matrix exponential is a scaled-and-squared Taylor series in plain matrix products: SciPy's
``expm`` goes through threaded LAPACK calls that cost milliseconds on a busy two-core machine,
a hundred times the arithmetic of these small matrices.
"""

from __future__ import annotations

import numpy as np

TAYLOR_ORDER = 12
STACK_AFTER = 4  # chunks run step by step before the stacked matrices are built
MAX_CHUNK = 20  # physics steps per chunk: the twin's systems are stacked over this many


def expm(a: np.ndarray) -> np.ndarray:
    """exp(a) for a small dense matrix (relative error ~1e-12)."""
    norm = float(np.abs(a).sum(axis=1).max())
    squarings = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    scaled = a / 2.0**squarings
    result = np.eye(len(a))
    term = np.eye(len(a))
    for k in range(1, TAYLOR_ORDER + 1):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


class DiscreteSystem:
    """x[k+1] = A x[k] + B u[k]: zero-order-hold discretisation of dx/dt = a x + b u.

    ``run`` handles m systems side by side (states (ns, m), inputs (n, nu, m)).
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, dt: float, max_steps: int):
        ns, nu = b.shape
        augmented = np.zeros((ns + nu, ns + nu))
        augmented[:ns, :ns], augmented[:ns, ns:] = a, b
        disc = expm(augmented * dt)
        self.a, self.b = disc[:ns, :ns], disc[:ns, ns:]
        self.states, self.inputs, self.max_steps = ns, nu, max_steps
        self._runs = 0
        self._free: np.ndarray | None = None
        self._forced: np.ndarray | None = None

    def run(self, initial: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """States after each of the n = len(inputs) <= max_steps steps: (n, ns[, m])."""
        self._runs += 1
        if self._forced is None and self._runs > STACK_AFTER:
            self._stack()
        n = len(inputs)
        if self._forced is None:
            out = np.empty((n, *initial.shape))
            state = initial
            for k in range(n):
                state = self.a @ state + self.b @ inputs[k]
                out[k] = state
            return out
        flat = inputs.reshape(n * self.inputs, *inputs.shape[2:])
        ns, nu = self.states, self.inputs
        out = self._free[: n * ns] @ initial + self._forced[: n * ns, : n * nu] @ flat
        return out.reshape(n, ns, *inputs.shape[2:])

    def _stack(self) -> None:
        steps, ns, nu = self.max_steps, self.states, self.inputs
        powers = [np.eye(ns)]
        for _ in range(steps):
            powers.append(self.a @ powers[-1])
        blocks = np.zeros((steps, ns, steps, nu))
        rows = np.arange(steps)
        for lag, power in enumerate(powers[:-1]):  # block (k, k - lag) = A^lag B
            blocks[rows[lag:], :, rows[: steps - lag], :] = power @ self.b
        self._forced = blocks.reshape(steps * ns, steps * nu)
        self._free = np.concatenate(powers[1:], axis=0)
