"""Smooth stand-ins for kinks, so that adaptive solvers and gradients behave.

docs/model.md section 9: kinks in the vector field (max(v, 0), a hard wall) break adaptive
stepping, so every one-sided quantity in helmetopt goes through these helpers.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def positive_part_squared(x: ArrayLike) -> Float[Array, "..."]:
    """``max(x, 0)**2``: continuous with a continuous first derivative (C1)."""
    x = jnp.asarray(x)
    return jnp.where(x > 0, x, 0.0) ** 2


def smooth_max_pair(a: ArrayLike, b: ArrayLike, width: ArrayLike) -> Float[Array, "..."]:
    """C-infinity ``max(a, b)`` that deviates by at most ``width/2`` near ``a == b``."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    return 0.5 * (a + b + jnp.sqrt((a - b) ** 2 + jnp.asarray(width) ** 2))


def smooth_max(values: Float[Array, " n"], sharpness: float | Float[Array, ""] = 200.0) -> Float[Array, ""]:
    """Differentiable upper aggregate of ``values`` (log-mean-exp), never above the max.

    The temperature is ``max|values| / sharpness``, so the result is within about
    ``log(n) / sharpness`` (relative) of the exact maximum for a sharp peak and much
    closer for a broad one. The temperature follows the values (no stop_gradient on
    it), so the gradient is that of the function itself and matches finite
    differences; only the shift by the peak, which cancels exactly, is held constant.
    """
    peak = jax.lax.stop_gradient(jnp.max(values))
    scale = jnp.maximum(jnp.max(jnp.abs(values)), 1e-30)
    beta = sharpness / scale
    return peak + jnp.log(jnp.mean(jnp.exp(beta * (values - peak)))) / beta


@jax.custom_jvp
def soft_ramp(x: ArrayLike, width: ArrayLike) -> Float[Array, "..."]:
    """``x^2 / (x + width)`` for ``x > 0``, else 0: a C1 ``max(x, 0)`` that is zero with
    zero slope at the origin and tends to ``x - width`` for ``x >> width``."""
    positive = jnp.where(jnp.asarray(x) > 0, x, 0.0)
    return positive**2 / (positive + width)


@soft_ramp.defjvp
def _soft_ramp_jvp(primals, tangents):
    # Value and both slopes from one reciprocal: the fixed-step solver evaluates this
    # in every contact law at every stage, and XLA gives each divide that has several
    # users a kernel of its own (autodiff of the quotient makes two).
    x, width = primals
    x_tangent, width_tangent = tangents
    positive = jnp.where(jnp.asarray(x) > 0, x, 0.0)
    reciprocal = 1.0 / (positive + width)
    value = positive**2 * reciprocal
    slope = positive * (positive + 2.0 * width) * reciprocal**2
    return value, slope * x_tangent - value * reciprocal * width_tangent


def smooth_step(x: ArrayLike, width: ArrayLike) -> Float[Array, "..."]:
    """C-infinity step from 0 (``x << -width``) to 1 (``x >> width``); 1/2 at 0."""
    # A product with the reciprocal, which XLA folds for a constant width, instead of
    # a divide, which would be a kernel of its own in every Newton iteration.
    return jax.nn.sigmoid(jnp.asarray(x) * (1.0 / jnp.asarray(width)))
