"""Exact discretisation of small linear systems, run over a chunk of steps as one product.

The servos and the plate are linear between events, so over a chunk of n fixed steps every
quantity the simulation reads (states after each step, accelerations, servo effort) is a fixed
linear map of the initial state, the inputs held for the whole chunk and the per-step inputs:
``outputs = M_n @ [x0; u_const; u_0; ...; u_{n-1}]``, one matrix product per chunk. A per-tick
cost in numpy is dominated by call overhead (about a microsecond per call on these tiny arrays),
so one product instead of a dozen small ones is what makes the twin run far faster than real
time. The stacked matrix of an n-step chunk is built by running the recursion on maps instead
of states (one product per step, about as much as stepping one chunk), so even a plate
linearisation that lives two chunks is run by products.

The matrix exponential is a scaled-and-squared Taylor series in plain matrix products: SciPy's
``expm`` goes through threaded LAPACK calls that cost milliseconds on a busy two-core machine,
a hundred times the arithmetic of these small matrices.
"""

from __future__ import annotations

import numpy as np

TAYLOR_ORDER = 12
MAX_CHUNK = 20  # physics steps per chunk: the twin's systems are stacked over this many


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (A, B) of dx/dt = a x + b u with u held over each step of ``dt``: the blocks
    (e^(a dt), integral of e^(a s) ds b) of exp([[a, b], [0, 0]] dt), relative error ~1e-12.

    A scaled-and-squared Taylor series on the two blocks alone: the powers of the augmented
    matrix are [[a^k, a^(k-1) b], [0, 0]], so each term and each squaring is one product of
    the state rows (ns x (ns + nu)) instead of the whole augmented square."""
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


class DiscreteSystem:
    """x[k+1] = A x[k] + B u[k], observed through y[k] = C_after x[k+1] + C_before x[k] + D u[k]
    at every step and through ``final`` = (F, G): f = F x[n] + G u_const once, at the end.

    The input is u = (varying, const): the first ``nu - n_const`` entries change every step,
    the last ``n_const`` are held over a whole chunk. ``run`` handles m systems side by side
    (trailing axis of every argument).
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, max_steps: int,
                 outputs: tuple[np.ndarray, np.ndarray, np.ndarray], n_const: int,
                 final: tuple[np.ndarray, np.ndarray] | None = None):
        self.a, self.b = a, b
        self.c_after, self.c_before, self.d = outputs
        self.states, self.n_var, self.n_const = len(a), b.shape[1] - n_const, n_const
        self.n_out = len(self.d)
        self.final = final or (np.zeros((0, len(a))), np.zeros((0, n_const)))
        self.max_steps = max_steps
        # X_k, x[k] as a map of the stacked columns (x0, u_const, u_0 .. u_(max_steps - 1)):
        # the recursion's prefix, extended as longer chunks are asked for.
        width = self.states + n_const + max_steps * self.n_var
        self._state_maps = [np.eye(self.states, width)]
        self._by_steps: dict[int, np.ndarray] = {}

    def run(self, initial: np.ndarray, const: np.ndarray, varying: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
        """Outputs of each of the n = len(varying) <= max_steps steps, (n, n_out[, m]), and
        the final outputs after the last step, (n_final[, m])."""
        n = len(varying)
        return self.apply(np.concatenate([initial, const,
                                          varying.reshape(n * self.n_var, *varying.shape[2:])]),
                          n)

    def apply(self, vector: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``run`` on the stacked columns (x0, u_const, u_0 .. u_{n-1}) as one vector (or one
        (columns, m) array): for callers that assemble it in one concatenation."""
        matrix = self._by_steps.get(n)
        if matrix is None:
            matrix = self._by_steps[n] = self._matrix(n)
        out = matrix.dot(vector)
        split = n * self.n_out
        return out[:split].reshape(n, self.n_out, *vector.shape[1:]), out[split:]

    def _matrix(self, n: int) -> np.ndarray:
        """The n-step map: n steps' outputs, then the final outputs, as rows on the stacked
        columns. Built from the state maps by the recursion itself, X_0 = [I | 0 | 0] and
        X_(k+1) = A X_k + [0 | B_c | B_v in u_k's columns]: one product per step, so the
        map costs about what stepping one chunk does (the Markov parameters and powers of A
        of a closed-form stacking cost several times more in numpy calls)."""
        ns, nv, nc = self.states, self.n_var, self.n_const
        b_var, b_const = self.b[:, :nv], self.b[:, nv:]
        maps = self._state_maps
        while len(maps) <= n:
            k = len(maps) - 1
            following = self.a.dot(maps[k])
            following[:, ns : ns + nc] += b_const
            following[:, ns + nc + k * nv : ns + nc + (k + 1) * nv] = b_var  # A X_k has zeros
            maps.append(following)
        width = ns + nc + n * nv
        states = np.array(maps[: n + 1])[:, :, :width]
        steps = np.matmul(self.c_after, states[1:])
        steps += np.matmul(self.c_before, states[:-1])
        steps[:, :, ns : ns + nc] += self.d[:, nv:]
        k = np.arange(n)[:, None]
        steps[k, :, ns + nc + k * nv + np.arange(nv)] += self.d[:, :nv].T  # D_v on u_k
        f_state, f_const = self.final
        final = f_state.dot(states[n])
        final[:, ns : ns + nc] += f_const
        return np.concatenate([steps.reshape(n * self.n_out, width), final])

