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

from .._validate import InputError
from ..models.pads.fluid import DEFAULT_PISTON_AREA_M2
from ..optimize.parameters import DamperDesign
from .design import read_design
from .jsonable import to_jsonable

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


def design_record(design: DamperDesign, location_names: tuple[str, ...]) -> dict:
    """The design's keys of design.json, in the layout ``helmetopt evaluate --design``
    reads (:mod:`helmetopt.io.design`): one location gives flat lists and scalars, which
    apply to every location of the matrix; several give per-location lists and a
    location -> stroke mapping."""
    areas = np.asarray(design.knot_areas_m2())
    k_h = np.asarray(design.hydraulic_constant_N_s2_m2())
    strokes = np.asarray(design.max_stroke_m())
    regions = np.asarray(design.region_index)
    knots = np.asarray(design.knot_fractions)[None, :] * strokes[:, None]
    if len(location_names) == 1:
        return {"location_names": list(location_names), "knot_stroke_m": knots[0].tolist(),
                "area_m2": areas[regions[0]].tolist(), "k_h": float(k_h[regions[0]]),
                "max_stroke_m": float(strokes[0]), "region_index": regions.tolist(),
                "piston_area_m2": DEFAULT_PISTON_AREA_M2}
    return {
        "location_names": list(location_names),
        "knot_stroke_m": knots.tolist(),
        "area_m2": areas[regions].tolist(),
        # The evaluate reader takes one k_h; it differs per location only if trained per region.
        "k_h": float(k_h[0]) if np.all(k_h == k_h[0]) else k_h[regions].tolist(),
        "max_stroke_m": dict(zip(location_names, strokes.tolist())),
        "region_index": regions.tolist(),
        "piston_area_m2": DEFAULT_PISTON_AREA_M2,
    }


def write_design(path: Path, record: dict, summary: dict, config: dict) -> None:
    payload = {"format": DESIGN_FORMAT, **record, **summary, "config": config, "software": software_versions()}
    Path(path).write_text(json.dumps(to_jsonable(payload), indent=2) + "\n")


def read_design_locations(path: Path) -> list[dict]:
    """Per-location dictionaries (``name``, ``region``, ``max_stroke_m``,
    ``knot_stroke_m``, ``area_m2``, ``k_h``, ``piston_area_m2``) of a design.json."""
    record = read_design(path)
    names = record.get("location_names") or ["all"]
    n = len(names)
    strokes = record["max_stroke_m"]
    if isinstance(strokes, dict):
        strokes = [strokes[name] for name in names]
    else:
        strokes = np.broadcast_to(strokes, (n,)).tolist()
    knots, areas = (np.asarray(record[key], dtype=float) for key in ("knot_stroke_m", "area_m2"))
    knots, areas = (np.broadcast_to(a, (n, a.shape[-1])) if a.ndim == 1 else a for a in (knots, areas))
    k_h = np.broadcast_to(np.asarray(record["k_h"], dtype=float), (n,))
    regions = record.get("region_index") or list(range(n))
    if knots.shape != areas.shape or knots.shape[0] != n:
        raise InputError(f"design file {path}: knot_stroke_m {list(knots.shape)} and area_m2 {list(areas.shape)} "
                         f"must both give {n} location(s)")
    return [
        {"name": name, "region": int(regions[i]), "max_stroke_m": float(strokes[i]),
         "knot_stroke_m": knots[i].tolist(), "area_m2": areas[i].tolist(), "k_h": float(k_h[i]),
         "piston_area_m2": float(record.get("piston_area_m2", DEFAULT_PISTON_AREA_M2))}
        for i, name in enumerate(names)
    ]


def write_history(path: Path, history: list[dict]) -> None:
    """history.csv: iteration, phase, objective, grad_norm, time_s."""
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["iteration", "phase", "objective", "grad_norm", "time_s"])
        writer.writeheader()
        writer.writerows(history)
