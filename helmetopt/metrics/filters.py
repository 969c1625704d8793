"""Zero-phase low-pass filters for measured head kinematics, written without scipy.

Both filters are cascades of Butterworth biquads run forward and then backward over the
record with ``jax.lax.scan``, so they are jit-able and differentiable and have no phase
lag. Each pass starts at rest on its first sample (every section has DC gain 1, so
``x = y = first sample`` is its steady state): a constant record passes unchanged. The
start-up is not part of the J211/1 recursion; this one is also what
``scipy.signal.sosfiltfilt`` does with ``padtype=None``.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError, _concrete, require_finite, require_positive
from ..constants import J211_CLASSES

CFC_DESIGN_FACTOR = 2.0775
"""SAE J211/1: the filter is designed at ``2.0775 * CFC`` Hz (wd = 2 pi CFC 2.0775)."""


class LowPassBiquad(eqx.Module):
    """``y[n] = a0 x[n] + a1 x[n-1] + a2 x[n-2] + b1 y[n-1] + b2 y[n-2]`` (SAE J211/1 signs)."""

    a0: Float[Array, ""]
    a1: Float[Array, ""]
    a2: Float[Array, ""]
    b1: Float[Array, ""]
    b2: Float[Array, ""]

    @classmethod
    def butterworth(cls, prewarped_frequency: ArrayLike, quality_factor: float) -> "LowPassBiquad":
        """Bilinear transform of ``1 / (s^2 + s/Q + 1)`` with ``s`` scaled by ``tan(pi f_c / f_s)``.

        With ``Q = 1/sqrt(2)`` this is exactly the SAE J211/1 CFC section: ``sqrt(2) wa``
        there is ``wa / Q`` here.
        """
        k = jnp.asarray(prewarped_frequency, dtype=float)
        denominator = 1 + k / quality_factor + k**2
        a0 = k**2 / denominator
        return cls(a0, 2 * a0, a0, -2 * (k**2 - 1) / denominator, (-1 + k / quality_factor - k**2) / denominator)

    def run(self, signal: Float[Array, " t *k"], reverse: bool = False) -> Float[Array, " t *k"]:
        """One pass over the time axis (backwards when ``reverse``), started at rest."""
        first = signal[-1] if reverse else signal[0]

        def step(state, x):
            x1, x2, y1, y2 = state
            y = self.a0 * x + self.a1 * x1 + self.a2 * x2 + self.b1 * y1 + self.b2 * y2
            return (x, x1, y, y1), y

        _, filtered = jax.lax.scan(step, (first, first, first, first), signal, reverse=reverse)
        return filtered


@eqx.filter_jit
def _zero_phase(signal: Float[Array, " t *k"], sections: list[LowPassBiquad]) -> Float[Array, " t *k"]:
    """Every section forward, then every section backward: one program per record shape
    and section count (called on measured records outside any trace)."""
    for section in sections:
        signal = section.run(signal)
    for section in sections:
        signal = section.run(signal, reverse=True)
    return signal


def _checked_signal(signal: Float[ArrayLike, " t *k"]) -> Float[Array, " t *k"]:
    shape = np.shape(signal)
    if len(shape) not in (1, 2) or shape[0] < 1:
        raise InputError(f"signal must have shape [t] or [t, k] with t >= 1, got shape {shape}")
    require_finite("signal", signal)
    return jnp.asarray(signal, dtype=float)


def _prewarped_frequency(name: str, frequency_hz: ArrayLike, sample_rate_hz: ArrayLike) -> Float[Array, ""]:
    """``tan(pi f / f_s)``: the bilinear-transform prewarping that keeps ``f`` in place."""
    require_positive("sample_rate_hz", sample_rate_hz)
    require_positive(name, frequency_hz)
    frequency, rate = _concrete(frequency_hz), _concrete(sample_rate_hz)
    if frequency is not None and rate is not None and not float(frequency) < 0.5 * float(rate):
        raise InputError(
            f"{name} {float(frequency):g} Hz is not below the Nyquist frequency {0.5 * float(rate):g} Hz; "
            "sample faster or lower the cutoff"
        )
    return jnp.tan(jnp.pi * jnp.asarray(frequency_hz, dtype=float) / jnp.asarray(sample_rate_hz, dtype=float))


def cfc_filter(signal: Float[ArrayLike, " t *k"], sample_rate_hz: ArrayLike, cfc_class: float) -> Float[Array, " t *k"]:
    """SAE J211/1 channel frequency class filter, run forward then backward.

    ``wd = 2 pi CFC 2.0775``, ``wa = tan(wd T / 2)``, one 2-pole Butterworth section with
    the J211/1 coefficients (docs/model.md section 6). Typical classes: CFC1000 for head
    linear acceleration, CFC60 for angular velocity. ``signal`` is [t] or [t, k] (each
    column filtered alone); its unit is kept. ``cfc_class`` is a plain number (static).
    """
    if cfc_class not in J211_CLASSES:
        classes = ", ".join(map(str, J211_CLASSES))
        raise InputError(f"cfc_class must be an SAE J211 class, one of {classes}; got {cfc_class!r}")
    wa = _prewarped_frequency(
        f"the CFC{float(cfc_class):g} design frequency (2.0775 x CFC)",
        CFC_DESIGN_FACTOR * float(cfc_class),
        sample_rate_hz,
    )
    return _zero_phase(_checked_signal(signal), [LowPassBiquad.butterworth(wa, 1 / np.sqrt(2.0))])


def butterworth_lowpass(
    signal: Float[ArrayLike, " t *k"], sample_rate_hz: ArrayLike, cutoff_hz: ArrayLike, order: int = 4
) -> Float[Array, " t *k"]:
    """Butterworth low-pass of even ``order``, zero phase (forward-backward), no scipy.

    Designed by the bilinear transform with prewarping (the -3 dB point of one pass stays
    at ``cutoff_hz``) as ``order/2`` biquads with ``Q_k = 1 / (2 sin((2k+1) pi / (2 order)))``.
    The forward-backward response is the one-pass magnitude squared (-6 dB at the cutoff).
    The paper low-passes its drop-test signals with order 4 at 300 Hz (docs/model.md section 4).
    """
    if not isinstance(order, int) or order < 2 or order % 2:
        raise InputError(f"order must be an even integer >= 2, got {order!r}; the default is 4")
    k = _prewarped_frequency("cutoff_hz", cutoff_hz, sample_rate_hz)
    sections = [
        LowPassBiquad.butterworth(k, 1 / (2 * np.sin((2 * index + 1) * np.pi / (2 * order))))
        for index in range(order // 2)
    ]
    return _zero_phase(_checked_signal(signal), sections)
