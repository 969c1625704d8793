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
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .._schema import MAX_NAME
from .._validate import InputError, Numbers
from ..constants import HYBRID_III_HEAD_MASS_KG
from ..models.liner import LinerElements
from ..models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2, FluidDamper
from ..models.pads.orifice import ConstantForceOrifice, default_knot_fractions, sampled_area_m2
from ..scenarios.impactor3d_build import element_share, liner_layout, load_impactor3d_data, nearest_location
from ..scenarios.matrix import TestMatrix, load_test_matrix
from .parameters import DamperDesign, trainable_filter

DEFAULT_STROKE_BOUNDS_M = (0.030, 0.045)
"""Stroke bounds [m] of the default liner: ASSUMED, the published 35-40 mm widened by
5 mm on each side so that its strokes (35-40 mm) lie strictly inside; a run's
``[design]`` bounds replace them where it sets them."""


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

    # The design protocol the optimiser's generic code reads (objective, constraints,
    # checkpoints, reports): a liner's "locations" are its regions, each with one stroke.

    @property
    def num_locations(self) -> int:
        """The regions, each with its own stroke (as a per-location design's locations)."""
        return self.regions.num_locations

    @property
    def knot_fractions(self) -> Float[Array, " k"]:
        return self.regions.knot_fractions

    @property
    def min_stroke_m(self) -> Float[Array, ""]:
        return self.regions.min_stroke_m

    @property
    def max_stroke_bound_m(self) -> Float[Array, ""]:
        return self.regions.max_stroke_bound_m

    def max_stroke_m(self) -> Float[Array, " r"]:
        """Stroke D [m] of each region (:meth:`region_stroke_m`)."""
        return self.regions.max_stroke_m()

    def knot_areas_m2(self) -> Float[Array, "r k"]:
        """Orifice area [m^2] at each knot of each region's schedule."""
        return self.regions.knot_areas_m2()

    def hydraulic_constant_N_s2_m2(self) -> Float[Array, " r"]:
        """k_h [N s^2 m^2] of each region's dampers."""
        return self.regions.hydraulic_constant_N_s2_m2()

    def location_area_m2(self, region: int, stroke_m: Float[ArrayLike, " s"]) -> Float[Array, " s"]:
        """Orifice area [m^2] of region ``region``'s dampers at each stroke [m]."""
        return self.regions.location_area_m2(region, stroke_m)

    def damper_stroke_m(self) -> Float[Array, " n"]:
        """Stroke D [m] of each damper (its region's)."""
        return self.region_stroke_m()[self.damper_region]

    def drop_dampers(self, share: ArrayLike) -> DamperDesign:
        """The regions as a drop certification loads them (docs/model.md section 16.9):
        each region's damper carrying its ``share`` (``A_e / A_engaged``) of the head, i.e.
        the whole head on the region's schedule and stroke at ``k_h / share`` (1/share
        such dampers in parallel). A rigid mass ``share M`` on one damper decelerates
        alike (``helmetopt drop --damper``'s default mass): force over mass is unchanged."""
        return eqx.tree_at(
            lambda d: d.log_hydraulic_constant,
            self.regions,
            self.regions.log_hydraulic_constant - jnp.log(jnp.asarray(share, dtype=float)),
        )

    def elements(self, shear_stiffness_N_m: ArrayLike, shear_damping_N_s_m: ArrayLike) -> LinerElements:
        """The 3-D model's liner: one element per damper at its position and axis, its
        normal law the damper (:meth:`pads`), its shear law ``k_t``, ``c_t`` [N/m,
        N s/m] (one value, or one per damper)."""
        return LinerElements(self.positions_m, self.axes, self.pads(), shear_stiffness_N_m, shear_damping_N_s_m)


Design = DamperDesign | LinerDesign
"""A design the optimiser trains: one damper per location, or a liner."""


def liner_trainable_filter(liner: LinerDesign, groups: tuple[str, ...]) -> LinerDesign:
    """Boolean pytree for :func:`equinox.partition` of a liner: its regions' ``groups``
    (:func:`~helmetopt.optimize.parameters.trainable_filter`) True; the geometry
    (positions, axes) and the damper-to-region map always False."""
    spec = jax.tree.map(lambda _: False, liner)
    return eqx.tree_at(lambda d: d.regions, spec, trainable_filter(liner.regions, groups))


def drop_design(design, share: ArrayLike | None) -> DamperDesign:
    """The dampers a drop certification drops onto: a per-location design's own, a
    liner's regions by :meth:`LinerDesign.drop_dampers` (``share`` required)."""
    if isinstance(design, LinerDesign):
        if share is None:
            raise InputError("a liner's drop certification needs the share A_e / A_engaged each damper carries")
        return design.drop_dampers(share)
    return design


def closed_form_knot_areas(head_mass_kg: float, k_h: float, stroke_m: float, fractions) -> np.ndarray:
    """Paper eq. 7 (constant force on a rigid head of this mass [kg], k_h [N s^2 m^2],
    stroke [m]) sampled at the knot ``fractions`` of the stroke: areas [m^2]."""
    orifice = ConstantForceOrifice.for_head(head_mass_kg, k_h, stroke_m)
    return np.asarray(sampled_area_m2(orifice, np.asarray(fractions) * stroke_m, stroke_m))


