"""Random impact conditions for Monte Carlo sweeps over the test matrix's locations.

Impact ``i`` of a seed is drawn from its own key, ``jax.random.fold_in(key(seed), i)``,
so it depends on the seed and its index alone: a sweep's chunk size and process count,
and the size of a robust training set, change which impacts are drawn together, never
what they are (impacts ``0 .. N-1`` of a seed are the same in every draw of them).
"""

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri

from .._validate import InputError, require_positive
from .matrix import TestMatrix


@dataclass(frozen=True)
class ImpactDistribution:
    """On-field impact conditions: ASSUMED, not fitted to any data set.

    Impact speed [m/s] is log-normal with this median and log-standard deviation,
    truncated to ``[min_speed_m_s, max_speed_m_s]`` (the defaults put the NFL test's
    5.5-9.3 m/s inside the central 90 %); the location is drawn with the given weights
    (default: the matrix's locations equally likely).
    """

    median_speed_m_s: float = 6.5
    log_speed_sd: float = 0.25
    min_speed_m_s: float = 3.0
    max_speed_m_s: float = 11.0
    location_weights: tuple[float, ...] | None = None

    def __post_init__(self):
        require_positive("median impact speed [m/s]", self.median_speed_m_s)
        require_positive("log-speed standard deviation [-]", self.log_speed_sd)
        require_positive("minimum impact speed [m/s]", self.min_speed_m_s)
        if not self.min_speed_m_s < self.max_speed_m_s:
            raise InputError(
                f"minimum impact speed {self.min_speed_m_s} m/s must be below the maximum {self.max_speed_m_s} m/s"
            )
        if self.location_weights is not None:
            require_positive("location weights", self.location_weights)


def _first_row_of_each_location(matrix: TestMatrix) -> np.ndarray:
    index = np.asarray(matrix.location_index)
    return np.array([np.flatnonzero(index == i)[0] for i in range(len(matrix.location_names))])


def take_tests(matrix: TestMatrix, rows: np.ndarray) -> TestMatrix:
    """The matrix restricted to (or repeating) the given test rows."""
    n = matrix.num_tests

    def take(leaf):
        if eqx.is_array(leaf) and leaf.ndim >= 1 and leaf.shape[0] == n:
            return jnp.asarray(np.asarray(leaf)[rows])  # on the host: no gather compiled per shape
        return leaf

    return jax.tree.map(take, matrix)


MAX_IMPACTS = 2**32
"""Impact indices are folded into the key as ``uint32``."""
DRAW_BLOCK = 1024
"""Impacts per call of the compiled draw: one shape for every request, so one compile."""


@jax.jit
def _draw_block(seed, first, cumulative_weights, median_speed_m_s, log_speed_sd, log_low, log_high):
    """Location (an index into ``cumulative_weights``) and speed [m/s] of impacts
    ``first .. first + DRAW_BLOCK - 1``, each from its own key ``fold_in(key(seed), index)``."""
    indices = first + jnp.arange(DRAW_BLOCK, dtype=jnp.uint32)
    keys = jax.vmap(jax.random.fold_in, in_axes=(None, 0))(jax.random.key(seed), indices)
    uniforms = jax.vmap(lambda key: jax.random.uniform(key, (2,), dtype=jnp.float64))(keys)
    chosen = jnp.minimum(
        jnp.searchsorted(cumulative_weights, uniforms[:, 0], side="right"), len(cumulative_weights) - 1
    )
    # Inverse-CDF sampling of the truncated normal in log-speed: exact, no rejection loop.
    low, high = ndtr(log_low), ndtr(log_high)
    speeds = median_speed_m_s * jnp.exp(log_speed_sd * ndtri(low + (high - low) * uniforms[:, 1]))
    return chosen, speeds


def check_impact_range(seed: int, first: int, num_samples: int) -> None:
    """Refuse a seed or impact indices the keys cannot hold (:data:`MAX_IMPACTS`)."""
    if not 0 <= seed < 2**32:
        raise InputError(f"seed must be in 0..{2**32 - 1}, got {seed}")
    if not (0 <= first and first + num_samples <= MAX_IMPACTS):
        raise InputError(f"impacts {first}..{first + num_samples - 1} are outside 0..{MAX_IMPACTS - 1}")


