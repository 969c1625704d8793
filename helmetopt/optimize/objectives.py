"""Design objectives: weighted terms, each a per-test quantity aggregated over a batch.

``J = sum_k w_k agg(q_k) / agg(q_k at the initial design)``: each term is scaled by its
value at the starting design, so weights are dimensionless and the initial J equals
the sum of the weights. The aggregation is a typed object: :class:`Mean`,
:class:`Exposure` (a mean weighted per test) or :class:`Worst` (a smooth maximum over
tests, for gradients); a configuration names one of :data:`AGGREGATIONS`.
"""

import abc
import functools
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._programs import stored_jit
from .._smooth import smooth_max
from .._validate import InputError, require_choice
from .batches import AbstractImpactBatch
from .liner_design import Design, LinerDesign
from .scenario_set import scenario_metric_names, scenario_names, split_name, with_prefix

TERM_METRICS: dict[str, tuple[str, ...]] = {
    "relative_displacement": ("smooth_max_relative_displacement_m",),
    "damage": ("smooth_damage",),
    "angular_acceleration": ("smooth_peak_angular_accel_rad_s2",),
    # The exact HIC over samples (a max over windows of a smooth integral) is
    # differentiable almost everywhere: a batch with no smoothed HIC (the drop) trains on it.
    "hic15": ("smooth_hic15", "hic15"),
    "peak_force": ("smooth_peak_force_N",),
    "expected_concussions": ("smooth_concussion_risk",),
    "combined_metric": ("smooth_combined_metric",),
    "mps95": ("smooth_mps95",),
    "csdm15": ("smooth_csdm15",),
    # Drop certification's (helmetopt.scenarios.certification): the Severity Index is an
    # integral of the pulse, smooth in the design; the peak has a smooth stand-in there.
    "severity_index": ("severity_index",),
    "peak_linear_accel": ("smooth_peak_linear_accel_g", "peak_linear_accel_g"),
}
"""Objective term name -> the per-test metrics of a batch it can read, in order of
preference: the smooth stand-in first; the term reads the first one the batch computes
(:func:`term_metric`)."""


def term_metric(term: str, metric_names: tuple[str, ...]) -> str | None:
    """The metric objective term ``term`` reads from a batch computing ``metric_names``,
    or None if the batch computes none of them."""
    return next((name for name in TERM_METRICS[term] if name in metric_names), None)


def _stroke_per_test(design, batch: AbstractImpactBatch) -> Float[Array, " t"]:
    if isinstance(design, LinerDesign):  # one helmet: every test sees the same liner
        return jnp.full(batch.location_index.shape, jnp.mean(design.damper_stroke_m()))
    return design.max_stroke_m()[batch.location_index]


DESIGN_TERMS: dict[str, Callable[[Design, AbstractImpactBatch], Float[Array, " t"]]] = {
    "stroke": _stroke_per_test,
}
"""Objective terms read from the design, not from the batch's metrics: ``stroke`` (helmet
thickness) is the stroke D [m] of the location each test hits (main scenario only); for
a liner, its dampers' mean stroke, the same for every test."""

TERMS = (*TERM_METRICS, *DESIGN_TERMS)
"""Every objective term."""


def _term_per_test(name: str, metrics: dict, design: Design, batch: AbstractImpactBatch) -> Float[Array, " t"]:
    """The term's quantity per row of its scenario (:meth:`DesignObjective.require_computable`
    has checked that ``metrics`` holds it)."""
    scenario, term = split_name(name)
    if term in DESIGN_TERMS:
        return DESIGN_TERMS[term](design, batch)
    return metrics[with_prefix(scenario, term_metric(term, scenario_metric_names(batch, scenario)))]


@functools.partial(stored_jit, "evaluate-design")
def evaluate_design(design: Design, batch: AbstractImpactBatch) -> dict[str, Float[Array, " t"]]:
    """Per-test metrics of ``design`` on ``batch`` (compiled once per batch shape): the
    reported scores of a study and of ``helmetopt evaluate --design``, one program for
    both (its traced program kept where the command line keeps programs)."""
    return batch.evaluate_design(design)


