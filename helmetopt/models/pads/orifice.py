"""Orifice-area schedules ``A_o(s)`` [m^2] for the fluid damper.

Each schedule is written in the stroke fraction ``s / D`` so that the same design scales
with the damper's stroke ``D`` [m], and gradients with respect to ``D`` flow through it.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ..._smooth import smooth_max_pair
from ..._validate import InputError, Numbers, require_positive
from ..fields import parameter


class AbstractOrifice(eqx.Module):
    """Orifice area as a function of stroke; positive everywhere."""

    @abc.abstractmethod
    def area_m2(self, stroke_m: ArrayLike, max_stroke_m: ArrayLike) -> Float[Array, "*n"]:
        """Orifice area [m^2] at stroke [m] for a damper of stroke ``max_stroke_m`` [m]."""


def _stroke_fraction(stroke_m: ArrayLike, max_stroke_m: ArrayLike) -> Float[Array, "..."]:
    """``s / D`` [-] as a product with ``1 / D``: in the fixed-step solver the reciprocal
    is loop-invariant, so XLA hoists it and the product fuses with its neighbours, where
    a divide would be a kernel of its own at every stage."""
    return jnp.asarray(stroke_m) * (1.0 / jnp.asarray(max_stroke_m))


DEFAULT_FLOOR_GAP_FRACTION = 1.0e-4
"""Closed-form schedule: the area stops shrinking this fraction of D before its zero."""
DEFAULT_DESIGN_MARGIN_FRACTION = 2.5e-3
"""Closed-form schedule: its zero sits this fraction of D short of the pad's stroke."""


class ConstantForceOrifice(AbstractOrifice):
    """The paper's constant-force schedule (eq. 7; docs/model.md section 3) with a floor.

    ``A_o(s) = A_0 sqrt(g(s) / g(0))`` with gap ``g(s) = smoothmax(Z - s, eps Z)`` and
    design zero ``Z = D (1 - margin)``. With ``A_0 = sqrt(2 k_h Z / M)`` a rigid head of
    mass M [kg] feels the constant force ``M v0^2 / (2 Z)`` at every speed v0.

    The exact law closes the orifice (A -> 0) at full stroke; a real orifice needs a
    floor, and with a floor the head only creeps to rest. So the area levels off at
    ``eps Z`` before ``Z``, and ``Z`` sits a margin short of ``D``, which lets the head
    come to rest (and creep on through a 20 ms free response) just short of bottoming
    out. The defaults (eps = 1e-4, floor area 1 % of A_0; margin = 2.5e-3) are our
    choice, not the paper's: they raise the plateau force by 0.25 % over M v0^2 / (2D).
    """

    full_area_m2: Float[Array, ""] = parameter()
    floor_gap_fraction: Float[Array, ""] = parameter(DEFAULT_FLOOR_GAP_FRACTION)
    design_margin_fraction: Float[Array, ""] = parameter(DEFAULT_DESIGN_MARGIN_FRACTION)

    @classmethod
    def for_head(
        cls,
        head_mass_kg: ArrayLike,
        hydraulic_constant_N_s2_m2: ArrayLike,
        max_stroke_m: ArrayLike,
        **fractions,
    ) -> "ConstantForceOrifice":
        """Schedule that gives a rigid head of this mass [kg] a constant force."""
        margin = fractions.get("design_margin_fraction", DEFAULT_DESIGN_MARGIN_FRACTION)
        zero_stroke_m = jnp.asarray(max_stroke_m) * (1.0 - margin)
        full_area = jnp.sqrt(2.0 * hydraulic_constant_N_s2_m2 * zero_stroke_m / head_mass_kg)
        return cls(full_area, **fractions)

    def area_m2(self, stroke_m, max_stroke_m):
        zero_stroke = 1.0 - self.design_margin_fraction
        floor = self.floor_gap_fraction * zero_stroke
        gap = smooth_max_pair(zero_stroke - _stroke_fraction(stroke_m, max_stroke_m), floor, 0.25 * floor)
        return self.full_area_m2 * jnp.sqrt(gap * (1.0 / zero_stroke))