def by_blocks(draw_block, seed: int, first: int, num_samples: int, *parameters) -> tuple[np.ndarray, ...]:
    """Each output of ``draw_block(seed, block_first, *parameters)`` (impacts
    ``block_first .. block_first + DRAW_BLOCK - 1``, one leading row each) for impacts
    ``first .. first + num_samples - 1``: whole blocks from the block that holds impact
    ``first`` (one compiled shape), cut to the request. Indices past 2^32 - 1 wrap in a
    block's tail, which is cut off."""
    start = first - first % DRAW_BLOCK
    blocks = [
        draw_block(np.uint32(seed), np.uint32(at), *parameters) for at in range(start, first + num_samples, DRAW_BLOCK)
    ]
    return tuple(
        np.concatenate([np.asarray(block[k]) for block in blocks])[first - start :][:num_samples]
        for k in range(len(blocks[0]))
    )


def speed_parameters(distribution: ImpactDistribution) -> tuple:
    """The speed law's parameters as :func:`_draw_block` takes them."""
    return (
        np.float64(distribution.median_speed_m_s),
        np.float64(distribution.log_speed_sd),
        np.log(distribution.min_speed_m_s / distribution.median_speed_m_s) / distribution.log_speed_sd,
        np.log(distribution.max_speed_m_s / distribution.median_speed_m_s) / distribution.log_speed_sd,
    )


def draw_speeds(num_samples: int, seed: int, distribution: ImpactDistribution, first: int = 0) -> np.ndarray:
    """The speeds [m/s] of impacts ``first .. first + num_samples - 1`` of ``seed``: the
    same as :func:`sample_impacts` draws for them, whatever the location weights."""
    check_impact_range(seed, first, num_samples)
    _, speeds = by_blocks(_draw_block, seed, first, num_samples, np.ones(1), *speed_parameters(distribution))
    return speeds


def _draw(
    matrix: TestMatrix, num_samples: int, seed: int, distribution: ImpactDistribution, first: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``matrix`` carrying each drawn location's geometry, and the drawn speeds,
    of impacts ``first .. first + num_samples - 1`` of ``seed``."""
    locations = len(matrix.location_names)
    weights = np.ones(locations) if distribution.location_weights is None else np.asarray(distribution.location_weights)
    if weights.shape != (locations,):
        raise InputError(
            f"give {locations} location weights (one per {', '.join(matrix.location_names)}), got {weights.size}"
        )
    check_impact_range(seed, first, num_samples)
    chosen, speeds = by_blocks(
        _draw_block, seed, first, num_samples, np.cumsum(weights) / weights.sum(), *speed_parameters(distribution)
    )
    return _first_row_of_each_location(matrix)[chosen], speeds


def sample_impacts(
    matrix: TestMatrix, num_samples: int, seed: int, distribution: ImpactDistribution, first: int = 0
) -> TestMatrix:
    """Impacts ``first .. first + num_samples - 1`` of ``seed`` (0 .. 2^32 - 1): each a
    location of ``matrix`` with its geometry and a random speed, as a
    :class:`TestMatrix` that :func:`evaluate_matrix` accepts. Impact ``i`` depends on
    ``seed`` and ``i`` only (module docstring)."""
    rows, speeds = _draw(matrix, num_samples, seed, distribution, first)
    return eqx.tree_at(lambda m: m.speed_m_s, take_tests(matrix, rows), jnp.asarray(speeds))


def with_random_impacts(
    matrix: TestMatrix, num_samples: int, seed: int, distribution: ImpactDistribution
) -> TestMatrix:
    """``matrix``'s own tests followed by impacts ``0 .. num_samples - 1`` of ``seed`` (as
    :func:`sample_impacts` draws them): the training set of a robust design."""
    rows, speeds = _draw(matrix, num_samples, seed, distribution)
    joined = take_tests(matrix, np.concatenate([np.arange(matrix.num_tests), rows]))
    return eqx.tree_at(lambda m: m.speed_m_s, joined, jnp.concatenate([matrix.speed_m_s, jnp.asarray(speeds)]))
