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
    tau = block.t - block.t[0]  # the same origin for both keeps their phases
    coefficients = np.linalg.lstsq(sine_basis(tau, block.omega),
                                   np.column_stack([block.command, block.response]),
                                   rcond=None)[0]
    cosine, sine = coefficients[2], coefficients[3]
    command, response = cosine - 1j * sine
    return complex(command), complex(response)


def frequency_response(sweep: Sweep, latency: float) -> tuple[np.ndarray, np.ndarray]:
    """Gain (response amplitude / command amplitude) and phase (rad, wrapped) per block.

    A latency ``L`` (s) of command plus measurement delays the recorded response by ``w L``;
    it is added back so the phase is the platform's own.
    """
    response = np.array([r / c for c, r in map(phasors, sweep.blocks)])
    return np.abs(response), np.angle(response) + 2.0 * np.pi * sweep.frequencies * latency
