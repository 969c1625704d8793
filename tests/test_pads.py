"""Force-law properties of the pads: zero at first contact, compression only,
monotone where the docstring claims it, smooth (C1) at contact, and the drop-test
finding the conventional pads are calibrated to."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import helmetopt  # noqa: F401
from helmetopt._validate import InputError
from helmetopt.models.pads import AirDamper, BucklingBeam, BucklingCone, FluidDamper, FoamPad
from helmetopt.scenarios.pad_drop import DROP_SPEEDS_M_S, constant_force_level_N, drop_pad, simulate_pad_drop

AREA, STROKE = 3.6e-3, 0.035
PADS = {
    "foam": FoamPad(AREA, 4e5, STROKE),
    "cone": BucklingCone(AREA, 4.5e5, STROKE),
    "cone_no_overshoot": BucklingCone(AREA, 4.5e5, STROKE, overshoot=0.0),
    "beam": BucklingBeam(AREA, 4.2e5, STROKE),
    "air": AirDamper(AREA, STROKE),
    "liquid": FluidDamper.constant_force(5.0, STROKE),
}
MONOTONE = ["foam", "cone_no_overshoot", "beam", "air", "liquid"]
CRUSHABLE = ["foam", "cone", "cone_no_overshoot", "beam"]
STROKES = jnp.linspace(-0.01, STROKE, 401)
RATES = jnp.array([-3.0, -0.5, 0.0, 0.5, 3.0, 9.0])


def force_grid(pad):
    return jax.vmap(lambda s: jax.vmap(lambda v: pad.force_N(s, v))(RATES))(STROKES)


@pytest.mark.parametrize("name", list(PADS))
def test_zero_force_at_zero_stroke_and_rate(name):
    assert float(PADS[name].force_N(0.0, 0.0)) == 0.0


@pytest.mark.parametrize("name", CRUSHABLE)
def test_crushable_pads_carry_no_load_without_contact_at_any_rate(name):
    pad = PADS[name]
    for rate in RATES:
        assert float(pad.force_N(0.0, rate)) == 0.0
        assert float(pad.force_N(-1e-3, rate)) == 0.0


@pytest.mark.parametrize("name", list(PADS))
def test_compression_only_force_never_pulls(name):
    forces = np.asarray(force_grid(PADS[name]))
    assert np.all(np.isfinite(forces)) and np.all(forces >= 0.0)


@pytest.mark.parametrize("name", MONOTONE)
def test_monotone_in_stroke_while_compressing(name):
    forces = np.asarray(force_grid(PADS[name]))[:, RATES > 0]
    assert np.all(np.diff(forces, axis=0) >= -1e-9 * np.max(forces))


def test_cone_buckling_peak_then_softening_to_the_plateau():
    pad = PADS["cone"]
    shape = np.asarray(jax.vmap(pad.plateau_shape)(jnp.linspace(0.0, 0.6, 601)))
    assert shape.max() > 1.1  # overshoot 0.3, partly spent while the walls load up
    assert shape[-1] == pytest.approx(1.0, abs=0.01)  # post-buckling plateau
    assert np.argmax(shape) < 150  # the peak comes early in the stroke


@pytest.mark.parametrize("name", CRUSHABLE)
def test_unloading_returns_less_force_than_loading(name):
    pad = PADS[name]
    loading, unloading = pad.force_N(0.5 * STROKE, 1.0), pad.force_N(0.5 * STROKE, -1.0)
    assert 0.0 < float(unloading) < float(loading)


@pytest.mark.parametrize("name", ["foam", "cone", "beam", "air"])
def test_force_is_c1_at_first_contact(name):
    slope = jax.grad(lambda s: PADS[name].force_N(s, 0.0))
    assert abs(float(slope(0.0))) == 0.0
    assert np.isfinite(float(slope(1e-4)))


def test_foam_rate_dependence_stiffens_faster_crush():
    pad = PADS["foam"]
    assert float(pad.force_N(0.01, 8.0)) > float(pad.force_N(0.01, 1.0)) > 0.0


def test_air_gas_spring_matches_polytropic_law_when_not_moving():
    pad = PADS["air"]
    s = 0.02
    column = float(pad.column_ratio) * STROKE
    closed = (s - 2e-4 * s / (s + 2e-4)) / column  # the C1 contact onset's shift
    expected = AREA * 101325.0 * ((1 - closed) ** -1.4 - 1)
    assert float(pad.force_N(s, 0.0)) == pytest.approx(expected, rel=1e-9)


def test_air_column_shorter_than_stroke_is_rejected():
    with pytest.raises(InputError, match="column ratio"):
        AirDamper(AREA, STROKE, column_ratio=0.9)


@pytest.fixture(scope="module")
def drop_peaks():
    return {
        name: [float(simulate_pad_drop(drop_pad(name), v).peak_force_N) / constant_force_level_N(v) for v in DROP_SPEEDS_M_S]
        for name in ["foam", "cone", "air", "beam", "liquid"]
    }


def test_drop_test_conventional_pads_peak_well_above_constant_force(drop_peaks):
    for name in ["foam", "cone", "air", "beam"]:
        assert min(drop_peaks[name]) > 1.5, name
    # The closed-form liquid damper holds the constant force (0.25% design margin).
    assert drop_peaks["liquid"] == pytest.approx([1.0, 1.0, 1.0], abs=0.01)


def test_drop_test_air_damper_peaks_highest(drop_peaks):
    for i in range(len(DROP_SPEEDS_M_S)):
        assert drop_peaks["air"][i] == max(row[i] for row in drop_peaks.values())
