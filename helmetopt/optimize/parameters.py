"""Design parameters of a fluid-damper helmet, reparameterised so that every real vector
the optimiser can reach is a physical design (docs/model.md sections 3 and 9: no bounded
L-BFGS, so positivity, monotonicity and bounds live in the parameterisation).

- orifice schedule: the log area at full opening (first knot) and raw log-area steps
  down from it (softplus keeps them positive, so the schedule is monotone
  non-increasing and ends at a positive floor); mapped onto
  :class:`~helmetopt.models.pads.orifice.KnotOrifice`. Anchoring the chain at the first
  knot rather than at the floor matters for Adam: with the floor as anchor, a step near
  full stroke moves every area above it, and sign-like Adam updates pile up at the
  first knot, which slows convergence on the closed-form check (docs/model.md section 9);
- hydraulic constant k_h [N s^2 m^2] through its log;
- stroke D [m] per location through a sigmoid into ``[min_stroke_m, max_stroke_m]``;
- one schedule and k_h per head region (``region_index`` maps locations to regions).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .._validate import InputError, Numbers, require_positive
from ..models.pads.fluid import FluidDamper
from ..models.pads.orifice import KnotOrifice


class DamperDesign(eqx.Module):
    """A helmet of fluid dampers: R region schedules on N knots, L location strokes.

    Array shapes: ``raw_log_area_steps`` [R, N-1], ``log_full_area_m2`` [R] (log of the
    area [m^2] at the first knot),
    ``log_hydraulic_constant`` [R] (log of k_h in N s^2 m^2), ``stroke_logit`` [L],
    ``region_index`` [L] (integers, never trained). ``knot_fractions`` [N] and the stroke
    bounds [m] are fixed by the configuration.
    """

    knot_fractions: Float[Array, " n"]
    raw_log_area_steps: Float[Array, "r n-1"]
    log_full_area_m2: Float[Array, " r"]
    log_hydraulic_constant: Float[Array, " r"]
    stroke_logit: Float[Array, " l"]
    min_stroke_m: Float[Array, ""]
    max_stroke_bound_m: Float[Array, ""]
    region_index: Int[Array, " l"]

    @classmethod
    def from_knot_areas(
        cls,
        knot_fractions: Numbers,
        knot_areas_m2: Numbers,
        hydraulic_constant_N_s2_m2: Numbers,
        stroke_m: Numbers,
        stroke_bounds_m: tuple[float, float],
        region_index: Numbers,
    ) -> "DamperDesign":
        """Design through given knot areas [m^2] ([R, N], strictly decreasing along N),
        k_h ``[R]`` and strokes ``[L]`` [m] strictly inside the bounds (or equal to them both)."""
        low, high = (float(b) for b in stroke_bounds_m)
        if not 0 < low <= high:
            raise InputError(f"stroke bounds must satisfy 0 < min <= max [m], got min {low}, max {high}")
        areas = np.atleast_2d(np.asarray(knot_areas_m2, dtype=float))
        orifices = [KnotOrifice.from_areas(knot_fractions, row) for row in areas]
        k_h = np.broadcast_to(np.asarray(hydraulic_constant_N_s2_m2, dtype=float), (areas.shape[0],))
        require_positive("hydraulic constant k_h [N s^2 m^2]", k_h)
        stroke = np.atleast_1d(np.asarray(stroke_m, dtype=float))
        regions = np.asarray(region_index, dtype=int)
        if regions.shape != stroke.shape or regions.min() < 0 or regions.max() >= areas.shape[0]:
            raise InputError(
                f"region_index {regions.tolist()} must give one region in 0..{areas.shape[0] - 1} per stroke"
            )
        return cls(
            knot_fractions=jnp.asarray(knot_fractions, dtype=float),
            raw_log_area_steps=jnp.stack([o.raw_log_area_steps for o in orifices]),
            log_full_area_m2=jnp.log(jnp.asarray(areas[:, 0])),
            log_hydraulic_constant=jnp.log(jnp.asarray(k_h)),
            stroke_logit=_stroke_logit(stroke, low, high),
            min_stroke_m=jnp.asarray(low),
            max_stroke_bound_m=jnp.asarray(high),
            region_index=jnp.asarray(regions),
        )

    @property
    def num_regions(self) -> int:
        return self.log_full_area_m2.shape[0]

    @property
    def num_locations(self) -> int:
        return self.stroke_logit.shape[0]

    def orifices(self) -> KnotOrifice:
        """The R region schedules as one KnotOrifice with a leading region axis."""
        fractions = jnp.broadcast_to(self.knot_fractions, (self.num_regions, self.knot_fractions.shape[0]))
        log_floor = self.log_full_area_m2 - jnp.sum(jax.nn.softplus(self.raw_log_area_steps), axis=-1)
        return KnotOrifice(fractions, self.raw_log_area_steps, log_floor)

    def knot_areas_m2(self) -> Float[Array, "r n"]:
        """Orifice area [m^2] at each knot of each region."""
        return jax.vmap(KnotOrifice.knot_areas_m2)(self.orifices())

    def hydraulic_constant_N_s2_m2(self) -> Float[Array, " r"]:
        """k_h [N s^2 m^2] of each region."""
        return jnp.exp(self.log_hydraulic_constant)

    def max_stroke_m(self) -> Float[Array, " l"]:
        """Stroke D [m] of each location, always inside the bounds."""
        span = self.max_stroke_bound_m - self.min_stroke_m
        return self.min_stroke_m + span * jax.nn.sigmoid(self.stroke_logit)

    def pads(self, location_index: Int[ArrayLike, " t"]) -> FluidDamper:
        """The damper at each of these locations, stacked along a leading axis [T]."""
        location_index = jnp.asarray(location_index)
        region = self.region_index[location_index]
        orifice = jax.tree.map(lambda leaf: leaf[region], self.orifices())
        return FluidDamper(
            orifice,
            self.max_stroke_m()[location_index],
            self.hydraulic_constant_N_s2_m2()[region],
        )

    def location_area_m2(self, location: int, stroke_m: Float[ArrayLike, " s"]) -> Float[Array, " s"]:
        """Orifice area [m^2] of one location's damper at each stroke [m], in one compiled
        call (for sampling outside a trace: plots, CSVs). The strokes go in padded to
        :data:`AREA_SAMPLES` (or the next power of two above), so that the plots' and the
        CSV's samplings of any stroke share one program."""
        stroke = np.asarray(stroke_m, dtype=float)
        padded = np.zeros(max(AREA_SAMPLES, 1 << max(stroke.size - 1, 0).bit_length()))  # 0: a valid stroke
        padded[: stroke.size] = stroke
        return _location_area_m2(self, jnp.asarray(location), jnp.asarray(padded))[: stroke.size]


