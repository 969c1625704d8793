"""Building 3-D impacts: the NFL tests, and the planar model's reduction (docs/model.md section 16).

Values and provenance: ``helmetopt/data/nfl_impactor3d.toml`` (bodies, liner, strike
geometry), ``helmetopt/data/nfl_test_matrix.toml`` (speeds, strokes, eccentricities,
facemask shares, the ram and the shell and facemask laws) and
``helmetopt/data/hybrid3_neck.toml`` (the neck).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..constants import AP_SKULL_MASS_KG, BRAIN_MASS_KG, HYBRID_III_HEAD_MASS_KG, LR_SKULL_MASS_KG
from ..data_files import read_toml
from ..models.head import THIM
from ..models.liner import LinerElements, ellipsoid_points
from ..models.neck import NeckBendingLaw
from ..models.neck3d import OccipitalJoint
from ..models.pads.base import AbstractPad
from ..models.pads.fluid import FluidDamper
from ..models.rigid_body import RigidBody, quaternion_from_matrix
from .helmets import HELMET_MASS_KG, helmet_pads
from .impactor3d import ImpactGeometry, Impactor3D
from .matrix import TestMatrix

DATA_FILE = "nfl_impactor3d.toml"
ON_THE_RAIL = {"carriage_free_translation": np.array([1.0, 0.0, 0.0]), "carriage_free_rotation": 0.0}
"""The table's rail: the carriage slides along the impact line (world x) and does not turn."""


def load_impactor3d_data(path=None) -> dict:
    """The 3-D impactor's data tables (default: the built-in file)."""
    return read_toml(path, DATA_FILE, "3-D impactor file", "omit it to use the built-in one")


def mount_orientation(direction: np.ndarray) -> Float[Array, " 4"]:
    """The head's orientation on the rig (head axes to world) that sends the ram's
    travel ``direction`` (head axes) to world x, keeping the head's up axis as near
    world up as that allows (ASSUMED: no roll about the impact line)."""
    return mount_orientations(np.asarray(direction, dtype=float)[None])[0]


def mount_orientations(directions: np.ndarray) -> Float[Array, "n 4"]:
    """:func:`mount_orientation` of each row of ``directions`` (n x 3, head axes)."""
    d = np.asarray(directions, dtype=float)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    up = np.array([0.0, 0.0, 1.0]) - d[:, 2:] * d
    # a vertical impact: keep the head's x in the plane
    vertical = np.linalg.norm(up, axis=-1, keepdims=True) < 1e-9
    up = np.where(vertical, np.array([1.0, 0.0, 0.0]) - d[:, :1] * d, up)
    up = up / np.linalg.norm(up, axis=-1, keepdims=True)
    side = np.cross(up, d)
    return _quaternions_from_matrices(jnp.asarray(np.stack([d, side, up], axis=1)))


_quaternions_from_matrices = jax.jit(jax.vmap(quaternion_from_matrix))
"""One compiled program per batch size: op by op, the vmapped Shepperd method compiles
some twenty-five small programs for each new batch size (every chunk of a sweep's draw)."""


def strike_point(
    direction: np.ndarray, line_point_m: np.ndarray, semi_axes_m: np.ndarray, centre_m: np.ndarray
) -> np.ndarray:
    """Where the line through ``line_point_m`` along ``direction`` (head axes) enters the
    ellipsoid (semi-axes, centre [m] from the head CG): the struck point [m]."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    p = np.asarray(line_point_m, float) - np.asarray(centre_m, float)
    a = np.asarray(semi_axes_m, float)
    qa, qb, qc = np.sum((d / a) ** 2), 2 * np.sum(d * p / a**2), np.sum((p / a) ** 2) - 1.0
    disc = qb * qb - 4 * qa * qc
    if disc <= 0:
        raise ValueError(f"impact line {line_point_m} along {direction} misses the shell")
    return np.asarray(centre_m, float) + p + d * (-qb - np.sqrt(disc)) / (2 * qa)


def ram_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Ram travel in head axes: azimuth as the planar table (0 strikes the front moving
    rearward, 90 the left side), elevation the travel's angle above the head's
    horizontal plane (> 0: upwards)."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([-np.cos(a) * np.cos(e), -np.sin(a) * np.cos(e), np.sin(e)])


def _law(table) -> NeckBendingLaw:
    return NeckBendingLaw(**{key: float(value) for key, value in table.items()})


def occipital_joint(matrix: TestMatrix, data: dict) -> OccipitalJoint:
    neck = data["neck"]
    return OccipitalJoint(
        matrix.head_neck, _law(neck["torsion"]), neck["axial_stiffness_N_m"], neck["axial_damping_N_s_m"]
    )


def head_inertia(data: dict) -> np.ndarray:
    return np.asarray(data["head"]["inertia_kg_m2"], dtype=float)


def skull_mass_kg(direction: np.ndarray) -> np.ndarray:
    """THIM's skull mass [kg] for a ram travel ``direction`` (head axes; rows): the
    A-P and L-R masses mixed by the travel's lateral share in the horizontal plane."""
    d = np.asarray(direction, dtype=float)
    lateral = d[..., 1] ** 2 / np.maximum(1e-12, 1.0 - d[..., 2] ** 2)
    return np.asarray((1.0 - lateral) * AP_SKULL_MASS_KG + lateral * LR_SKULL_MASS_KG)


