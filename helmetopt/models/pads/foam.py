"""Crushable foam liner (vinyl nitrile / EPP type): stiffening with densification."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..._validate import require_positive
from .base import AbstractPad
from .crush import compression_rate_m_s, densification, stroke_fraction, unloading_factor


class FoamPad(AbstractPad):
    """Foam stress ``sigma_p [tanh(u/u_y) + d u^m] (1 + b log(1 + v+/v_ref))`` times
    the unloading factor, over the loaded area; ``u = s / D``, ``v+`` the compressing
    stroke rate.

    ``tanh`` gives the linear-elastic rise and the cell-collapse plateau ``sigma_p``
    [Pa] at strain fraction ``u_y``; ``d u^m`` the densification (``d`` times the
    plateau at full stroke); ``b`` the logarithmic strain-rate sensitivity usual for
    polymer foams (Gibson and Ashby, Cellular Solids, ch. 5). Monotone in stroke at
    a fixed rate. Parameters are assumed or calibrated (helmetopt.scenarios.helmets),
    not published.
    """

    area_m2: Float[Array, ""]
    plateau_stress_Pa: Float[Array, ""]
    yield_fraction: Float[Array, ""]
    densification_ratio: Float[Array, ""]
    densification_exponent: Float[Array, ""]
    rate_sensitivity: Float[Array, ""]
    reference_rate_m_s: Float[Array, ""]
    return_fraction: Float[Array, ""]
    max_stroke_m: Float[Array, ""]

    def __init__(
        self,
        area_m2: ArrayLike,
        plateau_stress_Pa: ArrayLike,
        max_stroke_m: ArrayLike,
        yield_fraction: ArrayLike = 0.05,
        densification_ratio: ArrayLike = 4.0,
        densification_exponent: ArrayLike = 6.0,
        rate_sensitivity: ArrayLike = 0.1,
        reference_rate_m_s: ArrayLike = 1.0,
        return_fraction: ArrayLike = 0.2,
    ):
        require_positive("foam area [m^2]", area_m2)
        require_positive("foam plateau stress [Pa]", plateau_stress_Pa)
        require_positive("foam stroke [m]", max_stroke_m, "give the liner's usable crush, e.g. 0.035")
        self.area_m2 = jnp.asarray(area_m2, dtype=float)
        self.plateau_stress_Pa = jnp.asarray(plateau_stress_Pa, dtype=float)
        self.max_stroke_m = jnp.asarray(max_stroke_m, dtype=float)
        self.yield_fraction = jnp.asarray(yield_fraction, dtype=float)
        self.densification_ratio = jnp.asarray(densification_ratio, dtype=float)
        self.densification_exponent = jnp.asarray(densification_exponent, dtype=float)
        self.rate_sensitivity = jnp.asarray(rate_sensitivity, dtype=float)
        self.reference_rate_m_s = jnp.asarray(reference_rate_m_s, dtype=float)
        self.return_fraction = jnp.asarray(return_fraction, dtype=float)

    def force_N(self, stroke_m, stroke_rate_m_s):
        u = stroke_fraction(stroke_m, self.max_stroke_m)
        shape = jnp.tanh(u / self.yield_fraction) + densification(
            u, self.densification_ratio, self.densification_exponent
        )
        rate = 1.0 + self.rate_sensitivity * jnp.log1p(
            compression_rate_m_s(stroke_rate_m_s) / self.reference_rate_m_s
        )
        stress = self.plateau_stress_Pa * shape * rate * unloading_factor(stroke_rate_m_s, self.return_fraction)
        return self.area_m2 * stress
