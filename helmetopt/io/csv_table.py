"""The one CSV reader of helmetopt's measured records (head kinematics, pad drop tests).

A UTF-8 byte-order mark is skipped (spreadsheets write one), header names are stripped,
blank rows carry no sample, and every error is one line naming the file, the line (the
header is line 1) and, for a value, the column. Only a regular file of at most
:data:`MAX_CSV_BYTES` is read; it is read in chunks of :data:`CHUNK_ROWS` rows into
float arrays (memory bounded by the numbers kept, not the text), and a file over
:data:`LARGE_BYTES` gets a line up front with its size and the expected time, then its
progress, through the caller's ``progress`` (the command line's stderr). Standard
library and NumPy only.
"""

import csv
import dataclasses
import io
import math
import time
from pathlib import Path

import numpy as np

from .._schema import Bound, regular_file
from .._validate import InputError

MAX_CSV_BYTES = 2**31
"""Largest CSV record read [bytes] (numeric: 2 GiB of text is 2e7 rows, ~1 GB of floats)."""
LARGE_BYTES = 8 * 2**20
"""From this size [bytes] on, the reader says up front how long it will take."""
READ_RATE_BYTES_S = 6e6
"""Text read per second on one core, for the up-front estimate (measured: a
10^6-row record of 62 MiB in 10 s on a shared two-core host)."""
CHUNK_ROWS = 1 << 16
PROGRESS_EVERY_S = 2.0


@dataclasses.dataclass(frozen=True)
class CsvColumn:
    """A column of a CSV record: its header ``name``, the ``bound`` each value must lie
    in (with its unit and reason) and the ``hint`` a value outside gets (a unit slip)."""

    name: str
    bound: Bound
    hint: str = "check the units"


@dataclasses.dataclass(frozen=True)
class CsvTable:
    """A record's selected columns: ``values`` [rows, columns] and, per row, the file's
    ``lines`` (the header is line 1), for error messages."""

    header: list[str]
    values: np.ndarray
    lines: np.ndarray


def read_table(path: str | Path, what: str, select, progress=None) -> CsvTable:
    """Read the CSV file at ``path``: ``select(header)`` gives the :class:`CsvColumn` s
    to keep (or raises :class:`InputError` if columns are missing); ``what`` names the
    file in errors (``"signal file"``); ``progress(line)`` hears about a large file.
    A row with more fields than the header is an error."""
    path = Path(path)
    size = regular_file(path, what, MAX_CSV_BYTES, "give the path of a CSV file")
    report = _Progress(path, size, progress)
    try:
        with path.open("rb") as raw, io.TextIOWrapper(raw, encoding="utf-8-sig", newline="") as text:
            rows = csv.reader(text)
            first = next(rows, None)
            header = [name.strip() for name in first] if first else []
            columns = select(header)
            positions = [header.index(c.name) for c in columns]
            chunks, lines, chunk, chunk_lines = [], [], [], []
            for line, row in enumerate(rows, start=2):
                if not any(field.strip() for field in row):
                    continue  # a blank line (e.g. a trailing newline) carries no sample
                if len(row) > len(header):
                    raise InputError(
                        f"{path}: line {line} has {len(row)} fields, the header {len(header)}; "
                        "a stray comma or a shifted column?"
                    )
                chunk.append([row[p] if p < len(row) else "" for p in positions])
                chunk_lines.append(line)
                if len(chunk) == CHUNK_ROWS:
                    chunks.append(_convert(path, columns, chunk, chunk_lines))
                    lines.append(np.asarray(chunk_lines, dtype=np.int64))
                    chunk, chunk_lines = [], []
                    report(raw.tell(), line)
            if chunk:
                chunks.append(_convert(path, columns, chunk, chunk_lines))
                lines.append(np.asarray(chunk_lines, dtype=np.int64))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"cannot read {what} {str(path)!r}: {error}") from None
    report.done()
    values = np.concatenate(chunks) if chunks else np.empty((0, len(columns)))
    return CsvTable(header, values, np.concatenate(lines) if lines else np.empty(0, dtype=np.int64))


def _convert(path: Path, columns, chunk: list[list[str]], lines: list[int]) -> np.ndarray:
    """The chunk's cells as floats, each finite and in its column's bound."""
    try:
        values = np.array(chunk, dtype=float)
    except ValueError:
        values = np.array([[_cell(text) for text in row] for row in chunk])
    bad = ~np.isfinite(values)
    low = np.asarray([c.bound.low for c in columns])
    high = np.asarray([c.bound.high for c in columns])
    outside = bad | (values < low) | (values > high)
    if outside.any():
        r = int(np.argmax(outside.any(axis=1)))
        c = int(np.argmax(outside[r]))
        column, text = columns[c], chunk[r][c].strip()
        where = f"{path}: line {lines[r]}, column {column.name}:"
        if bad[r, c]:
            raise InputError(f"{where} {text!r} is not a finite number")
        raise InputError(
            f"{where} {text} is outside {column.bound.text()} ({column.bound.basis}: {column.bound.why}); {column.hint}"
        )
    return values


def _cell(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


class _Progress:
    """Lines about a large read: its size and expected time up front, then how far it
    got every :data:`PROGRESS_EVERY_S` seconds."""

    def __init__(self, path: Path, size: int, say):
        self.say = say if size >= LARGE_BYTES else None
        self.size, self.path, self.start, self.last = size, path, time.perf_counter(), time.perf_counter()
        if self.say is not None:
            self.say(
                f"reading {path}: {size / 2**20:.0f} MiB, expect about {size / READ_RATE_BYTES_S:.0f} s "
                f"(progress every {PROGRESS_EVERY_S:g} s)"
            )

    def __call__(self, position: int, line: int) -> None:
        now = time.perf_counter()
        if self.say is None or now - self.last < PROGRESS_EVERY_S:
            return
        self.last = now
        self.say(f"reading {self.path}: {position / self.size:.0%}, line {line:,}, {now - self.start:.0f} s")

    def done(self) -> None:
        if self.say is not None:
            self.say(f"read {self.path} in {time.perf_counter() - self.start:.1f} s")


def missing_columns(header: list[str], wanted) -> list[str]:
    """The names of ``wanted`` that ``header`` lacks."""
    return [name for name in wanted if name not in header]