def _thim(direction: np.ndarray) -> THIM:
    return THIM(float(skull_mass_kg(direction)), BRAIN_MASS_KG)


def planar_reduction(matrix: TestMatrix, index: int, pad: AbstractPad, data: dict | None = None) -> Impactor3D:
    """The 3-D model set up as the planar model of test ``index`` (a location in the
    mid-sagittal plane): the planar struck-shell mass as the shell body, its CG, the
    ram contact and one liner element (``pad``, no shear) on the impact line, the OC
    ``L`` straight below the CG, the head's pitch inertia the planar one. What remains
    different is the physics the planar model leaves out: large rotations and the
    motion out of the line (second order here)."""
    data = load_impactor3d_data() if data is None else data
    azimuth = float(np.degrees(matrix.impact_azimuth_rad[index]))
    direction = ram_direction(azimuth, 0.0)
    if abs(direction[1]) > 1e-9:
        raise ValueError("the planar reduction needs an impact in the mid-sagittal plane")
    e = float(matrix.eccentricity_m[index])
    hn = matrix.head_neck
    inertia = head_inertia(data).copy()
    inertia[1, 1] = float(hn.head_inertia_kg_m2)
    # Shell CG, struck point and liner element at the impact line's foot below the CG,
    # where the planar model's lever e is exact at every angle to first order.
    point = np.array([0.0, 0.0, -e])
    element = point
    liner = LinerElements(
        head_points_m=element[None, :],
        normals=-direction[None, :],
        pads=jax.tree.map(lambda leaf: jnp.asarray(leaf)[None] if eqx.is_array(leaf) else leaf, pad),
        shear_stiffness_N_m=0.0,
        shear_damping_N_s_m=0.0,
    )
    return Impactor3D(
        ram_mass_kg=matrix.rig.ram_mass_kg,
        head=_thim(direction),
        head_inertia_kg_m2=inertia,
        oc_point_m=np.array([0.0, 0.0, -float(hn.oc_below_cg_m)]),
        neck=occipital_joint(matrix, data),
        shell=RigidBody(matrix.rig.shell_mass_kg, np.eye(3) * 1e-3),
        shell_cg_m=point,
        liner=liner,
        carriage=RigidBody(matrix.rig.carriage_mass_kg, np.eye(3)),
        ram_cap=matrix.shell,
        facemask=matrix.facemask,
        facemask_fraction=matrix.facemask_fraction[index],
        geometry=ImpactGeometry(direction, point, 0.1, mount_orientation(direction)),
        **ON_THE_RAIL,
    )


def liner_layout(data: dict) -> tuple[np.ndarray, np.ndarray]:
    """Element points [m] from the head CG and outward normals (head axes) on the head
    ellipsoid, from the data file's (azimuth, elevation) list."""
    liner = data["liner"]
    angles = np.radians(np.asarray(liner["element_azimuth_elevation_deg"], dtype=float))
    az, el = angles[:, 0], angles[:, 1]
    rays = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    points, normals = ellipsoid_points(
        jnp.asarray(data["head"]["surface_semi_axes_m"], dtype=float),
        jnp.asarray(data["head"]["surface_centre_m"], dtype=float),
        jnp.asarray(rays),
    )
    return np.asarray(points), np.asarray(normals)


def location_directions(matrix: TestMatrix, data: dict) -> np.ndarray:
    """Ram travel per location (head axes), from the planar azimuth and the 3-D
    table's elevation."""
    rows = {row["name"]: row for row in data["location"]}
    azimuths = np.degrees(np.asarray(matrix.impact_azimuth_rad))
    per_location = {}
    for i, name in enumerate(matrix.location_names):
        first = int(np.flatnonzero(np.asarray(matrix.location_index) == i)[0])
        per_location[name] = ram_direction(azimuths[first], float(rows[name]["elevation_deg"]))
    return np.stack([per_location[name] for name in matrix.location_names])


