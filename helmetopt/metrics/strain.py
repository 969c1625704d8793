"""Brain strain from head rotation: the KTH-trained network of Zhan et al. (2021).

X. Zhan et al., "Rapid Estimation of Entire Brain Strain Using Deep Learning Models",
IEEE Trans. Biomed. Eng. 68(11):3424-3434, 2021. The network maps 160 features of a
head's angular kinematics to the maximum principal strain (MPS) of each of the 4,124
brain elements of the KTH finite-element head model, the brain model of the founding
paper. helmetopt ships its weights (``helmetopt/data/kth_mlhm/``, Apache-2.0, with the
licence and a note on the source and the conversion); the features are computed here
from the authors' description (docs/model.md section 11.1).

Inputs are in SAE J211 head axes (x forward, y right, z down), sampled uniformly; the
record's window and rate matter (docs/model.md section 11.1 gives the convention
helmetopt feeds the network and how MPS95 moves under other choices).

Two variants share one code path:

* exact (``sharpness=None``): the features as the network was trained on them;
* smooth (``sharpness`` a float): every max and min over time is
  :func:`~helmetopt._smooth.smooth_max`, for gradients. Peak counts are integers and
  enter as constants of the gradient; the 2nd-5th ranked peak values are the signal's
  values at those peaks, with the ranking held fixed, in both variants.
"""

import functools
from importlib import resources

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from .._smooth import smooth_max, smooth_step
from .._validate import InputError
from .kinematics import resultant

NUM_FEATURES = 160
"""Features of one record (docs/model.md section 11.1)."""
NUM_ELEMENTS = 4124
"""Brain elements of the KTH model whose MPS the network estimates."""
CHANNELS = ("wx", "wy", "wz", "alphax", "alphay", "alphaz", "|w|", "|alpha|")
"""The 8 channels every feature group runs over, in the network's order."""
RANKED_PEAKS = 5
"""Peaks ranked per channel: the count, then the 2nd to 5th largest (the largest is the max feature)."""
CSDM_THRESHOLD = 0.15
"""CSDM15: the share of brain elements whose MPS exceeds 0.15 (PUBLISHED: Zhan et al. 2021)."""
MPS_PERCENTILE = 95.0
"""MPS95: the 95th percentile of element MPS, linear interpolation (PUBLISHED: Zhan et al. 2021)."""
OUT_OF_DISTRIBUTION_Z = 10.0
"""A record is flagged as outside the network's training spread when any feature's
z-score (against the training mean and standard deviation the weights carry) exceeds
this in magnitude. ASSUMED, prior range 5-20: a feature 10 standard deviations from the
training mean is an extrapolation whatever the training distribution's tails. The
authors' own 300 ms worked examples reach |z| 26 and 11 (peak counts and integrals:
their window is longer than the training records'), so the flag warns; it never refuses."""
SMOOTH_SHARPNESS = 20000.0
"""The smooth variant's :func:`~helmetopt._smooth.smooth_max` parameter for every max and
min over time: within ``log(t) / 20000`` (0.03 % for 300 samples) of the exact extremum.
ASSUMED, prior 5000-50000: softer maxima move the network's operating point enough to
turn its piecewise-linear gradient (docs/model.md section 11.1 gives the measured
agreement with finite differences of the exact estimator)."""
SMOOTH_CSDM_WIDTH = 0.005
"""Width of the sigmoid standing in for CSDM15's step in the smooth variant [strain]
(ASSUMED, prior 0.002-0.02: the sigmoid rises from 12 % to 88 % over MPS 0.14-0.16;
the exact CSDM's gradient is zero almost everywhere)."""


def _sample_rate_hz(time_s: Float[Array, " t"]) -> Float[Array, ""]:
    # The authors' rule: the rate from one interval, rounded to a whole Hz.
    return jnp.round(1.0 / (time_s[9] - time_s[8]))


