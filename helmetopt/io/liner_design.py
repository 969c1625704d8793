"""The liner design file (format ``helmetopt-design/2``): the helmet as a set of fluid
dampers at positions on the head, each in a region that sets its schedule and stroke
(docs/model.md section 16.9; docs/liner.md walks through one).

Keys (JSON; SI units, head axes of SAE J211 from the head CG: x forward, y left, z up):

- ``format``: ``"helmetopt-design/2"`` (required);
- ``regions``: a list of tables, each ``name`` (an identifier), ``max_stroke_m`` (the
  stroke D [m] of its dampers), ``knot_stroke_m`` (knot strokes [m], from 0 increasing
  to at most D; every region's knots at the same fractions of its stroke), ``area_m2``
  (orifice area [m^2] at each knot, strictly decreasing), ``k_h`` (each damper's
  hydraulic constant [N s^2 m^2]) and optionally ``piston_area_m2`` (each damper's
  piston [m^2], for the LS-DYNA export; default the piston whose
  ``rho A_p^3 / (2 C_d^2)`` is ``k_h``);
- ``dampers``: a list of tables, each ``id`` (an identifier), ``region`` (a region's
  name), ``position_m`` (its head point [m]) and ``axis`` (its unit outward axis, the
  direction it strokes in; ``position_m . axis > 0``);
- optional: ``layout`` (where the positions come from: a source, or ASSUMED and why),
  ``mapped_from`` (the per-location design it was mapped from), ``stroke_bounds_m``
  (``[D_min, D_max]`` [m] an optimisation keeps the strokes in). Every other key is
  kept as :attr:`LinerDesignFile.metadata`; a near-miss of a key, and any unknown key
  of a region or a damper, is refused with the nearest name.

:func:`read_liner_design` also reads a per-location design (``helmetopt-design/1``,
:mod:`helmetopt.io.design`) by :func:`liner_from_design_file`: it maps the design onto
the default layout's dampers by the rule the 3-D model has applied to such files since
it exists (:func:`~helmetopt.scenarios.impactor3d_build.liner_pads_from_tests`), so
that both give each element the same damper. :func:`default_liner_design` is the
default helmet.
"""

import dataclasses
import json
import re
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._schema import Bound, Field, Table, check_table, load_json, near
from .._validate import InputError
from ..constants import HYBRID_III_HEAD_MASS_KG
from ..models.pads.fluid import DISCHARGE_COEFFICIENT, OIL_DENSITY_KG_M3
from ..optimize.liner_design import (
    DEFAULT_STROKE_BOUNDS_M,
    LinerDesign,
    closed_form_liner,
    closed_form_regions,
    layout_groups,
)
from ..optimize.parameters import DamperDesign
from ..optimize.settings import DesignSettings
from ..scenarios.impactor3d_build import element_share, liner_layout, load_impactor3d_data
from ..scenarios.matrix import load_test_matrix, pad_for_test
from .design import (
    _CONFIG_DESIGN,
    _STROKE,
    LINER_FORMAT,
    MAX_DESIGN_BYTES,
    PISTON_AREA,
    DesignFile,
    _require_plausible,
    _stroke_bounds,
    design_from_record,
)

