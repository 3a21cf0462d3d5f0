"""The parts of a sequence's result, for the kinds whose run is a sequence of trials: from
``meta/result``, or from the ``part_done`` events of a run cut short before it wrote one."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from stewart_cli.recording import Recording


def parts_of(result: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The part summaries in a meta/result (dicts only)."""
    if not result or not isinstance(result.get("result"), dict):
        return []
    return [p for p in result["result"].get("parts") or [] if isinstance(p, dict)]


def parts_in(recording: Recording) -> list[dict[str, Any]]:
    """The recording's parts: from its result, else from the parts its events say finished."""
    if recording.result is not None:
        return parts_of(recording.result)
    return [event.data["result"] for event in recording.events()
            if event.data.get("event") == "part_done" and isinstance(event.data.get("result"),
                                                                       dict)]