def _exponential_averages(
    derivative: Float[Array, "t c"], rate_hz: Float[Array, ""]
) -> tuple[Float[Array, "t c"], Float[Array, "t c"], Float[Array, "t c"]]:
    """The three moving averages of the backward differences (docs/model.md section 11.1, item 3).

    ``y_i = (1 - s) y_{i-1} + s d_i`` from 0, in closed form ``y_i = s sum_k (1-s)^(i-k) d_k``
    (a cumulative sum: stable here, since ``(1-s)^-T`` stays near 1 for the tiny ``s``
    the rates give). The third average is the trained model's: ``(1 - s3) y2_{i-1} + s3 d_i``.
    """
    steps = jnp.arange(derivative.shape[0], dtype=derivative.dtype)[:, None]

    def average(s):
        decay = jnp.log1p(-s)
        return s * jnp.exp(decay * steps) * jnp.cumsum(jnp.exp(-decay * steps) * derivative, axis=0)

    s1, s2, s3 = 1.0 / (100.0 * rate_hz), 1.0 / (10.0 * rate_hz), 1.0 / rate_hz
    y1 = average(s1)
    y2 = average(s2)
    y2_previous = jnp.concatenate([jnp.zeros_like(y2[:1]), y2[:-1]], axis=0)
    y3 = (1.0 - s3) * y2_previous + s3 * derivative
    return y1, y2, y3


def _local_extrema(signal: Float[Array, " t"]) -> tuple[Bool[Array, " t"], Bool[Array, " t"]]:
    """Masks of the strict local maxima and minima of one channel, a flat top or bottom
    counted once (at its first sample); the first and last samples are never extrema."""
    rise = jnp.sign(jnp.diff(signal))  # rise[i]: sign of x[i+1] - x[i]
    last = rise.shape[0]
    # For each i, the sign of the first non-zero change at or after i (0 if none).
    next_index = jax.lax.cummin(jnp.where(rise != 0, jnp.arange(last), last), reverse=True)
    next_change = jnp.where(next_index < last, rise[jnp.minimum(next_index, last - 1)], 0.0)
    before, after = rise[:-1], next_change[1:]  # at samples 1 .. t-2
    interior_max = (before > 0) & (after < 0)
    interior_min = (before < 0) & (after > 0)
    edge = jnp.zeros(1, dtype=bool)
    return jnp.concatenate([edge, interior_max, edge]), jnp.concatenate([edge, interior_min, edge])


def _ranked_peaks(values: Float[Array, " t"], mask: Bool[Array, " t"]) -> Float[Array, " 5"]:
    """``[count, 2nd, 3rd, 4th, 5th largest]`` of ``values`` where ``mask`` (0 where fewer).
    The count is a constant of the gradient; so is the ranking (each pick is an argmax,
    whose gradient flows to the chosen sample only). Five passes of max-and-remove: on
    the CPU several times faster than ``lax.top_k``, which sorts."""
    remaining = jnp.where(mask, values, -jnp.inf)
    ranked = []
    for _ in range(RANKED_PEAKS):
        pick = jnp.argmax(remaining)
        ranked.append(remaining[pick])
        remaining = remaining.at[pick].set(-jnp.inf)
    ranked = jnp.stack(ranked[1:])
    count = jax.lax.stop_gradient(jnp.sum(mask).astype(values.dtype))
    return jnp.concatenate([count[None], jnp.where(jnp.isfinite(ranked), ranked, 0.0)])


def _peak_features(channels: Float[Array, "t c"]) -> Float[Array, " 80"]:
    """Per channel, positive maxima (largest first), then per channel negative minima
    (most negative first): 5 numbers each (docs/model.md section 11.1, item 4)."""

    def one(signal):
        maxima, minima = _local_extrema(signal)
        positive = _ranked_peaks(signal, maxima & (signal > 0))
        negative = -_ranked_peaks(-signal, minima & (signal < 0))
        return positive, negative.at[0].multiply(-1.0)  # the count stays positive

    positive, negative = jax.vmap(one, in_axes=1)(channels)
    return jnp.concatenate([positive.reshape(-1), negative.reshape(-1)])


def _record_parts(time_s, angular_velocity_rad_s, angular_accel_rad_s2):
    """What every feature is taken from: the 8 channels and their three moving averages
    (each [t, 8]), the 16 integrals and the 80 peak features of one record."""
    time = jnp.asarray(time_s, dtype=float)
    omega = jnp.asarray(angular_velocity_rad_s, dtype=float)
    alpha = jnp.asarray(angular_accel_rad_s2, dtype=float)
    if time.ndim != 1 or time.shape[0] < 10 or omega.shape != (time.shape[0], 3) or alpha.shape != omega.shape:
        raise InputError(
            f"strain features need time [t >= 10], angular velocity and acceleration [t, 3]; got shapes "
            f"{tuple(time.shape)}, {tuple(omega.shape)}, {tuple(alpha.shape)}"
        )
    return _record_parts_of(time, omega, alpha)


