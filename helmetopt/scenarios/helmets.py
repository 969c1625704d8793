"""The five helmet technologies of the paper as batched pads over a test matrix.

Each conventional helmet is one pad law (helmetopt.models.pads) with a stress law
calibrated to the paper's drop-test findings (by hand, no fitting script is kept;
docs/model.md section 4: no curves are published, only that all three real pads peak well above the
constant-force level and the air damper highest), loaded over the matrix's engaged
liner area. The liquid helmet is the paper's closed-form constant-force damper
(eq. 7) at each test's stroke, designed for the 4.54 kg Hybrid III head.
"""

from collections.abc import Callable, Mapping

import equinox as eqx
import jax
import jax.numpy as jnp

from .._validate import require_choice
from ..constants import HELMETS
from ..models.head import HYBRID_III_HEAD_MASS_KG
from ..models.pads import AbstractPad, AirDamper, BucklingBeam, BucklingCone, FluidDamper, FoamPad, PadChoice
from ..models.pads.base import replace_parameters
from .matrix import TestMatrix

# Stress-law parameters per technology. ASSUMED orders of magnitude for helmet liners,
# then CALIBRATED to the paper's drop-test findings (the ranking of peak force over the
# constant-force level, air highest, none bottoming out; the calibrated figures are in
# docs/model.md section 4); none is the paper's.
FOAM_PLATEAU_STRESS_PA = 4.0e5
CONE_PLATEAU_STRESS_PA = 4.5e5
BEAM_PLATEAU_STRESS_PA = 4.2e5
AIR_VENT_COEFFICIENT_PA_S2_M2 = 1.2e5


def _foam(area_m2, stroke_m) -> AbstractPad:
    return FoamPad(area_m2, FOAM_PLATEAU_STRESS_PA, stroke_m)


def _cone(area_m2, stroke_m) -> AbstractPad:
    return BucklingCone(area_m2, CONE_PLATEAU_STRESS_PA, stroke_m)


def _air(area_m2, stroke_m) -> AbstractPad:
    return AirDamper(area_m2, stroke_m, vent_coefficient_Pa_s2_m2=AIR_VENT_COEFFICIENT_PA_S2_M2)


def _beam(area_m2, stroke_m) -> AbstractPad:
    return BucklingBeam(area_m2, BEAM_PLATEAU_STRESS_PA, stroke_m)


def _liquid(area_m2, stroke_m) -> AbstractPad:
    del area_m2  # the damper's force is set by its orifice schedule, not a liner area
    return FluidDamper.constant_force(HYBRID_III_HEAD_MASS_KG, stroke_m)


PAD_BUILDERS: dict[str, Callable[..., AbstractPad]] = {
    "foam": _foam,
    "cone": _cone,
    "air": _air,
    "beam": _beam,
    "liquid": _liquid,
}
"""Helmet name -> ``builder(area_m2, stroke_m)`` for one pad; order as in the paper."""
if tuple(PAD_BUILDERS) != HELMETS:
    raise ImportError(f"PAD_BUILDERS {tuple(PAD_BUILDERS)} and constants.HELMETS {HELMETS} must name the same helmets")
CONVENTIONAL_HELMETS = ("foam", "cone", "air", "beam")

HELMET_MASS_KG = {"foam": 2.052, "cone": 1.728, "air": 1.889, "beam": 2.134, "liquid": 2.014}
"""Helmet masses (paper); reported only, the planar model has no shell mass."""


def single_pad(name: str, area_m2, stroke_m) -> AbstractPad:
    """One pad of helmet ``name`` with this loaded area [m^2] and stroke [m]."""
    require_choice("helmet", name, HELMETS)
    return PAD_BUILDERS[name](area_m2, stroke_m)


def helmet_pads(name: str, matrix: TestMatrix) -> AbstractPad:
    """Pads of helmet ``name`` (foam, cone, air, beam, liquid), one per test: every array
    leaf leads with n_tests; test i's pad has that location's stroke."""
    require_choice("helmet", name, HELMETS)
    areas = jnp.full(matrix.num_tests, matrix.engaged_area_m2)
    return jax.vmap(PAD_BUILDERS[name])(areas, matrix.max_stroke_m)


def helmet_choice_pads(names: tuple[str, ...], choice, matrix: TestMatrix) -> PadChoice:
    """The pads of helmet ``names[choice]`` as :func:`helmet_pads` builds them, in a
    :class:`~helmetopt.models.pads.PadChoice` of every helmet in ``names``: ``choice``
    (an integer array) picks the helmet, so one compiled program scores them all."""
    options = tuple(helmet_pads(name, matrix) for name in names)
    return PadChoice(options, jnp.full(matrix.num_tests, choice, dtype=int))


def fitted_helmet_choice_pads(
    names: tuple[str, ...], technology: str, values: Mapping, matrix: TestMatrix
) -> PadChoice:
    """:func:`helmet_choice_pads` of ``names`` choosing ``technology``, whose option holds
    the fitted pads (:func:`fitted_helmet_pads`) in place of the calibrated ones: the same
    PyTree structure, shapes and dtypes as the built-in choice, so a program compiled for
    the built-in helmets scores any fit of their technologies without a compile."""
    require_choice("helmet", technology, CONVENTIONAL_HELMETS)
    k = names.index(technology)
    return eqx.tree_at(
        lambda choice: choice.options[k],
        helmet_choice_pads(names, k, matrix),
        fitted_helmet_pads(technology, values, matrix),
    )


def fitted_helmet_pads(technology: str, values: Mapping, matrix: TestMatrix) -> AbstractPad:
    """Pads of a fitted pad law over ``matrix``, one per test: helmet ``technology``'s pad
    over the matrix's engaged area at each test's stroke, with the fitted ``values``
    (parameter name -> value, as ``helmetopt fit-pad`` writes them) in place of the
    calibrated ones; the fitted stresses and stroke fractions carry over, the area and
    the stroke are the matrix's."""
    require_choice("helmet", technology, CONVENTIONAL_HELMETS)
    areas = jnp.full(matrix.num_tests, matrix.engaged_area_m2)
    return jax.vmap(lambda a, d: replace_parameters(PAD_BUILDERS[technology](a, d), values))(areas, matrix.max_stroke_m)
