"""The 24-test NFL matrix with the foam helmet's pads as one compiled program, for
tests/test_matrix.py, tests/test_strain.py and tests/test_sharding.py (one
SHARED_COMPILES group in tests/conftest.py, so one worker traces and compiles it once):
every test's metrics and the reverse-mode gradient, in every pad parameter, of a
weighted sum of the tests' HIC15 and smooth MPS95.

The impacts run on the fixed-step RK4 solver: the same steps whatever the batch, so a
test's metrics do not depend on the tests beside it up to round-off, and reverse mode
is the exact derivative of the discrete map, so the gradient meets central differences
to their own truncation error (no adaptive-step noise to keep below the check). Its
program compiles in about half the time of the adaptive solver's.

A test's metrics depend on its own pad alone, so one call gives the derivative of
``HIC_ROW``'s HIC15 (or smooth MPS95) in its pad and every other test's metrics at
once; the calls are kept, so the tests that need the same pads share them.
"""

import functools

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from helmetopt.scenarios import evaluate_matrix, helmet_pads, load_test_matrix
from helmetopt.solvers import FixedStepRK4Solver

SOLVER = FixedStepRK4Solver(duration_s=0.03, num_samples=301, steps_per_sample=16)
"""30 ms sampled at 10 kHz in 6.25 us steps (16 per sample)."""
HIC_ROW = 17
"""Location F at 9.3 m/s: the test whose pad the gradient checks vary."""
WEIGHTED = ("hic15", "smooth_mps95")
"""The metrics the objective weights: ``weights[:, k]`` multiplies ``WEIGHTED[k]``."""


def weighted_metrics(pads, weights, matrix):
    """``sum_i weights[i] . (HIC15_i, smooth MPS95_i)``, with every test's metrics."""
    metrics = evaluate_matrix(matrix, pads, SOLVER)
    return jnp.sum(weights[:, 0] * metrics.hic15 + weights[:, 1] * metrics.smooth_mps95), metrics


program = eqx.filter_jit(eqx.filter_value_and_grad(weighted_metrics, has_aux=True))
"""``((objective, metrics), gradient in the pads) = program(pads, weights, matrix)``."""


@functools.cache
def matrix_and_pads():
    matrix = load_test_matrix()
    return matrix, helmet_pads("foam", matrix)


def weights(metric: str = "hic15") -> np.ndarray:
    """``HIC_ROW`` on ``metric`` alone, every other test on its smooth MPS95 (a
    gradient in every test's pad, each of a smooth metric but ``HIC_ROW``'s)."""
    table = np.zeros((len(matrix_and_pads()[0].speed_m_s), 2))
    table[:, 1] = 1.0
    table[HIC_ROW] = [float(metric == name) for name in WEIGHTED]
    return table


def scaled_pads(log_scale: float):
    """The foam pads with ``HIC_ROW``'s plateau stress times ``exp(log_scale)``
    (on the host: no scatter compiled)."""
    _, pads = matrix_and_pads()
    stress = np.array(pads.plateau_stress_Pa)
    stress[HIC_ROW] *= np.exp(log_scale)
    return eqx.tree_at(lambda p: p.plateau_stress_Pa, pads, jnp.asarray(stress))


@functools.cache
def evaluated(log_scale: float = 0.0, metric: str = "hic15"):
    """``program`` at :func:`scaled_pads` with :func:`weights` ``(metric)``: the
    metrics do not depend on ``metric``, so a call for values alone takes the default."""
    matrix, _ = matrix_and_pads()
    return program(scaled_pads(log_scale), jnp.asarray(weights(metric)), matrix)


def log_stress_slope(log_scale: float, metric: str) -> float:
    """d ``metric`` of ``HIC_ROW`` / d log(its plateau stress), by reverse mode."""
    _, gradient = evaluated(log_scale, metric)
    stress = scaled_pads(log_scale).plateau_stress_Pa[HIC_ROW]
    return float(gradient.plateau_stress_Pa[HIC_ROW] * stress)


def central_difference(log_scale: float, metric: str, h: float) -> float:
    """Central difference in log(plateau stress) of ``HIC_ROW``'s ``metric`` (a field of
    the metrics: the exact one for the smooth one's check)."""
    (_, up), _ = evaluated(log_scale + h)
    (_, down), _ = evaluated(log_scale - h)
    return (float(getattr(up, metric)[HIC_ROW]) - float(getattr(down, metric)[HIC_ROW])) / (2 * h)