MAX_DAMPERS = 256
"""Most dampers of a liner (numeric: each adds an element to every 3-D test; the
paper's helmet has 25, Cecchi et al. 2023's 21)."""
MAX_REGIONS = 64
"""Most regions of a liner (numeric: each adds a schedule to the optimisation)."""
MAX_KNOTS = 64
"""Most knots of a schedule (numeric: the optimiser's default is 8)."""
AXIS_TOLERANCE = 1e-6
"""How far from 1 an axis's length may be (numeric: six written digits)."""
DEFAULT_LAYOUT = (
    "helmetopt/data/nfl_impactor3d.toml [liner]: 25 elements, ASSUMED (as many as the paper's dampers; their "
    "positions on its helmet are not published); regions: the shell location struck nearest each element"
)
_POSITION = Bound(
    -0.3, 0.3, "m", "physical", "a point of the head's surface lies within 0.15 m of the head CG; twice that"
)
_AXIS = Bound(-1.0, 1.0, "", "numeric", "the components of a unit vector")
LINER_SCHEMA = Table(
    "liner design",
    (
        Field("format", "str", "file format", choices=(LINER_FORMAT,), required=True),
        Field("layout", "str", "where the damper positions come from (a source, or ASSUMED and why)"),
        Field("mapped_from", "str", "the per-location design this liner was mapped from, if any"),
        Field("stroke_bounds_m", "float", "[D_min, D_max] an optimisation keeps the strokes in", _STROKE, many=(2, 2)),
    ),
    (
        Table(
            "regions",
            (
                Field("name", "identifier", "the region's name", required=True),
                Field(
                    "max_stroke_m",
                    "float",
                    "stroke D of the region's dampers",
                    _STROKE,
                    required=True,
                    slips="stroke_m",
                ),
                Field(
                    "knot_stroke_m",
                    "float",
                    "knot strokes, from 0 increasing to at most max_stroke_m",
                    Bound(0.0, _STROKE.high, "m", "physical", "a knot lies on the stroke, at most the largest stroke"),
                    required=True,
                    many=(2, MAX_KNOTS),
                ),
                Field(
                    "area_m2",
                    "float",
                    "orifice area at each knot, strictly decreasing",
                    Bound.plausible("orifice_area_m2"),
                    required=True,
                    many=(2, MAX_KNOTS),
                    slips="orifice_area_m2",
                ),
                Field(
                    "k_h",
                    "float",
                    "each damper's hydraulic constant",
                    Bound.plausible("hydraulic_constant_N_s2_m2"),
                    required=True,
                ),
                Field("piston_area_m2", "float", "each damper's piston area, for the LS-DYNA export", PISTON_AREA),
            ),
            required=True,
            many=(1, MAX_REGIONS),
        ),
        Table(
            "dampers",
            (
                Field("id", "identifier", "the damper's name", required=True),
                Field("region", "identifier", "the name of its region", required=True),
                Field(
                    "position_m",
                    "float",
                    "its head point from the head CG, head axes",
                    _POSITION,
                    required=True,
                    many=(3, 3),
                ),
                Field("axis", "float", "its unit outward axis, head axes", _AXIS, required=True, many=(3, 3)),
            ),
            required=True,
            many=(1, MAX_DAMPERS),
        ),
        Table("config", (), (_CONFIG_DESIGN,), extra=True),
    ),
    extra=True,
    doc="every other key (objective, metrics, software) is kept as metadata",
)
"""The liner design file's keys, types and ranges."""


def piston_area_for(hydraulic_constant_N_s2_m2: float) -> float:
    """The piston area [m^2] whose ``rho A_p^3 / (2 C_d^2)`` is this k_h (the inverse of
    :func:`~helmetopt.models.pads.fluid.hydraulic_constant_from_geometry`)."""
    return float((2.0 * DISCHARGE_COEFFICIENT**2 * hydraulic_constant_N_s2_m2 / OIL_DENSITY_KG_M3) ** (1.0 / 3.0))


