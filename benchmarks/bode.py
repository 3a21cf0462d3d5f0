"""Frequency-response analysis against analytic plants: the figures of the Bode issue.

Three plants with known curves: a 30 ms pure delay; a second-order low-pass (12 Hz, damping
0.4: -3 dB at 16.5 Hz, near the paper's roll bandwidth); two resonances (modes at 4 and 20 Hz
behind 5 ms of dead time: the magnitude dips below -3 dB and comes back, so the bandwidth is the
last downward crossing). Each is sampled like the platform, 20 times with different noise: 30
log-spaced sines 0.1-30 Hz of max(3 periods, 5 s) each, 100 Hz with +-2 ms of uniform time-stamp
jitter, Gaussian measurement noise of 1 % of the command amplitude, 8 ms latency (removed by the
analysis). Both methods analyse every sweep and are compared with the exact response.

Crossing errors are against the exact curve's crossings found from the same 30 frequencies, so
they measure the analysis, not the sweep's spacing; how far those lie from the continuous
curve's crossings (the resolution of a 30-point sweep) is printed as ``sweep resolution``.

Prints a table, then one JSON line: fit_worst_db, fit_worst_deg, fit_worst_crossing_hz (0.1-30
Hz), paper_worst_db_to_15hz, paper_worst_deg_to_15hz, paper_worst_crossing_hz (information: its
crossings lie above 15 Hz), sweep_resolution_hz, and whether each target is met. Targets: fit
within 0.5 dB, 5 deg and 0.3 Hz; paper within 1 dB and 10 deg up to 15 Hz.

    python benchmarks/bode.py
"""

from __future__ import annotations

import json
import time

import numpy as np

from stewart_cli.analysis.bode import BodeResult, bode
from stewart_cli.analysis.synthetic import PAPER_FREQUENCIES_HZ as FREQUENCIES
from stewart_cli.analysis.synthetic import (
    Response,
    Sampling,
    analytic_bode,
    delay,
    modes,
    sample_sweep,
    second_order,
)

SAMPLING = Sampling(rate=100.0, jitter=0.002, noise=0.01, latency=0.008, min_periods=3.0,
                    min_duration=5.0)
SEEDS = range(20)
PAPER_UP_TO_HZ = 15.0
PLANTS: dict[str, Response] = {
    "delay 30 ms": delay(0.03),
    "2nd order 12 Hz": second_order(12.0, 0.4),
    "modes 4+20 Hz": modes([(0.6, 4.0, 0.15), (0.4, 20.0, 0.1)], dead_time=0.005),
}
TARGETS = {"fit_worst_db": 0.5, "fit_worst_deg": 5.0, "fit_worst_crossing_hz": 0.3,
           "paper_worst_db_to_15hz": 1.0, "paper_worst_deg_to_15hz": 10.0}


def crossing_error(found: float | None, truth: float | None) -> float:
    """Distance between two crossings; infinite when only one of them exists."""
    if found is None or truth is None:
        return 0.0 if found is truth else float("inf")
    return abs(found - truth)


def errors(result: BodeResult, truth: BodeResult, up_to_hz: float) -> tuple[float, float, float]:
    """Worst magnitude (dB) and phase (deg) error up to a frequency, worst crossing error (Hz)."""
    band = result.freq_hz <= up_to_hz
    return (float(np.max(np.abs(result.magnitude_db - truth.magnitude_db)[band])),
            float(np.max(np.abs(result.phase_deg - truth.phase_deg)[band])),
            max(crossing_error(result.bandwidth_hz, truth.bandwidth_hz),
                crossing_error(result.phase180_hz, truth.phase180_hz)))


def main() -> None:
    start = time.perf_counter()
    worst = {"fit": np.zeros(3), "paper": np.zeros(3)}
    resolution = 0.0
    print(f"{'plant':18s}{'method':8s}{'range':>9s}{'dB':>7s}{'deg':>7s}{'crossing':>10s}   "
          f"{'bandwidth (Hz) found/true':>26s}   {'-180 deg (Hz) found/true':>25s}")
    for name, plant in PLANTS.items():
        sweeps = [sample_sweep(name, plant, FREQUENCIES, SAMPLING, seed) for seed in SEEDS]
        continuous = analytic_bode(plant, np.geomspace(FREQUENCIES[0], FREQUENCIES[-1], 20_000))
        for method, up_to in (("fit", FREQUENCIES[-1]), ("paper", PAPER_UP_TO_HZ)):
            truth = analytic_bode(plant, FREQUENCIES, normalise=method == "paper")
            results = [bode(sweep, method, SAMPLING.latency) for sweep in sweeps]
            plant_worst = np.max([errors(r, truth, up_to) for r in results], axis=0)
            worst[method] = np.maximum(worst[method], plant_worst)
            shown = results[0]
            print(f"{name:18s}{method:8s}{f'<={up_to:g} Hz':>9s}{plant_worst[0]:7.3f}"
                  f"{plant_worst[1]:7.2f}{plant_worst[2]:10.3f}   "
                  f"{_pair(shown.bandwidth_hz, truth.bandwidth_hz):>26s}   "
                  f"{_pair(shown.phase180_hz, truth.phase180_hz):>25s}")
        fit_truth = analytic_bode(plant, FREQUENCIES)
        gap = max(crossing_error(fit_truth.bandwidth_hz, continuous.bandwidth_hz),
                  crossing_error(fit_truth.phase180_hz, continuous.phase180_hz))
        resolution = max(resolution, gap)
        print(f"{'':18s}sweep resolution: {gap:.3f} Hz from the continuous curve's crossings "
              f"(bandwidth {_text(continuous.bandwidth_hz)}, -180 deg "
              f"{_text(continuous.phase180_hz)})")
    figures = {
        "fit_worst_db": worst["fit"][0], "fit_worst_deg": worst["fit"][1],
        "fit_worst_crossing_hz": worst["fit"][2],
        "paper_worst_db_to_15hz": worst["paper"][0], "paper_worst_deg_to_15hz": worst["paper"][1],
        "paper_worst_crossing_hz": worst["paper"][2], "sweep_resolution_hz": resolution,
    }
    summary = {key: (round(float(value), 3) if np.isfinite(value) else None)
               for key, value in figures.items()}
    for key, bound in TARGETS.items():
        summary[f"{key}_met"] = bool(figures[key] <= bound)
    summary["all_met"] = all(summary[f"{key}_met"] for key in TARGETS)
    print(f"{len(PLANTS)} plants x {len(SEEDS)} noise seeds x 2 methods in "
          f"{time.perf_counter() - start:.1f} s; targets: "
          + ", ".join(f"{key} <= {bound:g} {'ok' if summary[f'{key}_met'] else 'MISSED'}"
                      for key, bound in TARGETS.items()))
    print(json.dumps(summary))


def _pair(found: float | None, truth: float | None) -> str:
    return f"{_text(found)} / {_text(truth)}"


def _text(value: float | None) -> str:
    return "none" if value is None else f"{value:.3f}"


if __name__ == "__main__":
    main()
