"""A run in one page: what ran, with which calibration (and whether the present one differs),
how it ended (its stop reason), its figures of merit, the loop's timing and the platform faults
it met.

Reads what it shows and no more: the two documents, the servo error bits and, for a run cut
short (no result), the loop's lateness rows, besides what the run's kind needs for its metrics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from stewart_cli.recording import Recording, read_recording, schema
from stewart_cli.recording.metadata import calibration_files, model_record
from stewart_cli.reports.registry import report_for

RUN_FIELDS = ("kind", "command_line", "in_shell", "started_utc", "package_version", "backend",
              "seed", "ik", "realtime", "sim_camera", "camera", "port", "controller",
              "rate_hz", "schema_version")
# The stopped_by a PlatformFault gives (the runner's stopped_by): the one stop that is a fault.
STOPPED_BY_FAULT = ("fault",)
ROWS = {"commands": schema.JOINTS_COMMANDED_DEG, "joint_states": schema.JOINTS_ANGLE_DEG,
        "observations": schema.PLATE_MEASURED_MM_DEG, "ticks": schema.LATENESS_MS}


def entities_for(kind: str | None) -> tuple[str, ...]:
    """What a summary of a run of ``kind`` reads besides the documents."""
    report = report_for(kind)
    return (*ROWS.values(), schema.JOINTS_HARDWARE_ERROR,
            *(report.entities if report else ()))


def read_for_summary(path: Path) -> Recording:
    """The recording, with only what :func:`summarise` needs (meta first, for the kind)."""
    header = read_recording(path, entities=())
    return read_recording(path, entities=entities_for(header.meta.get("kind")))


def summarise(recording: Recording, calibration_dir: Path) -> dict[str, Any]:
    """The run's summary (JSON-able); ``calibration_dir`` is the calibration to compare with."""
    meta, result = recording.meta, recording.result or {}
    report = report_for(meta.get("kind"))
    return {
        "id": recording.path.name,
        "path": str(recording.path),
        "truncated": recording.truncated,
        "run": {key: meta.get(key) for key in RUN_FIELDS},
        "target": meta.get("target"),
        "calibration": compare_calibration(meta, calibration_dir),
        "result": {"stopped_by": result.get("stopped_by"),
                   "stop_reason": result.get("stop_reason"),
                   "started_s": result.get("started_s"), "ended_s": result.get("ended_s"),
                   "duration_s": _duration(result)},
        "metrics": report.metrics(recording) if report else None,
        "loop": loop_figures(recording),
        "faults": faults(recording),
        "rows": {name: len(recording.series(entity)) for name, entity in ROWS.items()},
    }


def _duration(result: dict[str, Any]) -> float | None:
    if result.get("ended_s") is None or result.get("started_s") is None:
        return None
    return float(result["ended_s"]) - float(result["started_s"])


def compare_calibration(meta: dict[str, Any], folder: Path) -> dict[str, Any]:
    """Each recorded calibration file against the same file in ``folder`` (SHA-256 of the
    bytes): same, changed, missing now (recorded, no longer there) or new (not recorded)."""
    recorded = (meta.get("calibration") or {}).get("files") or {}
    present = calibration_files(folder) if folder.is_dir() else {}
    files = {}
    for name in sorted(set(recorded) | set(present)):
        if name not in present:
            files[name] = "missing now"
        elif name not in recorded:
            files[name] = "new"
        else:
            files[name] = ("same" if recorded[name].get("sha256") == present[name]["sha256"]
                           else "changed")
    files.update(_compare_model(meta, folder))
    return {"recorded_folder": (meta.get("calibration") or {}).get("folder"),
            "compared_with": str(folder), "found": folder.is_dir(),
            "differs": not folder.is_dir() or any(s != "same" for s in files.values()),
            "files": files, "gains_set": meta.get("gains_set") or {}}


def _compare_model(meta: dict[str, Any], folder: Path) -> dict[str, str]:
    """The learned IK model the run commanded through (``ik_model``), against the file of its
    name in ``folder`` when it was the recorded calibration folder's, else at its recorded
    path: {name: same, changed or missing now}; {} for a run without one (rigid, or recorded
    before models were)."""
    model = meta.get("ik_model")
    if not isinstance(model, dict) or not model.get("file"):
        return {}
    recorded = Path(model["file"])
    in_folder = recorded.parent == Path((meta.get("calibration") or {}).get("folder") or "")
    name = recorded.name if in_folder else str(recorded)
    present = folder / recorded.name if in_folder else recorded
    if not present.is_file():
        return {name: "missing now"}
    return {name: "same" if model_record(present)["sha256"] == model.get("sha256")
            else "changed"}


def loop_figures(recording: Recording) -> dict[str, Any] | None:
    """The runner's loop counts from the result; for a run cut short, what its lateness rows
    show (ticks run and overruns: ``from_rows`` true)."""
    loop = (recording.result or {}).get("loop")
    if loop:
        return {**loop, "from_rows": False}
    lateness = recording.series(schema.LATENESS_MS)
    if not len(lateness):
        return None
    rate = float(recording.meta.get("rate_hz") or 100.0)
    fraction = float(recording.meta.get("overrun_fraction") or 0.2)
    late = lateness.values[:, 0]
    ticks = lateness.tick
    span = int(ticks[-1] - ticks[0] + 1) if ticks is not None else len(late)
    return {"ticks": len(late), "overruns": int(np.sum(late > fraction * 1e3 / rate)),
            "missed_or_slept": span - len(late),
            "worst_lateness_ms": float(late.max()), "from_rows": True}


def faults(recording: Recording) -> list[str]:
    """The platform faults the run met: the fault that stopped it (a failed move is one: its
    stop reason says which joint missed) and the servo error bits seen. How the run stopped
    otherwise (Ctrl-C, SIGTERM, an e-stop, an error, killed before its result) is its stop
    reason, shown as such (``result``), not a fault: the platform did nothing wrong."""
    from stewart_cli.dynamixel.control_table import hardware_error_names

    found = []
    result = recording.result
    if result is not None and result.get("stopped_by") in STOPPED_BY_FAULT:
        found.append(f"stopped by {result.get('stopped_by')}: {result.get('stop_reason')}")
    errors = recording.series(schema.JOINTS_HARDWARE_ERROR)
    if len(errors):
        bits = errors.values.astype(int)
        for joint in range(bits.shape[1]):
            seen = np.flatnonzero(bits[:, joint])
            if len(seen):
                union = int(np.bitwise_or.reduce(bits[seen, joint]))
                found.append(f"joint {joint + 1}: hardware error "
                             f"({', '.join(hardware_error_names(union))}) from "
                             f"{errors.t[seen[0]]:.3f} s, in {len(seen)} samples")
    return found
