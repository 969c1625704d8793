"""Buckling pads: thin-walled cones and bending beams (columns) in the liner.

Both rise fast to a plateau and densify at the end of the stroke; they differ in what
the walls do after buckling. Laws are phenomenological (no curves are published to fit;
REFERENCE section 4); parameters are assumed or calibrated, not the paper's.
"""

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..._validate import require_positive
from .base import AbstractPad
from .crush import densification, stroke_fraction, unloading_factor


def _require_common(area_m2, plateau_stress_Pa, max_stroke_m) -> None:
    require_positive("buckling pad area [m^2]", area_m2)
    require_positive("buckling plateau stress [Pa]", plateau_stress_Pa)
    require_positive("buckling pad stroke [m]", max_stroke_m, "give the usable crush, e.g. 0.035")


class AbstractBucklingPad(AbstractPad):
    """``F = A sigma_p [shape(u) + d u^m] * unloading``: a buckling plateau ``sigma_p``
    [Pa] over loaded area ``A`` [m^2], densification ``d u^m``, ``u = s / D``."""

    area_m2: eqx.AbstractVar[Float[Array, ""]]
    plateau_stress_Pa: eqx.AbstractVar[Float[Array, ""]]
    densification_ratio: eqx.AbstractVar[Float[Array, ""]]
    densification_exponent: eqx.AbstractVar[Float[Array, ""]]
    return_fraction: eqx.AbstractVar[Float[Array, ""]]

    @abc.abstractmethod
    def plateau_shape(self, u: ArrayLike) -> Float[Array, ""]:
        """Stress over the plateau stress before densification, at stroke fraction u."""

    def force_N(self, stroke_m, stroke_rate_m_s):
        u = stroke_fraction(stroke_m, self.max_stroke_m)
        shape = self.plateau_shape(u) + densification(u, self.densification_ratio, self.densification_exponent)
        return self.area_m2 * self.plateau_stress_Pa * shape * unloading_factor(stroke_rate_m_s, self.return_fraction)


class BucklingCone(AbstractBucklingPad):
    """Thin-walled cones crushed along their axis: a buckling peak ``(1 + a)`` times
    the plateau reached within ``u_r``, softening over ``u_s`` to the post-buckling
    plateau: ``shape = (1 - exp(-u/u_r)) (1 + a exp(-u/u_s))``. Monotone if a = 0."""

    area_m2: Float[Array, ""]
    plateau_stress_Pa: Float[Array, ""]
    rise_fraction: Float[Array, ""]
    overshoot: Float[Array, ""]
    softening_fraction: Float[Array, ""]
    densification_ratio: Float[Array, ""]
    densification_exponent: Float[Array, ""]
    return_fraction: Float[Array, ""]
    max_stroke_m: Float[Array, ""]

    def __init__(
        self,
        area_m2: ArrayLike,
        plateau_stress_Pa: ArrayLike,
        max_stroke_m: ArrayLike,
        rise_fraction: ArrayLike = 0.02,
        overshoot: ArrayLike = 0.3,
        softening_fraction: ArrayLike = 0.12,
        densification_ratio: ArrayLike = 6.0,
        densification_exponent: ArrayLike = 6.0,
        return_fraction: ArrayLike = 0.3,
    ):
        _require_common(area_m2, plateau_stress_Pa, max_stroke_m)
        self.area_m2 = jnp.asarray(area_m2, dtype=float)
        self.plateau_stress_Pa = jnp.asarray(plateau_stress_Pa, dtype=float)
        self.max_stroke_m = jnp.asarray(max_stroke_m, dtype=float)
        self.rise_fraction = jnp.asarray(rise_fraction, dtype=float)
        self.overshoot = jnp.asarray(overshoot, dtype=float)
        self.softening_fraction = jnp.asarray(softening_fraction, dtype=float)
        self.densification_ratio = jnp.asarray(densification_ratio, dtype=float)
        self.densification_exponent = jnp.asarray(densification_exponent, dtype=float)
        self.return_fraction = jnp.asarray(return_fraction, dtype=float)

    def plateau_shape(self, u):
        rise = -jnp.expm1(-u / self.rise_fraction)
        return rise * (1.0 + self.overshoot * jnp.exp(-u / self.softening_fraction))


class BucklingBeam(AbstractBucklingPad):
    """Slender beams (columns) that buckle in bending and stay stable after it: a rise
    over ``u_r`` to the plateau, which then hardens linearly as the beams wrap,
    ``shape = tanh(u/u_r) + h u``. Monotone in stroke."""

    area_m2: Float[Array, ""]
    plateau_stress_Pa: Float[Array, ""]
    rise_fraction: Float[Array, ""]
    hardening: Float[Array, ""]
    densification_ratio: Float[Array, ""]
    densification_exponent: Float[Array, ""]
    return_fraction: Float[Array, ""]
    max_stroke_m: Float[Array, ""]

    def __init__(
        self,
        area_m2: ArrayLike,
        plateau_stress_Pa: ArrayLike,
        max_stroke_m: ArrayLike,
        rise_fraction: ArrayLike = 0.06,
        hardening: ArrayLike = 0.3,
        densification_ratio: ArrayLike = 6.0,
        densification_exponent: ArrayLike = 6.0,
        return_fraction: ArrayLike = 0.3,
    ):
        _require_common(area_m2, plateau_stress_Pa, max_stroke_m)
        self.area_m2 = jnp.asarray(area_m2, dtype=float)
        self.plateau_stress_Pa = jnp.asarray(plateau_stress_Pa, dtype=float)
        self.max_stroke_m = jnp.asarray(max_stroke_m, dtype=float)
        self.rise_fraction = jnp.asarray(rise_fraction, dtype=float)
        self.hardening = jnp.asarray(hardening, dtype=float)
        self.densification_ratio = jnp.asarray(densification_ratio, dtype=float)
        self.densification_exponent = jnp.asarray(densification_exponent, dtype=float)
        self.return_fraction = jnp.asarray(return_fraction, dtype=float)

    def plateau_shape(self, u):
        return jnp.tanh(u / self.rise_fraction) + self.hardening * u
