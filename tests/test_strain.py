"""The KTH-trained strain network (Zhan et al. 2021): features, network, MPS95 and CSDM15
against the authors' worked examples, peak detection against scipy, and gradients
through an impactor run against central finite differences."""

from pathlib import Path

import jax
import jax.numpy as jnp
import matrix_program
import numpy as np
import pytest
from scipy.signal import find_peaks

from helmetopt.metrics.strain import (
    NUM_ELEMENTS,
    OUT_OF_DISTRIBUTION_Z,
    SMOOTH_SHARPNESS,
    KTHStrainNetwork,
    csdm15,
    mps95,
    strain_features,
)

EXAMPLES = Path(__file__).parent / "data" / "kth_mlhm_example.npz"
"""The authors' two worked examples (Apache-2.0, helmetopt/data/kth_mlhm/SOURCE.md)."""
PADDED_INDICES = (14, 15, 125, 126, 127, 128, 129)
"""Where the authors' batch features of impact 0 (one sample shorter than impact 1) saw
a zero row appended: the minima of |w| and |alpha|, and wy's negative-peak block."""


@pytest.fixture(scope="module")
def examples():
    with np.load(EXAMPLES) as data:
        return {name: data[name] for name in data.files}


@pytest.fixture(scope="module")
def network():
    return KTHStrainNetwork.shipped()


def record(examples, i):
    return examples[f"impact{i}_t_s"], examples[f"impact{i}_ang_vel_rad_s"], examples[f"impact{i}_ang_acc_rad_s2"]


def relative_error(actual, expected):
    return np.abs(np.asarray(actual) - expected) / np.maximum(np.abs(expected), 1e-300)


@pytest.mark.parametrize("impact", [0, 1])
def test_features_equal_the_authors_at_every_unpadded_index(examples, impact):
    features = np.asarray(strain_features(*record(examples, impact)))
    upstream = examples["features_upstream"][impact]
    keep = np.ones(160, dtype=bool)
    if impact == 0:
        keep[list(PADDED_INDICES)] = False
    assert np.max(relative_error(features[keep], upstream[keep])) <= 1e-10


def test_the_authors_zero_padding_explains_the_padded_indices(examples):
    """Appending the zero row the authors' batch code adds to the shorter record gives
    their features at the padded indices too (so the exclusion hides no error)."""
    t, w, a = record(examples, 0)
    padded = strain_features(np.append(t, t[-1] + (t[1] - t[0])), np.vstack([w, 0 * w[:1]]), np.vstack([a, 0 * a[:1]]))
    upstream = examples["features_upstream"][0]
    index = list(PADDED_INDICES)
    assert np.max(np.abs(np.asarray(padded)[index] - upstream[index])) <= 1e-9 * np.max(np.abs(upstream[index]))


def test_network_reproduces_the_reference_element_strains(examples, network):
    for impact, (expected_mps95, expected_csdm15) in enumerate([(0.29771, 0.6205), (0.23002, 0.4239)]):
        element = network.element_mps(jnp.asarray(examples["features_upstream"][impact]))
        assert element.shape == (NUM_ELEMENTS,)
        assert np.max(relative_error(element, examples["element_mps_reference"][impact])) <= 1e-5
        # The README's figures, to the digits it gives.
        assert float(mps95(element)) == pytest.approx(expected_mps95, abs=5e-6)
        assert float(csdm15(element)) == pytest.approx(expected_csdm15, abs=5e-5)
        assert float(mps95(element)) == pytest.approx(np.percentile(np.asarray(element), 95), rel=1e-12)


def test_extrema_match_scipy_find_peaks_with_flat_tops():
    rng = np.random.default_rng(7)
    # Quantised noise has many flat tops and bottoms, the hard case of the definition.
    for _ in range(20):
        signal = np.round(rng.normal(size=400) * 3) / 3
        features = np.asarray(
            strain_features(
                np.arange(400) * 1e-4, np.c_[signal, -signal, 0 * signal], 0 * np.c_[signal, signal, signal]
            )
        )
        maxima, _ = find_peaks(signal)
        minima, _ = find_peaks(-signal)
        assert features[80] == np.sum(signal[maxima] > 0)  # wx: positive maxima
        assert features[85] == np.sum(-signal[minima] > 0)  # wy = -wx: its maxima are wx's minima
        ranked = np.sort(signal[maxima][signal[maxima] > 0])[::-1]
        expected = np.zeros(4)
        expected[: max(0, min(4, ranked.size - 1))] = ranked[1:5]
        np.testing.assert_allclose(features[81:85], expected, rtol=1e-12)
        negative = np.sort(signal[minima][signal[minima] < 0])
        assert features[120] == negative.size
        expected = np.zeros(4)
        expected[: max(0, min(4, negative.size - 1))] = negative[1:5]
        np.testing.assert_allclose(features[121:125], expected, rtol=1e-12)


