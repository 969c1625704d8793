"""Read a fluid-damper design file (``design.json`` of ``helmetopt optimize``) into a design.

Keys: ``knot_stroke_m`` (knot strokes [m]: one list for every location, or one list
per location), ``area_m2`` (orifice area [m^2] at each knot, same shape, strictly
decreasing), ``k_h`` (hydraulic constant [N s^2 m^2]: one value, one per location or a
mapping location -> value) and ``max_stroke_m`` (one value, one per location, or a
mapping location -> value [m]). Optional: ``location_names`` (the locations the lists
follow; without it, per-location lists follow the NFL matrix's order, and flat lists
and scalars make one design for every location), ``region_index`` (locations that
share a schedule and k_h; without it each location is its own region),
``stroke_bounds_m`` ([D_min, D_max] of the run that wrote it), ``piston_area_m2`` (for
the LS-DYNA export). Every other key (objective, metrics, solver, config, software) is
kept as :attr:`DesignFile.metadata`.

:func:`read_design` returns a :class:`DesignFile`: its ``design`` is the
:class:`~helmetopt.optimize.parameters.DamperDesign` that the optimiser works on, and
:meth:`DesignFile.pads` gives the pads that ``helmetopt evaluate``, ``helmetopt sweep``
and :func:`~helmetopt.scenarios.matrix.evaluate_matrix` take. All knots of a design
sit at the same fractions of each location's stroke (as every design ``optimize``
writes); a file whose fractions differ between locations is rejected.
"""

import dataclasses
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._plausibility import implausible
from .._schema import Bound, Field, Table, check_table, load_json
from .._validate import InputError, require_finite, require_positive
from ..models.pads import FluidDamper
from ..models.pads.fluid import DEFAULT_PISTON_AREA_M2
from ..optimize.parameters import DamperDesign
from ..optimize.settings import DesignSettings
from ..scenarios.matrix import TestMatrix, load_test_matrix

REQUIRED_KEYS = ("knot_stroke_m", "area_m2", "k_h", "max_stroke_m")
DESIGN_KEYS = (*REQUIRED_KEYS, "format", "location_names", "region_index", "stroke_bounds_m", "piston_area_m2")
"""Keys that describe the design; the rest of a design file is metadata."""
DESIGN_FORMAT = "helmetopt-design/1"
LINER_FORMAT = "helmetopt-design/2"
"""The liner design's format (:mod:`helmetopt.io.liner_design`): dampers at positions."""
SHARED_LOCATION = "all"
"""Name of the single location of a design that applies to every location."""
MAX_LOCATIONS = 256
"""Most locations of a design (numeric: the NFL matrix has 8; each adds a stroke)."""
MAX_DESIGN_BYTES = 16 * 2**20
"""Largest design file [bytes] read (an optimisation's design.json is ~50 kB)."""
PISTON_AREA = Bound(
    1e-5, 0.1, "m^2", "physical", "a damper piston of 3.6 mm to 360 mm bore; a helmet's is 40 mm (1.26e-3 m^2)"
)
_STROKE = Bound.plausible("stroke_m")
_CONFIG_DESIGN = Table(
    "design",
    tuple(
        Field(f.name, "float", bound=_STROKE, slips="stroke_m")
        if f.name in ("min_stroke_m", "max_stroke_m")
        else Field(f.name, "any")
        for f in dataclasses.fields(DesignSettings)
    ),
    extra=True,
)
DESIGN_SCHEMA = Table(
    "design",
    (
        Field(
            "max_stroke_m",
            "array",
            "stroke: one value, one per location or a mapping location -> value",
            _STROKE,
            required=True,
            slips="stroke_m",
        ),
        Field(
            "k_h",
            "array",
            "hydraulic constant: one value, one per location or a mapping location -> value",
            Bound.plausible("hydraulic_constant_N_s2_m2"),
            required=True,
        ),
        Field(
            "area_m2",
            "array",
            "orifice area at each knot, the shape of knot_stroke_m, strictly decreasing",
            Bound.plausible("orifice_area_m2"),
            required=True,
            slips="orifice_area_m2",
        ),
        Field(
            "knot_stroke_m",
            "array",
            "knot strokes: one list for every location, one per location, or a mapping location -> list",
            Bound(0.0, _STROKE.high, "m", "physical", "a knot lies on the stroke, at most the largest helmet stroke"),
            required=True,
        ),
        Field("format", "str", "file format", choices=(DESIGN_FORMAT,)),
        Field("location_names", "identifier", "the locations the lists follow", many=(1, MAX_LOCATIONS)),
        Field(
            "region_index",
            "int",
            "each location's region (0, 1, ...)",
            Bound(0, MAX_LOCATIONS - 1, "", "numeric", "one region per location at most"),
            many=(1, MAX_LOCATIONS),
        ),
        Field("stroke_bounds_m", "float", "[D_min, D_max] of the run that wrote it", _STROKE, many=(2, 2)),
        Field("piston_area_m2", "float", "piston area, for the LS-DYNA export", PISTON_AREA),
    ),
    (Table("config", (), (_CONFIG_DESIGN,), extra=True),),
    extra=True,
    doc="every other key (objective, metrics, solver, software) is kept as metadata",
)
"""The design file's keys, types and ranges (the metadata keys are free, but a near-miss
of a design key is refused as a typo)."""


