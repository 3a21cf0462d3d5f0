"""Gain and phase by least squares: a sine at the known frequency, fitted on the real time stamps.

Fitting ``c0 + c1 t + a cos(wt) + b sin(wt)`` uses every sample at its true time, so jitter
costs nothing and noise averages out over the block; the drift term keeps a slow creep of the
soft struts from leaking into the amplitude. Unlike peak picking it is as accurate at 30 Hz as
at 0.1 Hz with 100 Hz sampling.
"""

from __future__ import annotations

import numpy as np

from stewart_cli.analysis.sweep import Sweep, SweepBlock


def sine_basis(tau: np.ndarray, omega: float) -> np.ndarray:
    """The fit's columns at times ``tau`` (s from an origin near the samples, for
    conditioning): offset, drift, cosine and sine at ``omega`` (rad/s)."""
    wt = omega * tau
    return np.column_stack([np.ones_like(tau), tau, np.cos(wt), np.sin(wt)])


def phasors(block: SweepBlock) -> tuple[complex, complex]:
    """Complex amplitudes X of command and response, each signal ~ Re(X exp(j w t))."""
    coefficients, _ = _fit(block)
    cosine, sine = coefficients[2], coefficients[3]
    command, response = cosine - 1j * sine
    return complex(command), complex(response)


def gain_stderr_db(sweep: Sweep) -> np.ndarray:
    """The standard error of each block's gain in dB, from what the fit leaves of command and
    response (noise, and whatever is not a sine at the block's frequency): a bump in the curve
    no larger than a few of these is the camera's noise, not the platform ringing. With N
    samples of residual deviation s, a fitted amplitude A is known to about s sqrt(2 / N)."""
    errors = []
    for block in sweep.blocks:
        coefficients, residual = _fit(block)
        amplitude = np.hypot(coefficients[2], coefficients[3])
        spread = residual.std(axis=0, ddof=coefficients.shape[0]) * np.sqrt(2.0 / len(block.t))
        relative = np.hypot(*(spread / amplitude)) if np.all(amplitude > 0) else np.inf
        errors.append(20.0 / np.log(10.0) * relative)
    return np.array(errors)


def _fit(block: SweepBlock) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares coefficients (4 x 2: command, response) and residuals (N x 2)."""
    tau = block.t - block.t[0]  # the same origin for both keeps their phases
    basis = sine_basis(tau, block.omega)
    signals = np.column_stack([block.command, block.response])
    coefficients = np.linalg.lstsq(basis, signals, rcond=None)[0]
    return coefficients, signals - basis @ coefficients


def frequency_response(sweep: Sweep, latency: float) -> tuple[np.ndarray, np.ndarray]:
    """Gain (response amplitude / command amplitude) and phase (rad, wrapped) per block.

    A latency ``L`` (s) of command plus measurement delays the recorded response by ``w L``;
    it is added back so the phase is the platform's own.
    """
    response = np.array([r / c for c, r in map(phasors, sweep.blocks)])
    return np.abs(response), np.angle(response) + 2.0 * np.pi * sweep.frequencies * latency
