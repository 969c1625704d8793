"""A helmet's score over the test matrix: Combined Metric and expected concussions.

Combined Metric: paper eq. 8. Expected concussions: ``E = sum_i p_i`` over the tests
for every risk function in :data:`helmetopt.metrics.risk.RISK_FUNCTIONS` (paper eqs.
9-12), with a 95% band where the function's parameter uncertainty is published
(the Rowson & Duma 2013 single-metric fits); Rowson 2012, the combined probability and
the BrIC Weibull curves have no published covariance, so no band. The Laksari et al.
functions are left out: their coefficients are not published in a reachable source.
"""

import equinox as eqx
from jaxtyping import Array, Float

from ..metrics.risk import RISK_FUNCTIONS, ExpectedConcussions, combined_metric, expected_concussions
from .matrix import MatrixMetrics


class HelmetScore(eqx.Module):
    """Combined Metric [-], per-test risks and expected concussions per risk function."""

    combined_metric: Float[Array, ""]
    risk: dict[str, Float[Array, " n"]]
    expected_concussions: dict[str, ExpectedConcussions]


def score_helmet(metrics: MatrixMetrics | dict) -> HelmetScore:
    """Score the per-test metrics of one helmet (:class:`MatrixMetrics`, or a mapping
    with its fields, as :class:`~helmetopt.optimize.batches.MatrixBatch` returns)."""
    if isinstance(metrics, dict):
        inputs = {name: metrics[name] for name in MatrixMetrics.__dataclass_fields__}
    else:
        inputs = {name: getattr(metrics, name) for name in MatrixMetrics.__dataclass_fields__}
    risk, expected = {}, {}
    for name, function in RISK_FUNCTIONS.items():
        risk[name] = function.probability(inputs)
        band = function.ci95(inputs) if function.supports_ci95 else None
        expected[name] = expected_concussions(risk[name], band)
    cm = combined_metric(inputs["peak_angular_accel_rad_s2"], inputs["peak_angular_velocity_rad_s"], inputs["hic15"])
    return HelmetScore(cm, risk, expected)