@dataclasses.dataclass(frozen=True)
class DesignFile:
    """A design read from a file: the damper design, its locations, and the rest.

    ``design`` has one stroke per entry of ``location_names``; a design with a single
    location (a drop-scenario design, or flat lists) applies to every location it is
    asked for. ``metadata`` holds the file's other keys; ``source`` names the file.
    """

    design: DamperDesign
    location_names: tuple[str, ...]
    piston_area_m2: float = DEFAULT_PISTON_AREA_M2
    metadata: dict = dataclasses.field(default_factory=dict)
    source: str = ""

    def location_rows(self, names) -> np.ndarray:
        """For each of ``names``, the design's location that serves it."""
        names = tuple(names)
        if len(self.location_names) == 1:
            return np.zeros(len(names), dtype=int)
        unknown = [name for name in names if name not in self.location_names]
        if unknown:
            raise InputError(
                f"design {self.source!r} has locations {', '.join(self.location_names)}, not "
                f"{', '.join(unknown)}; give a design for these locations or one shared by all"
            )
        return np.asarray([self.location_names.index(name) for name in names])

    def design_for(self, names) -> DamperDesign:
        """This design with one stroke per location of ``names`` (in that order), its
        regions and bounds kept: the design itself when ``names`` are its locations."""
        rows = self.location_rows(names)
        if tuple(names) == self.location_names:
            return self.design
        design = self.design
        return DamperDesign.from_knot_areas(
            np.asarray(design.knot_fractions),
            np.asarray(design.knot_areas_m2()),
            np.asarray(design.hydraulic_constant_N_s2_m2()),
            np.asarray(design.max_stroke_m())[rows],
            (float(design.min_stroke_m), float(design.max_stroke_bound_m)),
            np.asarray(design.region_index)[rows],
        )

    def pads(self, matrix: TestMatrix) -> FluidDamper:
        """One fluid damper per test of ``matrix`` (stacked along a leading axis)."""
        rows = jnp.asarray(self.location_rows(matrix.location_names))
        return self.design.pads(rows[matrix.location_index])

    def starting_design(self, names, stroke_bounds_m: tuple[float, float]) -> DamperDesign:
        """This design on the locations ``names`` (in that order), with the stroke
        bounds [m] of a new run: the start of ``helmetopt optimize --init``. Regions
        that none of ``names`` uses are dropped; the strokes must lie strictly inside
        the bounds (or equal them both, for a fixed stroke)."""
        rows = self.location_rows(names)
        regions = np.asarray(self.design.region_index)[rows]
        used, new_regions = np.unique(regions, return_inverse=True)
        try:
            return DamperDesign.from_knot_areas(
                np.asarray(self.design.knot_fractions),
                np.asarray(self.design.knot_areas_m2())[used],
                np.asarray(self.design.hydraulic_constant_N_s2_m2())[used],
                np.asarray(self.design.max_stroke_m())[rows],
                stroke_bounds_m,
                new_regions,
            )
        except (InputError, ValueError) as error:
            raise InputError(f"starting design {self.source!r}: {error}") from None

    def locations(self) -> list[dict]:
        """Per-location dictionaries (``name``, ``region``, ``max_stroke_m``,
        ``knot_stroke_m``, ``area_m2``, ``k_h``, ``piston_area_m2``), as the LS-DYNA
        export (:func:`helmetopt.io.lsdyna.keyword_text`) takes them."""
        design = self.design
        fractions = np.asarray(design.knot_fractions)
        areas = np.asarray(design.knot_areas_m2())
        k_h = np.asarray(design.hydraulic_constant_N_s2_m2())
        strokes = np.asarray(design.max_stroke_m())
        regions = np.asarray(design.region_index)
        return [
            {
                "name": name,
                "region": int(regions[i]),
                "max_stroke_m": float(strokes[i]),
                "knot_stroke_m": (fractions * strokes[i]).tolist(),
                "area_m2": areas[regions[i]].tolist(),
                "k_h": float(k_h[regions[i]]),
                "piston_area_m2": self.piston_area_m2,
            }
            for i, name in enumerate(self.location_names)
        ]


