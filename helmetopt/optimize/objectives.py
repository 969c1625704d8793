"""Design objectives: weighted terms, each a per-test quantity aggregated over a batch.

``J = sum_k w_k agg(q_k) / agg(q_k at the initial design)``: each term is scaled by its
value at the starting design, so weights are dimensionless and the initial J equals
the sum of the weights. Aggregates: ``mean`` (optionally exposure-weighted per test) and
``worst`` (a smooth maximum over tests, for gradients).
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._smooth import smooth_max
from .._validate import InputError, require_choice
from .batches import AbstractImpactBatch
from .parameters import DamperDesign

TERM_METRICS: dict[str, str] = {
    "relative_displacement": "smooth_max_relative_displacement_m",
    "damage": "smooth_damage",
    "angular_acceleration": "smooth_peak_angular_accel_rad_s2",
    "hic15": "smooth_hic15",
    "peak_force": "smooth_peak_force_N",
    "expected_concussions": "smooth_concussion_risk",
    "combined_metric": "smooth_combined_metric",
}
"""Objective term name -> the smooth per-test metric of the batch it reads."""

TERMS = (*TERM_METRICS, "stroke")
"""Every objective term; ``stroke`` (helmet thickness) is the stroke D [m] of the
location each test hits."""


def _term_per_test(name: str, metrics: dict, stroke_m: Float[Array, " t"]) -> Float[Array, " t"]:
    return stroke_m if name == "stroke" else metrics[TERM_METRICS[name]]


@eqx.filter_jit
def evaluate_design(design: DamperDesign, batch: AbstractImpactBatch) -> dict[str, Float[Array, " t"]]:
    """Per-test metrics of ``design`` on ``batch`` (compiled once per batch shape)."""
    return batch.evaluate(design.pads(batch.location_index))


AGGREGATES = ("mean", "worst", "exposure")


class DesignObjective(eqx.Module):
    """``J(design, batch)``: weighted, initial-value-scaled sum of aggregated terms.

    ``test_weights`` [T] are the exposure weights (uniform for ``mean``);
    ``worst_case_sharpness`` sets the smooth maximum's temperature (see
    :func:`~helmetopt._smooth.smooth_max`). ``scales`` [K] come from :meth:`calibrated`.
    """

    names: tuple[str, ...] = eqx.field(static=True)
    aggregate: str = eqx.field(static=True)
    worst_case_sharpness: float = eqx.field(static=True)
    weights: Float[Array, " k"]
    test_weights: Float[Array, " t"]
    scales: Float[Array, " k"]

    def __init__(
        self,
        weights: dict[str, float],
        test_weights: ArrayLike,
        aggregate="mean",
        worst_case_sharpness=50.0,
        scales=None,
    ):
        for name in weights:
            require_choice("objective term", name, TERMS)
        require_choice("aggregate", aggregate, AGGREGATES)
        if not weights:
            raise InputError("objective needs at least one term, e.g. terms = {peak_force = 1.0}")
        self.names = tuple(weights)
        self.aggregate = aggregate
        self.worst_case_sharpness = float(worst_case_sharpness)
        self.weights = jnp.asarray([weights[n] for n in self.names], dtype=float)
        self.test_weights = jnp.asarray(test_weights, dtype=float)
        self.scales = jnp.ones(len(self.names)) if scales is None else jnp.asarray(scales, dtype=float)

    def check_batch(self, metric_names) -> None:
        """Raise :class:`InputError` if a term needs a metric the scenario lacks."""
        for name in self.names:
            needed = TERM_METRICS.get(name)
            if needed is not None and needed not in metric_names:
                raise InputError(
                    f"objective term {name!r} needs metric {needed!r}, which this scenario does not compute"
                )

    def per_test(self, metrics: dict, design: DamperDesign, batch: AbstractImpactBatch) -> Float[Array, "k t"]:
        """Each term's per-test quantity."""
        stroke = design.max_stroke_m()[batch.location_index]
        return jnp.stack([_term_per_test(name, metrics, stroke) for name in self.names])

    def aggregated(self, metrics: dict, design: DamperDesign, batch: AbstractImpactBatch) -> Float[Array, " k"]:
        """Each term aggregated over the tests, unscaled (in the metric's own units)."""
        values = self.per_test(metrics, design, batch)
        if self.aggregate == "worst":
            return jnp.stack([smooth_max(row, self.worst_case_sharpness) for row in values])
        return values @ self.test_weights / jnp.sum(self.test_weights)

    def value(self, metrics: dict, design: DamperDesign, batch: AbstractImpactBatch) -> Float[Array, ""]:
        """J from already evaluated metrics."""
        return jnp.sum(self.weights * self.aggregated(metrics, design, batch) / self.scales)

    def __call__(self, design: DamperDesign, batch: AbstractImpactBatch) -> Float[Array, ""]:
        return self.value(batch.evaluate(design.pads(batch.location_index)), design, batch)

    def calibrated(self, design: DamperDesign, batch: AbstractImpactBatch) -> "DesignObjective":
        """This objective with each term scaled by its value at ``design``."""
        terms = self.aggregated(evaluate_design(design, batch), design, batch)
        for name, term in zip(self.names, terms.tolist()):
            if not term > 0 or not jnp.isfinite(term):
                raise InputError(
                    f"objective term {name!r} is {term} at the initial design, so it cannot be scaled "
                    "(e.g. relative_displacement on a rigid head); remove it or change the head"
                )
        weights = dict(zip(self.names, self.weights.tolist()))
        return DesignObjective(weights, self.test_weights, self.aggregate, self.worst_case_sharpness, terms)
