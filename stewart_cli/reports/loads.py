"""load_test and speed_test (`stewart load-test`, `stewart speed-test`): one run per payload,
each with the camera's pose at home, the top speed along z and in tilt, and (load test) the
share of the raster the platform holds. Reported as the paper's load table: per payload, the
sag against the unloaded run of the same command, the top speed and its loss, the usable share.

Everything is in each run's result (``PayloadResult.summary()``), the sag too: the unloaded
trial runs first and each later trial is given its home. Recordings made before a trial
recorded its sag have it from the unloaded run of the same command in the report (by
:func:`~stewart_cli.experiments.load.sag_mm`, as a trial does) and none in `stewart replay`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stewart_cli.recording import Recording
from stewart_cli.reports import markdown
from stewart_cli.reports.parts import cut_short
from stewart_cli.reports.registry import Headline, KindReport, Section

NOT_RECORDED = "not recorded"  # a trial recorded before trials kept their sag
# goal_missed counts across the verdicts (a servo off its goal, the plate still held or not)
VERDICT_LABELS = {"goal_missed": "  of those, a servo off its goal"}
PAPER = ("The paper: full control space with 2 kg (the working load), half of it with 3.5 kg; "
         "top speed 0.1 m/s unloaded, 0.09 m/s with 2 kg.")


def headline(meta: Mapping[str, Any], result: Mapping[str, Any] | None) -> Headline | None:
    trial = (result or {}).get("result")
    if not isinstance(trial, dict) or "payload_kg" not in trial:
        return None
    home = trial.get("home") or {}
    return {"payload_kg": trial["payload_kg"], "home_z_mm": home.get("z_mm"),
            "sag_mm": trial.get("sag_mm"),
            "top_speed_m_s": trial.get("top_speed_m_s"),
            "tilt_rate_deg_s": trial.get("tilt_rate_deg_s"),
            "usable_fraction": trial.get("usable_fraction"),
            "usable_interval95": trial.get("usable_interval95"),
            "visited": trial.get("visited"), "planned": trial.get("planned")}


def describe(figures: Headline) -> str:
    parts = [f"{figures['payload_kg']:g} kg"]
    if figures.get("sag_mm") is not None:
        parts.append(f"sag {figures['sag_mm']:.2f} mm")
    if figures["top_speed_m_s"] is not None:
        parts.append(f"top speed {figures['top_speed_m_s']:.3f} m/s, tilt "
                     f"{figures['tilt_rate_deg_s']:.1f} deg/s")
    if figures["usable_fraction"] is not None:
        parts.append(f"usable {_share(figures)} of {figures['visited']} poses")
    return ": ".join(parts[:1]) + (": " + ", ".join(parts[1:]) if parts[1:] else "")


def _share(figures: Mapping[str, Any]) -> str:
    low, high = figures["usable_interval95"] or (None, None)
    interval = f" ({100 * low:.0f}-{100 * high:.0f} %)" if low is not None else ""
    return f"{100 * figures['usable_fraction']:.0f} %{interval}"


def metrics(recording: Recording) -> dict[str, Any]:
    return {"headline": headline(recording.meta, recording.result),
            "trial": (recording.result or {}).get("result")}


def table(figures: dict[str, Any]) -> tuple[str, list[str], list[list[Any]]] | None:
    """The trial for `stewart replay`: the home, the sag, the usable share of the raster and
    what kept the rest (a load test), the top speeds (the camera's)."""
    trial, shown = figures.get("trial"), figures.get("headline")
    if not isinstance(trial, dict) or shown is None:
        return None
    rows: list[list[Any]] = [["home z (mm)", shown["home_z_mm"]],
                             ["sag (mm)", NOT_RECORDED if shown["sag_mm"] is None
                              else shown["sag_mm"]]]
    if shown["usable_fraction"] is not None:
        rows.append(["usable share (95 % interval)", _share(shown)])
        rows.append(["raster poses visited", f"{shown['visited']}/{shown['planned']}"])
        rows += [[VERDICT_LABELS.get(verdict, f"  {verdict.replace('_', ' ')}"), count]
                 for verdict, count in (trial.get("verdicts") or {}).items()]
    rows += [[key, trial[key]] for key in trial if key.endswith(("_m_s", "_deg_s"))]
    return f"{trial['payload_kg']:g} kg trial", ["figure", "value"], rows


def section(recordings: Sequence[Recording], out: Path) -> Section:
    from stewart_cli.experiments.load import sag_mm  # the runner's imports: not for a listing

    trials = [(r, headline(r.meta, r.result)) for r in recordings]
    unloaded: dict[str | None, Headline] = {}
    for recording, figures in trials:
        if figures is not None and figures["payload_kg"] == 0.0:
            unloaded.setdefault(recording.meta.get("command_line"), figures)
    rows = []
    for recording, figures in sorted(
            ((r, f) for r, f in trials if f is not None),
            key=lambda rf: (str(rf[0].meta.get("command_line")), rf[1]["payload_kg"])):
        reference = unloaded.get(recording.meta.get("command_line"))
        sag, loss = figures["sag_mm"], None
        if sag is None and reference is not None:  # recorded before trials kept their sag
            sag = sag_mm(reference["home_z_mm"], figures["home_z_mm"])
        if reference is not None and reference["top_speed_m_s"] and figures["top_speed_m_s"]:
            loss = 100.0 * (1.0 - figures["top_speed_m_s"] / reference["top_speed_m_s"])
        rows.append([recording.path.name, recording.meta.get("kind"), figures["payload_kg"],
                     figures["home_z_mm"], sag, figures["top_speed_m_s"], loss,
                     figures["tilt_rate_deg_s"],
                     _share(figures) if figures["usable_fraction"] is not None else None,
                     f"{figures['visited']}/{figures['planned']}" if figures["planned"] else None])
    blocks = ["Per payload (kg on top of the plate and fence): the camera's z at home, the sag "
              "against the unloaded run of the same command, the top speed along z and its "
              "loss against unloaded, the fastest tilt, and the share of the raster visited "
              "that the platform held (standing, no strut buckled, no servo error; 95 % "
              "interval). " + PAPER,
              markdown.table(["run", "kind", "payload (kg)", "home z (mm)", "sag (mm)",
                              "top speed (m/s)", "speed loss (%)", "tilt rate (deg/s)",
                              "usable share", "poses"], rows, 3)]
    blocks += cut_short([r.path.name for r, f in trials if f is None])
    return Section(REPORT.title, "\n\n".join(blocks))


REPORT = KindReport(
    kinds=("load_test", "speed_test"),
    title="Load and speed",
    headline=headline,
    describe=describe,
    metrics=metrics,
    section=section,
    table=table,
)