@jax.jit
def _record_parts_of(time, omega, alpha):
    """:func:`_record_parts` of a checked record: one program per record length."""
    # resultant, not jnp.linalg.norm: its gradient is 0, not NaN, at the zero rotation of
    # first contact (with norm every gradient through the network was NaN).
    channels = jnp.concatenate([omega, alpha, resultant(omega)[:, None], resultant(alpha)[:, None]], axis=1)
    interval = jnp.diff(time)[:, None]
    derivative = jnp.concatenate([jnp.zeros_like(channels[:1]), jnp.diff(channels, axis=0) / interval], axis=0)
    y1, y2, y3 = _exponential_averages(derivative, _sample_rate_hz(time))
    integrals = jnp.concatenate([jnp.trapezoid(channels, time, axis=0), jnp.trapezoid(jnp.abs(channels), time, axis=0)])
    return (channels, y1, y2, y3), integrals, _peak_features(channels)


@functools.partial(jax.jit, static_argnames="sharpness")
def _assemble(parts, sharpness: float | None) -> Float[Array, " 160"]:
    """The feature vector from :func:`_record_parts`, with exact or smooth extrema."""
    (channels, y1, y2, y3), integrals, peaks = parts

    def top(x):  # [t, c] -> [c]
        if sharpness is None:
            return jnp.max(x, axis=0)
        return jax.vmap(lambda column: smooth_max(column, sharpness), in_axes=1)(x)

    def extrema(x):
        return [top(x), -top(-x)]

    return jnp.concatenate([*extrema(channels), integrals, *extrema(y1), *extrema(y2), *extrema(y3), peaks])


def strain_features(
    time_s: Float[ArrayLike, " t"],
    angular_velocity_rad_s: Float[ArrayLike, "t 3"],
    angular_accel_rad_s2: Float[ArrayLike, "t 3"],
    sharpness: float | None = None,
) -> Float[Array, " 160"]:
    """The 160 network inputs of one record (docs/model.md section 11.1).

    ``time_s`` uniform [s] (at least 10 samples); angular velocity [rad/s] and angular
    acceleration [rad/s^2] in SAE J211 head axes. ``sharpness``: None for the exact
    features, else the temperature parameter of :func:`~helmetopt._smooth.smooth_max`
    applied to every max and min over time (the smooth variant, for gradients).
    """
    return _assemble(_record_parts(time_s, angular_velocity_rad_s, angular_accel_rad_s2), sharpness)


def exact_and_smooth_features(
    time_s: Float[ArrayLike, " t"],
    angular_velocity_rad_s: Float[ArrayLike, "t 3"],
    angular_accel_rad_s2: Float[ArrayLike, "t 3"],
    sharpness: float = SMOOTH_SHARPNESS,
) -> tuple[Float[Array, " 160"], Float[Array, " 160"]]:
    """:func:`strain_features` exact and smooth, from one pass over the record (the
    integrals, moving averages and peaks are the same in both)."""
    parts = _record_parts(time_s, angular_velocity_rad_s, angular_accel_rad_s2)
    return _assemble(parts, None), _assemble(parts, sharpness)


def extrapolation_warning(max_abs_feature_z: float | Float[ArrayLike, ""], where: str) -> str:
    """The one line a report prints when strains of ``where`` were estimated outside the
    network's training spread (:data:`OUT_OF_DISTRIBUTION_Z`)."""
    return (
        f"warning: MPS95/CSDM15 of {where} extrapolate the strain network (a feature {max_abs_feature_z:.1f} "
        f"standard deviations from its training mean, beyond {OUT_OF_DISTRIBUTION_Z:g}); treat them as indicative"
    )


