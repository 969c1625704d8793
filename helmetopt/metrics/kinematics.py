"""Kinematic injury metrics of head motion: HIC (exact and smooth), resultant peaks,
angular acceleration from angular velocity."""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError


def _max_lag(time_s: Float[Array, " t"], window_s: float) -> int:
    """Largest index lag that can fit in the window; all lags when times are traced."""
    n = time_s.shape[0]
    if isinstance(time_s, jax.core.Tracer):
        return n - 1
    steps = np.diff(np.asarray(time_s))
    return int(min(n - 1, np.ceil(window_s / steps.min()) + 1))


def _window_scan(
    time_s: Float[ArrayLike, " t"], accel_g: Float[ArrayLike, " t"], window_s: float, reduce, initial: Float[Array, ""]
) -> Float[Array, ""]:
    """Fold ``reduce(carry, values, valid)`` over index lags; ``values`` are the HIC of
    every window that starts at a sample and spans ``lag`` samples."""
    time_s = jnp.asarray(time_s, dtype=float)
    accel_g = jnp.asarray(accel_g, dtype=float)
    n = time_s.shape[0]
    integral = jnp.concatenate(
        [jnp.zeros(1), jnp.cumsum(0.5 * (accel_g[1:] + accel_g[:-1]) * jnp.diff(time_s))]
    )
    index = jnp.arange(n)

    def at_lag(carry, lag):
        duration = jnp.roll(time_s, -lag) - time_s
        valid = (index + lag < n) & (duration <= window_s * (1 + 1e-12)) & (duration > 0)
        safe_duration = jnp.where(valid, duration, 1.0)
        mean = jnp.maximum((jnp.roll(integral, -lag) - integral) / safe_duration, 0.0)
        # mean**2.5 as mean^2 sqrt(mean): same value, a fraction of pow's cost. The sqrt
        # takes a floored argument: sqrt's infinite slope at 0 times mean^2 = 0 would
        # otherwise make the gradient NaN for every window with zero mean.
        root = jnp.sqrt(jnp.maximum(mean, jnp.finfo(mean.dtype).tiny))
        values = jnp.where(valid, safe_duration * mean**2 * root, 0.0)
        return reduce(carry, values, valid), None

    lags = jnp.arange(1, _max_lag(time_s, window_s) + 1)
    carry, _ = jax.lax.scan(at_lag, initial, lags)
    return carry


def head_injury_criterion(
    time_s: Float[ArrayLike, " t"], accel_g: Float[ArrayLike, " t"], window_s: float = 0.015
) -> Float[Array, ""]:
    """HIC: max over t1 < t2 with t2 - t1 <= window of ``(t2-t1) [mean a]^2.5``.

    49 CFR 571.208 S6.2; ``accel_g`` is the resultant head-CG acceleration in g and
    ``time_s`` in seconds (strictly increasing, any spacing). Exact over the samples:
    the integral is a cumulative trapezoid and every sample pair inside the window is
    searched, O(N W) (REFERENCE section 6). Differentiable almost everywhere.
    """
    return _window_scan(
        time_s, accel_g, window_s, lambda best, values, valid: jnp.maximum(best, jnp.max(values)), jnp.zeros(())
    )