class AbstractAggregation(eqx.Module):
    """How the per-test values of each term become one number per term."""

    name: ClassVar[str]

    @classmethod
    def from_options(
        cls, *, worst_case_sharpness: float, location_weights: tuple[float, ...], speed_weights: tuple[float, ...]
    ) -> "AbstractAggregation":
        """This aggregation with the options of the ``[objective]`` settings
        (:class:`~helmetopt.optimize.settings.ObjectiveSettings`) it reads."""
        return cls()

    def test_weights(self, batch: AbstractImpactBatch) -> np.ndarray:
        """Per-test weights [T]: ones unless the aggregation weighs exposures."""
        return np.ones(batch.num_tests)

    @abc.abstractmethod
    def __call__(self, values: Float[Array, "k t"], test_weights: Float[Array, " t"]) -> Float[Array, " k"]:
        """Each row of ``values`` aggregated over the tests."""


def _weighted_mean(values: Float[Array, "k t"], test_weights: Float[Array, " t"]) -> Float[Array, " k"]:
    return values @ test_weights / jnp.sum(test_weights)


class Mean(AbstractAggregation):
    """The mean over the tests, each counted once."""

    name: ClassVar[str] = "mean"

    def __call__(self, values, test_weights):
        return _weighted_mean(values, test_weights)


class Worst(AbstractAggregation):
    """A smooth maximum over the tests (:func:`~helmetopt._smooth.smooth_max`, whose
    temperature ``sharpness`` sets), so that the worst test has a gradient."""

    name: ClassVar[str] = "worst"
    sharpness: float = eqx.field(static=True, default=50.0)

    @classmethod
    def from_options(cls, *, worst_case_sharpness, **unused):
        return cls(float(worst_case_sharpness))

    def __call__(self, values, test_weights):
        return jnp.stack([smooth_max(row, self.sharpness) for row in values])


class Exposure(AbstractAggregation):
    """The mean weighted by exposure: a test's weight is its location's weight times its
    speed's (``location_weights``: one per location, empty for ones; ``speed_weights``:
    one per distinct speed of the batch, in increasing order of speed)."""

    name: ClassVar[str] = "exposure"
    location_weights: tuple[float, ...] = eqx.field(static=True, default=())
    speed_weights: tuple[float, ...] = eqx.field(static=True, default=())

    @classmethod
    def from_options(cls, *, location_weights, speed_weights, **unused):
        return cls(tuple(location_weights), tuple(speed_weights))

    def test_weights(self, batch):
        speeds = np.unique(np.asarray(batch.speed_m_s))
        location = np.asarray(self.location_weights or np.ones(len(batch.location_names)))
        if location.shape[0] != len(batch.location_names):
            raise InputError(
                f"config [objective] location_weights needs one weight per location ({len(batch.location_names)}), "
                f"got {location.shape[0]}"
            )
        if len(self.speed_weights) != speeds.shape[0]:
            raise InputError(
                f"config [objective] speed_weights needs one weight per distinct speed of the tests "
                f"({speeds.shape[0]}: {', '.join(f'{v:g}' for v in speeds)} m/s), got {len(self.speed_weights)}"
            )
        speed_index = np.searchsorted(speeds, np.asarray(batch.speed_m_s))
        return location[np.asarray(batch.location_index)] * np.asarray(self.speed_weights)[speed_index]

    def __call__(self, values, test_weights):
        return _weighted_mean(values, test_weights)


AGGREGATIONS: dict[str, type[AbstractAggregation]] = {cls.name: cls for cls in (Mean, Worst, Exposure)}
"""Aggregation name (the config's ``[objective] aggregate``) -> class."""


