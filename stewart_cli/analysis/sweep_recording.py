"""Sweeps from a sweep recording (``stewart sweep``): the commanded axis against the measured one.

Read through the one reader of recordings. Each block is marked by the sweep's
``sweep_block`` event (frequency, first and last commanded tick); its command is the commanded
pose's axis (``plate/commanded_mm_deg``, every tick) and its response the plate pose the camera
measured in every frame (``camera/plate_frames_mm_deg``, 90 Hz, at the frames' own capture
stamps, which jitter on hardware; recordings from before it was kept fall back on the 45 Hz
published ``plate/measured_mm_deg``). The two are on different clocks' grids, so the command is
interpolated at the response stamps (its sine fitted at the block's frequency, plus a cubic
spline through the rest: a spline alone through the 100 Hz samples loses 0.3 dB at 30 Hz,
linear interpolation 1.2 dB at 20 Hz): the analysis then sees both at the response's real time
stamps.

What cannot be analysed is left out with a note rather than refused, as long as two blocks
remain: the incomplete last block of an interrupted or killed run, and frequencies at or above
the Nyquist frequency of the observations (45 Hz for the camera's 90 Hz frames, so all of the
paper's 0.1-30 Hz; 22.5 Hz for published observations alone; the paper measured with a 100 Hz
IMU). Observations that did not see the plate are dropped and counted.
Anything else wrong is one :class:`ConfigError` line naming the file, the entity and the time;
fewer than two analysable blocks is an :class:`UnanalysableSweep`.

A sweep run with nothing recorded (``--no-record``) keeps the same samples in memory
(:class:`~stewart_cli.experiments.sweep.SweepSamples`); :func:`sweep_from_samples` reads them by
the same rules, so a recorded and an unrecorded run of one sweep give one analysis.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stewart_cli.analysis.sine_fit import sine_basis
from stewart_cli.analysis.speed_demand import JointSpeedDemand
from stewart_cli.analysis.sweep import (
    Defect,
    Sweep,
    SweepBlock,
    UnanalysableSweep,
    find_defect,
)
from stewart_cli.errors import ConfigError
from stewart_cli.experiments.sweep import BLOCK_EVENT, RECORDING_KIND
from stewart_cli.recording import TruncatedRecordingWarning, read_recording, schema
from stewart_cli.recording.reader import Event, Recording, Series

if TYPE_CHECKING:
    from stewart_cli.experiments.sweep import SweepSamples

Samples = tuple[np.ndarray, np.ndarray]  # (t in s, the swept axis in deg)

DEFECT_ENTITY = {"command": schema.PLATE_COMMANDED_MM_DEG, "freq_hz": schema.EVENTS}


def load_sweep_recording(path: Path) -> list[Sweep]:
    """The sweeps of one recording, one per axis it swept (the sweep command records one)."""
    recording, notes = _read(path)
    kind = recording.meta.get("kind")
    if kind != RECORDING_KIND:
        raise ConfigError(f"{path}: a {kind!r} recording, not a sweep; record one with "
                          "'stewart sweep roll|pitch|yaw'")
    if recording.result is not None and recording.result.get("stopped_by") != "done":
        notes.append(f"the run ended early ({recording.result.get('stopped_by')}: "
                     f"{recording.result.get('stop_reason')})")
    starts = [e for e in recording.events() if e.data.get("event") == BLOCK_EVENT]
    if not starts:
        raise UnanalysableSweep(f"{path}: holds no sweep block (the run stopped before its "
                                "first frequency)")
    axes = sorted({str(e.data.get("axis")) for e in starts})
    commanded = recording.series(schema.PLATE_COMMANDED_MM_DEG)
    response = schema.CAMERA_PLATE_FRAMES_MM_DEG
    measured = recording.series(response)
    if not len(measured):  # recorded before every frame's pose was kept
        response = schema.PLATE_MEASURED_MM_DEG
        measured = recording.series(response)
    sweeps = []
    for axis in axes:
        column = _column(path, axis)
        sweeps.append(_sweep(path, axis, [e for e in starts if e.data.get("axis") == axis],
                             _axis_samples(commanded, column), _axis_samples(measured, column),
                             response, list(notes), _planned(recording, axis),
                             _demand(recording, axis)))
    return sweeps


def _axis_samples(series: Series, column: int) -> Samples:
    """One pose column of a series; an entity the run never logged (a camera that never saw
    the plate) has no columns at all, and reads as no samples, which each block then names."""
    values = series.values[:, column] if series.values.shape[1] else np.zeros(0)
    return series.t, values


def sweep_from_samples(samples: SweepSamples, source: str,
                       demand: JointSpeedDemand | None = None) -> Sweep:
    """The sweep of a run that kept its samples in memory instead of recording them, read as
    its recording would be; ``source`` names it in messages (there is no file), ``demand`` is
    what its check found it asks of the servos (a recording keeps it in its result)."""
    starts = [Event(t, tick, dict(data)) for t, tick, data in samples.events]
    if not starts:
        raise UnanalysableSweep(f"{source}: no sweep block ran")
    response = schema.CAMERA_PLATE_FRAMES_MM_DEG
    measured = samples.frames()
    if not len(measured[0]):  # a camera that publishes poses without its frames'
        response = schema.PLATE_MEASURED_MM_DEG
        measured = samples.published()
    return _sweep(source, samples.axis, starts, samples.commanded(), measured, response, [],
                  demand=demand)


def _read(path: Path) -> tuple[Recording, list[str]]:
    """The recording, and a note if it is truncated (the reader's warning, as text)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TruncatedRecordingWarning)
        recording = read_recording(path)
    notes = [str(w.message).removeprefix(f"{path}: ") for w in caught
             if issubclass(w.category, TruncatedRecordingWarning)]
    return recording, notes


def _planned(recording: Recording, axis: str) -> int | None:
    """The blocks the run planned for ``axis`` (meta/run's sweep plan), if it says."""
    plan = recording.meta.get("sweep")
    if not isinstance(plan, dict) or plan.get("axis") != axis:
        return None
    frequencies = plan.get("frequencies_hz")
    return len(frequencies) if isinstance(frequencies, list) else None


def _demand(recording: Recording, axis: str) -> JointSpeedDemand | None:
    """What the run's check found the sweep of ``axis`` asks of the servos, from its result."""
    summary = (recording.result or {}).get("result")
    if not isinstance(summary, dict) or summary.get("axis") != axis:
        return None
    return JointSpeedDemand.from_summary(summary)


def _sweep(path: Path | str, axis: str, starts: list[Event], commanded: Samples,
           measured: Samples, response: str, notes: list[str],
           planned: int | None = None, demand: JointSpeedDemand | None = None) -> Sweep:
    """One axis's blocks: the command at the response's stamps, what cannot be analysed left
    out with a note; ``path`` names the source in messages, ``planned`` the blocks the run
    planned (a run stopped early started fewer), ``demand`` what it asks of the servos."""
    blocks: list[SweepBlock] = []
    unseen = 0
    above_nyquist: list[float] = []
    commanded_t, commanded_v = commanded
    measured_t, measured_v = measured
    for event in starts:
        frequency, start, end = _block_event(path, event)
        cmd = (commanded_t >= start - 1e-9) & (commanded_t <= end + 1e-9)
        cmd_t, cmd_v = commanded_t[cmd], commanded_v[cmd]
        obs = (measured_t >= start) & (measured_t <= end)
        resp_t, resp_v = measured_t[obs], measured_v[obs]
        seen = np.isfinite(resp_v)
        unseen += int((~seen).sum())
        resp_t, resp_v = resp_t[seen], resp_v[seen]
        if not _complete(cmd_t, resp_t, end):
            notes.append(f"the {frequency:.4g} Hz block is incomplete (the recording stops "
                         "inside it): left out")
            continue
        if not resp_t.size:
            raise ConfigError(f"{path}: {response}: the camera did not see "
                              f"the plate during the {frequency:.4g} Hz block ({start:.3f} to "
                              f"{end:.3f} s)")
        if len(resp_t) > 1 and frequency >= 0.5 / float(np.median(np.diff(resp_t))):
            above_nyquist.append(frequency)
            continue
        block = SweepBlock(frequency, resp_t, _resample(frequency, cmd_t, cmd_v, resp_t),
                           resp_v)
        if (defect := find_defect(block)) is not None:
            raise _defect_error(path, block, defect, response)
        blocks.append(block)
    if unseen:
        notes.append(f"{unseen} observations without the plate left out")
    if above_nyquist:
        rate = 1.0 / float(np.median(np.diff(measured_t))) if len(measured_t) > 1 else 0.0
        notes.append(f"{len(above_nyquist)} frequencies at or above the Nyquist frequency of "
                     f"the {rate:.3g} Hz observations left out: "
                     + ", ".join(f"{f:.4g}" for f in above_nyquist) + " Hz")
    if len(blocks) < 2:
        why = f" ({'; '.join(notes)})" if notes else ""
        started = (f"{planned} planned ({len(starts)} started)"
                   if planned is not None and planned != len(starts) else f"{len(starts)}")
        raise UnanalysableSweep(f"{path}: {len(blocks)} analysable {axis} frequency block(s) "
                                f"of {started}; a sweep needs two or more{why}")
    blocks.sort(key=lambda b: b.frequency)
    return Sweep(axis, tuple(blocks), tuple(notes), demand)


def _column(path: Path, axis: str) -> int:
    name = f"{axis}_deg"
    if name not in schema.POSE_COLUMNS:
        raise ConfigError(f"{path}: {schema.EVENTS}: sweep axis {axis!r} is not one of roll, "
                          "pitch, yaw")
    return schema.POSE_COLUMNS.index(name)


def _block_event(path: Path | str, event: Event) -> tuple[float, float, float]:
    try:
        frequency, start, end = (float(event.data[key])
                                 for key in ("frequency_hz", "start_s", "end_s"))
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"{path}: {schema.EVENTS} at t = {event.t:.3f} s: a {BLOCK_EVENT} "
                          "event without frequency_hz, start_s and end_s numbers") from None
    if not (np.isfinite([frequency, start, end]).all() and frequency > 0 and end > start):
        raise ConfigError(f"{path}: {schema.EVENTS} at t = {event.t:.3f} s: a {BLOCK_EVENT} "
                          f"event with frequency {frequency:g} Hz from {start:g} to {end:g} s")
    return frequency, start, end


