"""The 24-test matrix: data, vmapped evaluation against a loop, gradients, scoring."""

import equinox as eqx
import jax
import jax.numpy as jnp
import matrix_program
import numpy as np
import pytest

import helmetopt  # noqa: F401
from helmetopt._validate import InputError
from helmetopt.metrics.risk import RISK_FUNCTIONS, combined_metric
from helmetopt.scenarios import (
    HELMETS,
    MatrixMetrics,
    evaluate_matrix,
    evaluate_test,
    helmet_pads,
    load_test_matrix,
    pad_for_test,
    score_helmet,
)

LOCATIONS = ("A", "AP", "B", "C", "D", "F", "R", "UT")


@pytest.fixture(scope="module")
def matrix():
    return load_test_matrix()


def test_matrix_layout_follows_the_protocol(matrix):
    assert matrix.location_names == LOCATIONS
    assert matrix.num_tests == 24
    np.testing.assert_array_equal(np.asarray(matrix.speed_m_s), np.tile([5.5, 7.4, 9.3], 8))
    np.testing.assert_array_equal(np.asarray(matrix.location_index), np.repeat(np.arange(8), 3))
    strokes = np.asarray(matrix.max_stroke_m)
    assert np.all((strokes >= 0.035) & (strokes <= 0.040))  # published range
    np.testing.assert_allclose(np.linalg.norm(np.asarray(matrix.rotation_axis), axis=1), 1.0, rtol=1e-12)


def test_facemask_path_only_at_facemask_locations(matrix):
    fraction = dict(zip(LOCATIONS, np.asarray(matrix.facemask_fraction)[::3]))
    assert all(fraction[loc] == 0.0 for loc in ("R", "C", "D", "F"))  # shell (paper)
    assert all(0.0 < fraction[loc] < 1.0 for loc in ("A", "AP", "B", "UT"))  # facemask (paper)


@pytest.mark.parametrize("name", HELMETS)
def test_helmet_pads_carry_one_pad_per_test(matrix, name):
    pads = helmet_pads(name, matrix)
    for leaf in jax.tree.leaves(eqx.filter(pads, eqx.is_array)):
        assert leaf.shape[0] == 24
    np.testing.assert_array_equal(np.asarray(pads.max_stroke_m), np.asarray(matrix.max_stroke_m))


def test_unknown_helmet_is_rejected_with_the_choices(matrix):
    with pytest.raises(InputError, match="unknown helmet 'steel'; choose one of: foam, cone, air, beam, liquid"):
        helmet_pads("steel", matrix)


def test_unbatched_pad_is_rejected(matrix):
    one = pad_for_test(helmet_pads("foam", matrix), 0)
    with pytest.raises(InputError, match="one pad per test"):
        evaluate_matrix(matrix, one)


@pytest.fixture(scope="module")
def foam():
    """Every test's metrics with the foam helmet (tests/matrix_program.py's program)."""
    (_, metrics), _ = matrix_program.evaluated()
    return metrics


@pytest.mark.slow
def test_vmapped_matrix_matches_a_loop_over_tests(matrix, foam):
    """The batch's metrics are each test's own, run alone. On fixed steps both take the
    same steps; batched and single-test code round differently (~1e-16), which the
    neck's unloading switch and the peak searches amplify: measured 1.2e-13 at worst."""
    pads = helmet_pads("foam", matrix)
    single = eqx.filter_jit(evaluate_test)
    for i in range(matrix.num_tests):
        expected = single(matrix, jnp.asarray(i), pad_for_test(pads, i), matrix_program.SOLVER)
        for name in MatrixMetrics.__dataclass_fields__:
            np.testing.assert_allclose(
                getattr(foam, name)[i], getattr(expected, name), rtol=1e-10, atol=1e-12, err_msg=name
            )


@pytest.mark.slow
def test_every_test_is_solved_without_bottoming_out(foam):
    assert bool(jnp.all(foam.solver_succeeded))
    assert not bool(jnp.any(foam.bottomed_out))


@pytest.mark.slow
def test_smooth_metrics_bracket_the_exact_ones(foam):
    # Log-sum-exp HIC lies above the exact value, log-mean-exp peaks below; both within 2%.
    assert np.all(foam.smooth_hic15 >= foam.hic15) and np.all(foam.smooth_hic15 <= 1.02 * foam.hic15)
    for smooth, exact in [
        (foam.smooth_peak_angular_accel_rad_s2, foam.peak_angular_accel_rad_s2),
        (foam.smooth_damage, foam.damage),
        (foam.smooth_max_relative_displacement_m, foam.max_relative_displacement_m),
    ]:
        assert np.all(smooth <= exact * (1 + 1e-12)) and np.all(smooth >= 0.97 * exact)