@dataclasses.dataclass(frozen=True)
class LinerDesignFile:
    """A liner design read from (or to be written to) a file: the :class:`LinerDesign`,
    its dampers' ids and regions' names (in the order of the design's arrays), each
    region's piston area [m^2], the layout's provenance, the file's other keys, and the
    file it came from (``source``; ``mapped_from``: the per-location design it was mapped
    from, if any). An optimised liner is written as ``dataclasses.replace(file,
    liner=trained)`` through :func:`liner_text`."""

    liner: LinerDesign
    damper_ids: tuple[str, ...]
    region_names: tuple[str, ...]
    piston_area_m2: tuple[float, ...]
    layout: str = ""
    metadata: dict = dataclasses.field(default_factory=dict)
    source: str = ""
    mapped_from: str = ""

    def starting_liner(self, stroke_bounds_m: tuple[float, float]) -> LinerDesign:
        """This liner with the stroke bounds [m] of a new run (its strokes strictly
        inside them, or equal to both): the start of an optimisation of the liner."""
        design = self.liner.regions
        try:
            regions = DamperDesign.from_knot_areas(
                np.asarray(design.knot_fractions),
                np.asarray(design.knot_areas_m2()),
                np.asarray(design.hydraulic_constant_N_s2_m2()),
                np.asarray(design.max_stroke_m()),
                stroke_bounds_m,
                np.arange(design.num_regions),
            )
        except (InputError, ValueError) as error:
            raise InputError(f"starting liner {self.source!r}: {error}") from None
        return dataclasses.replace(self.liner, regions=regions)

    def damper_index(self, damper_id: str) -> int:
        """The position of damper ``damper_id``; a one-line :class:`InputError` naming
        the valid ids if there is none."""
        if damper_id not in self.damper_ids:
            raise InputError(
                f"liner design {self.source!r} has no damper {damper_id!r}{near(damper_id, self.damper_ids)} "
                f"(its dampers: {', '.join(self.damper_ids)})"
            )
        return self.damper_ids.index(damper_id)

    def damper_region(self, damper_id: str) -> str:
        return self.region_names[int(self.liner.damper_region[self.damper_index(damper_id)])]

    def damper_pad(self, damper_id: str):
        """The fluid damper of damper ``damper_id`` (its region's schedule, k_h, stroke)."""
        return pad_for_test(self.liner.pads(), self.damper_index(damper_id))

    def regions(self) -> list[dict]:
        """Per-region dictionaries (``name``, ``region``, ``max_stroke_m``,
        ``knot_stroke_m``, ``area_m2``, ``k_h``, ``piston_area_m2``), in the layout of
        :meth:`helmetopt.io.design.DesignFile.locations` that the LS-DYNA writers take."""
        design = self.liner.regions
        fractions = np.asarray(design.knot_fractions)
        areas = np.asarray(design.knot_areas_m2())
        k_h = np.asarray(design.hydraulic_constant_N_s2_m2())
        strokes = np.asarray(design.max_stroke_m())
        return [
            {
                "name": name,
                "region": r,
                "max_stroke_m": float(strokes[r]),
                "knot_stroke_m": (fractions * strokes[r]).tolist(),
                "area_m2": areas[r].tolist(),
                "k_h": float(k_h[r]),
                "piston_area_m2": self.piston_area_m2[r],
            }
            for r, name in enumerate(self.region_names)
        ]

    def damper_location(self, damper_id: str) -> dict:
        """:meth:`regions`' entry of the damper's region, named after the damper: the
        location a single-damper drop deck (:func:`helmetopt.io.lsdyna_drop.drop_deck_text`)
        takes."""
        region = int(self.liner.damper_region[self.damper_index(damper_id)])
        return {**self.regions()[region], "name": damper_id}

    def dampers(self) -> list[dict]:
        """Per damper: ``id``, ``region`` (its name), ``position_m``, ``axis``."""
        positions, axes = np.asarray(self.liner.positions_m), np.asarray(self.liner.axes)
        return [
            {
                "id": damper_id,
                "region": self.region_names[int(r)],
                "position_m": positions[k].tolist(),
                "axis": axes[k].tolist(),
            }
            for k, (damper_id, r) in enumerate(zip(self.damper_ids, np.asarray(self.liner.damper_region)))
        ]

    def record(self) -> dict:
        """The file's JSON object (:data:`LINER_SCHEMA`); :func:`liner_from_record` reads
        it back to the same design."""
        regions = [
            {key: region[key] for key in ("name", "max_stroke_m", "knot_stroke_m", "area_m2", "k_h", "piston_area_m2")}
            for region in self.regions()
        ]
        design = self.liner.regions
        record = {
            "format": LINER_FORMAT,
            "layout": self.layout,
            "stroke_bounds_m": [float(design.min_stroke_m), float(design.max_stroke_bound_m)],
            "regions": regions,
            "dampers": self.dampers(),
        }
        if self.mapped_from:
            record["mapped_from"] = self.mapped_from
        return {**record, **{key: value for key, value in self.metadata.items() if key not in record}}


def liner_text(liner: LinerDesignFile) -> str:
    """The liner design file's text: its :meth:`~LinerDesignFile.record` as JSON (every
    number in Python's shortest round-trip form, so that it reads back exactly)."""
    text = json.dumps(liner.record(), indent=1)
    # Lists of numbers on one line each (a position, a schedule): only lists that hold
    # nothing but numbers, so that no string is touched.
    return _NUMBER_LIST.sub(lambda m: "[" + " ".join(m.group(1).split()) + "]", text) + "\n"


