"""Autodiff of max |x_b - x_s| against central finite differences (rel 1e-4).

The FD step is 1e-4 of each parameter's scale: small enough for truncation error
(~h^2) to vanish, large enough that the adaptive solver's noise (rtol 1e-9) divided by
the step stays below 1e-5.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import helmetopt as ho
from helmetopt.models.pads import default_knot_fractions

SPEED_M_S = 7.4
STROKE_M = 0.04


def _knot_damper():
    fractions = default_knot_fractions(6)
    closed = ho.FluidDamper.constant_force(4.54, STROKE_M)
    areas = np.array(closed.area_m2(fractions * STROKE_M))
    areas[-1] = 0.3 * areas[-2]
    return ho.FluidDamper(ho.KnotOrifice.from_areas(fractions, areas), STROKE_M)


def _max_relative_displacement(pad):
    # The rebound after the stop does not reach the peak displacement: not solved, so
    # the gradient's program holds two segments instead of three.
    drop = ho.DropImpact(ho.THIM.anterior_posterior(), pad, solve_rebound=False)
    return drop.simulate(SPEED_M_S).max_relative_displacement_m


@pytest.fixture(scope="module")
def setup():
    pad = _knot_damper()
    # One compiled program: the finite differences read the value off the value and
    # gradient, instead of compiling a forward pass of their own.
    value_and_grad = eqx.filter_jit(eqx.filter_value_and_grad(_max_relative_displacement))
    return pad, lambda p: value_and_grad(p)[0], value_and_grad(pad)[1]


def _central_difference(value, pad, where, step):
    plus = eqx.tree_at(where, pad, replace_fn=lambda x: x + step)
    minus = eqx.tree_at(where, pad, replace_fn=lambda x: x - step)
    return float(value(plus) - value(minus)) / (2 * float(jnp.max(jnp.abs(step))))


@pytest.mark.slow
def test_gradient_wrt_orifice_knots(setup):
    pad, value, gradient = setup
    raw = pad.orifice.raw_log_area_steps
    for i in range(raw.shape[0]):
        step = 1e-4 * jnp.eye(raw.shape[0])[i]
        fd = _central_difference(value, pad, lambda p: p.orifice.raw_log_area_steps, step)
        assert float(gradient.orifice.raw_log_area_steps[i]) == pytest.approx(fd, rel=1e-4)
    fd_floor = _central_difference(value, pad, lambda p: p.orifice.log_floor_area_m2, 1e-4)
    assert float(gradient.orifice.log_floor_area_m2) == pytest.approx(fd_floor, rel=1e-4)


@pytest.mark.slow
def test_gradient_wrt_hydraulic_constant_and_stroke(setup):
    pad, value, gradient = setup
    kh = float(pad.hydraulic_constant_N_s2_m2)
    fd_kh = _central_difference(value, pad, lambda p: p.hydraulic_constant_N_s2_m2, 1e-4 * kh)
    assert float(gradient.hydraulic_constant_N_s2_m2) == pytest.approx(fd_kh, rel=1e-4)
    fd_stroke = _central_difference(value, pad, lambda p: p.max_stroke_m, 1e-4 * STROKE_M)
    assert float(gradient.max_stroke_m) == pytest.approx(fd_stroke, rel=1e-4)
