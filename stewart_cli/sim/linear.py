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
                 final: tuple[np.ndarray, np.ndarray] | None = None,
                 stack_after: int = STACK_AFTER):
        self.a, self.b = a, b
        self.c_after, self.c_before, self.d = outputs
        self.states, self.n_var, self.n_const = len(a), b.shape[1] - n_const, n_const
        self.n_out = len(self.d)
        self.final = final or (np.zeros((0, len(a))), np.zeros((0, n_const)))
        self.max_steps = max_steps
        self._runs = 0
        self._stack_after = stack_after
        self._before: np.ndarray | None = None
        self._rows: np.ndarray | None = None
        self._by_steps: dict[int, np.ndarray] = {}

    def run(self, initial: np.ndarray, const: np.ndarray, varying: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
        """Outputs of each of the n = len(varying) <= max_steps steps, (n, n_out[, m]), and
        the final outputs after the last step, (n_final[, m])."""
        self._runs += 1
        if self._rows is None and self._runs > self._stack_after:
            self._stack()
        n = len(varying)
        if self._rows is None:
            return self._step_by_step(initial, const, varying)
        trailing = varying.shape[2:]
        return self.apply(np.concatenate([initial, const,
                                          varying.reshape(n * self.n_var, *trailing)]), n)

    def apply(self, vector: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``run`` on the stacked columns (x0, u_const, u_0 .. u_{n-1}) as one vector (or one
        (columns, m) array): for callers that assemble it in one concatenation."""
        if self._rows is None:
            self._stack()
        matrix = self._by_steps.get(n)
        if matrix is None:
            matrix = self._by_steps[n] = self._matrix(n)
        out = matrix @ vector
        split = n * self.n_out
        return out[:split].reshape(n, self.n_out, *vector.shape[1:]), out[split:]

    def _step_by_step(self, initial: np.ndarray, const: np.ndarray, varying: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((len(varying), self.n_out, *initial.shape[1:]))
        state = initial
        for k in range(len(varying)):
            u = np.concatenate([varying[k], const])
            after = self.a @ state + self.b @ u
            out[k] = self.c_after @ after + self.c_before @ state + self.d @ u
            state = after
        f_state, f_const = self.final
        return out, f_state @ state + f_const @ const

    def _stack(self) -> None:
        """Columns (x0, u_const, u_0 .. u_{K-1}); rows (y_0 .. y_{K-1}). Row k only sees
        inputs up to step k, so the first n rows and their columns are the n-step map."""
        steps, ns, nv, nc = self.max_steps, self.states, self.n_var, self.n_const
        width = ns + nc + steps * nv
        # before[k]: x[k] as a map of the columns; k = 0 .. steps.
        before = np.zeros((steps + 1, ns, width))
        before[0, :, :ns] = np.eye(ns)
        b_var, b_const = self.b[:, :nv], self.b[:, nv:]
        d_var, d_const = self.d[:, :nv], self.d[:, nv:]
        rows = np.zeros((steps, self.n_out, width))
        for k in range(steps):
            var = slice(ns + nc + k * nv, ns + nc + (k + 1) * nv)
            after = self.a @ before[k]
            after[:, ns : ns + nc] += b_const
            after[:, var] += b_var
            before[k + 1] = after
            rows[k] = self.c_after @ after + self.c_before @ before[k]
            rows[k, :, ns : ns + nc] += d_const
            rows[k, :, var] += d_var
        self._before, self._rows = before, rows.reshape(steps * self.n_out, width)

    def _matrix(self, n: int) -> np.ndarray:
        """The n-step map: n steps' outputs, then the final outputs of x[n]."""
        cols = self.states + self.n_const + n * self.n_var
        f_state, f_const = self.final
        final = f_state @ self._before[n][:, :cols]
        final[:, self.states : self.states + self.n_const] += f_const
        return np.ascontiguousarray(np.vstack([self._rows[: n * self.n_out, :cols], final]))
