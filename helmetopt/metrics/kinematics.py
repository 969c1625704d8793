"""Kinematic injury metrics of head acceleration: HIC and peaks."""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float


def _max_lag(time_s: Float[Array, " t"], window_s: float) -> int:
    """Largest index lag that can fit in the window; all lags when times are traced."""
    n = time_s.shape[0]
    if isinstance(time_s, jax.core.Tracer):
        return n - 1
    steps = np.diff(np.asarray(time_s))
    return int(min(n - 1, np.ceil(window_s / steps.min()) + 1))


def head_injury_criterion(
    time_s: Float[ArrayLike, " t"], accel_g: Float[ArrayLike, " t"], window_s: float = 0.015
) -> Float[Array, ""]:
    """HIC: max over t1 < t2 with t2 - t1 <= window of ``(t2-t1) [mean a]^2.5``.

    49 CFR 571.208 S6.2; ``accel_g`` is the resultant head-CG acceleration in g and
    ``time_s`` in seconds (strictly increasing, any spacing). Exact over the samples:
    the integral is a cumulative trapezoid and every sample pair inside the window is
    searched, O(N W) (REFERENCE section 6). Differentiable almost everywhere.
    """
    time_s = jnp.asarray(time_s, dtype=float)
    accel_g = jnp.asarray(accel_g, dtype=float)
    n = time_s.shape[0]
    integral = jnp.concatenate(
        [jnp.zeros(1), jnp.cumsum(0.5 * (accel_g[1:] + accel_g[:-1]) * jnp.diff(time_s))]
    )
    index = jnp.arange(n)

    def best_at_lag(best, lag):
        duration = jnp.roll(time_s, -lag) - time_s
        valid = (index + lag < n) & (duration <= window_s * (1 + 1e-12)) & (duration > 0)
        safe_duration = jnp.where(valid, duration, 1.0)
        mean = jnp.maximum((jnp.roll(integral, -lag) - integral) / safe_duration, 0.0)
        value = jnp.where(valid, safe_duration * mean**2.5, 0.0)
        return jnp.maximum(best, jnp.max(value)), None

    lags = jnp.arange(1, _max_lag(time_s, window_s) + 1)
    best, _ = jax.lax.scan(best_at_lag, jnp.zeros(()), lags)
    return best


def hic15(time_s, accel_g) -> Float[Array, ""]:
    """HIC with a 15 ms window."""
    return head_injury_criterion(time_s, accel_g, 0.015)


def hic36(time_s, accel_g) -> Float[Array, ""]:
    """HIC with a 36 ms window."""
    return head_injury_criterion(time_s, accel_g, 0.036)