def head_injury_criteria(
    time_s: Float[ArrayLike, " t"],
    accel_g: Float[ArrayLike, " t"],
    window_s: float = 0.015,
    sharpness: int = 1024,
) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """HIC and its smooth stand-in (:func:`smooth_head_injury_criterion`) in one scan.

    The p-norm is accumulated online against the running maximum (a block that raises
    the maximum rescales the sum by ``(old / new)^p``), so the exact HIC comes out of
    the same pass.
    """
    squarings = int(np.log2(sharpness))
    if 2**squarings != sharpness:
        raise InputError(f"smooth HIC sharpness must be a power of two (e.g. 1024), got {sharpness}")
    # Ratios below the floor contribute < 1e-200 each; the floor keeps every power a
    # normal float (subnormals run ~100x slower on x86).
    floor = 10.0 ** (-200.0 / sharpness)

    def power(ratio):
        ratio = jnp.maximum(ratio, floor)
        for _ in range(squarings):
            ratio = ratio * ratio
        return ratio

    def add(carry, values, valid):
        peak, total = carry
        raised = jnp.maximum(peak, jnp.max(values))
        # The scales cancel in the result, so they stay out of the gradient.
        scale = jax.lax.stop_gradient(jnp.maximum(raised, 1e-30))
        rescale = power(jax.lax.stop_gradient(jnp.maximum(peak, 1e-30)) / scale)
        total = total * rescale + jnp.sum(jnp.where(valid, power(values * (1.0 / scale)), 0.0))
        return raised, total

    peak, total = _window_scan(time_s, accel_g, window_s, add, (jnp.zeros(()), jnp.zeros(())))
    return peak, jax.lax.stop_gradient(jnp.maximum(peak, 1e-30)) * total ** (1.0 / sharpness)


def smooth_head_injury_criterion(
    time_s: Float[ArrayLike, " t"],
    accel_g: Float[ArrayLike, " t"],
    window_s: float = 0.015,
    sharpness: int = 1024,
) -> Float[Array, ""]:
    """HIC with the window max replaced by a p-norm, for gradient-based objectives.

    ``HIC_s = (sum_windows h_w^p)^(1/p)`` with ``p = sharpness`` (a power of two), so
    ``HIC <= HIC_s <= HIC n_windows^(1/p)`` (1.05 % for 45,000 windows at p = 1024) and
    the gradient spreads over all near-maximal windows instead of one. Like HIC it is
    homogeneous of degree 2.5 in the acceleration. The p-th power is taken by repeated
    squaring of ``h_w / HIC``: no ``exp``, no overflow.
    """
    return head_injury_criteria(time_s, accel_g, window_s, sharpness)[1]


def hic15(time_s, accel_g) -> Float[Array, ""]:
    """HIC with a 15 ms window."""
    return head_injury_criterion(time_s, accel_g, 0.015)


def hic36(time_s, accel_g) -> Float[Array, ""]:
    """HIC with a 36 ms window."""
    return head_injury_criterion(time_s, accel_g, 0.036)


def resultant(vectors: Float[ArrayLike, "t 3"]) -> Float[Array, " t"]:
    """Euclidean norm of each row; its gradient is 0 (not NaN) at a zero vector."""
    squared = jnp.sum(jnp.asarray(vectors, dtype=float) ** 2, axis=-1)
    nonzero = squared > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, squared, 1.0)), 0.0)


def peak_resultant(vectors: Float[ArrayLike, "t 3"]) -> Float[Array, ""]:
    """``max_t |v(t)|`` over the samples, in the unit of ``vectors``."""
    return jnp.max(resultant(vectors))


def angular_acceleration(
    time_s: Float[ArrayLike, " t"], angular_velocity_rad_s: Float[ArrayLike, "t 3"]
) -> Float[Array, "t 3"]:
    """Angular acceleration [rad/s^2] by differences on the sample grid.

    Interior samples: central difference ``(w[i+1] - w[i-1]) / (t[i+1] - t[i-1])``,
    second-order accurate on a uniform grid (exact for a quadratic ``w``); the two end
    samples use one-sided first differences. Noise is amplified by ``1/dt``: filter
    ``w`` first (CFC60, SAE J211/1 practice for angular velocity).
    """
    time_s = jnp.asarray(time_s, dtype=float)
    omega = jnp.asarray(angular_velocity_rad_s, dtype=float)
    if time_s.shape[0] < 2:
        raise InputError(f"angular_acceleration needs at least 2 samples, got {time_s.shape[0]}")
    index = jnp.arange(time_s.shape[0])
    # Clamping the neighbours at the ends turns the central formula into the one-sided one.
    lower = jnp.maximum(index - 1, 0)
    upper = jnp.minimum(index + 1, time_s.shape[0] - 1)
    return (omega[upper] - omega[lower]) / (time_s[upper] - time_s[lower])[:, None]
