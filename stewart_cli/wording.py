"""Counts said in words: "1 trial", "2 trials". The CLI's lines and the reports' headlines
name how many of something there were, and "1 trials" reads as a bug."""

from __future__ import annotations


def plural(count: int, noun: str, nouns: str | None = None) -> str:
    """``count`` and ``noun``, in the plural (``nouns``, or ``noun`` + s) unless it is 1."""
    return f"{count} {noun if count == 1 else nouns or noun + 's'}"
