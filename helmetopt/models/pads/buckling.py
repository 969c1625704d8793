"""Buckling pads: thin-walled cones and bending beams (columns) in the liner.

Both rise fast to a plateau and densify at the end of the stroke; they differ in what
the walls do after buckling. Laws are phenomenological (no curves are published to fit;
docs/model.md section 4); defaults are assumed, not the paper's.
"""

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..._validate import require_positive
from ..fields import parameter
from .base import AbstractPad
from .crush import densification, stroke_fraction, unloading_factor


class AbstractBucklingPad(AbstractPad):
    """``F = A sigma_p [shape(u) + d u^m] * unloading``: a buckling plateau ``sigma_p``
    [Pa] over loaded area ``A`` [m^2], densification ``d u^m``, ``u = s / D``.

    Unloading (stroke rate < 0): ``return_fraction`` times the loading force at the same
    stroke, so the pad returns ``r`` of the work put in (rate-independent law) and a
    mass bouncing off it alone has a coefficient of restitution ~ ``sqrt(r)``.
    ``return_fraction = 0.3`` is ASSUMED for cones and beams alike: no unloading curve
    is published (docs/model.md section 4); thin-walled elastomer cells and columns
    recover their shape, but the post-buckled walls unload along a much lower path than
    they buckled on. Prior range 0.2-0.5. (The restitution it gives in the pad drop:
    docs/model.md section 4.)
    """

    area_m2: eqx.AbstractVar[Float[Array, ""]]
    plateau_stress_Pa: eqx.AbstractVar[Float[Array, ""]]
    densification_ratio: eqx.AbstractVar[Float[Array, ""]]
    densification_exponent: eqx.AbstractVar[Float[Array, ""]]
    return_fraction: eqx.AbstractVar[Float[Array, ""]]

    def __check_init__(self):
        require_positive("buckling pad area [m^2]", self.area_m2)
        require_positive("buckling plateau stress [Pa]", self.plateau_stress_Pa)
        require_positive("buckling pad stroke [m]", self.max_stroke_m, "give the usable crush, e.g. 0.035")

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

    area_m2: Float[Array, ""] = parameter()
    plateau_stress_Pa: Float[Array, ""] = parameter()
    max_stroke_m: Float[Array, ""] = parameter()
    rise_fraction: Float[Array, ""] = parameter(0.02)
    overshoot: Float[Array, ""] = parameter(0.3)
    softening_fraction: Float[Array, ""] = parameter(0.12)
    densification_ratio: Float[Array, ""] = parameter(6.0)
    densification_exponent: Float[Array, ""] = parameter(6.0)
    return_fraction: Float[Array, ""] = parameter(0.3)

    def plateau_shape(self, u):
        rise = -jnp.expm1(-u / self.rise_fraction)
        return rise * (1.0 + self.overshoot * jnp.exp(-u / self.softening_fraction))


class BucklingBeam(AbstractBucklingPad):
    """Slender beams (columns) that buckle in bending and stay stable after it: a rise
    over ``u_r`` to the plateau, which then hardens linearly as the beams wrap,
    ``shape = tanh(u/u_r) + h u``. Monotone in stroke."""

    area_m2: Float[Array, ""] = parameter()
    plateau_stress_Pa: Float[Array, ""] = parameter()
    max_stroke_m: Float[Array, ""] = parameter()
    rise_fraction: Float[Array, ""] = parameter(0.06)
    hardening: Float[Array, ""] = parameter(0.3)
    densification_ratio: Float[Array, ""] = parameter(6.0)
    densification_exponent: Float[Array, ""] = parameter(6.0)
    return_fraction: Float[Array, ""] = parameter(0.3)

    def plateau_shape(self, u):
        return jnp.tanh(u / self.rise_fraction) + self.hardening * u
