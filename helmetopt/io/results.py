"""Outputs of ``helmetopt optimize``: design.json, history.csv and PNG plots.

design.json holds, per location, the knot strokes ``knot_stroke_m`` [m], knot areas
``area_m2`` [m^2], ``k_h`` [N s^2 m^2] and stroke ``max_stroke_m`` [m] (everything
``helmetopt export-lsdyna`` needs), the objective before and after, per-test metrics
before and after, the configuration echo and the software versions.
"""

import csv
import json
import platform
from importlib import metadata
from pathlib import Path

import numpy as np

from .._validate import InputError
from ..cli._common import to_jsonable
from ..models.pads.fluid import DEFAULT_PISTON_AREA_M2
from ..optimize.parameters import DamperDesign

DESIGN_FORMAT = "helmetopt-design/1"


def software_versions() -> dict[str, str]:
    """Versions of Python and of the packages that shape the result."""
    versions = {"python": platform.python_version()}
    for package in ("helmetopt", "jax", "jaxlib", "equinox", "diffrax", "optax", "numpy"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def design_locations(design: DamperDesign, location_names: tuple[str, ...]) -> list[dict]:
    """One design.json entry per location: its region's schedule and k_h, its stroke."""
    areas = np.asarray(design.knot_areas_m2())
    k_h = np.asarray(design.hydraulic_constant_N_s2_m2())
    strokes = np.asarray(design.max_stroke_m())
    fractions = np.asarray(design.knot_fractions)
    regions = np.asarray(design.region_index)
    return [
        {
            "name": name,
            "region": int(region),
            "max_stroke_m": float(stroke),
            "knot_stroke_m": (fractions * stroke).tolist(),
            "area_m2": areas[region].tolist(),
            "k_h": float(k_h[region]),
            "piston_area_m2": DEFAULT_PISTON_AREA_M2,
        }
        for name, region, stroke in zip(location_names, regions, strokes)
    ]


def write_design(path: Path, locations: list[dict], summary: dict, config: dict) -> None:
    payload = {"format": DESIGN_FORMAT, "locations": locations, **summary, "config": config,
               "software": software_versions()}
    Path(path).write_text(json.dumps(to_jsonable(payload), indent=2) + "\n")


def read_design_locations(path: Path) -> list[dict]:
    """The per-location designs of a design.json, checked for the fields export needs."""
    try:
        payload = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"design file {path} not found; run 'helmetopt optimize' first") from None
    except json.JSONDecodeError as error:
        raise InputError(f"design file {path} is not valid JSON ({error.msg} at line {error.lineno})") from None
    if not isinstance(payload, dict) or payload.get("format") != DESIGN_FORMAT:
        raise InputError(f"design file {path} is not a {DESIGN_FORMAT} file written by 'helmetopt optimize'")
    locations = payload.get("locations") or []
    for location in locations:
        for key in ("name", "max_stroke_m", "knot_stroke_m", "area_m2", "k_h", "piston_area_m2"):
            if key not in location:
                raise InputError(f"design file {path}: location {location.get('name', '?')} lacks {key!r}")
    return locations


def write_history(path: Path, history: list[dict]) -> None:
    """history.csv: iteration, phase, objective, grad_norm, time_s."""
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["iteration", "phase", "objective", "grad_norm", "time_s"])
        writer.writeheader()
        writer.writerows(history)
