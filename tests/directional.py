"""The steepest-descent directional derivative of a compiled merit, by reverse mode and
by a central difference, as the optimiser's gradient tests check it."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


def steepest_slopes(merit, design, spec, step: float = 1e-2) -> tuple[float, float]:
    """``(|g|, central difference of J along g/|g| at step h)`` for ``merit(design)``
    (an :class:`~helmetopt.optimize.loop.MeritEvaluation`) and the trainable leaves
    ``spec`` marks: the two agree (``d/dh J(x + h g/|g|) = |g|``) if reverse mode is right."""
    grad = merit(design).grad
    norm = float(jnp.sqrt(sum(jnp.sum(g**2) for g in jax.tree.leaves(grad))))
    assert np.isfinite(norm) and norm > 0
    direction = jax.tree.map(lambda g: g / norm, grad)

    def moved(h):
        trainable, frozen = eqx.partition(design, spec)
        trainable = jax.tree.map(lambda x, d: x + h * d, trainable, direction)
        return float(merit(eqx.combine(trainable, frozen)).objective)

    return norm, (moved(step) - moved(-step)) / (2 * step)
