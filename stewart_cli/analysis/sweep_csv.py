"""Sweeps as CSV: columns ``freq_hz,t_s,command,response``, one block of rows per frequency.

The format a spreadsheet, a logger or another lab's script can write. Extra columns are ignored
(loggers add their own); every problem is one :class:`ConfigError` line
``file:line: column: problem`` so an operator can open the file at the right place.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stewart_cli.analysis.sweep import Sweep, SweepBlock, UnanalysableSweep, find_defect
from stewart_cli.errors import ConfigError

if TYPE_CHECKING:
    from _csv import _reader

COLUMNS = ("freq_hz", "t_s", "command", "response")
# what to do with a sample the sensor missed: the fit reads every row at its own time stamp
DROP_THE_ROW = "; leave out the rows of samples not measured (the time stamps may have gaps)"
WHOLE_FILE = "(file)"


@dataclass
class _Rows:
    """The rows of one frequency as read, with their line numbers for messages."""

    frequency: float
    lines: list[int] = field(default_factory=list)
    values: list[tuple[float, float, float]] = field(default_factory=list)

    def block(self) -> SweepBlock:
        t, command, response = np.array(self.values, dtype=float).T
        return SweepBlock(self.frequency, t, command, response)


def load_sweep_csv(path: Path) -> Sweep:
    """Read and check a sweep; the name is the file's stem (it labels the axis)."""
    text = _read_text(path)
    reader = csv.reader(io.StringIO(text))
    try:
        header = next((row for row in reader if any(cell.strip() for cell in row)), None)
        if header is None:
            raise _error(path, 1, WHOLE_FILE, "the file is empty; expected a header line "
                                              f"{','.join(COLUMNS)}")
        positions = _positions(path, reader.line_num, header)
        blocks = _read_blocks(path, reader, positions)
    except csv.Error as exc:
        raise _error(path, reader.line_num, WHOLE_FILE, f"not valid CSV: {exc}") from None
    if not blocks:
        raise _error(path, reader.line_num + 1, WHOLE_FILE, "no data rows after the header",
                     UnanalysableSweep)
    if len(blocks) == 1:
        rows = blocks[0]
        raise _error(path, rows.lines[0], "freq_hz", f"only one frequency ({rows.frequency:g} "
                                                     "Hz); a sweep needs two or more",
                     UnanalysableSweep)
    checked = []
    for rows in blocks:
        block = rows.block()
        if (defect := find_defect(block)) is not None:
            raise _error(path, rows.lines[defect.index], defect.column, defect.problem)
        checked.append(block)
    return Sweep(path.stem, tuple(sorted(checked, key=lambda b: b.frequency)))


def write_sweep_csv(sweep: Sweep, path: Path) -> None:
    """The inverse of :func:`load_sweep_csv`, at full float precision."""
    with path.open("w", newline="", encoding="utf-8") as out:
        writer = csv.writer(out)
        writer.writerow(COLUMNS)
        for block in sweep.blocks:
            writer.writerows([block.frequency, *row]
                             for row in zip(block.t.tolist(), block.command.tolist(),
                                            block.response.tolist(), strict=True))


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{path}: sweep file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the sweep file: {exc.strerror}") from None
    if (nul := data.find(b"\0")) >= 0:
        raise _error(path, _line_at(data, nul), WHOLE_FILE, "binary data (a NUL byte), "
                                                            "not CSV text")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise _error(path, _line_at(data, exc.start), WHOLE_FILE,
                     f"not UTF-8 text (byte 0x{data[exc.start]:02x}), not CSV text") from None


def _positions(path: Path, line: int, header: list[str]) -> tuple[int, ...]:
    names = [cell.strip() for cell in header]
    for column in COLUMNS:
        if column not in names:
            raise _error(path, line, column, "required column is missing (the header needs "
                                             f"{','.join(COLUMNS)})")
    return tuple(names.index(column) for column in COLUMNS)


def _read_blocks(path: Path, reader: _reader, positions: tuple[int, ...]) -> list[_Rows]:
    """Group contiguous rows by frequency; a frequency coming back is an error (mixed data)."""
    blocks: list[_Rows] = []
    seen: set[float] = set()
    for row in reader:
        if not any(cell.strip() for cell in row):
            continue
        line = reader.line_num
        frequency, *values = (_number(path, line, row, column, position)
                              for column, position in zip(COLUMNS, positions, strict=True))
        if frequency <= 0:
            raise _error(path, line, "freq_hz", f"must be positive (got {frequency:g})")
        if not blocks or blocks[-1].frequency != frequency:
            if frequency in seen:
                raise _error(path, line, "freq_hz", f"{frequency:g} Hz appears again after "
                                                    "another frequency; keep each frequency's "
                                                    "rows together")
            seen.add(frequency)
            blocks.append(_Rows(frequency))
        blocks[-1].lines.append(line)
        blocks[-1].values.append(tuple(values))
    return blocks


def _number(path: Path, line: int, row: list[str], column: str, position: int) -> float:
    cell = row[position].strip() if position < len(row) else ""
    if not cell:
        raise _error(path, line, column, f"missing value{DROP_THE_ROW}")
    try:
        value = float(cell)
    except ValueError:
        raise _error(path, line, column, f"not a number (got {cell[:40]!r})") from None
    if not math.isfinite(value):
        raise _error(path, line, column, f"not a finite number (got {cell!r}){DROP_THE_ROW}")
    return value


def _line_at(data: bytes, offset: int) -> int:
    return data.count(b"\n", 0, offset) + 1


def _error(path: Path, line: int, column: str, problem: str,
           kind: type[ConfigError] = ConfigError) -> ConfigError:
    return kind(f"{path}:{line}: {column}: {problem}")
