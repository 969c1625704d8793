"""Air damper: a vented air chamber (polytropic gas spring plus orifice)."""

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..._smooth import positive_part_squared
from ..._validate import require_greater, require_positive
from ..fields import parameter
from .base import AbstractPad
from .crush import stroke_fraction

ATMOSPHERIC_PRESSURE_PA = 101325.0
"""Standard atmosphere [Pa]: the chamber's absolute pressure at first contact."""
MAX_COLUMN_COMPRESSION = 0.98
"""The gas law is evaluated no further than this fraction of the air column, so a
bottomed-out pad (held by the bottoming contact) never reaches the gas singularity."""


class AirDamper(AbstractPad):
    """Air chamber of area ``A`` [m^2] and column length ``L = r D`` (``r > 1``):

        F = A [ p0 ((L / (L - s))^n - 1) + c_v (v+)^2 tanh(u / u_v) ]

    The polytropic gas spring (exponent n; 1 isothermal, 1.4 adiabatic) stiffens
    steeply as the column closes; the vent adds a quadratic orifice pressure drop
    ``c_v v^2`` [Pa s^2/m^2] (Bernoulli) while compressing. The vent's pressure builds
    up over the first stroke fraction ``u_v`` (``u = s/D``): the quasi-static stand-in
    for the chamber's pressure dynamics (no pressure state). An assumed reduced model,
    not the paper's FE pad.
    Monotone in stroke at a fixed rate; 0 at zero stroke.

    Unloading (stroke rate < 0): the gas spring returns its stored energy elastically
    (the polytropic law is reversible and counts no air lost through the vent) and the
    vent term is 0 (``v+``). Both ASSUMED: a real chamber loses air and heat while
    loaded and draws air back through the vent as it re-extends, both of which would
    lower the return; here all of the loss is the vent's work on the way in. (The
    restitution it gives in the pad drop: docs/model.md section 4.)
    """

    area_m2: Float[Array, ""] = parameter()
    max_stroke_m: Float[Array, ""] = parameter()
    column_ratio: Float[Array, ""] = parameter(1.25)
    polytropic_exponent: Float[Array, ""] = parameter(1.4)
    initial_pressure_Pa: Float[Array, ""] = parameter(ATMOSPHERIC_PRESSURE_PA)
    vent_coefficient_Pa_s2_m2: Float[Array, ""] = parameter(1.2e5)
    vent_onset_fraction: Float[Array, ""] = parameter(0.1)

    def __check_init__(self):
        require_positive("air damper area [m^2]", self.area_m2)
        require_positive("air damper stroke [m]", self.max_stroke_m, "give the chamber's travel, e.g. 0.035")
        require_positive("air chamber initial pressure [Pa]", self.initial_pressure_Pa)
        require_greater("air column ratio L/D", self.column_ratio, 1.0, "the air column must outlast the stroke")

    def force_N(self, stroke_m, stroke_rate_m_s):
        u = stroke_fraction(stroke_m, self.max_stroke_m)
        closed = jnp.minimum(u / self.column_ratio, MAX_COLUMN_COMPRESSION)
        gas = self.initial_pressure_Pa * ((1.0 - closed) ** (-self.polytropic_exponent) - 1.0)
        vent_build_up = jnp.tanh(u / self.vent_onset_fraction)
        vent = self.vent_coefficient_Pa_s2_m2 * positive_part_squared(stroke_rate_m_s) * vent_build_up
        return self.area_m2 * (gas + vent)