def _complete(cmd_t: np.ndarray, resp_t: np.ndarray, end: float) -> bool:
    """The block's commands reach its last tick and the camera kept reporting to its end."""
    if len(cmd_t) < 2 or cmd_t[-1] < end - 1e-6:
        return False
    if len(resp_t) < 2:
        return True  # nothing seen, or too little: the defect check says which
    return bool(resp_t[-1] >= end - 3.0 * float(np.median(np.diff(resp_t))))


def _resample(frequency: float, cmd_t: np.ndarray, cmd_v: np.ndarray, at: np.ndarray
              ) -> np.ndarray:
    """The command at the response stamps: the sine (with offset and drift) fitted at the
    block's frequency, plus a cubic spline through what the sine leaves. A spline alone through
    100 Hz samples of a 30 Hz sine (3.3 per period) loses 0.3 dB of the command's amplitude
    between them, and the gain would gain it; the sweep commands a sine, which the fit carries
    exactly, and anything else in the command is still interpolated."""
    from scipy.interpolate import CubicSpline

    omega = 2.0 * np.pi * frequency
    at = np.clip(at, cmd_t[0], cmd_t[-1])
    basis = sine_basis(cmd_t - cmd_t[0], omega)
    sine = np.linalg.lstsq(basis, cmd_v, rcond=None)[0]
    rest = CubicSpline(cmd_t, cmd_v - basis @ sine)
    return sine_basis(at - cmd_t[0], omega) @ sine + rest(at)


def _defect_error(path: Path | str, block: SweepBlock, defect: Defect, response: str
                  ) -> ConfigError:
    entity = (response if defect.column in ("t_s", "response")
              else DEFECT_ENTITY.get(defect.column, defect.column))
    return ConfigError(f"{path}: {entity} at t = {block.t[defect.index]:.3f} s: "
                       f"{defect.problem}")