def test_moving_averages_follow_the_recursions_including_the_third_quirk():
    rng = np.random.default_rng(3)
    t = np.arange(500) * 2e-4  # 5 kHz: the averages' weights follow the rate
    w = np.cumsum(rng.normal(size=(500, 3)), axis=0)
    features = np.asarray(strain_features(t, w, 0 * w))
    rate = 5000.0
    s1, s2, s3 = 1 / (100 * rate), 1 / (10 * rate), 1 / rate
    d = np.vstack([np.zeros(3), np.diff(w, axis=0) / np.diff(t)[:, None]])
    y1, y2, y3 = np.zeros(3), np.zeros(3), np.zeros(3)
    history = []
    for di in d:
        y3 = (1 - s3) * y2 + s3 * di  # the trained model's: the previous y2, not y3
        y1 = (1 - s1) * y1 + s1 * di
        y2 = (1 - s2) * y2 + s2 * di
        history.append(np.concatenate([y1, y2, y3]))
    history = np.array(history)
    expected = {32: history[:, 0:3].max(0), 40: history[:, 0:3].min(0), 48: history[:, 3:6].max(0)}
    expected |= {56: history[:, 3:6].min(0), 64: history[:, 6:9].max(0), 72: history[:, 6:9].min(0)}
    for start, values in expected.items():
        np.testing.assert_allclose(features[start : start + 3], values, rtol=1e-9, atol=1e-15)


def test_smooth_variant_is_close_and_flags_follow_the_training_spread(examples, network):
    for impact in (0, 1):
        exact = network(*record(examples, impact))
        smooth = network(*record(examples, impact), sharpness=SMOOTH_SHARPNESS)
        assert float(smooth.mps95) == pytest.approx(float(exact.mps95), rel=0.01)
        assert float(smooth.csdm15) == pytest.approx(float(exact.csdm15), abs=0.02)
        # The one-pass pair (what the matrix computes) is the two estimates.
        pair = network.exact_and_smooth(*record(examples, impact), sharpness=SMOOTH_SHARPNESS)
        assert float(pair[0].mps95) == pytest.approx(float(exact.mps95), rel=1e-12)
        assert float(pair[1].mps95) == pytest.approx(float(smooth.mps95), rel=1e-12)
        assert float(pair[1].csdm15) == pytest.approx(float(smooth.csdm15), rel=1e-12)
        z = np.abs(np.asarray(network.feature_z(strain_features(*record(examples, impact)))))
        assert float(exact.max_abs_feature_z) == pytest.approx(z.max(), rel=1e-12)
        assert bool(exact.out_of_distribution) == (z.max() > OUT_OF_DISTRIBUTION_Z)
    # A record whose rotation is 20x the example's lies far outside the training spread.
    t, w, a = record(examples, 1)
    assert bool(network(t, 20 * w, 20 * a).out_of_distribution)


def test_estimator_vmaps_and_jits(examples, network):
    t, w, a = record(examples, 1)
    batch = jax.jit(jax.vmap(lambda scale: network(t, scale * w, scale * a).mps95))(jnp.array([1.0, 0.5]))
    assert float(batch[0]) == pytest.approx(float(network(t, w, a).mps95), rel=1e-12)
    assert float(batch[1]) < float(batch[0])  # half the rotation, less strain


@pytest.mark.slow
def test_mps95_gradient_through_an_impactor_run_matches_central_differences():
    """d MPS95 / d log(plateau stress) of the foam pad at location F, 9.3 m/s, at log
    offsets -0.3, 0, 0.3: the smooth estimator's autodiff gradient, reverse mode
    through the 24-test batch (tests/matrix_program.py's program, which test_matrix
    runs), against central differences (h = 1e-4, where the peak counts do not change)
    of the exact estimator. The smooth maxima sit within 0.03 % of the exact ones and
    the ranked peaks and counts are the same in both; the slopes agreed to 1.2 % when
    measured (docs/model.md section 5.4); 3 % allowed."""
    for point in (-0.3, 0.0, 0.3):
        slope = matrix_program.log_stress_slope(point, "smooth_mps95")
        numeric = matrix_program.central_difference(point, "mps95", 1e-4)
        assert abs(numeric) > 5e-3  # the strain does depend on the pad here
        assert slope == pytest.approx(numeric, rel=0.03)
