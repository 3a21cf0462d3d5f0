"""calibrate_rigid (`stewart calibrate rigid` measuring on the platform): the rigid model's strut
length map fitted by the IK-consistent protocol, reported as what an operator decides on: the
fitted model's home error (at its home joints, and as reached straight after moves: the struts'
memory), the map's slope per strut (mm of strut per degree of joint), and whether it was written
to platform.toml.

The protocol's result (``RigidCalibration.summary()``, inside the visit loop's summary) holds
every round's map and the home errors; anchoring at home moves the offsets only, so the last
round's slopes are the map's. Whether it was written is the command's, after the run:
``meta/result`` → ``written`` and ``file`` (the command keeps the recording open for the
operator's answer); recordings made before say nothing of it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stewart_cli.recording import Recording
from stewart_cli.reports.parts import headline_blocks
from stewart_cli.reports.registry import Headline, KindReport, Section

STRUTS = 6


def calibration_of(result: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The protocol's summary in a meta/result, or None (cut short before it finished)."""
    visits = (result or {}).get("result")
    calibration = visits.get("result") if isinstance(visits, dict) else None
    if not isinstance(calibration, dict) or not calibration.get("rounds"):
        return None
    return calibration


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    calibration = calibration_of(result)
    if calibration is None:
        return None
    assert result is not None  # calibration_of found the protocol's summary in it
    return {"home_error_mm": calibration.get("home_error_mm"),
            "home_error_deg": calibration.get("home_error_deg"),
            "home_after_moves_mm": calibration.get("home_after_moves_mm"),
            "home_after_moves_deg": calibration.get("home_after_moves_deg"),
            "mm_per_deg": calibration["rounds"][-1]["mm_per_deg"],
            "rounds": len(calibration["rounds"]), "written": result.get("written"),
            "file": result.get("file")}


def describe(figures: Headline) -> str:
    home = ("home not seen" if figures["home_error_mm"] is None else
            f"home {figures['home_error_mm']:.2f} mm / {figures['home_error_deg']:.2f} deg")
    if figures["home_after_moves_mm"] is not None:
        home += (f", after moves up to {figures['home_after_moves_mm']:.2f} mm / "
                 f"{figures['home_after_moves_deg']:.2f} deg")
    slopes = figures["mm_per_deg"]
    return f"{home}; {min(slopes):.3f}-{max(slopes):.3f} mm/deg; {written(figures)}"


def written(figures: Headline) -> str:
    """Whether the map went into platform.toml, in words."""
    if figures["written"] is None:
        return "write not recorded"
    return f"written to {figures['file']}" if figures["written"] else "not written (declined)"


def metrics(recording: Recording) -> dict[str, Any]:
    return {"headline": headline(recording.meta, recording.result),
            "calibration": calibration_of(recording.result)}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    """The last round's map per strut: what the anchored map keeps (its slopes) and the fit's
    residual, for `stewart replay`."""
    calibration = figures.get("calibration")
    if calibration is None:
        return None
    last = calibration["rounds"][-1]
    return (f"strut map, round {len(calibration['rounds'])} ({last['samples']} samples; "
            "anchoring at home then moves the offsets only)",
            ["strut", "L(0) (mm)", "mm/deg", "residual rms (mm)"],
            [[strut + 1, last["length_at_zero_mm"][strut], last["mm_per_deg"][strut],
              last["residual_rms_mm"][strut]] for strut in range(STRUTS)])


def section(recordings: Sequence[Recording], out: Path) -> Section:
    blocks = headline_blocks(
        recordings, headline,
        lambda recording, figures: [recording.path.name, figures["rounds"],
                                    figures["home_error_mm"], figures["home_error_deg"],
                                    figures["home_after_moves_mm"],
                                    figures["home_after_moves_deg"], *figures["mm_per_deg"],
                                    written(figures)],
        "The rigid model's strut length map fitted to the poses the camera measured at targets "
        "commanded through the rigid IK, round after round, then anchored at home: the fitted "
        "model's home error (its largest position and rotation component) at its home joints "
        "and as reached straight after moves (the struts' memory), the map's slope per strut, "
        "and whether it was written.",
        ["run", "rounds", "home (mm)", "home (deg)", "after moves (mm)", "after moves (deg)",
         *(f"strut {s + 1} (mm/deg)" for s in range(STRUTS)), "written"], 3)
    return Section(REPORT.title, "\n\n".join(blocks))


REPORT = KindReport(
    kinds=("calibrate_rigid",),
    title="Rigid model calibration",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    table=table,
)
