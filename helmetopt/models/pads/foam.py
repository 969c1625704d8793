"""Crushable foam liner (vinyl nitrile / EPP type): stiffening with densification."""

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..._validate import require_positive
from ..fields import parameter
from .base import AbstractPad
from .crush import compression_rate_m_s, densification, stroke_fraction, unloading_factor


class FoamPad(AbstractPad):
    """Foam stress ``sigma_p [tanh(u/u_y) + d u^m] (1 + b log(1 + v+/v_ref))`` times
    the unloading factor, over the loaded area; ``u = s / D``, ``v+`` the compressing
    stroke rate.

    ``tanh`` gives the linear-elastic rise and the cell-collapse plateau ``sigma_p``
    [Pa] at strain fraction ``u_y``; ``d u^m`` the densification (``d`` times the
    plateau at full stroke); ``b`` the logarithmic strain-rate sensitivity usual for
    polymer foams (Gibson and Ashby, Cellular Solids, ch. 5), ``v_ref`` [m/s];
    ``return_fraction`` the share of the force kept while unloading. Monotone in
    stroke at a fixed rate. Defaults are assumed (helmetopt.scenarios.helmets sets the
    calibrated plateau), not published.

    Unloading (stroke rate < 0): ``return_fraction`` times the rate-free loading stress
    at the same stroke (the rate term is 1 while unloading), so the foam returns less
    than ``r`` of the work put in. ``return_fraction = 0.2`` is ASSUMED, not measured:
    no unloading curve of the paper's liner is published, and crushable liner foams
    return little (EPS keeps most of its crush; vinyl nitrile and EPP are viscoelastic
    and recover partly, along a wide hysteresis loop). Prior range 0.1-0.4. (The
    restitution it gives in the pad drop: docs/model.md section 4.)
    """

    area_m2: Float[Array, ""] = parameter()
    plateau_stress_Pa: Float[Array, ""] = parameter()
    max_stroke_m: Float[Array, ""] = parameter()
    yield_fraction: Float[Array, ""] = parameter(0.05)
    densification_ratio: Float[Array, ""] = parameter(4.0)
    densification_exponent: Float[Array, ""] = parameter(6.0)
    rate_sensitivity: Float[Array, ""] = parameter(0.1)
    reference_rate_m_s: Float[Array, ""] = parameter(1.0)
    return_fraction: Float[Array, ""] = parameter(0.2)

    def __check_init__(self):
        require_positive("foam area [m^2]", self.area_m2)
        require_positive("foam plateau stress [Pa]", self.plateau_stress_Pa)
        require_positive("foam stroke [m]", self.max_stroke_m, "give the liner's usable crush, e.g. 0.035")

    def force_N(self, stroke_m, stroke_rate_m_s):
        u = stroke_fraction(stroke_m, self.max_stroke_m)
        shape = jnp.tanh(u / self.yield_fraction) + densification(
            u, self.densification_ratio, self.densification_exponent
        )
        rate = 1.0 + self.rate_sensitivity * jnp.log1p(compression_rate_m_s(stroke_rate_m_s) / self.reference_rate_m_s)
        stress = self.plateau_stress_Pa * shape * rate * unloading_factor(stroke_rate_m_s, self.return_fraction)
        return self.area_m2 * stress