def _order_statistics(values: Float[Array, " e"], rank: int) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """The ``rank``-th and ``rank + 1``-th smallest of ``values`` (0-based), each one of
    the values itself (so the gradient flows to that element, as through a sort).

    A bisection on the value (64 halvings, held out of the gradient) finds a threshold
    with ``rank + 1`` values at or below it; the two order statistics are then the
    largest value at or below it and the smallest above (or the same value again where
    it is repeated). One pass of compares per halving: on the CPU about ten times faster
    than sorting 4,124 elements."""
    frozen = jax.lax.stop_gradient(values)

    def halve(_, bracket):
        low, high = bracket
        middle = 0.5 * (low + high)
        enough = jnp.sum(frozen <= middle) >= rank + 1
        return jnp.where(enough, low, middle), jnp.where(enough, middle, high)

    _, high = jax.lax.fori_loop(0, 64, halve, (jnp.min(frozen), jnp.max(frozen)))
    below = frozen <= high
    at_rank = jnp.max(jnp.where(below, values, -jnp.inf))
    repeated = jnp.sum(frozen <= jax.lax.stop_gradient(at_rank)) >= rank + 2
    above = jnp.min(jnp.where(frozen > jax.lax.stop_gradient(at_rank), values, jnp.inf))
    return at_rank, jnp.where(repeated, at_rank, above)


def mps95(element_mps: Float[Array, "*b e"]) -> Float[Array, "*b"]:
    """The 95th percentile of element MPS, linearly interpolated (numpy's default):
    ``(1 - f) x_(k) + f x_(k+1)`` with ``k + f = 0.95 (e - 1)``."""
    count = element_mps.shape[-1]
    position = MPS_PERCENTILE / 100.0 * (count - 1)
    rank = int(np.floor(position))
    fraction = position - rank
    if rank + 1 >= count:
        return jnp.max(element_mps, axis=-1)

    def one(values):
        lower, upper = _order_statistics(values, rank)
        return (1.0 - fraction) * lower + fraction * upper

    flat = element_mps.reshape(-1, count)
    return jax.vmap(one)(flat).reshape(element_mps.shape[:-1])


def csdm15(element_mps: Float[Array, "*b e"], smooth: bool = False) -> Float[Array, "*b"]:
    """The share of elements with MPS > 0.15; ``smooth``: a sigmoid of width
    :data:`SMOOTH_CSDM_WIDTH` in place of the step, for gradients."""
    if smooth:
        return jnp.mean(smooth_step(element_mps - CSDM_THRESHOLD, SMOOTH_CSDM_WIDTH), axis=-1)
    # As a float of the strains' own precision: the mean of a boolean is float32 in JAX.
    return jnp.mean((element_mps > CSDM_THRESHOLD).astype(element_mps.dtype), axis=-1)


class StrainEstimate(eqx.Module):
    """The network's estimate for one record (or a batch along leading axes).

    ``max_abs_feature_z``: the largest |z-score| of the record's features against the
    training spread; ``out_of_distribution``: it exceeds :data:`OUT_OF_DISTRIBUTION_Z`,
    so the strains are an extrapolation and every report that shows them says so.
    """

    element_mps: Float[Array, "*b 4124"]
    mps95: Float[Array, "*b"]
    csdm15: Float[Array, "*b"]
    max_abs_feature_z: Float[Array, "*b"]
    out_of_distribution: Bool[Array, "*b"]


