"""Orifice schedules: every parameter value is physical; the closed form is eq. 7."""

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import helmetopt as ho
from helmetopt.models.pads import default_knot_fractions
from helmetopt.models.pads.orifice import sampled_area_m2


@settings(max_examples=40, deadline=None)
@given(
    raw=st.lists(st.floats(-20, 5), min_size=5, max_size=5),
    log_floor=st.floats(-16, -6),
)
@pytest.mark.slow
def test_any_knot_parameters_give_positive_monotone_schedule_with_floor(raw, log_floor):
    orifice = ho.KnotOrifice(default_knot_fractions(6), np.asarray(raw), np.asarray(log_floor))
    fractions = np.linspace(-0.1, 1.1, 241)
    # In one compiled call (the same program for every example), not op by op.
    areas = np.asarray(sampled_area_m2(orifice, fractions * 0.04, 0.04))
    assert np.all(areas > 0)
    assert np.all(np.diff(areas) <= 1e-12 * areas[:-1])
    assert areas.min() == pytest.approx(np.exp(log_floor), rel=1e-9)


def test_knot_schedule_passes_through_given_areas():
    fractions = default_knot_fractions(5)
    areas = np.array([2e-4, 1.5e-4, 9e-5, 4e-5, 1e-5])
    orifice = ho.KnotOrifice.from_areas(fractions, areas)
    np.testing.assert_allclose(orifice.knot_areas_m2(), areas, rtol=1e-12)
    np.testing.assert_allclose(orifice.area_m2(fractions * 0.03, 0.03), areas, rtol=1e-12)


def test_between_knots_log_area_is_the_fritsch_carlson_cubic_hermite_spline():
    """log A(s/D) is the C1 cubic Hermite spline through the knots' log areas whose slopes
    are the harmonic means of the neighbouring secants (the end secants at the ends):
    equal to scipy's ``CubicHermiteSpline`` with those slopes, in value and in slope,
    between knots, exactly at every knot (where the segment changes) and at the ends;
    constant past them. Round-off only: 1e-12 relative in log A."""
    import jax
    from scipy.interpolate import CubicHermiteSpline

    fractions = default_knot_fractions(7)
    areas = np.array([2e-4, 1.7e-4, 1.1e-4, 8e-5, 3e-5, 1.2e-5, 2e-6])
    orifice = ho.KnotOrifice.from_areas(fractions, areas)
    secants = np.diff(np.log(areas)) / np.diff(fractions)
    slopes = np.concatenate([secants[:1], 2.0 / (1.0 / secants[:-1] + 1.0 / secants[1:]), secants[-1:]])
    spline = CubicHermiteSpline(fractions, np.log(areas), slopes)
    inside = np.unique(np.concatenate([np.linspace(0.0, 1.0, 97), fractions]))
    log_area = np.log(np.asarray(sampled_area_m2(orifice, inside * 0.03, 0.03)))
    np.testing.assert_allclose(log_area, spline(inside), rtol=1e-12)
    # The ends are the clamp's kinks (half of each side's slope): interior points only.
    slope = jax.vmap(jax.grad(lambda f: jnp.log(orifice.area_m2(f * 0.03, 0.03))))(jnp.asarray(inside[1:-1]))
    np.testing.assert_allclose(np.asarray(slope), spline(inside[1:-1], 1), rtol=1e-9, atol=1e-9 * np.abs(slopes).max())
    outside = np.asarray(sampled_area_m2(orifice, np.array([-0.2, -0.01, 1.01, 1.5]) * 0.03, 0.03))
    np.testing.assert_allclose(outside, areas[[0, 0, -1, -1]], rtol=1e-12)


@pytest.mark.parametrize("areas", [[1e-4, 1e-4, 5e-5], [1e-4, 0.0, -1e-5], [1e-4, float("nan"), 1e-5]])
def test_non_physical_knot_areas_are_rejected(areas):
    with pytest.raises(ho.InputError, match="orifice area"):
        ho.KnotOrifice.from_areas([0.0, 0.5, 1.0], areas)


def test_closed_form_area_is_sqrt_of_remaining_stroke():
    """A_o(s)^2 = 2 k_h (Z - s) / M away from the floor (paper eq. 7)."""
    mass, stroke, kh = 4.54, 0.04, 2e-6
    damper = ho.FluidDamper.constant_force(mass, stroke, kh)
    margin = float(damper.orifice.design_margin_fraction)
    zero = stroke * (1 - margin)
    s = jnp.linspace(0.0, 0.95 * zero, 50)
    areas = np.asarray(damper.area_m2(s))
    np.testing.assert_allclose(areas**2, 2 * kh * (zero - np.asarray(s)) / mass, rtol=1e-6)


@pytest.mark.parametrize("stroke", [0.0, -0.01, float("nan")])
def test_bad_stroke_is_rejected(stroke):
    with pytest.raises(ho.InputError, match="stroke"):
        ho.FluidDamper.constant_force(4.54, stroke)
