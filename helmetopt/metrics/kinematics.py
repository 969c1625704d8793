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
        values = jnp.where(valid, safe_duration * mean**2.5, 0.0)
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


def smooth_head_injury_criterion(
    time_s: Float[ArrayLike, " t"],
    accel_g: Float[ArrayLike, " t"],
    window_s: float = 0.015,
    sharpness: float = 1000.0,
) -> Float[Array, ""]:
    """HIC with the window max replaced by a log-sum-exp, for gradient-based objectives.

    ``HIC_s = HIC + log(sum_windows exp(beta (h_w - HIC))) / beta`` with
    ``beta = sharpness / HIC`` (``HIC`` the exact value, held out of the gradient). The
    log-sum-exp bound gives ``HIC <= HIC_s <= HIC (1 + ln(n_windows) / sharpness)``;
    the gradient spreads over all near-maximal windows instead of one. Costs two scans.
    """
    exact = jax.lax.stop_gradient(head_injury_criterion(time_s, accel_g, window_s))
    scale = jnp.maximum(exact, 1e-30)
    beta = sharpness / scale

    def add(total, values, valid):
        return total + jnp.sum(jnp.where(valid, jnp.exp(beta * (values - scale)), 0.0))

    return scale + jnp.log(_window_scan(time_s, accel_g, window_s, add, jnp.zeros(()))) / beta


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
