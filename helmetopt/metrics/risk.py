"""Concussion risk functions, expected concussions and the Combined Metric.

Risk functions (paper eqs. 9-12) are small Equinox modules in :data:`RISK_FUNCTIONS`,
keyed by name. Each reads the per-test metrics it needs from a mapping
(``peak_linear_accel_g``, ``peak_angular_accel_rad_s2``, ``hic15``, ``bric``) and returns
one probability per test. These are scalars per test: resultant peaks and BrIC, computed
from J211 head-frame kinematics (:mod:`helmetopt.metrics.kinematics`,
:mod:`helmetopt.metrics.brain`); no axis enters here.

Omitted: the Laksari et al. (Stanford) risk functions on the angular-acceleration
vector, the angular-velocity vector and the brain angle, which the paper also uses:
their coefficients were not found in any source available here.
"""

import abc
from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError
from .brain import bric_risk

Z_95 = 1.96
"""Two-sided 95% normal quantile."""


class AbstractRisk(eqx.Module):
    """Probability of concussion from per-test metrics."""

    source: eqx.AbstractVar[str]

    @property
    @abc.abstractmethod
    def inputs(self) -> tuple[str, ...]:
        """Names of the metrics read from the mapping."""

    @property
    def supports_ci95(self) -> bool:
        """Whether a 95% confidence band is published for this function."""
        return False

    @abc.abstractmethod
    def probability(self, metrics: Mapping[str, ArrayLike]) -> Float[Array, "*n"]:
        """Risk in [0, 1], one value per test."""

    def ci95(self, metrics: Mapping[str, ArrayLike]) -> tuple[Float[Array, "*n"], Float[Array, "*n"]]:
        """95% band (lower, upper) of the probability."""
        raise InputError(
            f"no 95% CI for {self.source}: no parameter uncertainty (SE or covariance) is available for it"
        )

    def _metric(self, metrics: Mapping[str, ArrayLike], name: str) -> Float[Array, "*n"]:
        if name not in metrics:
            raise InputError(f"{self.source} needs metric {name!r}; given: {', '.join(sorted(metrics)) or 'none'}")
        return jnp.asarray(metrics[name], dtype=float)


class LogisticRisk(AbstractRisk):
    """``p = 1 / (1 + exp(-(b0 + sum_j b_j x_j)))``; each term ``x_j`` is a product of metrics.

    With ``slope_standard_error`` (single-term fits only) the 95% band takes the slope
    ``b1 +- 1.96 SE(b1)`` with ``b0`` held fixed. This is an approximation: only SE(b1)
    is published, not SE(b0) or the covariance, so the intercept's uncertainty is left out.
    """

    intercept: float
    slopes: tuple[float, ...]
    terms: tuple[tuple[str, ...], ...] = eqx.field(static=True)
    source: str = eqx.field(static=True)
    slope_standard_error: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if len(self.slopes) != len(self.terms):
            raise InputError(f"{self.source}: {len(self.slopes)} slopes for {len(self.terms)} terms")
        if self.slope_standard_error is not None and len(self.terms) != 1:
            raise InputError(f"{self.source}: a slope standard error needs exactly one term")

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(name for term in self.terms for name in term))

    @property
    def supports_ci95(self) -> bool:
        return self.slope_standard_error is not None

    def _probability_with(self, metrics, slopes) -> Float[Array, "*n"]:
        predictor = self.intercept
        for slope, term in zip(slopes, self.terms):
            product = 1.0
            for name in term:
                product = product * self._metric(metrics, name)
            predictor = predictor + slope * product
        return jax.nn.sigmoid(predictor)

    def probability(self, metrics):
        return self._probability_with(metrics, self.slopes)

    def ci95(self, metrics):
        if not self.supports_ci95:
            return super().ci95(metrics)
        (slope,) = self.slopes
        shift = Z_95 * self.slope_standard_error
        low = self._probability_with(metrics, (slope - shift,))
        high = self._probability_with(metrics, (slope + shift,))
        return jnp.minimum(low, high), jnp.maximum(low, high)


