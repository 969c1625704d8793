"""Resultant peaks, angular acceleration by differences, exact and smooth HIC."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import helmetopt  # noqa: F401  (float64)
from helmetopt._validate import InputError
from helmetopt.metrics.kinematics import (
    angular_acceleration,
    head_injury_criteria,
    head_injury_criterion,
    hic15,
    peak_resultant,
    smooth_head_injury_criterion,
)


def half_sine(amplitude_g=100.0, duration_s=0.010, sample_rate_hz=10_000.0, record_s=0.030):
    time_s = np.arange(round(record_s * sample_rate_hz) + 1) / sample_rate_hz
    return time_s, np.where(time_s <= duration_s, amplitude_g * np.sin(np.pi * time_s / duration_s), 0.0)


def half_sine_hic_continuous(amplitude_g, duration_s):
    """Continuous HIC of a half-sine (window shorter than 15 ms): symmetric windows of
    width w give w^-1.5 (2 A T / pi sin(pi w / 2T))^2.5; maximised on a fine grid."""
    width = np.linspace(1e-5, duration_s, 200_001)
    area = 2 * amplitude_g * duration_s / np.pi * np.sin(np.pi * width / (2 * duration_s))
    return np.max(width**-1.5 * area**2.5)


def test_peak_resultant_is_the_largest_norm_and_has_finite_gradient_at_rest():
    vectors = np.array([[3.0, 4.0, 0.0], [1.0, 1.0, 1.0], [0.0, 0.0, -6.0], [0.0, 0.0, 0.0]])
    assert float(peak_resultant(vectors)) == pytest.approx(6.0, rel=1e-15)
    gradient = jax.grad(peak_resultant)(jnp.zeros((4, 3)))
    assert np.all(np.isfinite(gradient))


def test_central_differences_are_exact_for_a_quadratic_on_a_uniform_grid():
    time_s = np.linspace(0.0, 0.02, 41)
    c, d = np.array([2e5, -1e5, 3e4]), np.array([10.0, 0.0, -4.0])
    omega = time_s[:, None] ** 2 * c + time_s[:, None] * d
    alpha = np.asarray(angular_acceleration(time_s, omega))
    np.testing.assert_allclose(alpha[1:-1], 2 * time_s[1:-1, None] * c + d, rtol=1e-10, atol=1e-8)
    step = time_s[1] - time_s[0]
    # Ends: one-sided first differences, (w1 - w0)/h = c (2 t0 + h) + d.
    np.testing.assert_allclose(alpha[0], c * (2 * time_s[0] + step) + d, rtol=1e-10)
    np.testing.assert_allclose(alpha[-1], c * (2 * time_s[-1] - step) + d, rtol=1e-10)


def test_central_differences_converge_at_second_order():
    errors = []
    for n in (101, 201):
        time_s = np.linspace(0.0, 0.05, n)
        omega = np.stack([np.sin(100 * time_s)] * 3, axis=1)
        alpha = np.asarray(angular_acceleration(time_s, omega))[1:-1, 0]
        errors.append(np.max(np.abs(alpha - 100 * np.cos(100 * time_s[1:-1]))))
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.02)


def test_exact_hic_of_a_half_sine_matches_the_continuous_optimum():
    time_s, accel_g = half_sine(sample_rate_hz=50_000.0)
    expected = half_sine_hic_continuous(100.0, 0.010)
    assert expected == pytest.approx(414.6, abs=0.1)  # docs/model.md section 6 check value
    assert float(hic15(time_s, accel_g)) == pytest.approx(expected, rel=1e-4)


def test_smooth_hic_lies_within_the_p_norm_bound_of_the_exact_one():
    time_s, accel_g = half_sine()
    sharpness = 1024
    exact = float(head_injury_criterion(time_s, accel_g))
    smooth = float(smooth_head_injury_criterion(time_s, accel_g, sharpness=sharpness))
    windows = time_s.size * 151  # at most one window per start sample and lag (15 ms at 10 kHz)
    assert exact <= smooth <= exact * windows ** (1 / sharpness)
    assert smooth == pytest.approx(exact, rel=0.01)  # the stated objective tolerance


@pytest.mark.slow
def test_hic_gradients_follow_the_power_law_in_amplitude():
    # HIC(s a) = s^2.5 HIC(a), exactly for both (the p-norm is homogeneous too); the
    # smooth value is within 1 % of the exact one, so its gradient is held to 1 %.
    time_s, accel_g = half_sine()

    def scaled(function):
        return lambda scale: function(time_s, scale * jnp.asarray(accel_g))

    exact_gradient = jax.grad(scaled(head_injury_criterion))(1.0)
    smooth_gradient = jax.grad(scaled(smooth_head_injury_criterion))(1.0)
    exact = float(head_injury_criterion(time_s, accel_g))
    assert float(exact_gradient) == pytest.approx(2.5 * exact, rel=1e-10)
    assert float(smooth_gradient) == pytest.approx(2.5 * exact, rel=0.01)
    smooth = float(smooth_head_injury_criterion(time_s, accel_g))
    assert float(smooth_gradient) == pytest.approx(2.5 * smooth, rel=1e-9)


def two_pulses(time_s):
    """The later pulse is larger, so the running maximum of a lag scan rises mid-scan."""
    accel_g = np.where(time_s < 0.008, 60 * np.sin(np.pi * time_s / 0.008), 0.0)
    return accel_g + np.where((time_s > 0.012) & (time_s < 0.024), 90 * np.sin(np.pi * (time_s - 0.012) / 0.012), 0.0)


def windows_hic_by_brute_force(time_s, accel_g, window_s=0.015):
    """HIC of every sample pair within the window, from its definition (NumPy)."""
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (accel_g[1:] + accel_g[:-1]) * np.diff(time_s))])
    start, end = np.triu_indices(time_s.size, k=1)
    duration = time_s[end] - time_s[start]
    inside = duration <= window_s * (1 + 1e-12)
    return duration[inside] * np.maximum((integral[end] - integral[start])[inside] / duration[inside], 0) ** 2.5


def test_one_pass_hic_pair_equals_the_exact_hic_and_a_direct_p_norm():
    time_s = np.arange(301) / 10_000.0
    accel_g = two_pulses(time_s)
    exact, smooth = (float(value) for value in head_injury_criteria(time_s, accel_g, 0.015, 1024))
    assert exact == pytest.approx(float(head_injury_criterion(time_s, accel_g)), rel=1e-14)
    hic_w = windows_hic_by_brute_force(time_s, accel_g)
    direct = hic_w.max() * np.sum((hic_w / hic_w.max()) ** 1024.0) ** (1 / 1024)
    assert exact == pytest.approx(hic_w.max(), rel=1e-12)
    assert smooth == pytest.approx(direct, rel=1e-12)


def test_hic_on_a_non_uniform_grid_and_with_traced_times_matches_brute_force():
    # A uniform grid takes the per-lag constant path; jittered or traced times take the
    # per-window one. All three must search the same windows. On the rippled plateau
    # the longest window wins, so a window even one sample too long would show.
    rng = np.random.default_rng(7)
    uniform = np.arange(241) / 8_000.0
    jittered = uniform + rng.uniform(-0.3, 0.3, uniform.size) / 8_000.0
    plateau = lambda t: np.where((t > 0.002) & (t < 0.028), 50 + 5 * np.sin(900 * t), 0.0)  # noqa: E731
    for time_s, accel_g in [(t, signal(t)) for t in (uniform, jittered) for signal in (two_pulses, plateau)]:
        hic_w = windows_hic_by_brute_force(time_s, accel_g)
        direct = hic_w.max() * np.sum((hic_w / hic_w.max()) ** 64.0) ** (1 / 64)
        concrete = head_injury_criteria(time_s, accel_g, 0.015, 64)
        traced = jax.jit(lambda t, a: head_injury_criteria(t, a, 0.015, 64))(time_s, accel_g)
        for exact, smooth in (concrete, traced):
            assert float(exact) == pytest.approx(hic_w.max(), rel=1e-12)
            assert float(smooth) == pytest.approx(direct, rel=1e-11)


def test_smooth_hic_rejects_a_sharpness_that_is_not_a_power_of_two():
    time_s, accel_g = half_sine()
    with pytest.raises(InputError, match="power of two"):
        smooth_head_injury_criterion(time_s, accel_g, sharpness=1000)


def test_bad_records_are_input_errors_not_zero(unchecked_types):
    time_s, accel_g = half_sine()
    cases = [
        ((time_s, accel_g, 0.0), r"HIC window_s \[s\] must be > 0"),
        ((time_s, accel_g, -0.015), r"HIC window_s \[s\] must be > 0"),
        ((time_s, accel_g[:-1], 0.015), "same length >= 2"),
        ((time_s, np.stack([accel_g] * 3, axis=1), 0.015), "resultant of"),
        ((time_s[::-1], accel_g, 0.015), "strictly increase"),
        ((np.zeros(0), np.zeros(0), 0.015), "same length >= 2"),
    ]
    for arguments, message in cases:
        with pytest.raises(InputError, match=message):
            head_injury_criterion(*arguments)
    assert np.isnan(float(hic15(time_s, np.full_like(accel_g, np.nan))))  # not 0
    assert np.isnan(float(hic15(time_s, np.where(time_s > 0.005, np.nan, accel_g))))
    for vectors in (np.array([3.0, 4.0, 0.0]), np.zeros((0, 3)), np.zeros((4, 2))):
        with pytest.raises(InputError, match=r"peak_resultant needs \[t >= 1, 3\]"):
            peak_resultant(vectors)
    # Inside jit the checks are shape checks only, and the value is unchanged.
    assert float(jax.jit(hic15)(time_s, accel_g)) == pytest.approx(float(hic15(time_s, accel_g)), rel=1e-12)
