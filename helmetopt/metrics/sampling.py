"""The sample interval of a uniformly sampled record.

The CFC filter, the DAMAGE discretisation and the CLI assume one fixed step. Printed
times carry rounding (e.g. 1/3 ms written with 6 decimals), so a step may vary by
``relative_tolerance`` of the mean before the record counts as non-uniform.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError

UNIFORM_STEP_RELATIVE_TOLERANCE = 0.01


def uniform_sample_interval_s(
    time_s: Float[ArrayLike, " t"], relative_tolerance: float = UNIFORM_STEP_RELATIVE_TOLERANCE
) -> Float[Array, ""]:
    """Mean step ``(t[-1] - t[0]) / (n - 1)`` [s]; :class:`InputError` if steps differ.

    The check runs on concrete times only (inside ``jit`` the mean step is returned).
    """
    if not isinstance(time_s, jax.core.Tracer):
        worst = nonuniform_step(time_s, relative_tolerance)
        if worst is not None:
            raise InputError(nonuniform_message(time_s, worst, relative_tolerance))
    time_s = jnp.asarray(time_s, dtype=float)
    return (time_s[-1] - time_s[0]) / (time_s.shape[0] - 1)


def nonuniform_step(
    time_s: Float[ArrayLike, " t"], relative_tolerance: float = UNIFORM_STEP_RELATIVE_TOLERANCE
) -> int | None:
    """The index ``i`` of the step ``t[i+1] - t[i]`` farthest from the mean when it is
    farther than ``relative_tolerance`` of it (or the mean is not > 0); None for a
    uniform record. :class:`InputError` unless ``time_s`` is 1-D with >= 2 samples."""
    times = np.asarray(time_s, dtype=float)
    if times.ndim != 1 or times.size < 2:
        raise InputError(f"time_s must be a 1-D array of at least 2 samples, got shape {times.shape}")
    steps = np.diff(times)
    mean_step = (times[-1] - times[0]) / (times.size - 1)
    worst = int(np.argmax(np.abs(steps - mean_step)))
    if not mean_step > 0 or abs(steps[worst] - mean_step) > relative_tolerance * mean_step:
        return worst
    return None


def nonuniform_message(time_s, worst: int, relative_tolerance: float = UNIFORM_STEP_RELATIVE_TOLERANCE) -> str:
    """The words of the non-uniform error for step ``worst`` of ``time_s``."""
    times = np.asarray(time_s, dtype=float)
    step = times[worst + 1] - times[worst]
    mean_step = (times[-1] - times[0]) / (times.size - 1)
    return (
        f"sampling is not uniform: step {worst} is {step:.6g} s against a mean of "
        f"{mean_step:.6g} s (allowed {relative_tolerance:.0%}); resample the record onto a uniform grid"
    )