def read_design(path: str | Path) -> DesignFile:
    """The design in a design file; a one-line :class:`InputError` if the file is
    missing, is not a regular file of at most :data:`MAX_DESIGN_BYTES`, is not JSON,
    breaks :data:`DESIGN_SCHEMA` or describes no valid damper."""
    return design_from_record(load_json(path, "design file", MAX_DESIGN_BYTES), str(path))


def design_from_record(record, source: str = "design") -> DesignFile:
    """A :class:`DesignFile` from a design file's parsed JSON object."""
    if not isinstance(record, dict):
        raise InputError(f"design file {source!r} must hold a JSON object with keys {', '.join(REQUIRED_KEYS)}")
    if record.get("format") == LINER_FORMAT:
        raise InputError(
            f"design file {source!r} is a liner design ({LINER_FORMAT}), which this command does not take yet: "
            "evaluate, compare, sweep, 'drop --damper ID' and export-lsdyna take one; here give a per-location design"
        )
    missing = [key for key in REQUIRED_KEYS if key not in record]
    if missing:
        raise InputError(f"design file {source!r} lacks {', '.join(missing)}; it needs {', '.join(REQUIRED_KEYS)}")
    if "format" in record and record["format"] != DESIGN_FORMAT:
        raise InputError(
            f"design file {source!r} has format {record['format']!r}; this helmetopt reads {DESIGN_FORMAT!r}"
        )
    check_table(record, DESIGN_SCHEMA, f"design file {source!r}", json_style=True)
    names = _location_names(record)
    knots = _schedule("knot_stroke_m", record["knot_stroke_m"], names)
    areas = _schedule("area_m2", record["area_m2"], names)
    require_finite("design knot_stroke_m [m]", knots)
    require_finite("design area_m2 [m^2]", areas)
    if knots.shape != areas.shape:
        raise InputError(
            f"design knot_stroke_m {list(knots.shape)} and area_m2 {list(areas.shape)} must match in shape"
        )
    strokes = _one_per_location("max_stroke_m", record["max_stroke_m"], names)
    require_positive("design max_stroke_m [m]", strokes)
    _require_plausible("max_stroke_m", strokes, "stroke_m")
    k_h = _one_per_location("k_h", record["k_h"], names)
    require_positive("design k_h [N s^2 m^2]", k_h)
    _require_plausible("k_h", k_h, "hydraulic_constant_N_s2_m2")
    fractions = knots / strokes[:, None]
    if np.any(np.diff(fractions, axis=1) <= 0) or np.any(fractions < 0) or np.any(fractions > 1 + 1e-9):
        raise InputError("design knot_stroke_m must increase from 0 up to at most max_stroke_m at every location")
    if not np.allclose(fractions, fractions[0], rtol=0, atol=1e-9):
        raise InputError("design knot_stroke_m must sit at the same fractions of max_stroke_m at every location")
    regions = _regions(record.get("region_index"), len(names))
    first = [int(np.flatnonzero(regions == r)[0]) for r in range(regions.max() + 1)]
    for i, r in enumerate(regions):
        if not (
            np.allclose(areas[i], areas[first[r]], rtol=1e-12, atol=0) and np.isclose(k_h[i], k_h[first[r]], rtol=1e-12)
        ):
            raise InputError(
                f"design locations {names[first[r]]} and {names[i]} share region {r} but differ in area_m2 or k_h"
            )
    bounds = _stroke_bounds(record, strokes)
    try:
        design = DamperDesign.from_knot_areas(fractions[0], areas[first], k_h[first], strokes, bounds, regions)
    except (InputError, ValueError) as error:
        raise InputError(f"design area_m2: {error}") from None
    _require_plausible("area_m2", areas, "orifice_area_m2")
    piston = _numbers("piston_area_m2", record.get("piston_area_m2", DEFAULT_PISTON_AREA_M2))
    if piston.ndim != 0:
        raise InputError(f"design piston_area_m2 must be one number [m^2], got shape {list(piston.shape)}")
    require_positive("design piston_area_m2 [m^2]", piston)
    piston = float(piston)
    metadata = {key: value for key, value in record.items() if key not in DESIGN_KEYS}
    return DesignFile(design, names, piston, metadata, source)