def closed_form_regions(liner: LinerDesign, share: float, num_knots: int) -> LinerDesign:
    """``liner`` (its geometry, regions, strokes, k_h and stroke bounds) with every
    region's schedule the closed form of paper eq. 7 for its stroke on ``num_knots``
    knots: a constant force on a rigid head of ``share`` (``A_e / A_engaged``) of the
    Hybrid III head's mass at the region's k_h. A liner study's closed-form reference
    (for the default liner, the default liner itself)."""
    fractions = default_knot_fractions(num_knots)
    strokes = np.asarray(liner.region_stroke_m())
    k_h = np.asarray(liner.hydraulic_constant_N_s2_m2())
    mass = HYBRID_III_HEAD_MASS_KG * float(share)
    areas = np.asarray([closed_form_knot_areas(mass, k, d, fractions) for k, d in zip(k_h, strokes)])
    bounds = (float(liner.min_stroke_m), float(liner.max_stroke_bound_m))
    regions = DamperDesign.from_knot_areas(fractions, areas, k_h, strokes, bounds, np.arange(liner.num_regions))
    return eqx.tree_at(lambda d: d.regions, liner, regions)


def layout_groups(matrix: TestMatrix, data: dict, stroke_m: np.ndarray, region_index: np.ndarray):
    """The regions of a liner on the data file's layout from per-location strokes and
    schedules: each element joins the location :func:`nearest_location` gives it;
    elements whose locations share a schedule (``region_index``) and a stroke form one
    region, named after its locations (``C-D``). Returns the regions' (name, first
    location) and each element's region."""
    nearest = nearest_location(matrix, data)
    keys, names, firsts, element_region = [], [], [], []
    for location in nearest:
        key = (int(region_index[location]), float(stroke_m[location]))
        if key not in keys:
            keys.append(key)
            names.append([])
            firsts.append(int(location))
        group = keys.index(key)
        if matrix.location_names[location] not in names[group]:
            names[group].append(matrix.location_names[location])
        element_region.append(group)
    order = np.argsort(firsts, kind="stable")  # regions in the matrix's location order
    rank = np.argsort(order)
    joined = ["-".join(sorted(names[g], key=matrix.location_names.index)) for g in order]
    # A name too long for an identifier (a matrix of many shell locations) is numbered.
    named = [
        (name if len(name) <= MAX_NAME else f"region{r + 1}", firsts[g])
        for r, (name, g) in enumerate(zip(joined, order))
    ]
    return named, rank[np.asarray(element_region)]


def closed_form_liner(
    matrix: TestMatrix | None = None,
    data: dict | None = None,
    stroke_bounds_m: tuple[float, float] = DEFAULT_STROKE_BOUNDS_M,
    num_knots: int = 8,
) -> tuple[LinerDesign, tuple[str, ...]]:
    """The default helmet and its region names: a damper at each element of the data
    file's layout (ASSUMED), in the region of the shell location struck nearest it,
    with that location's stroke (``nfl_test_matrix.toml``) and the closed-form schedule
    of paper eq. 7 for it at the default knots: a constant force on a rigid head of the
    element's share ``A_e / A_engaged`` of the Hybrid III head's mass, at that share of
    the default hydraulic constant, on ``num_knots`` knots (``[design] num_knots``, whose
    default is 8). ``stroke_bounds_m`` [m] must hold the strokes strictly inside (or
    equal them all)."""
    matrix = load_test_matrix() if matrix is None else matrix
    data = load_impactor3d_data() if data is None else data
    index = np.asarray(matrix.location_index)
    first_test = [int(np.flatnonzero(index == i)[0]) for i in range(len(matrix.location_names))]
    strokes = np.asarray(matrix.max_stroke_m)[first_test]
    named, element_region = layout_groups(matrix, data, strokes, np.arange(len(strokes)))
    share = element_share(matrix, data)
    k_h = DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2 * share
    fractions = default_knot_fractions(num_knots)
    region_strokes = strokes[[first for _, first in named]]
    areas = np.asarray(
        [closed_form_knot_areas(HYBRID_III_HEAD_MASS_KG * share, k_h, d, fractions) for d in region_strokes]
    )
    points, normals = liner_layout(data)
    try:
        liner = LinerDesign.from_regions(
            fractions, areas, k_h, region_strokes, stroke_bounds_m, element_region, points, normals
        )
    except InputError as error:
        low, high = (1e3 * b for b in stroke_bounds_m)
        raise InputError(
            f"the default liner's strokes ({', '.join(f'{1e3 * d:g}' for d in region_strokes)} mm) must lie strictly "
            f"inside the stroke bounds [{low:g}, {high:g}] mm ({error}); widen [design] min_stroke_m/max_stroke_m"
        ) from None
    return liner, tuple(name for name, _ in named)
