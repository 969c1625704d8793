"""Concussion risk functions, expected concussions and the Combined Metric."""

import jax
import numpy as np
import pytest

import helmetopt  # noqa: F401  (float64)
from helmetopt._validate import InputError
from helmetopt.metrics.risk import RISK_FUNCTIONS, combined_metric, expected_concussions


def test_combined_metric_is_paper_eq8_with_the_published_normalisers():
    """Recomputed term by term in plain Python from paper eq. 8 (normalisers 4127 rad/s^2,
    38.0 rad/s and HIC15 208, the paper's grand averages) on 24 unequal tests."""
    rng = np.random.default_rng(8)
    alpha, omega, hic = rng.uniform(1e3, 9e3, 24), rng.uniform(10.0, 60.0, 24), rng.uniform(50.0, 500.0, 24)
    expected = sum(a / 4127.0 + w / 38.0 + h / 208.0 for a, w, h in zip(alpha, omega, hic)) / 24
    assert float(combined_metric(alpha, omega, hic)) == pytest.approx(expected, rel=1e-14)


def test_combined_metric_is_the_mean_over_tests():
    cm = combined_metric([4127.0, 0.0], [0.0, 76.0], [0.0, 0.0])
    assert float(cm) == pytest.approx((1.0 + 2.0) / 2, rel=1e-15)


def test_rowson_2012_is_a_logistic_about_its_even_odds_point():
    """P = 1/(1 + exp(-(b0 + b1 x))) with the published b0 = -12.531, b1 = 0.002 s^2/rad:
    even odds at x50 = -b0/b1, odd symmetry P(x50 + d) + P(x50 - d) = 1, and slope b1/4
    at x50 (the logistic's derivative at z = 0 is 1/4)."""
    risk = RISK_FUNCTIONS["rowson2012_rotational"]

    def probability(alpha_rad_s2):
        return risk.probability({"peak_angular_accel_rad_s2": alpha_rad_s2})

    x50 = 12.531 / 0.002
    assert float(probability(x50)) == pytest.approx(0.5, abs=1e-12)
    d = np.array([100.0, 1000.0, 3000.0])
    np.testing.assert_allclose(np.asarray(probability(x50 + d)) + np.asarray(probability(x50 - d)), 1.0, atol=1e-12)
    assert float(jax.grad(probability)(x50)) == pytest.approx(0.002 / 4, rel=1e-10)


# Hand values: 1 / (1 + exp(-z)) with z worked out from the published coefficients.
HAND_VALUES = [
    ("rowson2012_rotational", {"peak_angular_accel_rad_s2": 5000.0}, 0.0737133),  # z = -2.531
    (
        "rowson_duma2013_combined",
        {"peak_linear_accel_g": 0.0, "peak_angular_accel_rad_s2": 0.0},
        3.71689e-5,
    ),  # z = -10.2
    # z = -10.2 + 4.33 + 4.365 - 0.46 = -1.965
    ("rowson_duma2013_combined", {"peak_linear_accel_g": 100.0, "peak_angular_accel_rad_s2": 5000.0}, 0.122927),
    ("rowson_duma2013_hic15", {"hic15": 300.0}, 0.00413140),  # z = -5.485
    ("rowson_duma2013_linear", {"peak_linear_accel_g": 197.0}, 0.499825),  # z = -0.0007
    ("rowson_duma2013_rotational", {"peak_angular_accel_rad_s2": 11177.5}, 0.5),  # z = 0
    ("takhounts2013_bric_ais2", {"bric": 0.602}, 0.632121),  # 1 - 1/e
]


@pytest.mark.parametrize("name, metrics, expected", HAND_VALUES)
def test_hand_values(name, metrics, expected):
    assert float(RISK_FUNCTIONS[name].probability(metrics)) == pytest.approx(expected, rel=1e-5)


def test_only_the_single_metric_fits_with_a_published_se_have_a_ci():
    with_ci = {name for name, risk in RISK_FUNCTIONS.items() if risk.supports_ci95}
    assert with_ci == {"rowson_duma2013_linear", "rowson_duma2013_rotational", "rowson_duma2013_hic15"}
    with pytest.raises(InputError, match="no parameter uncertainty"):
        RISK_FUNCTIONS["rowson2012_rotational"].ci95({"peak_angular_accel_rad_s2": 5000.0})


def test_hic15_ci_uses_the_slope_plus_minus_196_se_with_fixed_intercept():
    lower, upper = RISK_FUNCTIONS["rowson_duma2013_hic15"].ci95({"hic15": 300.0})
    # z = -7.825 + (0.0078 -+ 1.96 * 0.00052) * 300 = -5.79076 and -5.17924
    assert float(lower) == pytest.approx(0.00304635, rel=1e-5)
    assert float(upper) == pytest.approx(0.00560074, rel=1e-5)


@pytest.mark.parametrize("name", ["rowson_duma2013_linear", "rowson_duma2013_rotational", "rowson_duma2013_hic15"])
def test_ci_brackets_the_estimate_and_collapses_at_zero_exposure(name):
    risk = RISK_FUNCTIONS[name]
    (metric,) = risk.inputs
    even_odds = -risk.intercept / risk.slopes[0]
    values = even_odds * np.array([0.0, 0.25, 0.5, 1.0, 1.5])
    point = np.asarray(risk.probability({metric: values}))
    lower, upper = (np.asarray(bound) for bound in risk.ci95({metric: values}))
    assert np.all(lower <= point) and np.all(point <= upper)
    assert np.all(lower[1:] < upper[1:])
    # With b0 held fixed the band has zero width where the metric is zero.
    assert lower[0] == pytest.approx(point[0], rel=1e-14) == upper[0]


def test_expected_concussions_sum_the_per_test_risks_and_bounds():
    risk = RISK_FUNCTIONS["rowson_duma2013_hic15"]
    metrics = {"hic15": np.linspace(50.0, 700.0, 24)}
    probabilities = np.asarray(risk.probability(metrics))
    lower, upper = risk.ci95(metrics)
    total = expected_concussions(probabilities, (lower, upper))
    assert float(total.expected) == pytest.approx(sum(float(p) for p in probabilities), rel=1e-14)
    assert float(total.lower) == pytest.approx(float(np.sum(lower)), rel=1e-14)
    assert float(total.lower) < float(total.expected) < float(total.upper)
    assert expected_concussions(probabilities).lower is None


def test_missing_metric_is_named():
    with pytest.raises(InputError, match="peak_linear_accel_g"):
        RISK_FUNCTIONS["rowson_duma2013_combined"].probability({"peak_angular_accel_rad_s2": 1000.0})
