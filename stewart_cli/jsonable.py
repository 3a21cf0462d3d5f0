"""JSON for what commands and recordings hold: numpy arrays and scalars (their ``tolist``), and
anything else (paths, enums) as its string. Imports nothing, so the CLI can use it at start-up."""

from typing import Any


def json_default(value: Any) -> Any:
    """``default=`` for :func:`json.dumps`."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)
