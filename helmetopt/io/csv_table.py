"""The one CSV reader of helmetopt's measured records (head kinematics, pad drop tests).

A UTF-8 byte-order mark is skipped (spreadsheets write one), header names are stripped,
blank rows carry no sample, and every error is one line naming the file, the line (the
header is line 1) and, for a value, the column. Standard library and NumPy only.
"""

import csv
import math
from pathlib import Path

import numpy as np

from .._validate import InputError


def read_rows(path: str | Path, what: str) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """The header of the CSV file at ``path`` (``[]`` for an empty file) and its
    non-blank data rows, each with its line number. ``what`` names the file in errors
    (``"signal file"``). A row with more fields than the header is an error."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise InputError(f"{what} {str(path)!r} not found; give the path of a CSV file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"cannot read {what} {str(path)!r}: {error}") from None
    header = [name.strip() for name in rows[0]] if rows else []
    data = []
    for line, row in enumerate(rows[1:], start=2):
        if not any(field.strip() for field in row):
            continue  # a blank line (e.g. a trailing newline) carries no sample
        if len(row) > len(header):
            raise InputError(
                f"{path}: line {line} has {len(row)} fields, the header {len(header)}; "
                "a stray comma or a shifted column?"
            )
        data.append((line, row))
    return header, data


def missing_columns(header: list[str], wanted) -> list[str]:
    """The names of ``wanted`` that ``header`` lacks."""
    return [name for name in wanted if name not in header]


def column_values(
    path: str | Path, header: list[str], rows: list[tuple[int, list[str]]], columns, check=None
) -> np.ndarray:
    """The finite numbers of ``columns`` (header names, all present) in every row, as an
    array [rows, columns]. ``check(column, value)`` may return a reason to refuse a
    value (an implausible magnitude), which the error quotes with the line."""
    positions = [header.index(name) for name in columns]
    values = np.empty((len(rows), len(positions)))
    for r, (line, row) in enumerate(rows):
        for c, (name, position) in enumerate(zip(columns, positions)):
            text = row[position] if position < len(row) else ""
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise InputError(f"{path}: line {line}, column {name}: {text.strip()!r} is not a finite number")
            if check is not None and (reason := check(name, value)) is not None:
                raise InputError(f"{path}: line {line}, column {name}: {text.strip()} {reason}")
            values[r, c] = value
    return values
