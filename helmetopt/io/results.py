"""Outputs of ``helmetopt optimize``: design.json, history.csv, orifice_schedule.csv.

design.json holds the knot strokes ``knot_stroke_m`` [m], knot areas ``area_m2`` [m^2],
``k_h`` [N s^2 m^2] and strokes ``max_stroke_m`` [m] per location (what
``helmetopt export-lsdyna`` and ``helmetopt evaluate --design`` read), the objective
before and after, per-test metrics and scores before and after with the solver that
produced them, the configuration echo and the software versions. orifice_schedule.csv
is the machining table: per location, orifice area [mm^2] every 0.25 mm of stroke.
"""

import csv
import json
import platform
from importlib import metadata
from pathlib import Path

import numpy as np

from .._atomic import atomic_open, write_text_atomic
from .._schema import require_identifier
from ..models.pads.fluid import DEFAULT_PISTON_AREA_M2
from ..optimize.parameters import DamperDesign
from .design import DESIGN_FORMAT, read_design
from .jsonable import to_jsonable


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
    location -> stroke mapping. ``stroke_bounds_m`` are the run's ``[D_min, D_max]`` [m]."""
    areas = np.asarray(design.knot_areas_m2())
    k_h = np.asarray(design.hydraulic_constant_N_s2_m2())
    strokes = np.asarray(design.max_stroke_m())
    regions = np.asarray(design.region_index)
    knots = np.asarray(design.knot_fractions)[None, :] * strokes[:, None]
    bounds = [float(design.min_stroke_m), float(design.max_stroke_bound_m)]
    if len(location_names) == 1:
        return {
            "location_names": list(location_names),
            "knot_stroke_m": knots[0].tolist(),
            "area_m2": areas[regions[0]].tolist(),
            "k_h": float(k_h[regions[0]]),
            "max_stroke_m": float(strokes[0]),
            "region_index": regions.tolist(),
            "stroke_bounds_m": bounds,
            "piston_area_m2": DEFAULT_PISTON_AREA_M2,
        }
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
    write_text_atomic(path, json.dumps(to_jsonable(payload), indent=2) + "\n")


def read_design_locations(path: Path) -> list[dict]:
    """Per-location dictionaries (``name``, ``region``, ``max_stroke_m``,
    ``knot_stroke_m``, ``area_m2``, ``k_h``, ``piston_area_m2``) of a design.json
    (:meth:`helmetopt.io.design.DesignFile.locations`)."""
    return read_design(path).locations()


ORIFICE_SCHEDULE_STEP_MM = 0.25
"""Stroke spacing [mm] of orifice_schedule.csv: a machining resolution, and finer than
the knots (the last knot interval of an 8-knot 40 mm schedule is 0.8 mm long)."""


def orifice_schedule_rows(
    design: DamperDesign, location_names: tuple[str, ...], step_mm: float = ORIFICE_SCHEDULE_STEP_MM
) -> list[dict]:
    """Per location, the orifice area [mm^2] every ``step_mm`` of stroke from 0 to the
    location's stroke D (D itself, to 1 um below, as the last row), from the same
    monotone cubic the simulation uses: rows ``location``, ``stroke_mm``,
    ``orifice_area_mm2``. The CSV writes each stroke exactly (``repr``), so a reader
    gets the design's area at the stroke it reads."""
    strokes_mm = 1e3 * np.asarray(design.max_stroke_m())
    rows = []
    for i, name in enumerate(location_names):
        full_mm = np.floor(strokes_mm[i] * 1e3) / 1e3
        grid = [k * step_mm for k in range(int(np.floor(full_mm / step_mm + 1e-9)) + 1)]
        if full_mm - grid[-1] > 1e-9:
            grid.append(float(full_mm))
        stroke_mm = np.asarray(grid, dtype=float)
        area_mm2 = 1e6 * np.asarray(design.location_area_m2(i, 1e-3 * stroke_mm))
        rows += [
            {"location": name, "stroke_mm": float(s), "orifice_area_mm2": float(a)} for s, a in zip(stroke_mm, area_mm2)
        ]
    return rows


def write_orifice_schedule(path: Path, design: DamperDesign, location_names: tuple[str, ...]) -> None:
    """orifice_schedule.csv: ``location,stroke_mm,orifice_area_mm2`` (see
    :func:`orifice_schedule_rows`), areas to 12 significant digits; a location name
    that is not an identifier is refused before the file is opened."""
    for name in location_names:
        require_identifier("orifice_schedule.csv: location name", name)
    with atomic_open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["location", "stroke_mm", "orifice_area_mm2"])
        for row in orifice_schedule_rows(design, location_names):
            writer.writerow([row["location"], repr(row["stroke_mm"]), f"{row['orifice_area_mm2']:.12g}"])


def write_history(path: Path, history: list[dict]) -> None:
    """history.csv: iteration, phase, objective, max_violation (the worst constraint
    residual, <= 0 when feasible; 0 without constraints), grad_norm, time_s."""
    with atomic_open(path, "w", newline="") as handle:
        fields = ["iteration", "phase", "objective", "max_violation", "grad_norm", "time_s"]
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(history)