def _monotone_cubic(x_knots: Float[Array, " n"], y_knots: Float[Array, " n"], x: ArrayLike) -> Float[Array, "*m"]:
    """Fritsch-Carlson monotone cubic Hermite interpolation (C1), constant outside.

    The segment is found by counting the interior knots at or below ``x`` (a search
    loop, ``jnp.searchsorted``'s default, would put a loop inside every solver stage
    that calls this) and read with clipped takes (no negative-index handling):
    benchmarks/RESULTS.md, "The orifice interpolant"."""
    secants = jnp.diff(y_knots) / jnp.diff(x_knots)
    # Harmonic-mean slopes keep the interpolant monotone; every secant here is strictly
    # negative by construction, so the harmonic mean never divides by zero.
    interior = 2.0 / (1.0 / secants[:-1] + 1.0 / secants[1:])
    slopes = jnp.concatenate([secants[:1], interior, secants[-1:]])
    x = jnp.clip(jnp.asarray(x), x_knots[0], x_knots[-1])
    i = jnp.sum(x[..., None] >= x_knots[1:-1], axis=-1)

    def at(values, index):
        return jnp.take(values, index, mode="clip")

    start = at(x_knots, i)
    h = at(x_knots, i + 1) - start
    t = (x - start) / h
    h00 = (1 + 2 * t) * (1 - t) ** 2
    h10 = t * (1 - t) ** 2
    h01 = t**2 * (3 - 2 * t)
    h11 = t**2 * (t - 1)
    return h00 * at(y_knots, i) + h10 * h * at(slopes, i) + h01 * at(y_knots, i + 1) + h11 * h * at(slopes, i + 1)


def default_knot_fractions(num_knots: int) -> np.ndarray:
    """Knot positions as fractions of the stroke, clustered towards full stroke where
    the constant-force law ``sqrt(D - s)`` bends fastest."""
    u = np.linspace(0.0, 1.0, num_knots)
    return 1.0 - (1.0 - u) ** 2


class KnotOrifice(AbstractOrifice):
    """Learnable schedule on N knots: positive, monotone non-increasing, with a floor.

    ``log A_{N-1} = log_floor_area``; ``log A_i = log A_{i+1} + softplus(raw_i)``, so
    every real parameter vector gives a physical, monotone schedule. Between knots
    ``log A`` follows a monotone cubic in ``s / D``; past the last knot it stays at the
    floor.
    """

    knot_fractions: Float[Array, " n"] = parameter()
    raw_log_area_steps: Float[Array, " n-1"] = parameter()
    log_floor_area_m2: Float[Array, ""] = parameter()

    def __check_init__(self):
        if self.raw_log_area_steps.shape[-1] != self.knot_fractions.shape[-1] - 1:
            raise InputError(
                f"KnotOrifice needs one raw step fewer than knots: got "
                f"{self.raw_log_area_steps.shape[-1]} steps for {self.knot_fractions.shape[-1]} knots"
            )

    @classmethod
    def from_areas(cls, knot_fractions: Numbers, areas_m2: Numbers) -> "KnotOrifice":
        """Schedule through given knot areas [m^2] (strictly decreasing, positive)."""
        areas = np.asarray(areas_m2, dtype=float)
        fractions_shape = np.shape(knot_fractions)
        if areas.ndim != 1 or areas.shape[0] < 2 or fractions_shape != areas.shape:
            raise InputError(
                f"a knot schedule needs one area per knot fraction, at least 2 of each; got {list(areas.shape)} areas "
                f"for {list(fractions_shape)} fractions"
            )
        require_positive("orifice area [m^2]", areas, "use a floor area > 0 near full stroke")
        steps = -np.diff(np.log(areas))
        if np.any(steps <= 0):
            raise InputError(
                "orifice areas must strictly decrease with stroke (the schedule is "
                f"monotone non-increasing with a floor); got {areas.tolist()}"
            )
        raw = np.log(np.expm1(steps))
        return cls(knot_fractions, raw, np.log(areas[-1]))

    def knot_areas_m2(self) -> Float[Array, " n"]:
        """Orifice area [m^2] at each knot."""
        steps = jax.nn.softplus(self.raw_log_area_steps)
        log_areas = self.log_floor_area_m2 + jnp.concatenate([jnp.cumsum(steps[::-1])[::-1], jnp.zeros(1)])
        return jnp.exp(log_areas)

    def area_m2(self, stroke_m, max_stroke_m):
        log_areas = jnp.log(self.knot_areas_m2())
        return jnp.exp(_monotone_cubic(self.knot_fractions, log_areas, _stroke_fraction(stroke_m, max_stroke_m)))


@eqx.filter_jit
def _sampled_area_m2(orifice: AbstractOrifice, stroke_m, max_stroke_m):
    return orifice.area_m2(stroke_m, max_stroke_m)


def sampled_area_m2(orifice: AbstractOrifice, stroke_m: ArrayLike, max_stroke_m: ArrayLike) -> Float[Array, " s"]:
    """``orifice.area_m2`` [m^2] at every stroke [m] of ``stroke_m`` in one compiled call,
    for sampling a schedule outside any trace (plots, CSVs, decks): run eagerly, each of
    the interpolant's ~100 operations is compiled and dispatched on its own."""
    return _sampled_area_m2(orifice, jnp.asarray(stroke_m, dtype=float), jnp.asarray(max_stroke_m, dtype=float))
