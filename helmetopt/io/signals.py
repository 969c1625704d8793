"""Read a measured head-kinematics record from CSV (numpy and the standard library only).

Header columns: ``time_s, ax_g, ay_g, az_g`` (linear acceleration of the head CG in g)
and, optionally, all of ``wx_rad_s, wy_rad_s, wz_rad_s`` (angular velocity in rad/s),
each vector in the SAE J211 head frame (x forward, y right, z down), which the metrics
expect; nothing is converted on reading.
Other columns are ignored; a row with more fields than the header is an error, and so
is a value outside :data:`PLAUSIBLE_MAGNITUDE` (1e300 is no measurement) or a sampling
rate below :data:`MINIMUM_SAMPLE_RATE_HZ` (times in ms, most likely). The sampling must
be uniform (:mod:`helmetopt.metrics.sampling`). A UTF-8 byte-order mark is skipped. Line
numbers in errors count the header as line 1.
"""

import csv
import math
from pathlib import Path

import equinox as eqx
import numpy as np
from jaxtyping import Float

from .._validate import InputError
from ..metrics.sampling import nonuniform_message, nonuniform_step

TIME_COLUMN = "time_s"
LINEAR_ACCEL_COLUMNS = ("ax_g", "ay_g", "az_g")
ANGULAR_VELOCITY_COLUMNS = ("wx_rad_s", "wy_rad_s", "wz_rad_s")
REQUIRED_COLUMNS = (TIME_COLUMN, *LINEAR_ACCEL_COLUMNS)
MINIMUM_ROWS = 3
MINIMUM_SAMPLE_RATE_HZ = 1000.0
"""Head-impact records are sampled at 10 kHz or more (SAE J211 CFC1000 needs it); below
1 kHz the times are most likely in milliseconds."""
PLAUSIBLE_MAGNITUDE = {"time_s": 1e4, "_g": 1e5, "_rad_s": 1e5}
"""Largest magnitude taken per column (by name or unit suffix): far beyond any impact,
short of where squares and integrals overflow."""
UNIT_HINTS = {
    "time_s": "times must be in seconds",
    "_g": "accelerations must be in g, not m/s^2",
    "_rad_s": "angular velocities must be in rad/s, not deg/s",
}


class MeasuredSignal(eqx.Module):
    """One record: times [s], linear acceleration [g] and, if measured, angular velocity [rad/s]."""

    time_s: Float[np.ndarray, " t"]
    linear_accel_g: Float[np.ndarray, "t 3"]
    angular_velocity_rad_s: Float[np.ndarray, "t 3"] | None


def read_signal_csv(path: str | Path) -> MeasuredSignal:
    """Parse ``path``; raise a one-line :class:`InputError` naming the bad file, line or column."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise InputError(f"signal file {str(path)!r} not found; give the path of a CSV file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"cannot read signal file {str(path)!r}: {error}") from None
    if not rows:
        raise InputError(f"{path}: the file is empty; it needs a header {','.join(REQUIRED_COLUMNS)}")
    header = [name.strip() for name in rows[0]]
    missing = [name for name in REQUIRED_COLUMNS if name not in header]
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(missing)}; required: {', '.join(REQUIRED_COLUMNS)} "
            f"(optional: {', '.join(ANGULAR_VELOCITY_COLUMNS)})"
        )
    angular = [name for name in ANGULAR_VELOCITY_COLUMNS if name in header]
    if angular and len(angular) != len(ANGULAR_VELOCITY_COLUMNS):
        absent = [name for name in ANGULAR_VELOCITY_COLUMNS if name not in header]
        raise InputError(
            f"{path}: angular velocity needs all of {', '.join(ANGULAR_VELOCITY_COLUMNS)}; missing {', '.join(absent)}"
        )
    columns = [*REQUIRED_COLUMNS, *angular]
    lines, values = _parse_rows(path, header, columns, rows[1:])
    _require_increasing_time(path, lines, values[:, 0])
    _require_uniform_sampling(path, lines, values[:, 0])
    return MeasuredSignal(values[:, 0], values[:, 1:4], values[:, 4:7] if angular else None)


def _parse_rows(path: Path, header: list[str], columns: list[str], rows: list[list[str]]):
    """File line numbers and the values of ``columns`` of every non-blank data row."""
    positions = [header.index(name) for name in columns]
    lines, values = [], []
    for line, row in enumerate(rows, start=2):
        if not any(field.strip() for field in row):
            continue  # a blank line (e.g. a trailing newline) carries no sample
        if len(row) > len(header):
            raise InputError(
                f"{path}: line {line} has {len(row)} fields, the header {len(header)}; "
                "a stray comma or a shifted column?"
            )
        lines.append(line)
        values.append(
            [
                _number(path, line, name, row[position] if position < len(row) else "")
                for name, position in zip(columns, positions)
            ]
        )
    if len(values) < MINIMUM_ROWS:
        raise InputError(f"{path}: {len(values)} data row(s); at least {MINIMUM_ROWS} are needed")
    return lines, np.array(values, dtype=float)


def _number(path: Path, line: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise InputError(f"{path}: line {line}, column {column}: {text.strip()!r} is not a finite number")
    suffix = next(key for key in PLAUSIBLE_MAGNITUDE if column.endswith(key))
    if abs(value) > PLAUSIBLE_MAGNITUDE[suffix]:
        hint = UNIT_HINTS.get(suffix, "check the units")
        raise InputError(
            f"{path}: line {line}, column {column}: {text.strip()} is beyond {PLAUSIBLE_MAGNITUDE[suffix]:g} "
            f"in magnitude; {hint}"
        )
    return value


def _require_increasing_time(path: Path, lines: list[int], time_s: np.ndarray) -> None:
    steps = np.diff(time_s)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0)) + 1
        raise InputError(
            f"{path}: line {lines[bad]}: time_s {time_s[bad]:g} is not after the previous time "
            f"{time_s[bad - 1]:g}; time must strictly increase"
        )


def _require_uniform_sampling(path: Path, lines: list[int], time_s: np.ndarray) -> None:
    worst = nonuniform_step(time_s)
    if worst is not None:
        raise InputError(f"{path}: line {lines[worst + 1]}: {nonuniform_message(time_s, worst)}")
    rate_hz = (time_s.size - 1) / (time_s[-1] - time_s[0])
    if rate_hz < MINIMUM_SAMPLE_RATE_HZ:
        raise InputError(
            f"{path}: sampled at {rate_hz:.6g} Hz, below {MINIMUM_SAMPLE_RATE_HZ:g} Hz; time_s must be in "
            f"seconds (if these times are milliseconds, divide them by 1000)"
        )
