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


def zero_order_hold(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (A, B) of dx/dt = a x + b u with u held over each step of ``dt``."""
    ns, nu = b.shape
    augmented = np.zeros((ns + nu, ns + nu))
    augmented[:ns, :ns], augmented[:ns, ns:] = a, b
    disc = expm(augmented * dt)
    return disc[:ns, :ns], disc[:ns, ns:]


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
        # Built by _stack: Markov parameters, A^k, S_k and the x0 and u_const rows per step.
        self._markov: np.ndarray | None = None
        self._power = self._partial = self._free = self._held = np.zeros(0)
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
        """The pieces of every n-step map, from the powers of A: y_k = (C_a A + C_b) A^k x0
        + (C_a S_{k+1} + C_b S_k) B_c u_c + D_c u_c + sum_{j<=k} G_{k-j} u_j, with
        S_k = A^0 + .. + A^{k-1} and the Markov parameters G_0 = C_a B_v + D_v,
        G_m = (C_a A + C_b) A^{m-1} B_v."""
        steps, nv = self.max_steps, self.n_var
        powers = [np.eye(self.states)]
        for _ in range(steps):
            powers.append(self.a @ powers[-1])
        power = np.array(powers)  # A^0 .. A^K
        partial = np.zeros_like(power)  # S_0 .. S_K
        np.cumsum(power[:-1], axis=0, out=partial[1:])
        b_var, b_const = self.b[:, :nv], self.b[:, nv:]
        c_a, c_b = self.c_after, self.c_before
        lead = c_a @ self.a + c_b
        self._free = lead @ power[:-1]
        self._held = (c_a @ partial[1:] + c_b @ partial[:-1]) @ b_const + self.d[:, nv:]
        markov = np.empty((steps, self.n_out, nv))
        markov[0] = c_a @ b_var + self.d[:, :nv]
        markov[1:] = lead @ power[: steps - 1] @ b_var
        self._markov, self._power, self._partial = markov, power, partial

    def _matrix(self, n: int) -> np.ndarray:
        """The n-step map: n steps' outputs (block-Toeplitz in the per-step inputs), then the
        final outputs of x[n] = A^n x0 + S_n B_c u_c + sum_j A^(n-1-j) B_v u_j."""
        ns, nv, nc, no = self.states, self.n_var, self.n_const, self.n_out
        matrix = np.zeros((n * no + len(self.final[0]), ns + nc + n * nv))
        steps = matrix[: n * no].reshape(n, no, -1)
        steps[:, :, :ns], steps[:, :, ns : ns + nc] = self._free[:n], self._held[:n]
        per_step = steps[:, :, ns + nc :].reshape(n, no, n, nv)
        rows = np.arange(n)
        for lag in range(n):  # block (k, k - lag) = G_lag
            per_step[rows[lag:], :, rows[: n - lag], :] = self._markov[lag]
        f_state, f_const = self.final
        final = matrix[n * no :]
        final[:, :ns] = f_state @ self._power[n]
        final[:, ns : ns + nc] = f_state @ self._partial[n] @ self.b[:, nv:] + f_const
        final[:, ns + nc :] = np.concatenate(
            list(f_state @ self._power[n - 1 :: -1] @ self.b[:, :nv]), axis=1)
        return matrix


def _per_step(matrix: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``matrix`` applied to every step of (n, k[, m]) ``rows``: (n, len(matrix)[, m])."""
    if rows.ndim == 2:
        return rows @ matrix.T
    return matrix @ rows