_NUMBER_LIST = re.compile(r"\[([\s0-9.eE+,-]*)\]")


def read_liner_design(path: str | Path) -> LinerDesignFile:
    """The liner design in a design file: a liner design (``helmetopt-design/2``) as it
    is, a per-location design (``helmetopt-design/1`` or no format) mapped onto the
    default layout (:func:`liner_from_design_file`); a one-line :class:`InputError` if
    the file is missing, too large, not JSON, or breaks its schema."""
    return as_liner(read_any_design(path))


def read_any_design(path: str | Path) -> "LinerDesignFile | DesignFile":
    """The design in a design file as it is: a :class:`LinerDesignFile` of a liner
    design, a :class:`~helmetopt.io.design.DesignFile` of a per-location design."""
    record = load_json(path, "design file", MAX_DESIGN_BYTES)
    if is_liner_record(record):
        return liner_from_record(record, str(path))
    return design_from_record(record, str(path))


def as_liner(design: "LinerDesignFile | DesignFile") -> "LinerDesignFile":
    """A liner design as it is; a per-location design mapped (:func:`liner_from_design_file`)."""
    return design if isinstance(design, LinerDesignFile) else liner_from_design_file(design)


def is_liner_record(record) -> bool:
    """Whether a parsed design file is a liner design (its ``format``)."""
    return isinstance(record, dict) and record.get("format") == LINER_FORMAT


def liner_from_record(record, source: str = "liner design") -> LinerDesignFile:
    """A :class:`LinerDesignFile` from a liner design file's parsed JSON object; every
    field's type and range by :data:`LINER_SCHEMA`, then what no single field shows:
    unique ids and names, each damper's region known and each region used, unit axes
    pointing out of the head, knots at the same fractions of every region's stroke,
    areas strictly decreasing, strokes inside ``stroke_bounds_m``."""
    where = f"liner design {source!r}"
    check_table(record, LINER_SCHEMA, where, json_style=True)
    regions, dampers = record["regions"], record["dampers"]
    names = tuple(region["name"] for region in regions)
    ids = tuple(damper["id"] for damper in dampers)
    for what, values in (("region name", names), ("damper id", ids)):
        repeated = sorted({value for value in values if values.count(value) > 1})
        if repeated:
            raise InputError(f"{where}: {what} {repeated[0]!r} is given more than once; each must be unique")
    for damper in dampers:
        if damper["region"] not in names:
            raise InputError(
                f"{where}: damper {damper['id']} names region {damper['region']!r}{near(damper['region'], names)}, "
                f"which is not one of its regions ({', '.join(names)})"
            )
    unused = [name for name in names if name not in {damper["region"] for damper in dampers}]
    if unused:
        raise InputError(f"{where}: region {unused[0]!r} has no damper; give it dampers or remove it")
    strokes = np.asarray([region["max_stroke_m"] for region in regions], dtype=float)
    fractions = _knot_fractions(where, regions, strokes)
    positions = np.asarray([damper["position_m"] for damper in dampers], dtype=float)
    axes = np.asarray([damper["axis"] for damper in dampers], dtype=float)
    _check_axes(where, dampers, positions, axes)
    areas = np.asarray([region["area_m2"] for region in regions], dtype=float)
    k_h = np.asarray([region["k_h"] for region in regions], dtype=float)
    _require_plausible("area_m2", areas, "orifice_area_m2")
    bounds = _stroke_bounds(record, strokes)
    try:
        liner = LinerDesign.from_regions(
            fractions,
            areas,
            k_h,
            strokes,
            bounds,
            [names.index(damper["region"]) for damper in dampers],
            positions,
            axes / np.linalg.norm(axes, axis=1, keepdims=True),
        )
    except (InputError, ValueError) as error:
        raise InputError(f"{where}: {error}") from None
    pistons = tuple(float(region.get("piston_area_m2", piston_area_for(k))) for region, k in zip(regions, k_h))
    metadata = {key: value for key, value in record.items() if key not in LINER_SCHEMA.keys() or key == "config"}
    return LinerDesignFile(
        liner, ids, names, pistons, record.get("layout", ""), metadata, source, record.get("mapped_from", "")
    )


