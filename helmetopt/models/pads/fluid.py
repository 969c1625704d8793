"""The fluid (hydraulic) damper of the paper (eqs. 6-7; LS-DYNA MAT_070)."""

from jaxtyping import Array, ArrayLike, Float

from ..._smooth import positive_part_squared
from ..._validate import require_positive
from ..fields import parameter
from .base import AbstractPad
from .orifice import AbstractOrifice, ConstantForceOrifice

OIL_DENSITY_KG_M3 = 870.0
"""Hydraulic oil density [kg/m^3]: a typical mineral oil; assumed, not from the paper."""
DISCHARGE_COEFFICIENT = 0.7
"""Sharp-edged orifice discharge coefficient [-]: textbook value, assumed."""
DEFAULT_PISTON_AREA_M2 = 1.2566e-3
"""Equivalent piston area [m^2] (40 mm bore) lumping the helmet's dampers on the impact
line into one: assumed, not from the paper (its 25 dampers are not dimensioned)."""


def hydraulic_constant_from_geometry(
    piston_area_m2: ArrayLike,
    density_kg_m3: ArrayLike = OIL_DENSITY_KG_M3,
    discharge_coefficient: ArrayLike = DISCHARGE_COEFFICIENT,
) -> Float[ArrayLike, ""]:
    """``k_h = rho A_p^3 / (2 C_d^2)`` [N s^2 m^2] for incompressible orifice flow
    (our derivation; docs/model.md section 3), so that ``F = k_h (v / A_o)^2``. Plain
    arithmetic, so that floats give a float (the module's default, computed at import
    without starting JAX) and arrays an array."""
    return density_kg_m3 * piston_area_m2**3 / (2.0 * discharge_coefficient**2)


DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2 = float(hydraulic_constant_from_geometry(DEFAULT_PISTON_AREA_M2))


class FluidDamper(AbstractPad):
    """Hydraulic damper ``F = k_h (v / A_o(s))^2`` while compressing (v > 0), else 0.

    Paper eq. 6; LS-DYNA MAT_070 with the gas terms off (docs/model.md section 3).
    ``hydraulic_constant_N_s2_m2`` is KH [N s^2 m^2 = kg m^3]; the orifice schedule gives
    ``A_o(s)`` [m^2]; ``max_stroke_m`` is the stroke D [m] before bottoming out.
    The damper has no state of its own: if the skull separates and comes back, it meets
    the orifice area of its current position, not of the deepest compression so far.

    Unloading: the damper returns NOTHING itself, ``F = 0`` for ``v <= 0`` (paper eq. 6
    acts in compression; MAT_070's gas spring is off). ASSUMED: no reset spring, which a
    real damper needs to re-extend and which would push back a little. On a rigid head
    the restitution is 0 unless the head bottoms out (the bottoming contact is elastic);
    on THIM the brain-skull spring pushes the skull off the damper (~0.02 at 5.5 m/s).
    """

    orifice: AbstractOrifice
    max_stroke_m: Float[Array, ""] = parameter()
    hydraulic_constant_N_s2_m2: Float[Array, ""] = parameter(DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2)

    def __check_init__(self):
        require_positive("stroke [m]", self.max_stroke_m, "give the damper's travel, e.g. 0.04")
        require_positive("hydraulic constant k_h [N s^2 m^2]", self.hydraulic_constant_N_s2_m2)

    @classmethod
    def constant_force(
        cls,
        head_mass_kg: ArrayLike,
        max_stroke_m: ArrayLike,
        hydraulic_constant_N_s2_m2: ArrayLike = DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2,
    ) -> "FluidDamper":
        """The paper's damper: constant force ``M v0^2 / (2D)`` on a rigid head of this
        mass [kg] at every impact speed (eq. 7), with a floor area near full stroke."""
        require_positive("head mass [kg]", head_mass_kg, "the Hybrid III head is 4.54")
        require_positive("stroke [m]", max_stroke_m, "give the damper's travel, e.g. 0.04")
        orifice = ConstantForceOrifice.for_head(head_mass_kg, hydraulic_constant_N_s2_m2, max_stroke_m)
        return cls(orifice, max_stroke_m, hydraulic_constant_N_s2_m2)

    def area_m2(self, stroke_m: ArrayLike) -> Float[Array, "*n"]:
        """Orifice area [m^2] at this stroke [m]."""
        return self.orifice.area_m2(stroke_m, self.max_stroke_m)

    def force_N(self, stroke_m, stroke_rate_m_s):
        # The stroke-only factor first, as one subexpression of the stroke: the
        # fixed-step solver holds a stage's stroke fixed while it iterates on the
        # rate, so XLA can share it between those evaluations.
        resistance = self.hydraulic_constant_N_s2_m2 / self.area_m2(stroke_m) ** 2
        return resistance * positive_part_squared(stroke_rate_m_s)
