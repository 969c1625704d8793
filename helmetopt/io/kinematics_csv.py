"""Write a test's head kinematics as a CSV record that ``helmetopt metrics --csv`` reads
back (:mod:`helmetopt.io.signals`) and an FE brain model can be driven with.

One file per test, named ``{location}_{speed:g}.csv`` (``F_9.3.csv``); columns
``time_s, ax_g, ay_g, az_g, wx_rad_s, wy_rad_s, wz_rad_s, alphax_rad_s2, alphay_rad_s2,
alphaz_rad_s2`` in SAE J211 head axes (x forward, y right, z down), every value written
with 17 significant digits, so that reading the file back gives the same floats.
"""

from pathlib import Path

import numpy as np

from .._atomic import write_text_atomic
from .._schema import require_identifier
from .signals import ANGULAR_ACCEL_COLUMNS, ANGULAR_VELOCITY_COLUMNS, LINEAR_ACCEL_COLUMNS, TIME_COLUMN

KINEMATICS_COLUMNS = (TIME_COLUMN, *LINEAR_ACCEL_COLUMNS, *ANGULAR_VELOCITY_COLUMNS, *ANGULAR_ACCEL_COLUMNS)


def kinematics_file_name(location: str, speed_m_s: float) -> str:
    """``{location}_{speed:g}.csv``; a location that is not an identifier (a ``/`` or
    ``..`` in it) is refused."""
    return f"{require_identifier('kinematics CSV: location name', location)}_{speed_m_s:g}.csv"


def write_kinematics_csv(path: str | Path, kinematics, index: int | None = None) -> None:
    """Write one record of ``kinematics`` (a
    :class:`~helmetopt.scenarios.matrix.HeadKinematics`; ``index`` picks a test of a
    batched one) to ``path``, atomically."""

    def column_block(values):
        values = np.asarray(values)
        return values if index is None else values[index]

    table = np.column_stack(
        [
            column_block(kinematics.time_s),
            column_block(kinematics.linear_accel_g),
            column_block(kinematics.angular_velocity_rad_s),
            column_block(kinematics.angular_accel_rad_s2),
        ]
    )
    lines = [",".join(KINEMATICS_COLUMNS)] + [",".join(f"{value:.17g}" for value in row) for row in table]
    write_text_atomic(path, "\n".join(lines) + "\n")