def _knot_fractions(where: str, regions: list[dict], strokes: np.ndarray) -> np.ndarray:
    """The knots' fractions of the stroke, the same for every region (a
    :class:`DamperDesign` has one set), each from 0 increasing to at most 1."""
    fractions = []
    for region, stroke in zip(regions, strokes):
        knots, areas = (np.asarray(region[key], dtype=float) for key in ("knot_stroke_m", "area_m2"))
        if knots.shape != areas.shape:
            raise InputError(
                f"{where}: region {region['name']} has {knots.size} knot_stroke_m but {areas.size} area_m2; "
                "give one area per knot"
            )
        fraction = knots / stroke
        if fraction[0] != 0 or np.any(np.diff(fraction) <= 0) or fraction[-1] > 1 + 1e-9:
            raise InputError(
                f"{where}: region {region['name']} knot_stroke_m must start at 0 and increase up to at most its "
                f"max_stroke_m = {stroke:g} m"
            )
        fractions.append(fraction)
    if len({f.size for f in fractions}) > 1 or not all(
        np.allclose(f, fractions[0], rtol=0, atol=1e-9) for f in fractions
    ):
        raise InputError(
            f"{where}: every region's knot_stroke_m must sit at the same fractions of its max_stroke_m "
            f"(region {regions[0]['name']}: {np.round(fractions[0], 6).tolist()})"
        )
    return fractions[0]


def _check_axes(where: str, dampers: list[dict], positions: np.ndarray, axes: np.ndarray) -> None:
    """Each damper's axis a unit vector (within :data:`AXIS_TOLERANCE`) pointing out of
    the head from its position."""
    for damper, position, axis in zip(dampers, positions, axes):
        length = float(np.linalg.norm(axis))
        if abs(length - 1.0) > AXIS_TOLERANCE:
            raise InputError(
                f"{where}: damper {damper['id']} axis {damper['axis']} has length {length:.6g}; give a unit vector"
            )
        if float(position @ axis) <= 0:
            raise InputError(
                f"{where}: damper {damper['id']} axis {damper['axis']} points into the head from its position "
                f"{damper['position_m']} m; give the outward normal (position_m . axis > 0)"
            )


def damper_ids(data: dict) -> tuple[str, ...]:
    """Names of the data file's liner elements from their rays: ``L025_05`` is the
    element at azimuth 25 deg to the left of forward, elevation 5 deg (``R``: to the
    right, ``M``: in the mid-sagittal plane, azimuth 0 forward or 180 rearward)."""
    angles = np.asarray(data["liner"]["element_azimuth_elevation_deg"], dtype=float)
    sides = ["M" if az % 180 == 0 else "L" if az > 0 else "R" for az in angles[:, 0]]
    return tuple(f"{side}{abs(az):03.0f}_{el:02.0f}" for side, (az, el) in zip(sides, angles))


