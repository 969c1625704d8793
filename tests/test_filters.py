"""SAE J211/1 CFC and Butterworth zero-phase filters against closed forms and scipy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import helmetopt  # noqa: F401  (float64)
from helmetopt._validate import InputError
from helmetopt.metrics.filters import LowPassBiquad, butterworth_lowpass, cfc_filter

SAMPLE_RATE_HZ = 10_000.0


def forward_backward_gain(frequency_hz, design_hz, order, sample_rate_hz=SAMPLE_RATE_HZ):
    """|H|^2 of a prewarped bilinear Butterworth: 1 / (1 + (tan(pi f/fs) / tan(pi fc/fs))^(2N))."""
    ratio = np.tan(np.pi * frequency_hz / sample_rate_hz) / np.tan(np.pi * design_hz / sample_rate_hz)
    return 1.0 / (1.0 + ratio ** (2 * order))


def steady_amplitude(filtered, frequency_hz, middle):
    """Amplitude of the ``frequency_hz`` sinusoid in ``filtered[middle]`` by least squares."""
    t = np.arange(filtered.shape[0])[middle] / SAMPLE_RATE_HZ
    basis = np.stack([np.sin(2 * np.pi * frequency_hz * t), np.cos(2 * np.pi * frequency_hz * t)], axis=1)
    coefficients, *_ = np.linalg.lstsq(basis, np.asarray(filtered)[middle], rcond=None)
    return np.hypot(*coefficients)


def test_constant_record_passes_unchanged():
    constant = np.full((400, 3), [1.0, -250.0, 7.5])
    np.testing.assert_allclose(cfc_filter(constant, SAMPLE_RATE_HZ, 1000), constant, rtol=1e-12)
    np.testing.assert_allclose(butterworth_lowpass(constant, SAMPLE_RATE_HZ, 300.0), constant, rtol=1e-12)


def test_cfc_coefficients_are_the_j211_formulas():
    cfc, period = 180.0, 1 / SAMPLE_RATE_HZ
    wd = 2 * np.pi * cfc * 2.0775
    wa = np.tan(wd * period / 2)
    d = 1 + np.sqrt(2) * wa + wa**2
    a0 = wa**2 / d
    expected = [a0, 2 * a0, a0, -2 * (wa**2 - 1) / d, (-1 + np.sqrt(2) * wa - wa**2) / d]
    section = LowPassBiquad.butterworth(wa, 1 / np.sqrt(2))
    got = [section.a0, section.a1, section.a2, section.b1, section.b2]
    np.testing.assert_allclose(got, expected, rtol=1e-14)
    # One pass of the J211 recursion on an impulse must match the difference equation by hand.
    impulse = np.zeros(5)
    impulse[2] = 1.0  # leading zeros: the at-rest start on x[0] = 0 is then plain zero state
    y = np.asarray(section.run(jnp.asarray(impulse)))
    by_hand = [0.0, 0.0, a0]
    by_hand.append(2 * a0 + expected[3] * by_hand[2])
    by_hand.append(a0 + expected[3] * by_hand[3] + expected[4] * by_hand[2])
    np.testing.assert_allclose(y, by_hand, rtol=1e-13, atol=1e-300)


@pytest.mark.parametrize("frequency_hz", [124.65, 600.0, 1500.0])
def test_cfc60_attenuation_matches_the_squared_magnitude(frequency_hz):
    n = 6000
    tone = np.sin(2 * np.pi * frequency_hz * np.arange(n) / SAMPLE_RATE_HZ)
    filtered = cfc_filter(tone, SAMPLE_RATE_HZ, 60)
    expected = forward_backward_gain(frequency_hz, 2.0775 * 60, order=2)
    np.testing.assert_allclose(steady_amplitude(filtered, frequency_hz, slice(1500, 4500)), expected, rtol=1e-7)
    if frequency_hz > 1000:
        assert expected < 1e-4  # the check is on a strongly attenuated tone, not a passband one


@pytest.mark.parametrize("frequency_hz", [300.0, 1200.0])
def test_butterworth_attenuation_matches_the_squared_magnitude(frequency_hz):
    n = 6000
    tone = np.sin(2 * np.pi * frequency_hz * np.arange(n) / SAMPLE_RATE_HZ)
    filtered = butterworth_lowpass(tone, SAMPLE_RATE_HZ, 300.0)
    expected = forward_backward_gain(frequency_hz, 300.0, order=4)
    np.testing.assert_allclose(steady_amplitude(filtered, frequency_hz, slice(1500, 4500)), expected, rtol=1e-7)


def test_butterworth_matches_scipy_design_and_filtfilt():
    signal = pytest.importorskip("scipy.signal")
    t = np.arange(3000) / SAMPLE_RATE_HZ
    record = np.sin(2 * np.pi * 40 * t) + 0.3 * np.sin(2 * np.pi * 900 * t) + 5 * t
    sos = signal.butter(4, 300.0, fs=SAMPLE_RATE_HZ, output="sos")
    # Same start-up as scipy without padding: steady state on the end samples.
    np.testing.assert_allclose(
        butterworth_lowpass(record, SAMPLE_RATE_HZ, 300.0), signal.sosfiltfilt(sos, record, padtype=None), atol=1e-12
    )
    # Default odd padding differs only near the ends; the interior must agree.
    b, a = signal.butter(4, 300.0, fs=SAMPLE_RATE_HZ)
    ours = np.asarray(butterworth_lowpass(record, SAMPLE_RATE_HZ, 300.0))
    np.testing.assert_allclose(ours[500:-500], signal.filtfilt(b, a, record)[500:-500], atol=1e-9)


def test_butterworth_sections_multiply_to_scipy_transfer_function():
    signal = pytest.importorskip("scipy.signal")
    b_ref, a_ref = signal.butter(4, 300.0, fs=SAMPLE_RATE_HZ)
    k = np.tan(np.pi * 300.0 / SAMPLE_RATE_HZ)
    numerator, denominator = np.ones(1), np.ones(1)
    for index in range(2):
        section = LowPassBiquad.butterworth(k, 1 / (2 * np.sin((2 * index + 1) * np.pi / 8)))
        numerator = np.convolve(numerator, [section.a0, section.a1, section.a2])
        denominator = np.convolve(denominator, [1.0, -section.b1, -section.b2])
    np.testing.assert_allclose(numerator, b_ref, rtol=1e-10)
    np.testing.assert_allclose(denominator, a_ref, rtol=1e-10, atol=1e-14)


def test_filters_are_jittable_and_differentiable():
    rng = np.random.default_rng(0)
    record, weights = rng.normal(size=300), rng.normal(size=300)

    def objective(cutoff_hz):
        return jnp.dot(weights, butterworth_lowpass(record, SAMPLE_RATE_HZ, cutoff_hz))

    gradient = jax.jit(jax.grad(objective))(300.0)
    step = 1e-3
    finite_difference = (objective(300.0 + step) - objective(300.0 - step)) / (2 * step)
    np.testing.assert_allclose(gradient, finite_difference, rtol=1e-6)


def test_bad_parameters_are_rejected_with_the_fix():
    with pytest.raises(InputError, match="Nyquist"):
        cfc_filter(np.zeros(10), 2000.0, 1000)
    with pytest.raises(InputError, match="even integer"):
        butterworth_lowpass(np.zeros(10), SAMPLE_RATE_HZ, 300.0, order=3)
    with pytest.raises(InputError, match="cfc_class"):
        cfc_filter(np.zeros(10), SAMPLE_RATE_HZ, -60)
    with pytest.raises(InputError, match="cfc_class must be an SAE J211 class, one of 60, 180, 600, 1000; got 7"):
        cfc_filter(np.zeros(10), SAMPLE_RATE_HZ, 7)