def nearest_location(matrix: TestMatrix, data: dict) -> np.ndarray:
    """Per element, the shell location struck nearest to it (whose ram travel points
    most nearly into the element, the helmet taken as symmetric about its mid-sagittal
    plane, so right-side elements take their mirror's location): the region an element
    belongs to. The liner lies under the shell, so only shell locations (R, C, D, F)
    have regions; facemask strikes reach it through the shell."""
    _, normals = liner_layout(data)
    mirrored = normals * np.array([1.0, 0.0, 1.0]) + np.abs(normals) * np.array([0.0, 1.0, 0.0])
    alignment = mirrored @ (-location_directions(matrix, data)).T
    shell = np.asarray([region == "shell" for region in matrix.location_regions])
    return np.argmax(np.where(shell, alignment, -np.inf), axis=1)


def element_share(matrix: TestMatrix, data: dict) -> float:
    """``A_e / A_engaged``: an element's share of the planar model's engaged liner."""
    return float(data["liner"]["element_area_m2"]) / float(matrix.engaged_area_m2)


def liner_pads_from_tests(pads: AbstractPad, matrix: TestMatrix, data: dict) -> AbstractPad:
    """Per-test pads (leading axis n_tests: :func:`~helmetopt.scenarios.helmets.helmet_pads`'s
    or a design file's dampers) onto the liner's elements: each element takes the pad
    of its region's location (:func:`nearest_location`, that location's first test) as
    its share ``A_e / A_engaged`` of the planar engaged liner, a fluid damper by its
    hydraulic constant (same orifice schedule and stroke), any other pad by its area.
    A per-location design thus carries over to the elements of its region, and the
    elements under one strike together make the planar model's pad."""
    return pads_on_elements(pads, *element_rows(matrix, data))


def element_rows(matrix: TestMatrix, data: dict) -> tuple[np.ndarray, float]:
    """The host half of :func:`liner_pads_from_tests`: per element, the test (row of the
    per-test pads) whose pad it takes, and its share ``A_e / A_engaged``."""
    first = first_tests(matrix)
    if np.any(first < 0):
        missing = [name for name, row in zip(matrix.location_names, first) if row < 0]
        raise ValueError(f"per-test pads need a test at every location; none at {', '.join(missing)}")
    return first[nearest_location(matrix, data)], element_share(matrix, data)


def first_tests(matrix: TestMatrix) -> np.ndarray:
    """Each location's first test in ``matrix`` (-1 where it has none: random impacts)."""
    index = np.asarray(matrix.location_index)
    return np.asarray(
        [int(np.argmax(index == i)) if np.any(index == i) else -1 for i in range(len(matrix.location_names))]
    )


def pads_on_elements(pads: AbstractPad, rows, share) -> AbstractPad:
    """The traced half of :func:`liner_pads_from_tests`: per-test ``pads`` (they may be
    traced) taken at ``rows`` and scaled by ``share`` (:func:`element_rows`)."""
    elements = jax.tree.map(lambda leaf: leaf[jnp.asarray(rows)] if eqx.is_array(leaf) else leaf, pads)
    if isinstance(elements, FluidDamper):
        return eqx.tree_at(
            lambda p: p.hydraulic_constant_N_s2_m2, elements, elements.hydraulic_constant_N_s2_m2 * share
        )
    return eqx.tree_at(lambda p: p.area_m2, elements, elements.area_m2 * share)


def element_pads(helmet: str, matrix: TestMatrix, data: dict) -> AbstractPad:
    """The liner's normal laws for ``helmet``: its per-test pads
    (:func:`~helmetopt.scenarios.helmets.helmet_pads`) by :func:`liner_pads_from_tests`:
    each conventional pad over the element's area at its region's stroke, and for the
    liquid helmet the paper's constant-force damper at a share of the hydraulic
    constant, i.e. designed for the head mass times ``A_e / A_engaged``."""
    return liner_pads_from_tests(helmet_pads(helmet, matrix), matrix, data)


def shell_body(helmet: str, data: dict) -> tuple[RigidBody, np.ndarray]:
    """The helmet as a rigid body (mass from the paper's table) and its CG [m] from the
    head CG (head axes)."""
    shell = data["shell"]
    head_mass = HYBRID_III_HEAD_MASS_KG
    mass = HELMET_MASS_KG[helmet]
    # Funk et al. 2018: the helmeted head's CG lies this far from the bare head's, so
    # the helmet's own CG lies (M + m) / m times as far.
    cg = np.asarray(shell["helmeted_cg_shift_m"], dtype=float) * (head_mass + mass) / mass
    about_head_cg = float(shell["inertia_ratio_minus_one"]) * head_inertia(data)
    inertia = about_head_cg - mass * (np.dot(cg, cg) * np.eye(3) - np.outer(cg, cg))
    return RigidBody(mass, inertia), cg


