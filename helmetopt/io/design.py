"""Read a fluid-damper design file (``design.json`` of ``helmetopt optimize``) into pads.

Keys: ``knot_stroke_m`` (knot strokes [m]: one list for every location, or one list
per location), ``area_m2`` (orifice area [m^2] at each knot, same shape, strictly
decreasing), ``k_h`` (hydraulic constant [N s^2 m^2]) and ``max_stroke_m`` (one value,
one per location in the matrix's order, or a mapping location -> value [m]).
"""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._validate import InputError, require_positive
from ..models.pads import FluidDamper, KnotOrifice
from ..scenarios.matrix import TestMatrix

REQUIRED_KEYS = ("knot_stroke_m", "area_m2", "k_h", "max_stroke_m")


def read_design(path: str | Path) -> dict:
    """The design file's JSON object; one-line :class:`InputError` if unreadable."""
    try:
        design = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"design file {str(path)!r} not found") from None
    except (OSError, json.JSONDecodeError) as error:
        raise InputError(f"cannot read design file {str(path)!r}: {error}") from None
    if not isinstance(design, dict):
        raise InputError(f"design file {str(path)!r} must hold a JSON object with keys {', '.join(REQUIRED_KEYS)}")
    missing = [key for key in REQUIRED_KEYS if key not in design]
    if missing:
        raise InputError(f"design file {str(path)!r} lacks {', '.join(missing)}; it needs {', '.join(REQUIRED_KEYS)}")
    return design


def _per_location(name: str, value, locations: tuple[str, ...]) -> np.ndarray:
    """A [n_locations, ...] array from one shared value, a per-location list or a mapping."""
    n = len(locations)
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(locations))
        absent = [loc for loc in locations if loc not in value]
        if unknown or absent:
            raise InputError(
                f"design {name}: unknown location(s) {unknown} / missing {absent}; locations are {', '.join(locations)}"
            )
        value = [value[loc] for loc in locations]
        return np.asarray(value, dtype=float)
    try:
        array = np.asarray(value, dtype=float)
    except ValueError:
        raise InputError(f"design {name} must be numbers (a ragged or non-numeric list was given)") from None
    return array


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


def design_pads(design: dict, matrix: TestMatrix):
    """Batched fluid-damper pads (one per test) from a design dictionary."""
    locations = matrix.location_names
    knots = _schedule("knot_stroke_m", design["knot_stroke_m"], locations)
    areas = _schedule("area_m2", design["area_m2"], locations)
    if knots.shape != areas.shape:
        raise InputError(f"design knot_stroke_m {list(knots.shape)} and area_m2 {list(areas.shape)} must match in shape")
    strokes = _per_location("max_stroke_m", design["max_stroke_m"], locations)
    strokes = np.broadcast_to(strokes, (len(locations),)) if strokes.ndim == 0 else strokes
    if strokes.shape != (len(locations),):
        raise InputError(f"design max_stroke_m has shape {list(strokes.shape)}; give one value or {len(locations)}")
    require_positive("design max_stroke_m [m]", strokes)
    require_positive("design k_h [N s^2 m^2]", design["k_h"])
    fractions = knots / strokes[:, None]
    if np.any(np.diff(fractions, axis=1) <= 0) or np.any(fractions < 0) or np.any(fractions > 1 + 1e-9):
        raise InputError("design knot_stroke_m must increase from 0 up to at most max_stroke_m at every location")
    try:
        per_location = [
            FluidDamper(KnotOrifice.from_areas(fractions[i], areas[i]), strokes[i], design["k_h"])
            for i in range(len(locations))
        ]
    except ValueError as error:
        raise InputError(f"design area_m2: {error}") from None
    index = np.asarray(matrix.location_index)
    return jax.tree.map(lambda *leaves: jnp.stack(leaves)[index], *per_location)
