"""Outputs of ``helmetopt optimize``: design.json, history.csv and PNG plots.

design.json holds the knot strokes ``knot_stroke_m`` [m], knot areas ``area_m2`` [m^2],
``k_h`` [N s^2 m^2] and strokes ``max_stroke_m`` [m] per location (what
``helmetopt export-lsdyna`` and ``helmetopt evaluate --design`` read), the objective
before and after, per-test metrics before and after, the configuration echo and the
software versions.
"""

import csv
import json
import platform
from importlib import metadata
from pathlib import Path

import numpy as np

from .design import DESIGN_FORMAT, read_design
from ..cli._common import to_jsonable
from ..models.pads.fluid import DEFAULT_PISTON_AREA_M2
from ..optimize.parameters import DamperDesign


def software_versions() -> dict[str, str]:
    """Versions of Python and of the packages that shape the result."""
    versions = {"python": platform.python_version()}
    for package in ("helmetopt", "jax", "jaxlib", "equinox", "diffrax", "optax", "numpy"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def design_record(design: DamperDesign, location_names: tuple[str, ...]) -> dict:
    """The design's keys of design.json, in the layout ``helmetopt evaluate --design``
    reads (:mod:`helmetopt.io.design`): one location gives flat lists and scalars, which
    apply to every location of the matrix; several give per-location lists and a
    location -> stroke mapping. ``stroke_bounds_m`` are the run's [D_min, D_max] [m]."""
    areas = np.asarray(design.knot_areas_m2())
    k_h = np.asarray(design.hydraulic_constant_N_s2_m2())
    strokes = np.asarray(design.max_stroke_m())
    regions = np.asarray(design.region_index)
    knots = np.asarray(design.knot_fractions)[None, :] * strokes[:, None]
    bounds = [float(design.min_stroke_m), float(design.max_stroke_bound_m)]
    if len(location_names) == 1:
        return {"location_names": list(location_names), "knot_stroke_m": knots[0].tolist(),
                "area_m2": areas[regions[0]].tolist(), "k_h": float(k_h[regions[0]]),
                "max_stroke_m": float(strokes[0]), "region_index": regions.tolist(),
                "stroke_bounds_m": bounds, "piston_area_m2": DEFAULT_PISTON_AREA_M2}
    return {
        "location_names": list(location_names),
        "knot_stroke_m": knots.tolist(),
        "area_m2": areas[regions].tolist(),
        # The evaluate reader takes one k_h; it differs per location only if trained per region.
        "k_h": float(k_h[0]) if np.all(k_h == k_h[0]) else k_h[regions].tolist(),
        "max_stroke_m": dict(zip(location_names, strokes.tolist())),
        "region_index": regions.tolist(),
        "stroke_bounds_m": bounds,
        "piston_area_m2": DEFAULT_PISTON_AREA_M2,
    }


def write_design(path: Path, record: dict, summary: dict, config: dict) -> None:
    payload = {"format": DESIGN_FORMAT, **record, **summary, "config": config, "software": software_versions()}
    Path(path).write_text(json.dumps(to_jsonable(payload), indent=2) + "\n")


def read_design_locations(path: Path) -> list[dict]:
    """Per-location dictionaries (``name``, ``region``, ``max_stroke_m``,
    ``knot_stroke_m``, ``area_m2``, ``k_h``, ``piston_area_m2``) of a design.json
    (:meth:`helmetopt.io.design.DesignFile.locations`)."""
    return read_design(path).locations()


def write_history(path: Path, history: list[dict]) -> None:
    """history.csv: iteration, phase, objective, grad_norm, time_s."""
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["iteration", "phase", "objective", "grad_norm", "time_s"])
        writer.writeheader()
        writer.writerows(history)