AREA_SAMPLES = 256
"""The strokes :meth:`DamperDesign.location_area_m2` samples in one call (more: the next
power of two): the plots' 200 and an orifice-schedule CSV's 0.25 mm grid of a helmet stroke."""


@eqx.filter_jit
def _location_area_m2(design: DamperDesign, location: Int[Array, ""], stroke_m: Float[Array, " s"]):
    pad = jax.tree.map(lambda leaf: leaf[0], design.pads(location[None]))
    return jax.vmap(pad.area_m2)(stroke_m)


def _stroke_logit(stroke_m: np.ndarray, low: float, high: float) -> Float[Array, " l"]:
    """Inverse of the stroke sigmoid; a fixed stroke (low == high) gets logit 0."""
    if high == low:
        if not np.allclose(stroke_m, low):
            raise InputError(f"stroke {stroke_m.tolist()} m must equal the fixed bound {low} m")
        return jnp.zeros(stroke_m.shape)
    unit = (stroke_m - low) / (high - low)
    if np.any(unit <= 0) or np.any(unit >= 1):
        raise InputError(f"initial stroke {stroke_m.tolist()} m must lie strictly inside the bounds [{low}, {high}] m")
    return jnp.asarray(np.log(unit) - np.log1p(-unit))


TRAINABLE_GROUPS = ("schedule", "area_scale", "hydraulic_constant", "stroke")
"""Names of the parameter groups a configuration can train or freeze."""

_GROUP_FIELDS = {
    "schedule": "raw_log_area_steps",
    "area_scale": "log_full_area_m2",
    "hydraulic_constant": "log_hydraulic_constant",
    "stroke": "stroke_logit",
}


def trainable_filter(design: DamperDesign, groups: tuple[str, ...]) -> DamperDesign:
    """Boolean pytree for :func:`equinox.partition`: True on the leaves of ``groups``.

    k_h and the areas enter the force only as ``k_h / A_o^2``, so training both is
    redundant; k_h is frozen by default (configuration ``train``).
    """
    unknown = sorted(set(groups) - set(TRAINABLE_GROUPS))
    if unknown:
        raise InputError(f"unknown trainable group {unknown[0]!r}; choose from: {', '.join(TRAINABLE_GROUPS)}")
    spec = jax.tree.map(lambda _: False, design)
    for group in groups:
        spec = eqx.tree_at(lambda d, f=_GROUP_FIELDS[group]: getattr(d, f), spec, True)
    return spec