def design_pads(design, matrix: TestMatrix) -> FluidDamper:
    """Batched fluid-damper pads (one per test) from a :class:`DesignFile` or a design
    file's parsed JSON object."""
    if not isinstance(design, DesignFile):
        design = design_from_record(design)
    return design.pads(matrix)


def _require_plausible(name: str, values: np.ndarray, quantity: str) -> None:
    """One-line InputError naming the design field whose value is implausible (a unit
    slip such as a stroke in mm, or a number no damper has)."""
    for value in np.unique(values):
        if (message := implausible(quantity, float(value))) is not None:
            raise InputError(f"design {name} = {float(value):g}: {message}")


def _location_names(record: dict) -> tuple[str, ...]:
    """The file's locations: ``location_names``, else the mapping's keys, else one
    shared location for flat lists and scalars, else the NFL matrix's order."""
    names = record.get("location_names")
    if names is not None:
        if (
            not isinstance(names, list)
            or not names
            or not all(isinstance(n, str) for n in names)
            or len(set(names)) != len(names)
        ):
            raise InputError(f"design location_names must be a list of distinct names, got {names!r}")
        return tuple(names)
    lists = [key for key in ("knot_stroke_m", "area_m2") if not isinstance(record[key], dict)]
    shaped = [_numbers(key, record[key]).ndim for key in lists]
    per_location = [record[key] for key in ("max_stroke_m", "k_h") if isinstance(record[key], (dict, list))]
    if all(n <= 1 for n in shaped) and not per_location:
        return (SHARED_LOCATION,)
    return load_test_matrix().location_names


def _per_location(name: str, value, locations: tuple[str, ...]) -> np.ndarray:
    """An array from one shared value, a per-location list or a location mapping."""
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(locations))
        absent = [loc for loc in locations if loc not in value]
        if unknown or absent:
            raise InputError(
                f"design {name}: unknown location(s) {unknown} / missing {absent}; locations are {', '.join(locations)}"
            )
        value = [value[loc] for loc in locations]
    return _numbers(name, value)