def impactor3d_for_test(
    matrix: TestMatrix,
    index: int,
    helmet: str,
    data: dict | None = None,
    liner_pads: AbstractPad | None = None,
    layout: TestMatrix | None = None,
) -> Impactor3D:
    """Test ``index`` (location-major, as the planar matrix) with ``helmet``'s shell and
    liner; ``liner_pads`` (one per element, :func:`liner_pads_from_tests`) replaces the
    liner's normal laws (a design file's dampers). ``layout``: the matrix whose tests give
    each location's ram direction (default ``matrix``; random impacts over a matrix's
    locations, which may miss some, take that matrix)."""
    data = load_impactor3d_data() if data is None else data
    location = int(matrix.location_index[index])
    direction = location_directions(matrix if layout is None else layout, data)[location]
    row = {r["name"]: r for r in data["location"]}[matrix.location_names[location]]
    outer = np.asarray(data["head"]["surface_semi_axes_m"], float) + float(data["shell"]["liner_and_shell_m"])
    offset = float(matrix.eccentricity_m[index]) * np.asarray(row["offset_direction"], float)
    point = strike_point(direction, offset, outer, np.asarray(data["head"]["surface_centre_m"], float))
    if liner_pads is None and layout is not None:  # the helmet's liner, its regions' pads from the layout's tests
        liner_pads = element_pads(helmet, layout, data)
    return impactor3d_for_strike(matrix, helmet, direction, point, matrix.facemask_fraction[index], data, liner_pads)


def impactor3d_for_strike(
    matrix: TestMatrix,
    helmet: str,
    direction: np.ndarray,
    point_m: np.ndarray,
    facemask_fraction,
    data: dict | None = None,
    liner_pads: AbstractPad | None = None,
) -> Impactor3D:
    """A strike of the ram travelling along ``direction`` (head axes) onto the shell's
    outer surface at ``point_m`` [m] from the head CG, ``facemask_fraction`` of its
    footprint on the mask, with ``helmet``'s shell and liner (``liner_pads`` as in
    :func:`impactor3d_for_test`); the rig (ram, carriage, neck, laws) is ``matrix``'s."""
    data = load_impactor3d_data() if data is None else data
    points, normals = liner_layout(data)
    shell, cg = shell_body(helmet, data)
    hn = matrix.head_neck
    liner = data["liner"]
    return Impactor3D(
        ram_mass_kg=matrix.rig.ram_mass_kg,
        head=_thim(direction),
        head_inertia_kg_m2=head_inertia(data),
        oc_point_m=np.array([-float(hn.oc_behind_cg_m), 0.0, -float(hn.oc_below_cg_m)]),
        neck=occipital_joint(matrix, data),
        shell=shell,
        shell_cg_m=cg,
        liner=LinerElements(
            points,
            normals,
            element_pads(helmet, matrix, data) if liner_pads is None else liner_pads,
            liner["shear_stiffness_N_m"],
            liner["shear_damping_N_s_m"],
        ),
        carriage=RigidBody(matrix.rig.carriage_mass_kg, np.asarray(data["carriage"]["inertia_kg_m2"], float)),
        ram_cap=matrix.shell,
        facemask=matrix.facemask,
        facemask_fraction=facemask_fraction,
        geometry=ImpactGeometry(
            direction, point_m, float(data["shell"]["contact_radius_m"]), mount_orientation(direction)
        ),
        **ON_THE_RAIL,
    )


def impactors3d_for_matrix(
    matrix: TestMatrix,
    helmet: str,
    pads: AbstractPad | None = None,
    data: dict | None = None,
    layout: TestMatrix | None = None,
) -> Impactor3D:
    """Every test of ``matrix`` as one batched :class:`Impactor3D` (array leaves lead
    with the test), with ``helmet``'s shell and, with ``pads`` (per test, as the planar
    matrix takes them: :func:`~helmetopt.scenarios.helmets.helmet_pads` or a design
    file's dampers), those pads on the liner (:func:`liner_pads_from_tests`; default
    ``helmet``'s; without ``pads``, ``layout`` gives the locations' ram directions, as in
    :func:`impactor3d_for_test`). The geometry is NumPy: build outside a trace (``pads``
    may be traced)."""
    data = load_impactor3d_data() if data is None else data
    elements = None if pads is None else liner_pads_from_tests(pads, matrix, data)
    layout = matrix if layout is None else layout
    models = [impactor3d_for_test(matrix, i, helmet, data, elements, layout) for i in range(matrix.num_tests)]
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *models)
