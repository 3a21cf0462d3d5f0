"""Exact discretisation of small linear systems, run over a chunk of steps as one product.

The servos and the plate are linear between events, so over a chunk of n fixed steps every
quantity the simulation reads (states after each step, accelerations, servo effort) is a fixed
linear map of the initial state, the inputs held for the whole chunk and the per-step inputs:
``outputs = M_n @ [x0; u_const; u_0; ...; u_{n-1}]``, one matrix product per chunk. A per-tick
cost in numpy is dominated by call overhead (about a microsecond per call on these tiny arrays),
so one product instead of a dozen small ones is what makes the twin run far faster than real
time. Building the stacked matrix costs about as much as 30 single steps, so a system steps
one step at a time for its first few chunks and stacks itself only once it has proved
long-lived (the servos' system lives forever, the plate's until its next re-linearisation).

The matrix exponential is a scaled-and-squared Taylor series in plain matrix products: SciPy's
``expm`` goes through threaded LAPACK calls that cost milliseconds on a busy two-core machine,
a hundred times the arithmetic of these small matrices.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided

TAYLOR_ORDER = 12
STACK_AFTER = 4  # chunks run step by step before the stacked matrices are built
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
        self._runs = 0
        # Built by _stack: Markov parameters, the x0 and u_const rows per step, and the
        # final outputs' f A^k, f A^k B_v and f S_k B_c + g.
        self._markov: np.ndarray | None = None
        self._free = self._held = self._final_state = np.zeros(0)
        self._final_var = self._final_held = np.zeros(0)
        self._by_steps: dict[int, np.ndarray] = {}

    def run(self, initial: np.ndarray, const: np.ndarray, varying: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
        """Outputs of each of the n = len(varying) <= max_steps steps, (n, n_out[, m]), and
        the final outputs after the last step, (n_final[, m])."""
        self._runs += 1
        if self._markov is None and self._runs > STACK_AFTER:
            self._stack()
        n = len(varying)
        if self._markov is None:
            return self._step_by_step(initial, const, varying)
        trailing = varying.shape[2:]
        return self.apply(np.concatenate([initial, const,
                                          varying.reshape(n * self.n_var, *trailing)]), n)

    def apply(self, vector: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``run`` on the stacked columns (x0, u_const, u_0 .. u_{n-1}) as one vector (or one
        (columns, m) array): for callers that assemble it in one concatenation."""
        if self._markov is None:
            self._stack()
        matrix = self._by_steps.get(n)
        if matrix is None:
            matrix = self._by_steps[n] = self._matrix(n)
        out = matrix @ vector
        split = n * self.n_out
        return out[:split].reshape(n, self.n_out, *vector.shape[1:]), out[split:]

    def _step_by_step(self, initial: np.ndarray, const: np.ndarray, varying: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The recursion itself, one matrix-vector product per step; the input and output maps
        are applied to all steps at once (a young system runs this way, and a large motion
        re-linearises the plate every few chunks, so its systems mostly do)."""
        nv = self.n_var
        drive = _per_step(self.b[:, :nv], varying)
        drive += self.b[:, nv:] @ const
        states = np.empty((len(varying) + 1, *initial.shape))
        states[0] = state = initial
        a = self.a
        for k, push in enumerate(drive, 1):
            state = states[k] = a @ state + push
        out = _per_step(self.c_after, states[1:])
        out += _per_step(self.c_before, states[:-1])
        out += _per_step(self.d[:, :nv], varying)
        out += self.d[:, nv:] @ const
        f_state, f_const = self.final
        return out, f_state @ state + f_const @ const

    def _stack(self) -> None:
        """The pieces of every n-step map: y_k = F_k x0 + H_k u_c + sum_{j<=k} G_{k-j} u_j with
        F_k = (C_a A + C_b) A^k, the Markov parameters G_0 = C_a B_v + D_v, G_m = F_{m-1} B_v,
        and H_k = (C_a S_{k+1} + C_b S_k) B_c + D_c = C_a B_c + D_c + sum_{i<k} F_i B_c, with
        S_k = A^0 + .. + A^{k-1}. The final outputs f x[n] + g u_c, with x[n] = A^n x0
        + S_n B_c u_c + sum_j A^(n-1-j) B_v u_j, take f A^k, f A^k B_v and the running sums of
        f A^k B_c. Every piece is kept as (output, k, column), and the powers of A side by side
        as [A^0 | A^1 | ..]: each product over all k is then one matrix product (a stack of
        small products costs a call each)."""
        steps, ns, nv, no = self.max_steps, self.states, self.n_var, self.n_out
        power = np.empty((ns, steps + 1, ns))  # power[:, k] = A^k
        power[:, 0] = np.eye(ns)
        done = 1
        while done <= steps:  # doubling: A^done times the powers so far
            count = min(done, steps + 1 - done)
            block = power[:, done - 1].dot(self.a).dot(power[:, :count].reshape(ns, count * ns))
            power[:, done : done + count] = block.reshape(ns, count, ns)
            done += count
        side_by_side = power.reshape(ns, (steps + 1) * ns)
        b_var, b_const = self.b[:, :nv], self.b[:, nv:]
        c_a = self.c_after
        free = (c_a.dot(self.a) + self.c_before).dot(side_by_side[:, : steps * ns]).reshape(
            no, steps, ns)
        rows = free.reshape(no * steps, ns)
        self._free = free
        self._held = held = rows.dot(b_const).reshape(no, steps, self.n_const)
        np.cumsum(held, axis=1, out=held)
        held[:, 1:] = held[:, :-1]
        held[:, 0] = 0.0
        held += (c_a @ b_const + self.d[:, nv:])[:, None]
        self._markov = markov = np.empty((no, steps, nv))
        markov[:, 0] = c_a @ b_var + self.d[:, :nv]
        markov[:, 1:] = rows.dot(b_var).reshape(no, steps, nv)[:, :-1]
        f_state, f_const = self.final
        n_final = len(f_state)
        seen = f_state.dot(side_by_side)
        seen_rows = seen.reshape(n_final * (steps + 1), ns)
        self._final_state = seen.reshape(n_final, steps + 1, ns)
        self._final_var = seen_rows.dot(b_var).reshape(n_final, steps + 1, nv)
        self._final_held = np.cumsum(seen_rows.dot(b_const).reshape(n_final, steps + 1,
                                                                    self.n_const),
                                     axis=1) + f_const[:, None]  # f S_(k+1) B_c + g

    def _matrix(self, n: int) -> np.ndarray:
        """The n-step map: n steps' outputs, then the final outputs. The per-step inputs' part
        is block-Toeplitz, block (k, j) = G_(k-j) and zero above the diagonal: row k of
        output o is a window, starting n - 1 - k blocks in, on the sequence G_(n-1) .. G_0
        of that output's rows followed by zeros (one strided copy, not one per block)."""
        ns, nv, nc, no = self.states, self.n_var, self.n_const, self.n_out
        n_final, width = len(self.final[0]), n * nv
        matrix = np.empty((n * no + n_final, ns + nc + width))
        steps = matrix[: n * no].reshape(n, no, -1)
        steps[:, :, :ns] = self._free[:, :n].transpose(1, 0, 2)
        steps[:, :, ns : ns + nc] = self._held[:, :n].transpose(1, 0, 2)
        sequence = np.zeros((no, width + width - nv))
        sequence[:, :width].reshape(no, n, nv)[:] = self._markov[:, n - 1 :: -1]
        along_output, along_input = sequence.strides
        steps[:, :, ns + nc :] = as_strided(sequence[:, width - nv :], shape=(n, no, width),
                                            strides=(-nv * along_input, along_output,
                                                     along_input), writeable=False)
        final = matrix[n * no :]
        final[:, :ns], final[:, ns : ns + nc] = self._final_state[:, n], self._final_held[:, n - 1]
        final[:, ns + nc :].reshape(n_final, n, nv)[:] = self._final_var[:, n - 1 :: -1]
        return matrix


def _per_step(matrix: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``matrix`` applied to every step of (n, k[, m]) ``rows``: (n, len(matrix)[, m])."""
    if rows.ndim == 2:
        return rows @ matrix.T
    return matrix @ rows