class KTHStrainNetwork(eqx.Module):
    """Zhan et al. (2021)'s network: ``z = (f - x_mean) / x_std``, three dense ReLU layers
    (300, 100, 20), one linear layer (4124), ``MPS = exp(y y_std + y_mean)``.

    Weights PUBLISHED (the authors' trained model; ``helmetopt/data/kth_mlhm/SOURCE.md``).
    Load the shipped weights with :meth:`shipped`.
    """

    kernels: tuple[Float[Array, "_ _"], ...]  # each layer its own [in, out]: sizes differ, so unnamed
    biases: tuple[Float[Array, " _"], ...]
    feature_mean: Float[Array, " 160"]
    feature_std: Float[Array, " 160"]
    log_mps_mean: Float[Array, " 4124"]
    log_mps_std: Float[Array, " 4124"]

    def __check_init__(self):
        shapes = [tuple(k.shape) for k in self.kernels]
        expected = [(NUM_FEATURES, 300), (300, 100), (100, 20), (20, NUM_ELEMENTS)]
        if shapes != expected:
            raise InputError(f"KTH strain network kernels must have shapes {expected}, got {shapes}")

    @classmethod
    def from_arrays(cls, arrays) -> "KTHStrainNetwork":
        """From a mapping with the shipped file's names (``layer{1..4}_kernel``, ``_bias``,
        ``x_mean``, ``x_std``, ``y_mean``, ``y_std``), computed in float64."""

        def array(name):
            return jnp.asarray(np.asarray(arrays[name], dtype=np.float64))

        return cls(
            kernels=tuple(array(f"layer{i}_kernel") for i in range(1, 5)),
            biases=tuple(array(f"layer{i}_bias") for i in range(1, 5)),
            feature_mean=array("x_mean"),
            feature_std=array("x_std"),
            log_mps_mean=array("y_mean"),
            log_mps_std=array("y_std"),
        )

    @classmethod
    def shipped(cls) -> "KTHStrainNetwork":
        """The weights shipped in ``helmetopt/data/kth_mlhm/weights.npz`` (the file is
        read once; the module is built anew, so that inside a trace its arrays are
        that trace's constants)."""
        return cls.from_arrays(_shipped_arrays())

    def feature_z(self, features: Float[Array, " 160"]) -> Float[Array, " 160"]:
        """Standard scores of ``features`` against the training spread."""
        return (features - self.feature_mean) / self.feature_std

    def element_mps(self, features: Float[Array, " 160"]) -> Float[Array, " 4124"]:
        """MPS of each brain element [strain, -] from one record's features."""
        hidden = self.feature_z(features)
        for kernel, bias in zip(self.kernels[:-1], self.biases[:-1]):
            hidden = jax.nn.relu(hidden @ kernel + bias)
        output = hidden @ self.kernels[-1] + self.biases[-1]
        return jnp.exp(output * self.log_mps_std + self.log_mps_mean)

    @eqx.filter_jit
    def estimate_from_features(self, features: Float[Array, " 160"], smooth: bool = False) -> StrainEstimate:
        """MPS95, CSDM15 and the validity check from one record's features (one program
        for every record: the features have one shape)."""
        element = self.element_mps(features)
        worst_z = jnp.max(jnp.abs(self.feature_z(features)))
        return StrainEstimate(
            element_mps=element,
            mps95=mps95(element),
            csdm15=csdm15(element, smooth),
            max_abs_feature_z=jax.lax.stop_gradient(worst_z),
            out_of_distribution=worst_z > OUT_OF_DISTRIBUTION_Z,
        )

    def exact_and_smooth(
        self,
        time_s: Float[ArrayLike, " t"],
        angular_velocity_rad_s: Float[ArrayLike, "t 3"],
        angular_accel_rad_s2: Float[ArrayLike, "t 3"],
        sharpness: float = SMOOTH_SHARPNESS,
    ) -> tuple[StrainEstimate, StrainEstimate]:
        """The exact estimate and the smooth one (for gradients) of one record, its
        features computed in one pass (:func:`exact_and_smooth_features`)."""
        exact, smooth = exact_and_smooth_features(time_s, angular_velocity_rad_s, angular_accel_rad_s2, sharpness)
        return self.estimate_from_features(exact), self.estimate_from_features(smooth, smooth=True)

    def __call__(
        self,
        time_s: Float[ArrayLike, " t"],
        angular_velocity_rad_s: Float[ArrayLike, "t 3"],
        angular_accel_rad_s2: Float[ArrayLike, "t 3"],
        sharpness: float | None = None,
    ) -> StrainEstimate:
        """The estimate of one record (J211 axes; see :func:`strain_features`);
        ``sharpness`` selects the smooth variant (smooth maxima and CSDM)."""
        features = strain_features(time_s, angular_velocity_rad_s, angular_accel_rad_s2, sharpness)
        return self.estimate_from_features(features, smooth=sharpness is not None)


@functools.cache
def _shipped_arrays() -> dict[str, np.ndarray]:
    path = resources.files("helmetopt").joinpath("data", "kth_mlhm", "weights.npz")
    with path.open("rb") as handle, np.load(handle) as arrays:
        return {name: np.asarray(arrays[name], dtype=np.float64) for name in arrays.files}