@pytest.mark.slow
def test_metrics_rise_with_impact_speed_at_every_location(foam):
    for name in ("hic15", "peak_angular_velocity_rad_s", "damage", "max_relative_displacement_m"):
        per_location = np.asarray(getattr(foam, name)).reshape(8, 3)
        assert np.all(np.diff(per_location, axis=1) > 0), name


@pytest.mark.slow
def test_gradient_through_one_test_matches_finite_differences():
    """d HIC15 / d log(plateau stress) of test 17 (F at 9.3 m/s), reverse mode through
    the batch against central differences. Exact HIC: the smooth versions hold their
    temperature out of the gradient (by design), so their gradient is not exactly the
    derivative of their value. On fixed steps reverse mode is the exact derivative of
    the discrete map, so the two differ by the differences' own error alone."""
    assert matrix_program.HIC_ROW == 17
    slope = matrix_program.log_stress_slope(0.0, "hic15")
    # h = 1e-4: HIC15 bends sharply within 1e-3 of this stress (central differences at
    # h = 3e-3, 1e-3, 3e-4, 1e-4 gave 86.53, 86.56, 86.93, 86.99 against the gradient's
    # 86.99, on the adaptive solver at rtol 1e-11); here 86.9871 against 86.9871, 1.2e-7
    # apart.
    central = matrix_program.central_difference(0.0, "hic15", 1e-4)
    assert slope == pytest.approx(central, rel=5e-4)


@pytest.mark.slow
def test_a_conventional_helmet_scores_like_the_helmets_that_set_the_normalisers(foam):
    """The CM normalisers (4127 rad/s^2, 38 rad/s, HIC15 208) are the grand averages over
    the helmets the paper tested, so a helmet like those scores about 3. The matrix is
    calibrated to them with the conventional helmets (data/nfl_test_matrix.toml: their
    grand averages miss by +32 %, +26 %, -14 %), so the foam helmet's mean of each
    metric must lie within a factor 2 of its normaliser (it is at 1.34, 1.28, 0.85).
    A unit slip (g for m/s^2: x9.81; degrees: x57; HIC of m/s^2: x300) or a swapped
    metric lands far outside; calibration drift does not. Its CM is the mean over the
    tests of the three ratios, with the published normalisers written out here."""
    ratios = [
        float(np.mean(foam.peak_angular_accel_rad_s2)) / 4127.0,
        float(np.mean(foam.peak_angular_velocity_rad_s)) / 38.0,
        float(np.mean(foam.hic15)) / 208.0,
    ]
    assert all(0.5 < ratio < 2.0 for ratio in ratios), ratios
    assert float(score_helmet(foam).combined_metric) == pytest.approx(sum(ratios), rel=1e-12)
    assert float(
        combined_metric(foam.peak_angular_accel_rad_s2, foam.peak_angular_velocity_rad_s, foam.hic15)
    ) == pytest.approx(sum(ratios), rel=1e-12)


@pytest.mark.slow
def test_expected_concussions_are_sums_of_per_test_risks(foam):
    score = score_helmet(foam)
    inputs = {name: getattr(foam, name) for name in MatrixMetrics.__dataclass_fields__}
    for name, function in RISK_FUNCTIONS.items():
        risk = np.asarray(function.probability(inputs))
        assert float(score.expected_concussions[name].expected) == pytest.approx(risk.sum(), rel=1e-12)
        if function.supports_ci95:
            e = score.expected_concussions[name]
            assert float(e.lower) <= float(e.expected) <= float(e.upper)
    # Hand check of one point: Rowson 2012 at the first test's peak angular acceleration.
    alpha = float(foam.peak_angular_accel_rad_s2[0])
    hand = 1.0 / (1.0 + np.exp(-(-12.531 + 0.0020 * alpha)))
    assert float(score.risk["rowson2012_rotational"][0]) == pytest.approx(hand, rel=1e-12)


def test_malformed_matrix_file_gives_one_line_error(tmp_path):
    path = tmp_path / "matrix.toml"
    path.write_text("speeds_m_s = [5.5]\n")
    with pytest.raises(InputError, match=r"\[rig\] is missing; follow the layout of helmetopt/data/nfl_test_matrix"):
        load_test_matrix(path)