def _numbers(name: str, value) -> np.ndarray:
    """``value`` (a number or nested lists of them) as a float array; booleans, nulls,
    strings and ragged lists are refused rather than read as 1, NaN or an object."""

    def check(item):
        if isinstance(item, (list, tuple)):
            for entry in item:
                check(entry)
        elif isinstance(item, np.ndarray) and item.dtype.kind in "iuf":
            return  # a caller's own arrays (design_pads takes Python objects too)
        elif isinstance(item, (bool, np.bool_)) or not isinstance(item, (int, float, np.integer, np.floating)):
            shown = json.dumps(item) if isinstance(item, (bool, type(None), str)) else repr(item)
            raise InputError(f"design {name} must be numbers, got {shown}")

    check(value)
    try:
        return np.asarray(value, dtype=float)
    except ValueError:
        raise InputError(f"design {name} must be numbers in a regular layout (a ragged list was given)") from None


def _schedule(name: str, value, locations) -> np.ndarray:
    array = _per_location(name, value, locations)
    if array.ndim == 1:
        array = np.broadcast_to(array, (len(locations), array.shape[0]))
    if array.ndim != 2 or array.shape[0] != len(locations) or array.shape[1] < 2:
        raise InputError(
            f"design {name} has shape {list(np.shape(value))}; give [n_knots >= 2] or "
            f"[{len(locations)} locations, n_knots]"
        )
    return array


def _one_per_location(name: str, value, locations) -> np.ndarray:
    array = _per_location(name, value, locations)
    array = np.broadcast_to(array, (len(locations),)) if array.ndim == 0 else array
    if array.shape != (len(locations),):
        raise InputError(f"design {name} has shape {list(array.shape)}; give one value or {len(locations)}")
    return np.array(array)


def _regions(value, num_locations: int) -> np.ndarray:
    if value is None:
        return np.arange(num_locations)
    if isinstance(value, np.ndarray) and value.dtype.kind in "iu":
        value = value.tolist()
    whole = isinstance(value, (list, tuple)) and all(isinstance(r, int) and not isinstance(r, bool) for r in value)
    if not whole or len(value) != num_locations or min(value) < 0 or set(value) != set(range(max(value) + 1)):
        raise InputError(
            f"design region_index must give each of the {num_locations} location(s) a region "
            f"numbered 0, 1, ... with none skipped, got {value!r}"
        )
    return np.asarray(value, dtype=int)


def _stroke_bounds(record: dict, strokes: np.ndarray) -> tuple[float, float]:
    """The design's stroke bounds [m]: the file's ``stroke_bounds_m``, else those of its
    configuration echo, when they hold every stroke strictly inside (or equal to both);
    else bounds around the strokes. They shape only a continued optimisation. Bounds
    that exclude a stroke, or a ``stroke_bounds_m`` that differs from the echo's, are
    refused with both values (types and ranges are :data:`DESIGN_SCHEMA`'s)."""
    echo = record.get("config", {}).get("design", {})
    given = {"stroke_bounds_m": record.get("stroke_bounds_m")}
    if "min_stroke_m" in echo and "max_stroke_m" in echo:
        given["config.design min_stroke_m, max_stroke_m"] = [echo["min_stroke_m"], echo["max_stroke_m"]]
    given = {name: [float(b) for b in bounds] for name, bounds in given.items() if bounds is not None}
    if len(given) == 2 and len({tuple(b) for b in given.values()}) == 2:
        (a, first), (b, second) = given.items()
        raise InputError(f"design {a} = {first} contradicts {b} = {second}; give one pair of stroke bounds [m]")
    for name, (low, high) in given.items():
        outside = strokes[(strokes < low) | (strokes > high)]
        if low > high or outside.size:
            shown = f"max_stroke_m = {outside[0]:g}" if outside.size else "its lower bound above its upper"
            raise InputError(
                f"design {name} = [{low:g}, {high:g}] contradicts {shown} [m]: the bounds must hold every stroke"
            )
        if 0 < low == high and np.all(strokes == low) or 0 < low < high and np.all((low < strokes) & (strokes < high)):
            return low, high
    low, high = float(strokes.min()), float(strokes.max())
    return (low, high) if low == high else (0.5 * low, 2.0 * high)
