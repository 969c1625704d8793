"""Shared pieces of the conventional (crushable) pad laws: contact onset and unloading.

Every conventional pad is written as a stress [Pa] over its loaded area [m^2] in the
stroke fraction ``u = s / D`` (D = ``max_stroke_m``), so one design scales with the
location's stroke. Helmet pads are neither published as curves nor dimensioned in the
paper (docs/model.md section 4): these laws are phenomenological, not fitted to its data.
"""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..._smooth import smooth_step, soft_ramp

CONTACT_ONSET_M = 2.0e-4
"""Stroke [m] over which contact engages smoothly (C1 at first touch; docs/model.md section 9)."""
UNLOADING_RATE_WIDTH_M_S = 0.05
"""Stroke rate [m/s] over which a pad switches smoothly from loading to unloading."""


def stroke_fraction(stroke_m: ArrayLike, max_stroke_m: ArrayLike) -> Float[Array, "..."]:
    """``u = s / D`` with a C1 onset: 0 with zero slope for ``s <= 0`` (no tension)."""
    return soft_ramp(stroke_m, CONTACT_ONSET_M) / max_stroke_m


def compression_rate_m_s(stroke_rate_m_s: ArrayLike) -> Float[Array, "..."]:
    """The compressing part of the stroke rate [m/s]: C1, 0 while unloading."""
    return soft_ramp(stroke_rate_m_s, UNLOADING_RATE_WIDTH_M_S)


def unloading_factor(stroke_rate_m_s: ArrayLike, return_fraction: ArrayLike) -> Float[Array, "..."]:
    """Share of the loading force a crushed pad pushes back with: 1 while compressing,
    ``return_fraction`` ``r`` while it recovers (stroke rate < 0), switching over
    ``UNLOADING_RATE_WIDTH_M_S``. The gap between the two is the hysteresis that
    dissipates the impact energy. Unloading follows the loading curve scaled by ``r``, so
    a rate-independent pad returns ``r`` of the work done on it and a mass bouncing off
    it alone has a coefficient of restitution ~ ``sqrt(r)``."""
    loading = smooth_step(stroke_rate_m_s, UNLOADING_RATE_WIDTH_M_S)
    return return_fraction + (1.0 - return_fraction) * loading


def densification(u: ArrayLike, ratio: ArrayLike, exponent: ArrayLike) -> Float[Array, "..."]:
    """Densification stress over the plateau stress: ``ratio * u^exponent``, so it
    reaches ``ratio`` times the plateau at full stroke (smooth, monotone, 0 at u = 0)."""
    return ratio * jnp.asarray(u) ** exponent