class BricWeibullRisk(AbstractRisk):
    """Takhounts et al. 2013 Weibull risk of AIS1+ or AIS2+ brain injury from BrIC."""

    level: str = eqx.field(static=True)
    source: str = eqx.field(static=True)

    @property
    def inputs(self) -> tuple[str, ...]:
        return ("bric",)

    def probability(self, metrics):
        return bric_risk(self._metric(metrics, "bric"), self.level)


_ACCEL = "peak_linear_accel_g"
_ROTATION = "peak_angular_accel_rad_s2"
_SINGLE_FIT = "Rowson & Duma, Ann Biomed Eng 41 (2013), Table 3 (PMC3605215)"

RISK_FUNCTIONS: dict[str, AbstractRisk] = {
    "rowson2012_rotational": LogisticRisk(
        -12.531, (0.0020,), ((_ROTATION,),), "Rowson et al., Ann Biomed Eng 40 (2012), rotational acceleration"
    ),
    "rowson_duma2013_combined": LogisticRisk(
        -10.2,
        (0.0433, 0.000873, -9.2e-7),
        ((_ACCEL,), (_ROTATION,), (_ACCEL, _ROTATION)),
        "Rowson & Duma, Ann Biomed Eng 41 (2013), combined probability",
    ),
    "rowson_duma2013_linear": LogisticRisk(
        -10.028, (0.0509,), ((_ACCEL,),), _SINGLE_FIT + ", linear acceleration", 0.00279
    ),
    "rowson_duma2013_rotational": LogisticRisk(
        -8.942, (0.0008,), ((_ROTATION,),), _SINGLE_FIT + ", rotational acceleration", 0.00005
    ),
    "rowson_duma2013_hic15": LogisticRisk(-7.825, (0.0078,), (("hic15",),), _SINGLE_FIT + ", HIC15", 0.00052),
    "takhounts2013_bric_ais1": BricWeibullRisk("AIS1+", "Takhounts et al., Stapp 57 (2013), BrIC AIS1+"),
    "takhounts2013_bric_ais2": BricWeibullRisk("AIS2+", "Takhounts et al., Stapp 57 (2013), BrIC AIS2+"),
}


class ExpectedConcussions(eqx.Module):
    """Expected number of concussions over a test series, with its 95% band if known."""

    expected: Float[Array, ""]
    lower: Float[Array, ""] | None = None
    upper: Float[Array, ""] | None = None


def expected_concussions(
    probabilities: Float[ArrayLike, " n"],
    ci95: tuple[Float[ArrayLike, " n"], Float[ArrayLike, " n"]] | None = None,
) -> ExpectedConcussions:
    """``E = sum_i p_i`` over the tests; the band sums the per-test bounds (docs/model.md section 7).

    Summing the bounds treats the tests' errors as fully correlated, which they are: one
    fitted coefficient drives them all.
    """
    expected = jnp.sum(jnp.asarray(probabilities, dtype=float))
    if ci95 is None:
        return ExpectedConcussions(expected)
    lower, upper = ci95
    return ExpectedConcussions(
        expected, jnp.sum(jnp.asarray(lower, dtype=float)), jnp.sum(jnp.asarray(upper, dtype=float))
    )


# Combined Metric normalisers: grand averages over all helmets the paper tested (eq. 8).
CM_ANGULAR_ACCEL_RAD_S2 = 4127.0
CM_ANGULAR_VELOCITY_RAD_S = 38.0
CM_HIC15 = 208.0


def combined_metric(
    peak_angular_accel_rad_s2: Float[ArrayLike, "*n"] | Sequence[float],
    peak_angular_velocity_rad_s: Float[ArrayLike, "*n"] | Sequence[float],
    hic15: Float[ArrayLike, "*n"] | Sequence[float],
) -> Float[Array, ""]:
    """Combined Metric (paper eq. 8): mean over tests of ``alpha/4127 + omega/38.0 + HIC15/208``.

    The paper averages over its 24 NFL linear-impactor tests; any number of tests works,
    one test's scalars included (the design batch maps it over its tests).
    """
    per_test = (
        jnp.asarray(peak_angular_accel_rad_s2, dtype=float) / CM_ANGULAR_ACCEL_RAD_S2
        + jnp.asarray(peak_angular_velocity_rad_s, dtype=float) / CM_ANGULAR_VELOCITY_RAD_S
        + jnp.asarray(hic15, dtype=float) / CM_HIC15
    )
    return jnp.mean(per_test)
