"""A helmet liner of fluid dampers at positions on the head: the design that every impact
of the 3-D model loads (docs/model.md section 16.9).

A :class:`LinerDesign` is the helmet, not one test's damper: ``n`` dampers, each at a
head-fixed point with its axis (the outward surface normal), each belonging to one of
``R`` regions; a region ties the dampers that share one orifice schedule, hydraulic
constant and stroke. Its trainable parameters are those of a
:class:`~helmetopt.optimize.parameters.DamperDesign` whose locations are the regions
(one stroke per region, ``region_index = 0 .. R-1``), so the optimiser's
parameterisation, bounds and trainable groups apply to it unchanged; the geometry and
the damper-to-region map are fixed. :meth:`LinerDesign.elements` builds the 3-D
model's :class:`~helmetopt.models.liner.LinerElements` from it.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .._validate import InputError, Numbers
from ..models.liner import LinerElements
from ..models.pads.fluid import FluidDamper
from .parameters import DamperDesign


class LinerDesign(eqx.Module):
    """``n`` fluid dampers on the head in ``R`` regions.

    ``regions``: a :class:`DamperDesign` with one location per region (its
    ``max_stroke_m()`` [R] are the regions' strokes [m], its ``region_index`` is
    ``0 .. R-1``); ``damper_region`` [n]: each damper's region; ``positions_m`` [n, 3]:
    each damper's head point [m] from the head CG in head axes (SAE J211: x forward, y
    left, z up); ``axes`` [n, 3]: its unit outward axis, the direction it strokes in.
    """

    regions: DamperDesign
    damper_region: Int[Array, " n"]
    positions_m: Float[Array, "n 3"]
    axes: Float[Array, "n 3"]

    def __check_init__(self):
        n = self.damper_region.shape[0]
        if self.positions_m.shape != (n, 3) or self.axes.shape != (n, 3):
            raise InputError(
                f"a liner of {n} dampers needs positions_m and axes of shape [{n}, 3], got "
                f"{list(self.positions_m.shape)} and {list(self.axes.shape)}"
            )
        if self.regions.num_locations != self.regions.num_regions:
            raise InputError(
                f"a liner's region design needs one stroke per region: {self.regions.num_regions} regions, "
                f"{self.regions.num_locations} strokes"
            )

    @classmethod
    def from_regions(
        cls,
        knot_fractions: Numbers,
        knot_areas_m2: Numbers,
        hydraulic_constant_N_s2_m2: Numbers,
        stroke_m: Numbers,
        stroke_bounds_m: tuple[float, float],
        damper_region: Numbers,
        positions_m: Numbers,
        axes: Numbers,
    ) -> "LinerDesign":
        """A liner through given region knot areas [m^2] ([R, N], strictly decreasing),
        k_h ``[R]`` [N s^2 m^2] and strokes ``[R]`` [m] (strictly inside ``stroke_bounds_m``, or
        equal to both), and the dampers' regions, positions [m] and unit axes."""
        strokes = np.atleast_1d(np.asarray(stroke_m, dtype=float))
        regions = DamperDesign.from_knot_areas(
            knot_fractions,
            knot_areas_m2,
            hydraulic_constant_N_s2_m2,
            strokes,
            stroke_bounds_m,
            np.arange(strokes.shape[0]),
        )
        return cls(
            regions,
            jnp.asarray(np.asarray(damper_region, dtype=int)),
            jnp.asarray(positions_m, dtype=float),
            jnp.asarray(axes, dtype=float),
        )

    @property
    def num_dampers(self) -> int:
        return self.damper_region.shape[0]

    @property
    def num_regions(self) -> int:
        return self.regions.num_regions

    def region_stroke_m(self) -> Float[Array, " r"]:
        """Stroke D [m] of each region."""
        return self.regions.max_stroke_m()

    def pads(self) -> FluidDamper:
        """Each damper's fluid damper (its region's schedule, k_h and stroke), stacked
        along a leading damper axis [n]."""
        return self.regions.pads(self.damper_region)

    def elements(self, shear_stiffness_N_m: ArrayLike, shear_damping_N_s_m: ArrayLike) -> LinerElements:
        """The 3-D model's liner: one element per damper at its position and axis, its
        normal law the damper (:meth:`pads`), its shear law ``k_t``, ``c_t`` [N/m,
        N s/m] (one value, or one per damper)."""
        return LinerElements(self.positions_m, self.axes, self.pads(), shear_stiffness_N_m, shear_damping_N_s_m)

    def whole_head_regions(self, share: float) -> DamperDesign:
        """Each region's damper scaled to the whole head: its schedule and stroke, its k_h
        over ``share`` (the share ``A_e / A_engaged`` of the head one damper carries). A
        drop of a head on it is the drop of that share of the head on the region's damper
        with every mass and force scaled by ``share`` (the same accelerations; the end stop
        is the drop's own), so a liner's certification drops are those of this design
        (``evaluate --design LINER.json``), and a liner mapped from a per-location design
        certifies as that design's damper at each region's location."""
        return eqx.tree_at(
            lambda d: d.log_hydraulic_constant, self.regions, self.regions.log_hydraulic_constant - jnp.log(share)
        )
