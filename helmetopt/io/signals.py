"""Read a measured head-kinematics record from CSV (numpy and the standard library only).

Header columns: ``time_s, ax_g, ay_g, az_g`` (linear acceleration of the head CG in g)
and, optionally, all of ``wx_rad_s, wy_rad_s, wz_rad_s`` (angular velocity in rad/s) and,
with them, optionally all of ``alphax_rad_s2, alphay_rad_s2, alphaz_rad_s2`` (angular
acceleration in rad/s^2; :func:`helmetopt.io.kinematics_csv.write_kinematics_csv` writes
every column), each vector in the SAE J211 head frame (x forward, y right, z down), which the metrics
expect; nothing is converted on reading.
Other columns are ignored; a row with more fields than the header is an error, and so
is a value outside :data:`PLAUSIBLE_MAGNITUDE` (1e300 is no measurement) or a sampling
rate below :data:`MINIMUM_SAMPLE_RATE_HZ` (times in ms, most likely). The sampling must
be uniform (:mod:`helmetopt.metrics.sampling`). Read by :mod:`helmetopt.io.csv_table`
(byte-order mark skipped; errors name the line, the header being line 1, and the column).
"""

from pathlib import Path

import equinox as eqx
import numpy as np
from jaxtyping import Float

from .._validate import InputError
from ..metrics.sampling import nonuniform_message, nonuniform_step
from .csv_table import column_values, missing_columns, read_rows

TIME_COLUMN = "time_s"
LINEAR_ACCEL_COLUMNS = ("ax_g", "ay_g", "az_g")
ANGULAR_VELOCITY_COLUMNS = ("wx_rad_s", "wy_rad_s", "wz_rad_s")
ANGULAR_ACCEL_COLUMNS = ("alphax_rad_s2", "alphay_rad_s2", "alphaz_rad_s2")
REQUIRED_COLUMNS = (TIME_COLUMN, *LINEAR_ACCEL_COLUMNS)
MINIMUM_ROWS = 3
MINIMUM_SAMPLE_RATE_HZ = 1000.0
"""Head-impact records are sampled at 10 kHz or more (SAE J211 CFC1000 needs it); below
1 kHz the times are most likely in milliseconds."""
PLAUSIBLE_MAGNITUDE = {"time_s": 1e4, "_g": 1e5, "_rad_s": 1e5, "_rad_s2": 1e8}
"""Largest magnitude taken per column (by name or unit suffix): far beyond any impact,
short of where squares and integrals overflow."""
UNIT_HINTS = {
    "time_s": "times must be in seconds",
    "_g": "accelerations must be in g, not m/s^2",
    "_rad_s": "angular velocities must be in rad/s, not deg/s",
    "_rad_s2": "angular accelerations must be in rad/s^2, not deg/s^2",
}


class MeasuredSignal(eqx.Module):
    """One record: times [s], linear acceleration [g] and, if measured, angular velocity
    [rad/s] and angular acceleration [rad/s^2]."""

    time_s: Float[np.ndarray, " t"]
    linear_accel_g: Float[np.ndarray, "t 3"]
    angular_velocity_rad_s: Float[np.ndarray, "t 3"] | None
    angular_accel_rad_s2: Float[np.ndarray, "t 3"] | None = None


def read_signal_csv(path: str | Path) -> MeasuredSignal:
    """Parse ``path``; raise a one-line :class:`InputError` naming the bad file, line or column."""
    path = Path(path)
    header, rows = read_rows(path, "signal file")
    if not header:
        raise InputError(f"{path}: the file is empty; it needs a header {','.join(REQUIRED_COLUMNS)}")
    missing = missing_columns(header, REQUIRED_COLUMNS)
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(missing)}; required: {', '.join(REQUIRED_COLUMNS)} "
            f"(optional: {', '.join(ANGULAR_VELOCITY_COLUMNS)})"
        )
    angular = _optional_group(path, header, ANGULAR_VELOCITY_COLUMNS, "angular velocity")
    accel = _optional_group(path, header, ANGULAR_ACCEL_COLUMNS, "angular acceleration")
    if accel and not angular:
        raise InputError(
            f"{path}: angular acceleration columns need the angular velocity ones "
            f"({', '.join(ANGULAR_VELOCITY_COLUMNS)})"
        )
    values = column_values(path, header, rows, [*REQUIRED_COLUMNS, *angular, *accel], _implausible)
    if len(values) < MINIMUM_ROWS:
        raise InputError(f"{path}: {len(values)} data row(s); at least {MINIMUM_ROWS} are needed")
    lines = [line for line, _ in rows]
    _require_increasing_time(path, lines, values[:, 0])
    _require_uniform_sampling(path, lines, values[:, 0])
    return MeasuredSignal(
        values[:, 0], values[:, 1:4], values[:, 4:7] if angular else None, values[:, 7:10] if accel else None
    )


def _optional_group(path: Path, header: list[str], columns: tuple[str, ...], what: str) -> list[str]:
    present = [name for name in columns if name in header]
    if present and len(present) != len(columns):
        absent = missing_columns(header, columns)
        raise InputError(f"{path}: {what} needs all of {', '.join(columns)}; missing {', '.join(absent)}")
    return present


def _implausible(column: str, value: float) -> str | None:
    # The longest matching suffix: "_rad_s2" before "_rad_s".
    suffix = max((key for key in PLAUSIBLE_MAGNITUDE if column.endswith(key)), key=len)
    if abs(value) <= PLAUSIBLE_MAGNITUDE[suffix]:
        return None
    return f"is beyond {PLAUSIBLE_MAGNITUDE[suffix]:g} in magnitude; {UNIT_HINTS.get(suffix, 'check the units')}"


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
