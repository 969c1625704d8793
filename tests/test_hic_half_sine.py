"""HIC of a half-sine pulse against an independent closed-form search."""

import numpy as np
import pytest

from helmetopt.metrics.kinematics import head_injury_criterion, hic15, hic36


def _half_sine(peak_g, duration_s, sample_rate_hz=20_000):
    time = np.arange(0.0, 3 * duration_s, 1 / sample_rate_hz)
    accel = np.where(time < duration_s, peak_g * np.sin(np.pi * time / duration_s), 0.0)
    return time, accel


def test_hic15_of_100g_10ms_half_sine():
    time, accel = _half_sine(100.0, 0.010)
    assert float(hic15(time, accel)) == pytest.approx(414.6, abs=0.5)


def _hic_by_symmetric_window(peak_g, duration_s, window_s):
    """Analytic: the best window of a half-sine is centred on its peak; search its width."""
    widths = np.linspace(1e-6, min(window_s, duration_s), 200_001)
    half = widths / 2
    mid = duration_s / 2
    integral = (
        peak_g
        * duration_s
        / np.pi
        * (np.cos(np.pi * (mid - half) / duration_s) - np.cos(np.pi * (mid + half) / duration_s))
    )
    return np.max(widths * (integral / widths) ** 2.5)


@pytest.mark.parametrize("peak_g,duration_s", [(80.0, 0.006), (150.0, 0.020), (60.0, 0.040)])
def test_hic_matches_analytic_window_search(peak_g, duration_s):
    time, accel = _half_sine(peak_g, duration_s, sample_rate_hz=10_000)
    for window_s, measured in [(0.015, hic15(time, accel)), (0.036, hic36(time, accel))]:
        assert float(measured) == pytest.approx(_hic_by_symmetric_window(peak_g, duration_s, window_s), rel=2e-3)


def test_hic_scales_with_amplitude_to_the_2_5():
    time, accel = _half_sine(100.0, 0.010, 5_000)
    ratio = float(head_injury_criterion(time, 2 * accel)) / float(head_injury_criterion(time, accel))
    assert ratio == pytest.approx(2**2.5, rel=1e-12)


@pytest.mark.parametrize("peak_g, duration_s", [(100.0, 0.010), (40.0, 0.014), (220.0, 0.006)])
def test_severity_index_of_a_half_sine_is_the_closed_form(peak_g, duration_s):
    """SI = A^2.5 T Gamma(1.75) / (sqrt(pi) Gamma(2.25)) for a half-sine of peak A [g] and
    duration T [s]; the trapezoid rule on 10 kHz samples is within 1e-4 of it (the pulse
    is smooth inside and the 2.5 power is C1 at its ends), and zero padding adds nothing."""
    from math import gamma, pi, sqrt

    from helmetopt.metrics.kinematics import severity_index

    time_s = np.arange(0.0, 0.05, 1e-5)
    accel = np.where(time_s <= duration_s, peak_g * np.sin(np.pi * time_s / duration_s), 0.0)
    expected = peak_g**2.5 * duration_s * gamma(1.75) / (sqrt(pi) * gamma(2.25))
    assert float(severity_index(time_s, accel)) == pytest.approx(expected, rel=1e-4)
    assert float(severity_index(time_s, -accel)) == pytest.approx(expected, rel=1e-4)  # |a|
