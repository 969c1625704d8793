"""Kinematic injury metrics of head motion: HIC (exact and smooth), resultant peaks,
angular acceleration from angular velocity.

Vector inputs are [t, 3] in the SAE J211 head frame (origin at the head CG, x forward,
y right, z down). HIC and the peaks use resultants, which no change of axes alters;
:func:`angular_acceleration` keeps the axes of its input.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError, require_finite, require_positive

LAG_BLOCK = 16
"""Window lags evaluated together per scan step of the HIC search: on the development
CPU 16 beat 8 and 32-160 (the larger blocks fall out of L1 under a 24-test vmap)."""


def _uniform_step_s(times: np.ndarray) -> float | None:
    """The step [s] of a uniform grid (steps equal to 1e-9 relative), else ``None``."""
    steps = np.diff(times)
    mean = (times[-1] - times[0]) / (times.size - 1)
    return float(mean) if np.max(np.abs(steps - mean)) <= 1e-9 * mean else None


def _window_roots_scan(time_s: Float[ArrayLike, " t"], accel_g: Float[ArrayLike, " t"], window_s: float, fold):
    """Fold ``fold(carry, roots)`` over blocks of index lags, from ``fold.initial()``,
    and return ``fold.finish(carry, accel_g)``.

    ``roots[j, i] = HIC_w^(2/5) = max(I(t_i+l) - I(t_i), 0) (t_i+l - t_i)^-0.6`` for the
    window that starts at sample ``i`` and spans ``l`` samples (the j-th lag of the
    block), zero where that window leaves the record or exceeds ``window_s``; ``I`` is
    the cumulative trapezoid of ``accel_g``. ``HIC_w = duration mean^2.5 = dI^2.5
    duration^-1.5``, so its 2/5-th power needs no divide or square root per window, and
    on a uniform grid (concrete times) each lag's ``duration^-0.6`` is a constant.
    ``fold`` is a frozen dataclass, so the whole search is one compiled program per
    record length and fold.
    """
    _check_record(time_s, accel_g, window_s)
    concrete = not isinstance(time_s, jax.core.Tracer)
    times = np.asarray(time_s, dtype=float) if concrete else None
    n = jnp.shape(time_s)[0]
    # Lags past the window are never searched when the spacing is known.
    max_lag = int(min(n - 1, np.ceil(window_s / np.diff(times).min()) + 1)) if concrete else n - 1
    block = min(LAG_BLOCK, max_lag)
    blocks = -(-max_lag // block)
    lags = np.arange(1, blocks * block + 1).reshape(blocks, block)
    step_s = _uniform_step_s(times) if concrete else None
    lag_scale = None
    if step_s is not None:
        # duration^-0.6 of every lag, indexed by lag (0 for lag 0 and past the window).
        duration = np.arange(1, max_lag + 1) * step_s
        lag_scale = np.zeros(blocks * block + 1)
        lag_scale[1 : max_lag + 1] = np.where(duration <= window_s * (1 + 1e-12), duration**-0.6, 0.0)
    return _fold_window_roots(
        jnp.asarray(time_s, dtype=float), jnp.asarray(accel_g, dtype=float), window_s, lags, lag_scale, fold
    )


@functools.partial(jax.jit, static_argnames="fold")
def _fold_window_roots(time_s, accel_g, window_s, lags, lag_scale, fold):
    """:func:`_window_roots_scan`'s fold, given its lag blocks and (on a uniform grid) the
    ``duration^-0.6`` of each lag (``lag_scale``; ``None`` computes it per window)."""
    n = time_s.shape[0]
    integral = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (accel_g[1:] + accel_g[:-1]) * jnp.diff(time_s))])
    index = jnp.arange(n)

    def at_lags(carry, lag):
        later = index[None, :] + lag[:, None]
        inside = later < n
        later = jnp.minimum(later, n - 1)
        if lag_scale is not None:
            scale = jnp.where(inside, lag_scale[lag][:, None], 0.0)
        else:
            duration = time_s[later] - time_s[None, :]
            valid = inside & (duration <= window_s * (1 + 1e-12)) & (duration > 0)
            scale = jnp.where(valid, jnp.where(valid, duration, 1.0) ** -0.6, 0.0)
        roots = jnp.maximum(integral[later] - integral[None, :], 0.0) * scale
        return fold(carry, roots), None

    carry, _ = jax.lax.scan(at_lags, fold.initial(), lags)
    return fold.finish(carry, accel_g)


@dataclasses.dataclass(frozen=True)
class _WindowMaximum:
    """The fold of :func:`head_injury_criterion`: the largest root, then HIC."""

    def initial(self):
        return jnp.zeros(())

    def __call__(self, best, roots):
        return jnp.maximum(best, jnp.max(roots))

    def finish(self, root, accel_g):
        # The windows' max(., 0) would turn a NaN record into HIC 0; a NaN record has no HIC.
        return jnp.where(jnp.all(jnp.isfinite(accel_g)), root**2.5, jnp.nan)


def head_injury_criterion(
    time_s: Float[ArrayLike, " t"], accel_g: Float[ArrayLike, " t"], window_s: float = 0.015
) -> Float[Array, ""]:
    """HIC: max over t1 < t2 with t2 - t1 <= window of ``(t2-t1) [mean a]^2.5``.

    49 CFR 571.208 S6.2; ``accel_g`` is the resultant head-CG acceleration in g and
    ``time_s`` in seconds (strictly increasing, any spacing); NaN if ``accel_g`` is not
    finite. Exact over the samples:
    the integral is a cumulative trapezoid and every sample pair inside the window is
    searched, O(N W) (docs/model.md section 6). Differentiable almost everywhere.
    """
    return _window_roots_scan(time_s, accel_g, window_s, _WindowMaximum())


def _check_record(time_s, accel_g, window_s) -> None:
    """HIC's inputs: a window > 0 [s], and times [s] and a resultant [g] of one length
    >= 2, the times finite and strictly increasing (value checks on concrete values
    only). A non-finite acceleration is no input error: a failed simulation gives one."""
    require_positive("HIC window_s [s]", window_s, "HIC15 uses 0.015 s, HIC36 0.036 s")
    shape_t, shape_a = jnp.shape(time_s), jnp.shape(accel_g)
    if len(shape_t) != 1 or shape_t != shape_a or shape_t[0] < 2:
        raise InputError(
            f"HIC needs time_s [t] and a resultant accel_g [t] of the same length >= 2, got shapes "
            f"{list(shape_t)} and {list(shape_a)}; take the resultant of [t, 3] components first"
        )
    require_finite("HIC time_s", time_s)
    if not isinstance(time_s, jax.core.Tracer) and not np.all(np.diff(np.asarray(time_s, dtype=float)) > 0):
        raise InputError("HIC time_s must strictly increase")


def _ratio_power(sharpness: int):
    """``ratio -> ratio^(2.5 p)`` for ``p = sharpness`` (a power of two >= 2), by
    repeated squaring: ``r^(p/2)``, ``r^p``, then ``r^(2.5p) = r^(p/2) (r^p)^2``.

    Its derivative is ``2.5 p out / ratio`` (a custom JVP): reverse mode then stores one
    array per window instead of every squaring.
    """
    squarings = int(np.log2(sharpness)) - 1
    exponent = 2.5 * sharpness

    @jax.custom_jvp
    def power(ratio):
        half = ratio
        for _ in range(squarings):
            half = half * half
        full = half * half
        return half * full * full

    @power.defjvp
    def _(primals, tangents):
        (ratio,), (ratio_dot,) = primals, tangents
        out = power(ratio)
        return out, exponent * out / ratio * ratio_dot

    return power


@dataclasses.dataclass(frozen=True)
class _OnlinePNorm:
    """The fold of :func:`head_injury_criteria`: the running maximum of the windows'
    roots and the sum of ``(root / maximum)^(2.5 p)``, rescaled when the maximum rises."""

    sharpness: int

    def initial(self):
        return jnp.zeros(()), jnp.zeros(())

    def __call__(self, carry, roots):
        power = _ratio_power(self.sharpness)
        # Ratios below the floor contribute < 1e-200 each; the floor keeps every power a
        # normal float (subnormals run ~100x slower on x86) and the JVP's divide finite.
        floor = 10.0 ** (-200.0 / (2.5 * self.sharpness))
        peak, total = carry
        raised = jnp.maximum(peak, jnp.max(roots))
        # The scales cancel in the result, so they stay out of the gradient.
        scale = jax.lax.stop_gradient(jnp.maximum(raised, 1e-30))
        rescale = power(jnp.maximum(jax.lax.stop_gradient(jnp.maximum(peak, 1e-30)) / scale, floor))
        total = total * rescale + jnp.sum(power(jnp.maximum(roots * (1.0 / scale), floor)))
        return raised, total

    def finish(self, carry, accel_g):
        peak, total = carry
        return peak**2.5, jax.lax.stop_gradient(jnp.maximum(peak, 1e-30)) ** 2.5 * total ** (1.0 / self.sharpness)


def head_injury_criteria(
    time_s: Float[ArrayLike, " t"],
    accel_g: Float[ArrayLike, " t"],
    window_s: float = 0.015,
    sharpness: int = 1024,
) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """HIC and its smooth stand-in (:func:`smooth_head_injury_criterion`) in one scan.

    The p-norm is accumulated online against the running maximum (a block that raises
    the maximum rescales the sum by ``(old / new)^p``), so the exact HIC comes out of
    the same pass. Both are computed from the windows' ``HIC_w^(2/5)``
    (:func:`_window_roots_scan`); ``(h_w / h_max)^p = (root_w / root_max)^(2.5 p)``.
    """
    if sharpness < 2 or 2 ** int(np.log2(sharpness)) != sharpness:
        raise InputError(f"smooth HIC sharpness must be a power of two >= 2 (e.g. 1024), got {sharpness}")
    return _window_roots_scan(time_s, accel_g, window_s, _OnlinePNorm(sharpness))


def smooth_head_injury_criterion(
    time_s: Float[ArrayLike, " t"],
    accel_g: Float[ArrayLike, " t"],
    window_s: float = 0.015,
    sharpness: int = 1024,
) -> Float[Array, ""]:
    """HIC with the window max replaced by a p-norm, for gradient-based objectives.

    ``HIC_s = (sum_windows h_w^p)^(1/p)`` with ``p = sharpness`` (a power of two), so
    ``HIC <= HIC_s <= HIC n_windows^(1/p)`` (1.05 % for 45,000 windows at p = 1024) and
    the gradient spreads over all near-maximal windows instead of one. Like HIC it is
    homogeneous of degree 2.5 in the acceleration. The p-th power is taken by repeated
    squaring of ``h_w / HIC``: no ``exp``, no overflow.
    """
    return head_injury_criteria(time_s, accel_g, window_s, sharpness)[1]


def hic15(time_s, accel_g) -> Float[Array, ""]:
    """HIC with a 15 ms window."""
    return head_injury_criterion(time_s, accel_g, 0.015)


def hic36(time_s, accel_g) -> Float[Array, ""]:
    """HIC with a 36 ms window."""
    return head_injury_criterion(time_s, accel_g, 0.036)


def severity_index(time_s: Float[ArrayLike, " t"], accel_g: Float[ArrayLike, " t"]) -> Float[Array, ""]:
    """Gadd Severity Index ``SI = integral |a(t)|^2.5 dt`` [s] with ``a`` in g over the
    whole record (Gadd 1966; the drop-certification measure of helmet standards such as
    NOCSAE's), by the trapezoidal rule on the samples. Smooth in the samples (the 2.5
    power has a continuous derivative at 0), so it needs no smooth stand-in.
    For a half-sine of peak ``A`` g and duration ``T`` s,
    ``SI = A^2.5 T Gamma(1.75) / (sqrt(pi) Gamma(2.25))`` (docs/model.md section 6)."""
    time = jnp.asarray(time_s, dtype=float)
    accel = jnp.asarray(accel_g, dtype=float)
    if time.ndim != 1 or accel.shape != time.shape or time.shape[0] < 2:
        raise InputError(f"severity_index needs matching 1-D time and acceleration, got {time.shape}, {accel.shape}")
    return _severity_integral(time, accel)


@jax.jit
def _severity_integral(time_s, accel_g):
    return jnp.trapezoid(jnp.abs(accel_g) ** 2.5, time_s)


def resultant(vectors: Float[ArrayLike, "*t 3"]) -> Float[Array, "*t"]:
    """Euclidean norm of each row (J211 x, y, z components; any orthonormal axes give the
    same); its gradient is 0 (not NaN) at a zero vector. ``vectors`` is [3] or [..., 3]."""
    shape = jnp.shape(vectors)
    if len(shape) == 0 or shape[-1] != 3:
        raise InputError(f"resultant needs x, y, z on the last axis ([3] or [t, 3]), got shape {list(shape)}")
    return _norms(jnp.asarray(vectors, dtype=float))


@jax.jit
def _norms(vectors):
    squared = jnp.sum(vectors**2, axis=-1)
    nonzero = squared > 0
    return jnp.where(nonzero, jnp.sqrt(jnp.where(nonzero, squared, 1.0)), 0.0)


def peak_resultant(vectors: Float[ArrayLike, "t 3"]) -> Float[Array, ""]:
    """``max_t |v(t)|`` over the samples of [t, 3] J211-axis ``vectors``, in their unit."""
    shape = jnp.shape(vectors)
    if len(shape) != 2 or shape[1] != 3 or shape[0] < 1:
        raise InputError(f"peak_resultant needs [t >= 1, 3] vectors (x, y, z per sample), got shape {list(shape)}")
    return _peak_norm(jnp.asarray(vectors, dtype=float))


@jax.jit
def _peak_norm(vectors):
    return jnp.max(_norms(vectors))


def angular_acceleration(
    time_s: Float[ArrayLike, " t"], angular_velocity_rad_s: Float[ArrayLike, "t 3"]
) -> Float[Array, "t 3"]:
    """Angular acceleration [rad/s^2] by differences on the sample grid, about the same
    axes as ``angular_velocity_rad_s`` [t, 3] (J211: x forward, y right, z down).

    Interior samples: central difference ``(w[i+1] - w[i-1]) / (t[i+1] - t[i-1])``,
    second-order accurate on a uniform grid (exact for a quadratic ``w``); the two end
    samples use one-sided first differences. Noise is amplified by ``1/dt``: filter
    ``w`` first (CFC60, SAE J211/1 practice for angular velocity).
    """
    time_s = jnp.asarray(time_s, dtype=float)
    omega = jnp.asarray(angular_velocity_rad_s, dtype=float)
    if time_s.shape[0] < 2:
        raise InputError(f"angular_acceleration needs at least 2 samples, got {time_s.shape[0]}")
    return _central_differences(time_s, omega)


@jax.jit
def _central_differences(time_s, omega):
    index = jnp.arange(time_s.shape[0])
    # Clamping the neighbours at the ends turns the central formula into the one-sided one.
    lower = jnp.maximum(index - 1, 0)
    upper = jnp.minimum(index + 1, time_s.shape[0] - 1)
    return (omega[upper] - omega[lower]) / (time_s[upper] - time_s[lower])[:, None]
