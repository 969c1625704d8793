"""Read a measured pad drop test from CSV and reconstruct the pad's stroke.

Columns ``time_s, accel_m_s2, force_N`` (read by :mod:`helmetopt.io.csv_table`: a
byte-order mark is skipped; errors name the line, the header being line 1, and the
column): time [s] from first contact, the dropped mass's deceleration [m/s^2] (positive
while the pad pushes it back) and the plate force [N]. As in the paper (docs/model.md
section 4): a 4th-order Butterworth low-pass at 300 Hz, zero phase, then the
acceleration integrated twice from the impact speed v0 to the stroke (trapezoids).
Numpy and the standard library only, plus helmetopt's filters.
"""

from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._schema import Bound
from .._validate import InputError, require_positive
from ..metrics.filters import butterworth_lowpass
from ..metrics.sampling import uniform_sample_interval_s
from ..optimize.pad_fit import ForceSamples
from .csv_table import CsvColumn, missing_columns, read_table

COLUMNS = ("time_s", "accel_m_s2", "force_N")
PAPER_CUTOFF_HZ = 300.0
PAPER_FILTER_ORDER = 4
_MAGNITUDE = "beyond any drop test, short of where filtering and integrating overflow"
COLUMN_BOUNDS = {
    "time_s": Bound(-1e4, 1e4, "s", "numeric", _MAGNITUDE),
    "accel_m_s2": Bound(-1e9, 1e9, "m/s^2", "physical", _MAGNITUDE),
    "force_N": Bound(-1e9, 1e9, "N", "physical", _MAGNITUDE),
}
"""Each column's bound."""
SAMPLE_INTERVAL = Bound(
    1e-7,
    1e-3,
    "s",
    "physical",
    "drop tests are sampled at 10 kHz (the paper) to 10 MHz; the 300 Hz filter needs over 600 Hz",
)


class DropRecord(eqx.Module):
    """A filtered drop record with the reconstructed stroke [m] and stroke rate [m/s],
    and the low-pass filter it went through (sample rate and cutoff [Hz])."""

    time_s: Float[Array, " t"]
    force_N: Float[Array, " t"]
    stroke_m: Float[Array, " t"]
    stroke_rate_m_s: Float[Array, " t"]
    sample_rate_hz: Float[Array, ""]
    cutoff_hz: float = eqx.field(static=True)

    def filtered(self, signal: Float[Array, " t"]) -> Float[Array, " t"]:
        """``signal`` through the same zero-phase Butterworth as the record."""
        return butterworth_lowpass(signal, self.sample_rate_hz, self.cutoff_hz, PAPER_FILTER_ORDER)

    def force_samples(self) -> ForceSamples:
        """The arrays :func:`helmetopt.optimize.pad_fit.fit_pad` fits to."""
        return ForceSamples(
            self.stroke_m, self.stroke_rate_m_s, self.force_N, self.sample_rate_hz, self.cutoff_hz, PAPER_FILTER_ORDER
        )


def read_drop_csv(
    path: str | Path, columns: dict[str, str] | None = None, progress=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three columns of a drop-test CSV; one-line :class:`InputError` on bad input.
    ``columns`` maps a name of :data:`COLUMNS` to the file's header for it (e.g.
    ``{"time_s": "t"}``); the values are read as they are, in the units the names say,
    each within :data:`COLUMN_BOUNDS` (the sample interval, once the times are in
    seconds: :func:`require_sample_interval`). ``progress(line)`` hears about a large file."""
    wanted = [(columns or {}).get(name, name) for name in COLUMNS]

    def select(header):
        missing = missing_columns(header, wanted)
        if missing:
            raise InputError(
                f"{path}: missing column(s) {', '.join(missing)}; required: {', '.join(wanted)} "
                f"(the file has {', '.join(header) or 'no header'})"
            )
        return [CsvColumn(given, COLUMN_BOUNDS[name]) for name, given in zip(COLUMNS, wanted)]

    values = read_table(path, "drop-test file", select, progress).values
    if values.shape[0] < 8:
        raise InputError(
            f"{path}: only {values.shape[0]} rows; a drop record needs many samples (the paper used 10 kHz)"
        )
    return values[:, 0], values[:, 1], values[:, 2]


def require_sample_interval(path, time_s: np.ndarray) -> None:
    """:class:`InputError` unless the mean step of ``time_s`` [s] is in :data:`SAMPLE_INTERVAL`."""
    time_s = np.asarray(time_s)
    interval_s = (time_s[-1] - time_s[0]) / (time_s.size - 1)
    if not SAMPLE_INTERVAL.holds(interval_s):
        raise InputError(
            f"{path}: sample interval {interval_s:.6g} s is outside {SAMPLE_INTERVAL.text()} "
            f"({SAMPLE_INTERVAL.basis}: {SAMPLE_INTERVAL.why}); give the times' unit with --time-unit"
        )


def reconstruct_drop(
    time_s, accel_m_s2, force_N, impact_speed_m_s: float, cutoff_hz: float = PAPER_CUTOFF_HZ
) -> DropRecord:
    """Filter both signals and integrate the deceleration from ``impact_speed_m_s``
    [m/s] to the stroke rate and the stroke."""
    require_positive("impact speed [m/s]", impact_speed_m_s, "give the speed at first contact, sqrt(2 g h)")
    time = jnp.asarray(time_s, dtype=float)
    step = uniform_sample_interval_s(time)
    rate_hz = 1.0 / step
    unfiltered = DropRecord(time, jnp.asarray(force_N, dtype=float), time, time, rate_hz, float(cutoff_hz))
    accel = unfiltered.filtered(jnp.asarray(accel_m_s2, dtype=float))
    rate = impact_speed_m_s - _cumulative_trapezoid(accel, step)
    stroke = _cumulative_trapezoid(rate, step)
    return DropRecord(time, unfiltered.filtered(unfiltered.force_N), stroke, rate, rate_hz, float(cutoff_hz))


def _cumulative_trapezoid(values: Float[Array, " t"], step) -> Float[Array, " t"]:
    return jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (values[1:] + values[:-1]) * step)])
