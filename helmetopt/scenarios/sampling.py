"""Random impact conditions for Monte Carlo sweeps over the test matrix's locations."""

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
            return leaf[jnp.asarray(rows)]
        return leaf

    return jax.tree.map(take, matrix)


def _draw(
    matrix: TestMatrix, num_samples: int, rng: np.random.Generator, distribution: ImpactDistribution
) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``matrix`` carrying each drawn location's geometry, and the drawn speeds."""
    locations = len(matrix.location_names)
    weights = np.ones(locations) if distribution.location_weights is None else np.asarray(distribution.location_weights)
    if weights.shape != (locations,):
        raise InputError(
            f"give {locations} location weights (one per {', '.join(matrix.location_names)}), got {weights.size}"
        )
    chosen = rng.choice(locations, size=num_samples, p=weights / weights.sum())
    log_low = np.log(distribution.min_speed_m_s / distribution.median_speed_m_s) / distribution.log_speed_sd
    log_high = np.log(distribution.max_speed_m_s / distribution.median_speed_m_s) / distribution.log_speed_sd
    # Inverse-CDF sampling of the truncated normal in log-speed: exact, no rejection loop.
    uniform = rng.uniform(float(ndtr(log_low)), float(ndtr(log_high)), size=num_samples)
    speeds = distribution.median_speed_m_s * np.exp(distribution.log_speed_sd * np.asarray(ndtri(uniform)))
    return _first_row_of_each_location(matrix)[chosen], speeds


def sample_impacts(
    matrix: TestMatrix, num_samples: int, rng: np.random.Generator, distribution: ImpactDistribution
) -> TestMatrix:
    """``num_samples`` impacts: each a location of ``matrix`` with its geometry and a
    random speed, as a :class:`TestMatrix` that :func:`evaluate_matrix` accepts."""
    rows, speeds = _draw(matrix, num_samples, rng, distribution)
    return eqx.tree_at(lambda m: m.speed_m_s, take_tests(matrix, rows), jnp.asarray(speeds))


def with_random_impacts(
    matrix: TestMatrix, num_samples: int, rng: np.random.Generator, distribution: ImpactDistribution
) -> TestMatrix:
    """``matrix``'s own tests followed by ``num_samples`` random impacts (as
    :func:`sample_impacts` draws them): the training set of a robust design."""
    rows, speeds = _draw(matrix, num_samples, rng, distribution)
    joined = take_tests(matrix, np.concatenate([np.arange(matrix.num_tests), rows]))
    return eqx.tree_at(lambda m: m.speed_m_s, joined, jnp.concatenate([matrix.speed_m_s, jnp.asarray(speeds)]))