def liner_from_design_file(design_file: DesignFile, matrix=None, data=None) -> LinerDesignFile:
    """A per-location design as a liner on the data file's layout, by the rule of
    :func:`~helmetopt.scenarios.impactor3d_build.liner_pads_from_tests`: each element
    takes the damper of the shell location struck nearest it (:func:`nearest_location`),
    its schedule and stroke, at its share ``A_e / A_engaged`` of that damper's hydraulic
    constant. Locations that share a schedule and a stroke become one region; the
    design's stroke bounds are kept. The mapped liner gives every element the same
    damper as that rule gives from the file (tests/test_liner_design.py)."""
    matrix = load_test_matrix() if matrix is None else matrix
    data = load_impactor3d_data() if data is None else data
    old = design_file.design_for(matrix.location_names)
    strokes = np.asarray(old.max_stroke_m())
    named, element_region = layout_groups(matrix, data, strokes, np.asarray(old.region_index))
    # The gathers on the host (NumPy: exact, as jnp's; op by op, jnp compiles a small
    # program for each).
    locations = np.asarray([first for _, first in named])
    schedule = np.asarray(old.region_index)[locations]
    regions = DamperDesign(
        knot_fractions=old.knot_fractions,
        raw_log_area_steps=jnp.asarray(np.asarray(old.raw_log_area_steps)[schedule]),
        log_full_area_m2=jnp.asarray(np.asarray(old.log_full_area_m2)[schedule]),
        log_hydraulic_constant=jnp.asarray(
            np.asarray(old.log_hydraulic_constant)[schedule] + np.log(element_share(matrix, data))
        ),
        stroke_logit=jnp.asarray(np.asarray(old.stroke_logit)[locations]),
        min_stroke_m=old.min_stroke_m,
        max_stroke_bound_m=old.max_stroke_bound_m,
        region_index=jnp.arange(len(named)),
    )
    points, normals = liner_layout(data)
    liner = LinerDesign(regions, jnp.asarray(element_region), jnp.asarray(points), jnp.asarray(normals))
    k_h = np.asarray(regions.hydraulic_constant_N_s2_m2())
    return LinerDesignFile(
        liner,
        damper_ids(data),
        tuple(name for name, _ in named),
        tuple(piston_area_for(k) for k in k_h),
        DEFAULT_LAYOUT + "; mapped from a per-location design (docs/model.md section 16.9)",
        {},
        design_file.source,
        design_file.source,
    )


def default_liner_design(matrix=None, data=None) -> LinerDesignFile:
    """The default helmet (:func:`~helmetopt.optimize.liner_design.closed_form_liner`): a
    damper at each element of the data file's layout (ASSUMED: :data:`DEFAULT_LAYOUT`),
    in the region of the shell location struck nearest it, with that location's stroke
    (``nfl_test_matrix.toml``) and the closed-form schedule of paper eq. 7 for it sampled
    at the optimiser's default knots: a constant force on a rigid head of the element's
    share ``A_e / A_engaged`` of the Hybrid III head's mass, at that share of the default
    hydraulic constant (so its areas are the planar liquid helmet's)."""
    data = load_impactor3d_data() if data is None else data
    liner, names = closed_form_liner(matrix, data, DEFAULT_STROKE_BOUNDS_M, DesignSettings().num_knots)
    return LinerDesignFile(
        liner,
        damper_ids(data),
        names,
        tuple(piston_area_for(k) for k in np.asarray(liner.hydraulic_constant_N_s2_m2())),
        DEFAULT_LAYOUT,
        {"schedule": "closed form (paper eq. 7) for each region's stroke, sampled at the default knots"},
        "default liner",
    )


def damper_share(data: dict | None = None, matrix=None) -> float:
    """``A_e / A_engaged``: the share of the head one damper of the default layout is
    sized for (an element's area over the planar model's engaged liner, on the NFL
    matrix by default)."""
    matrix = load_test_matrix() if matrix is None else matrix
    data = load_impactor3d_data() if data is None else data
    return element_share(matrix, data)


def damper_share_mass_kg(data: dict | None = None, matrix=None) -> float:
    """The head mass [kg] one damper of the default layout is sized for: the Hybrid III
    head's times the element's share ``A_e / A_engaged`` of the planar engaged liner
    (the default drop mass of ``helmetopt drop --damper``)."""
    return HYBRID_III_HEAD_MASS_KG * damper_share(data, matrix)


CLOSED_FORM_SCHEDULE = "closed form (paper eq. 7) for each region's stroke, sampled at the default knots"


def closed_form_start(liner: LinerDesignFile) -> LinerDesignFile:
    """The closed-form start of a liner design (``evaluate --design``'s side-by-side
    column): the same dampers, regions, strokes and k_h, each region's schedule paper
    eq. 7 for its stroke on as many knots
    (:func:`~helmetopt.optimize.liner_design.closed_form_regions`: one compiled 3-D
    program scores both), sized for the damper's share of the head. The default liner is
    its own closed form."""
    regions = closed_form_regions(liner.liner, damper_share(), int(liner.liner.regions.knot_fractions.shape[0]))
    return dataclasses.replace(
        liner,
        liner=regions,
        metadata={"schedule": CLOSED_FORM_SCHEDULE},
        source=f"closed form of {liner.source}",
        mapped_from="",
    )
