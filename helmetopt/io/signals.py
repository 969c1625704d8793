"""Read a measured head-kinematics record from CSV (numpy and the standard library only).

Header columns: ``time_s, ax_g, ay_g, az_g`` (linear acceleration of the head CG in g)
and, optionally, all of ``wx_rad_s, wy_rad_s, wz_rad_s`` (angular velocity in rad/s) and,
with them, optionally all of ``alphax_rad_s2, alphay_rad_s2, alphaz_rad_s2`` (angular
acceleration in rad/s^2; :func:`helmetopt.io.kinematics_csv.write_kinematics_csv` writes
every column), each vector in the SAE J211 head frame (x forward, y right, z down), which the metrics
expect; nothing is converted on reading.
Other columns are ignored; a row with more fields than the header is an error, and so
is a value outside its column's bound (:data:`COLUMN_BOUNDS`: 1e300 is no measurement)
or a sample interval outside :data:`SAMPLE_INTERVAL` (times in ms, most likely, or
picoseconds). The sampling must be uniform (:mod:`helmetopt.metrics.sampling`). Read by
:mod:`helmetopt.io.csv_table` (byte-order mark skipped; errors name the line, the
header being line 1, and the column; a large file reports its progress).
"""

import dataclasses
from pathlib import Path

import equinox as eqx
import numpy as np
from jaxtyping import Float

from .._schema import Bound
from .._validate import InputError
from ..metrics.sampling import nonuniform_message, nonuniform_step
from .csv_table import CsvColumn, missing_columns, read_table

TIME_COLUMN = "time_s"
LINEAR_ACCEL_COLUMNS = ("ax_g", "ay_g", "az_g")
ANGULAR_VELOCITY_COLUMNS = ("wx_rad_s", "wy_rad_s", "wz_rad_s")
ANGULAR_ACCEL_COLUMNS = ("alphax_rad_s2", "alphay_rad_s2", "alphaz_rad_s2")
REQUIRED_COLUMNS = (TIME_COLUMN, *LINEAR_ACCEL_COLUMNS)
MINIMUM_ROWS = 3
_MAGNITUDE = "far beyond any impact, short of where squares and integrals overflow"
COLUMN_BOUNDS = {
    "time_s": CsvColumn("time_s", Bound(-1e4, 1e4, "s", "numeric", _MAGNITUDE), "times must be in seconds"),
    "_g": CsvColumn("_g", Bound(-1e5, 1e5, "g", "physical", _MAGNITUDE), "accelerations must be in g, not m/s^2"),
    "_rad_s": CsvColumn(
        "_rad_s", Bound(-1e5, 1e5, "rad/s", "physical", _MAGNITUDE), "angular velocities must be in rad/s, not deg/s"
    ),
    "_rad_s2": CsvColumn(
        "_rad_s2",
        Bound(-1e8, 1e8, "rad/s^2", "physical", _MAGNITUDE),
        "angular accelerations must be in rad/s^2, not deg/s^2",
    ),
}
"""Each column's bound, by name or unit suffix (the longest suffix that matches)."""
SAMPLE_INTERVAL = Bound(
    1e-7,
    1e-3,
    "s",
    "physical",
    "head-impact records are sampled at 1 kHz to 1 MHz (SAE J211 CFC1000 needs 10 kHz); an interval over "
    "1 ms is most likely times in milliseconds, one under 0.1 us times in microseconds",
)
"""The sample interval of a record."""


def signal_column(name: str) -> CsvColumn:
    """The :class:`CsvColumn` of the record column ``name``."""
    suffix = max((key for key in COLUMN_BOUNDS if name.endswith(key)), key=len)
    return dataclasses.replace(COLUMN_BOUNDS[suffix], name=name)


class MeasuredSignal(eqx.Module):
    """One record: times [s], linear acceleration [g] and, if measured, angular velocity
    [rad/s] and angular acceleration [rad/s^2]."""

    time_s: Float[np.ndarray, " t"]
    linear_accel_g: Float[np.ndarray, "t 3"]
    angular_velocity_rad_s: Float[np.ndarray, "t 3"] | None
    angular_accel_rad_s2: Float[np.ndarray, "t 3"] | None = None


def read_signal_csv(path: str | Path, progress=None) -> MeasuredSignal:
    """Parse ``path``; raise a one-line :class:`InputError` naming the bad file, line or
    column. ``progress(line)`` hears the size, expected time and progress of a large file."""
    path = Path(path)
    table = read_table(path, "signal file", lambda header: _columns(path, header), progress)
    values, lines = table.values, table.lines
    if len(values) < MINIMUM_ROWS:
        raise InputError(f"{path}: {len(values)} data row(s); at least {MINIMUM_ROWS} are needed")
    _require_increasing_time(path, lines, values[:, 0])
    _require_uniform_sampling(path, lines, values[:, 0])
    angular, accel = values.shape[1] >= 7, values.shape[1] == 10
    return MeasuredSignal(
        values[:, 0], values[:, 1:4], values[:, 4:7] if angular else None, values[:, 7:10] if accel else None
    )


def _columns(path: Path, header: list[str]) -> list[CsvColumn]:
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
    return [signal_column(name) for name in (*REQUIRED_COLUMNS, *angular, *accel)]


def _optional_group(path: Path, header: list[str], columns: tuple[str, ...], what: str) -> list[str]:
    present = [name for name in columns if name in header]
    if present and len(present) != len(columns):
        absent = missing_columns(header, columns)
        raise InputError(f"{path}: {what} needs all of {', '.join(columns)}; missing {', '.join(absent)}")
    return present


def _require_increasing_time(path: Path, lines: np.ndarray, time_s: np.ndarray) -> None:
    steps = np.diff(time_s)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0)) + 1
        raise InputError(
            f"{path}: line {lines[bad]}: time_s {time_s[bad]:g} is not after the previous time "
            f"{time_s[bad - 1]:g}; time must strictly increase"
        )


def _require_uniform_sampling(path: Path, lines: np.ndarray, time_s: np.ndarray) -> None:
    worst = nonuniform_step(time_s)
    if worst is not None:
        raise InputError(f"{path}: line {lines[worst + 1]}: {nonuniform_message(time_s, worst)}")
    interval_s = (time_s[-1] - time_s[0]) / (time_s.size - 1)
    if not SAMPLE_INTERVAL.holds(interval_s):
        raise InputError(
            f"{path}: sample interval {interval_s:.6g} s is outside {SAMPLE_INTERVAL.text()} "
            f"({SAMPLE_INTERVAL.basis}: {SAMPLE_INTERVAL.why}); time_s must be in seconds"
        )