class DesignObjective(eqx.Module):
    """``J(design, batch)``: weighted, initial-value-scaled sum of aggregated terms.

    ``test_weights`` [T] weigh the tests (``aggregation.test_weights(batch)``; uniform
    but for :class:`Exposure`). ``scales`` [K] come from :meth:`calibrated`.

    A term's name is a term of :data:`TERMS` (on the main scenario) or
    ``<scenario>.<term>``, on a named scenario of a
    :class:`~helmetopt.optimize.scenario_set.ScenarioBatch`; those are aggregated
    over their own rows, each counted once (the exposure weights are the main
    scenario's tests').
    """

    names: tuple[str, ...] = eqx.field(static=True)
    aggregation: AbstractAggregation
    weights: Float[Array, " k"]
    test_weights: Float[Array, " t"]
    scales: Float[Array, " k"]

    def __init__(
        self,
        weights: dict[str, float],
        test_weights: ArrayLike,
        aggregation: AbstractAggregation = Mean(),
        scales=None,
    ):
        for name in weights:
            require_choice("objective term", split_name(name)[1], TERMS)
        if not isinstance(aggregation, AbstractAggregation):
            raise InputError(
                f"aggregation must be one of {', '.join(f'{c.__name__}()' for c in AGGREGATIONS.values())} "
                f"(parse a name with AGGREGATIONS[name]), got {aggregation!r}"
            )
        if not weights:
            raise InputError("objective needs at least one term, e.g. terms = {peak_force = 1.0}")
        self.names = tuple(weights)
        self.aggregation = aggregation
        self.weights = jnp.asarray([weights[n] for n in self.names], dtype=float)
        self.test_weights = jnp.asarray(test_weights, dtype=float)
        self.scales = jnp.ones(len(self.names)) if scales is None else jnp.asarray(scales, dtype=float)

    def require_computable(self, batch: AbstractImpactBatch) -> None:
        """:class:`InputError` naming the first term that needs a metric ``batch`` does not
        compute (from its :attr:`~AbstractImpactBatch.metric_names`, before anything is traced)."""
        for name in self.names:
            scenario, term = split_name(name)
            if scenario is not None and scenario not in scenario_names(batch):
                raise InputError(
                    f"objective term {name!r} names scenario {scenario!r}, which this study does not have; "
                    f"its named scenarios: {', '.join(scenario_names(batch)) or 'none'}"
                )
            if scenario is not None and term in DESIGN_TERMS:
                raise InputError(f"objective term {name!r} reads the design, not a scenario: write {term!r}")
            metric_names = scenario_metric_names(batch, scenario)
            if term in TERM_METRICS and term_metric(term, metric_names) is None:
                needed = " or ".join(repr(metric) for metric in TERM_METRICS[term])
                where = "this scenario" if scenario is None else f"scenario {scenario!r}"
                computable = [t for t in TERM_METRICS if term_metric(t, metric_names) is not None]
                raise InputError(
                    f"objective term {name!r} needs metric {needed}, which {where} does not compute; "
                    f"its terms: {', '.join(computable)}"
                )

    def per_test(self, metrics: dict, design: Design, batch: AbstractImpactBatch) -> list[Array]:
        """Each term's quantity per row of its scenario."""
        self.require_computable(batch)  # for callers that skipped build_problem's check
        return [_term_per_test(name, metrics, design, batch) for name in self.names]

    def aggregated(self, metrics: dict, design: Design, batch: AbstractImpactBatch) -> Float[Array, " k"]:
        """Each term aggregated over its scenario's rows, unscaled (in the metric's own units)."""
        values = self.per_test(metrics, design, batch)
        if all(split_name(name)[0] is None for name in self.names):  # one scenario: one aggregation
            return self.aggregation(jnp.stack(values), self.test_weights)
        return jnp.stack(
            [
                self.aggregation(row[None], self.test_weights if split_name(name)[0] is None else jnp.ones_like(row))[0]
                for name, row in zip(self.names, values)
            ]
        )

    def value(self, metrics: dict, design: Design, batch: AbstractImpactBatch) -> Float[Array, ""]:
        """J from already evaluated metrics."""
        return jnp.sum(self.weights * self.aggregated(metrics, design, batch) / self.scales)

    def __call__(self, design: Design, batch: AbstractImpactBatch) -> Float[Array, ""]:
        return self.value(batch.evaluate_design(design), design, batch)

    def calibrated(self, metrics: dict, design: Design, batch: AbstractImpactBatch) -> "DesignObjective":
        """This objective with each term scaled by its value at ``design``, whose per-test
        ``metrics`` on ``batch`` are given (e.g. :func:`~helmetopt.optimize.loop.design_metrics`)."""
        terms = self.aggregated(metrics, design, batch)
        for name, term in zip(self.names, terms.tolist()):
            if not term > 0 or not jnp.isfinite(term):
                raise InputError(
                    f"objective term {name!r} is {term} at the initial design, so it cannot be scaled "
                    "(e.g. relative_displacement on a rigid head); remove it or change the head"
                )
        weights = dict(zip(self.names, self.weights.tolist()))
        return DesignObjective(weights, self.test_weights, self.aggregation, terms)
