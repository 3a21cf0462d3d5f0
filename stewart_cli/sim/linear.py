"""Exact discretisation of small linear systems, run over a chunk of steps as one product.

The servos and the plate are linear between events, so over a chunk of n fixed steps every
quantity the simulation reads (states after each step, accelerations, servo effort) is a fixed
linear map of the initial state, the inputs held for the whole chunk and the per-step inputs:
``outputs = M_n @ [x0; u_const; u_0; ...; u_{n-1}]``, one matrix product per chunk. A per-tick
cost in numpy is dominated by call overhead (about a microsecond per call on these tiny arrays),
so one product instead of a dozen small ones is what makes the twin run far faster than real
time. The pieces of the stacked matrices are built by running the recursion on maps instead of
states (one small product per step, about what stepping one chunk costs), so even a plate
linearisation that lives two chunks is run by products.

The matrix exponential is a scaled-and-squared Taylor series in plain matrix products: SciPy's
``expm`` goes through threaded LAPACK calls that cost milliseconds on a busy two-core machine,
a hundred times the arithmetic of these small matrices.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided

TAYLOR_ORDER = 12
MAX_CHUNK = 20  # physics steps per chunk: the twin's systems are stacked over this many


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


class DiscreteSystem:
    """x[k+1] = A x[k] + B u[k], observed through y[k] = C_after x[k+1] + C_before x[k] + D u[k]
    at every step and through ``final`` = (F, G): f = F x[n] + G u_const once, at the end.

    The input is u = (varying, const): the first ``nu - n_const`` entries change every step,
    the last ``n_const`` are held over a whole chunk.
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
        # Cut into every n-step map (see _build): the outputs' rows on (x0, u_const) per step,
        # the Markov parameters, and the final outputs' rows per step count.
        self._pieces: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._by_steps: dict[int, np.ndarray] = {}
        self._constant: dict[int, np.ndarray] = {}  # the n-step maps for a constant input

    def apply(self, vector: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Outputs of each of the n <= max_steps steps, (n, n_out[, m]), and the final outputs
        after the last step, (n_final[, m]), from the stacked columns (x0, u_const, u_0 ..
        u_{n-1}) as one vector (or one (columns, m) array: m systems side by side)."""
        matrix = self._by_steps.get(n)
        if matrix is None:
            matrix = self._by_steps[n] = self._matrix(n)
        return self._split(matrix.dot(vector), n, vector.shape[1:])

    def apply_constant(self, vector: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``apply`` with the varying input the same at every step: (x0, u_const, u) as one
        vector. Its map is the n-step map with the per-step blocks summed (a held goal: a
        product a seventh the size of the full map, which for the fused servo-plate system is
        what its chunk costs), built from the pieces without the full map."""
        matrix = self._constant.get(n)
        if matrix is None:
            matrix = self._constant[n] = self._constant_matrix(n)
        return self._split(matrix.dot(vector), n, vector.shape[1:])

    def _constant_matrix(self, n: int) -> np.ndarray:
        """The n-step map for a constant varying input: step k's block is G_0 + .. + G_k (a
        running sum of the Markov parameters), the final outputs' the sum of F A^m B_v over
        m < n."""
        if self._pieces is None:
            self._pieces = self._build()
        held, markov, seen = self._pieces
        head, no = self.states + self.n_const, self.n_out
        matrix = np.empty((n * no + len(self.final[0]), head + self.n_var))
        steps = matrix[: n * no].reshape(n, no, -1)
        steps[:, :, :head] = held[:n]
        np.cumsum(markov[:n], axis=0, out=steps[:, :, head:])
        final = matrix[n * no :]
        final[:, :head] = seen[n, :, :head]
        final[:, head:] = seen[:n, :, head:].sum(axis=0)
        return matrix

    def _split(self, out: np.ndarray, n: int, trailing: tuple[int, ...]
               ) -> tuple[np.ndarray, np.ndarray]:
        """A product's rows as (n, n_out[, m]) step outputs and the final outputs."""
        split = n * self.n_out
        return out[:split].reshape(n, self.n_out, *trailing), out[split:]

    def _build(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pieces of every n-step map, from the maps W_k = [A^k | S_k B_c | A^k B_v]
        (S_k = A^0 + .. + A^(k-1)) of k = 0 .. max_steps, by doubling: W_m = A W_(m-1) +
        [0 | B_c | 0], then W_(m+j) = A^m W_j + [0 | S_m B_c | 0] for all j < m in one product
        (a small product costs about 2 us whatever its size, so 5 rounds instead of 20 steps).
        Step k's outputs are (C_a W_(k+1) + C_b W_k) + [0 | D_c] on (x0, u_c) and the Markov
        parameter G_(k-j) on u_j: G_0 = C_a B_v + D_v, G_m = C_a A^m B_v + C_b A^(m-1) B_v;
        the final outputs after n steps are F W_n + [0 | G] on (x0, u_c) and F A^(n-1-j) B_v
        on u_j. Returned as (steps, output, column) arrays: the outputs' (x0, u_c) rows, the
        Markov parameters, and F W_k + [0 | G]."""
        ns, nv, nc, steps = self.states, self.n_var, self.n_const, self.max_steps
        width = ns + nc + nv
        maps = np.zeros((ns, steps + 1, width))  # maps[:, k] = W_k, side by side
        maps[:, 0, :ns] = np.eye(ns)
        maps[:, 0, ns + nc :] = self.b[:, :nv]
        b_const = self.b[:, nv:]
        done = 1
        while done <= steps:
            latest = maps[:, done]
            latest[:] = self.a.dot(maps[:, done - 1])
            latest[:, ns : ns + nc] += b_const
            count = min(done, steps + 1 - done)
            if count > 1:
                block = latest[:, :ns].dot(maps[:, 1:count].reshape(ns, (count - 1) * width))
                maps[:, done + 1 : done + count] = block.reshape(ns, count - 1, width)
                maps[:, done + 1 : done + count, ns : ns + nc] += latest[:, None, ns : ns + nc]
            done += count
        maps = np.ascontiguousarray(maps.transpose(1, 0, 2))  # matmul runs BLAS on these
        after = np.matmul(self.c_after, maps)
        rows = after[1:]
        if self.c_before.any():  # the plate's outputs are all after the step
            rows = rows + np.matmul(self.c_before, maps[:-1])
        rows[:, :, ns : ns + nc] += self.d[:, nv:]
        markov = np.empty((steps, self.n_out, nv))
        markov[0] = after[0, :, ns + nc :] + self.d[:, :nv]
        markov[1:] = rows[:-1, :, ns + nc :]
        f_state, f_const = self.final
        seen = np.matmul(f_state, maps)
        seen[:, :, ns : ns + nc] += f_const
        return rows[:, :, : ns + nc], markov, seen

    def _matrix(self, n: int) -> np.ndarray:
        """The n-step map: n steps' outputs, then the final outputs. The per-step inputs' part
        is block-Toeplitz, block (k, j) = G_(k-j) and zero above the diagonal: row k of
        output o is a window, starting n - 1 - k blocks in, on the sequence G_(n-1) .. G_0
        of that output's rows followed by zeros (one strided copy, not one per block)."""
        if self._pieces is None:
            self._pieces = self._build()
        held, markov, seen = self._pieces
        ns, nv, nc, no = self.states, self.n_var, self.n_const, self.n_out
        n_final, width = len(self.final[0]), n * nv
        matrix = np.empty((n * no + n_final, ns + nc + width))
        steps = matrix[: n * no].reshape(n, no, -1)
        steps[:, :, : ns + nc] = held[:n]
        sequence = np.zeros((no, width + width - nv))
        sequence[:, :width].reshape(no, n, nv)[:] = markov[n - 1 :: -1].transpose(1, 0, 2)
        along_output, along_input = sequence.strides
        steps[:, :, ns + nc :] = as_strided(sequence[:, width - nv :], shape=(n, no, width),
                                            strides=(-nv * along_input, along_output,
                                                     along_input), writeable=False)
        final = matrix[n * no :]
        final[:, : ns + nc] = seen[n, :, : ns + nc]
        final[:, ns + nc :].reshape(n_final, n, nv)[:] = seen[n - 1 :: -1, :, ns + nc :].transpose(
            1, 0, 2)
        return matrix
