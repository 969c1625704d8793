"""Force-law properties of the pads: zero at first contact, compression only,
monotone where the docstring claims it, smooth (C1) at contact, and the drop-test
finding the conventional pads are calibrated to."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import helmetopt  # noqa: F401
from helmetopt._validate import InputError
from helmetopt.models.head import RigidHead
from helmetopt.models.pads import AirDamper, BucklingBeam, BucklingCone, FluidDamper, FoamPad
from helmetopt.models.pads.crush import CONTACT_ONSET_M
from helmetopt.scenarios.drop import DropImpact
from helmetopt.scenarios.matrix import impactor_for_test, load_test_matrix
from helmetopt.scenarios.pad_drop import DROP_SPEEDS_M_S, constant_force_level_N, drop_pad_choice, simulate_pad_drop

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


def _pad_force(pad, stroke_m, rate_m_s):
    return pad.force_N(stroke_m, rate_m_s)


# Compiled once per pad law, the pad an argument (run eagerly, each of a law's dozens of
# operations compiles on its own, for every test and parameter again).
force = jax.jit(_pad_force)
slope = jax.jit(jax.grad(_pad_force, argnums=1))
force_grid = jax.jit(lambda pad: jax.vmap(lambda s: jax.vmap(lambda v: pad.force_N(s, v))(RATES))(STROKES))


@pytest.mark.parametrize("name", list(PADS))
def test_zero_force_at_zero_stroke_and_rate(name):
    assert float(force(PADS[name], 0.0, 0.0)) == 0.0


@pytest.mark.parametrize("name", CRUSHABLE)
def test_crushable_pads_carry_no_load_without_contact_at_any_rate(name):
    pad = PADS[name]
    for rate in RATES:
        assert float(force(pad, 0.0, float(rate))) == 0.0
        assert float(force(pad, -1e-3, float(rate))) == 0.0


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
    loading, unloading = force(pad, 0.5 * STROKE, 1.0), force(pad, 0.5 * STROKE, -1.0)
    assert 0.0 < float(unloading) < float(loading)


def _c1_onset_defects(force, slope, onset_m: float) -> list[str]:
    """What keeps ``force(s)`` (its autodiff derivative: ``slope(s)``) from being C1
    through first contact at ``s = 0``, judged
    by finite differences on both sides and against the autodiff slope.

    Left of 0 there is no contact: force and slope are exactly 0. Right of it the onset
    is quadratic (``soft_ramp``: ``s^2 / (s + w)``), so the one-sided difference quotient
    ``D+(h) = (F(h) - F(0)) / h`` must fall to 0 linearly, ``D+(h) / h -> F''(0+) / 2``,
    and the autodiff slope must follow it, ``F'(h) -> 2 D+(h)``: then the slopes from the
    left (0) and from the right (``lim D+ = 0``) meet, and ``F'(h) -> 0 = F'(0)``. Both
    limits hold to O(h / w); at ``h <= 1e-3 w`` that is <= 0.1 %, checked at 1 %. A kink
    instead leaves ``D+(h) -> F'(0+) != 0``, so ``D+(h) / h`` grows like 1/h and misses by
    orders of magnitude. Away from 0 the autodiff slope must equal the central difference
    with step ``1e-3 |s|``, whose truncation error ``(1e-3 s)^2 |F'''| / (6 |F'|)`` is
    ~1e-6 relative for these laws (measured up to 2e-6, at s = 10 w): checked at 1e-5.
    """
    defects = []
    for s in (-onset_m, -0.1 * onset_m, -1e-3 * onset_m, 0.0):
        if float(force(s)) != 0.0 or float(slope(s)) != 0.0:
            defects.append(f"force {float(force(s))} / slope {float(slope(s))} at s = {s} before contact")
    f0 = float(force(0.0))
    steps = onset_m * np.array([1e-3, 1e-4, 1e-5])
    left = [(f0 - float(force(-h))) / h for h in steps]
    right = [(float(force(h)) - f0) / h for h in steps]
    if any(value != 0.0 for value in left):
        defects.append(f"left difference quotients {left} are not 0")
    curvature = [quotient / h for quotient, h in zip(right, steps)]
    if not all(c > 0 for c in curvature) or max(curvature) > 1.01 * min(curvature):
        defects.append(f"right quotient over h, {curvature}, does not settle: the slope jumps at contact")
    for quotient, h in zip(right, steps):
        if abs(float(slope(h)) - 2 * quotient) > 0.01 * abs(2 * quotient):
            defects.append(f"autodiff slope {float(slope(h))} at h = {h} is not twice the quotient {quotient}")
    for s in onset_m * np.array([0.01, 0.1, 1.0, 3.0, 10.0]):
        delta = 1e-3 * s
        central = (float(force(s + delta)) - float(force(s - delta))) / (2 * delta)
        if abs(float(slope(s)) - central) > 1e-5 * abs(central):
            defects.append(f"autodiff slope {float(slope(s))} at s = {s} against central difference {central}")
    return defects


@pytest.mark.parametrize("rate", [0.0, 3.0])
@pytest.mark.parametrize("name", ["foam", "cone", "beam", "air"])
def test_force_is_c1_through_contact_onset(name, rate):
    pad = PADS[name]
    defects = _c1_onset_defects(lambda s: force(pad, s, rate), lambda s: slope(pad, s, rate), CONTACT_ONSET_M)
    assert defects == []


def test_the_c1_check_rejects_a_kink_at_contact():
    # The foam law behind a linear (C0) onset: slope 1e4 N/m from the first touch.
    foam = PADS["foam"]

    def kinked(s):
        return foam.force_N(s, 0.0) + 1e4 * jnp.maximum(s, 0.0)

    defects = _c1_onset_defects(jax.jit(kinked), jax.jit(jax.grad(kinked)), CONTACT_ONSET_M)
    assert any("does not settle" in defect for defect in defects), defects


def test_foam_rate_dependence_stiffens_faster_crush():
    pad = PADS["foam"]
    assert float(force(pad, 0.01, 8.0)) > float(force(pad, 0.01, 1.0)) > 0.0


def test_air_gas_spring_matches_polytropic_law_when_not_moving():
    pad = PADS["air"]
    s = 0.02
    column = float(pad.column_ratio) * STROKE
    closed = (s - 2e-4 * s / (s + 2e-4)) / column  # the C1 contact onset's shift
    expected = AREA * 101325.0 * ((1 - closed) ** -1.4 - 1)
    assert float(force(pad, s, 0.0)) == pytest.approx(expected, rel=1e-9)


def test_air_column_shorter_than_stroke_is_rejected():
    with pytest.raises(InputError, match="column ratio"):
        AirDamper(AREA, STROKE, column_ratio=0.9)


@pytest.fixture(scope="module")
def drop_peaks():
    """Peak force over the constant-force level, per helmet pad and drop speed."""
    # The pad drop's own compiled summary at pad_drop_restitution's 256 samples, each
    # piece as its option of pad_drop_restitution's PadChoice of every helmet's piece
    # (one compile for all, shared with tests/test_pad_rebound.py's pad drops; each
    # option's force to round-off, test_a_pad_choice_is_each_option... below), far
    # inside the margins checked here (a factor 1.5; air's lead over the next pad is
    # percents).
    peaks = {}
    for name in ("foam", "cone", "air", "beam"):
        pad = drop_pad_choice(name)
        peaks[name] = [
            float(simulate_pad_drop(pad, v, num_samples=256).peak_force_N) / constant_force_level_N(v)
            for v in DROP_SPEEDS_M_S
        ]
    return peaks


@pytest.mark.slow
def test_drop_test_conventional_pads_peak_well_above_constant_force(drop_peaks):
    # (The liquid damper's constant force is checked in test_drop_closed_form.py.)
    for name in ["foam", "cone", "air", "beam"]:
        assert min(drop_peaks[name]) > 1.5, name


@pytest.mark.slow
def test_drop_test_air_damper_peaks_highest(drop_peaks):
    for i in range(len(DROP_SPEEDS_M_S)):
        assert drop_peaks["air"][i] == max(row[i] for row in drop_peaks.values())


def test_bottomed_out_rule_at_its_boundary_on_the_drop_and_matrix_paths():
    """One rule, each path with its onset allowance: the drop flags any stroke used past
    D, the matrix only past D + w (its end stop's onset width). Exactly at the allowance
    is not bottomed out; the next float above is."""
    pad = FluidDamper.constant_force(5.0, STROKE)
    drop = DropImpact(RigidHead(5.0), pad)
    impactor = impactor_for_test(load_test_matrix(), 0, pad)
    onset_width = float(impactor.bottoming.onset_width_m)
    for model, allowance in ((drop, 0.0), (impactor, onset_width)):
        boundary = STROKE + allowance
        assert not bool(model.bottomed_out(jnp.asarray(boundary)))
        assert bool(model.bottomed_out(jnp.asarray(np.nextafter(boundary, 1.0))))
    halfway = jnp.asarray(STROKE + 0.5 * onset_width)
    assert bool(drop.bottomed_out(halfway)) and not bool(impactor.bottomed_out(halfway))


def test_a_pad_choice_is_each_option_under_vmap_and_one_structure_for_every_choice():
    """PadChoice (several helmets in one compiled program) gives option k's force and
    stroke to round-off (XLA may fuse a branch differently from the pad alone; near full
    stroke the densification power u^6 scales an ulp of u six-fold, hence 1e-13), with
    the choice batched as the matrix batches it, and its pytree structure does not
    depend on the choice (so one program serves all)."""
    from helmetopt.models.pads import PadChoice

    options = tuple(PADS[name] for name in ("foam", "cone", "air", "beam", "liquid"))
    rates = jnp.linspace(-2.0, 9.0, STROKES.size)
    structures = set()
    for k, option in enumerate(options):
        choice = PadChoice(options, k)
        structures.add(jax.tree.structure(choice))
        batched = jax.vmap(lambda c, s, r: c.force_N(s, r), in_axes=(None, 0, 0))

        def with_batched_index(s, r, k=k):
            return PadChoice(options, k + 0 * jnp.asarray(s > 0, dtype=int)).force_N(s, r)

        expected = jax.vmap(option.force_N)(STROKES, rates)
        np.testing.assert_allclose(batched(choice, STROKES, rates), expected, rtol=1e-13, atol=0)
        np.testing.assert_allclose(jax.vmap(with_batched_index)(STROKES, rates), expected, rtol=1e-13, atol=0)
        assert float(choice.max_stroke_m) == float(option.max_stroke_m)
    assert len(structures) == 1
    with pytest.raises(ValueError, match="at least one"):
        PadChoice((), 0)
