"""Pareto fronts by the epsilon-constraint method: minimise one objective term ``y``
while a second quantity ``x`` is held at (stroke) or below (a ceiling) each of a row of
values, every point warm-started from the one before.

``x``:

- ``stroke``: the helmet's stroke D [m], fixed at each value (both bounds), the
  thickness a designer trades against protection;
- ``hic15`` or ``peak_force``: the ceiling on every training impact
  (:class:`~helmetopt.optimize.constraints.DesignConstraints`).

The design, the objective's structure and the constraints' structure are the same at
every point (only arrays change), so the compiled optimisation step is reused. Each
point's figures come from the reporting solver, as in :mod:`helmetopt.optimize.study`.
"""

import dataclasses
from collections.abc import Callable

import equinox as eqx
import numpy as np

from .._validate import InputError, require_choice
from .liner_design import DEFAULT_STROKE_BOUNDS_M, LinerDesign, closed_form_liner
from .objectives import DESIGN_TERMS, TERM_METRICS, TERMS
from .settings import StudySettings
from .study import DesignStudy, run_study

PARETO_X = ("stroke", "hic15", "peak_force")
"""What a front can hold fixed (stroke) or bound (the ceilings)."""

PARETO_Y = tuple(term for term in TERMS if term != "severity_index")
"""Objective terms a front can minimise: a metric's, or the stroke (the thinnest damper
under each ceiling); on the main scenario, so not drop certification's Severity Index."""

_DESIGN_Y = {"stroke": "stroke_m"}
"""A design term's reported name (the stroke D of the location each test hits [m])."""

_CEILING_KEYS = {"hic15": "hic15_max", "peak_force": "peak_force_max_N"}
X_UNITS = {"stroke": "m", "hic15": "", "peak_force": "N"}


def exact_metric(term: str) -> str:
    """The reported (exact) per-test metric behind objective term ``term``."""
    if term in _DESIGN_Y:
        return _DESIGN_Y[term]
    return TERM_METRICS[term][0].removeprefix("smooth_")


def point_settings(settings: StudySettings, x: str, value: float, y: str) -> StudySettings:
    """``settings`` minimising ``y`` alone with ``x`` at ``value``, and no held-out set
    (a front's points are compared on the training impacts)."""
    require_choice("pareto x", x, PARETO_X)
    require_choice("pareto y", y, PARETO_Y)
    if x == "stroke" and y in DESIGN_TERMS:
        raise InputError(f"pareto --y {y} needs --x hic15 or peak_force: with the stroke held fixed it cannot move")
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"pareto {x} value must be a finite number > 0 {X_UNITS[x]}, got {value}")
    objective = dataclasses.replace(settings.objective, terms={y: 1.0})
    robust = dataclasses.replace(settings.robust, validation_samples=0)
    changes = {"objective": objective, "robust": robust}
    if x == "stroke":
        changes["design"] = dataclasses.replace(
            settings.design, min_stroke_m=value, max_stroke_m=value, initial_stroke_m=value
        )
    else:
        changes["constraints"] = dataclasses.replace(settings.constraints, **{_CEILING_KEYS[x]: value})
    return dataclasses.replace(settings, **changes)


def _rebounded(start: Callable | None, liner: bool = False) -> Callable | None:
    """``start`` with its strokes moved inside each point's bounds (:func:`_warm_start`);
    a liner study without one starts from the default liner so moved (its strokes
    differ, so a point of one fixed stroke cannot start from it as it is)."""
    if start is None and liner:
        start = lambda names, bounds: closed_form_liner(None, None, DEFAULT_STROKE_BOUNDS_M)[0]  # noqa: E731
    if start is None:
        return None

    def begin(names, bounds):
        # Bounds wide enough for any design's strokes; the point's own are applied next.
        return _warm_start_from(start(names, (1e-9, 10.0)))(names, bounds)

    return begin


def _warm_start(previous: DesignStudy) -> Callable:
    return _warm_start_from(previous.result.design)


def _warm_start_from(design) -> Callable:
    """``design`` as the next start, its strokes moved inside the new bounds (onto
    them, for a fixed stroke)."""

    if isinstance(design, LinerDesign):  # its regions moved; the geometry as it is
        regions = _warm_start_from(design.regions)
        return lambda names, bounds: eqx.tree_at(lambda d: d.regions, design, regions(names, bounds))

    def start(names, bounds):
        low, high = bounds
        stroke = np.asarray(design.max_stroke_m())
        inset = 1e-3 * (high - low)
        stroke = np.full_like(stroke, low) if high == low else np.clip(stroke, low + inset, high - inset)
        return type(design).from_knot_areas(
            np.asarray(design.knot_fractions),
            np.asarray(design.knot_areas_m2()),
            np.asarray(design.hydraulic_constant_N_s2_m2()),
            stroke,
            bounds,
            np.asarray(design.region_index),
        )

    return start


def pareto_point(study: DesignStudy, x: str, value: float, y: str) -> dict:
    """One point of the front: ``x``, the reported ``y`` (its mean over the training
    impacts; for ``expected_concussions`` also the sum, the expected count) and the
    headline scores."""
    summary = study.summary
    if y in DESIGN_TERMS:
        per_test = np.asarray(DESIGN_TERMS[y](study.result.design, study.problem.batch))
    else:
        per_test = np.asarray(summary["metrics_final"][exact_metric(y)])
    point = {
        "x": value,
        "y_mean": float(per_test.mean()),
        "feasible": summary["constraints_feasible"],
        "iterations": summary["iterations"],
        "constraints": summary["constraints"],
        "max_stroke_m": np.asarray(study.result.design.max_stroke_m()).tolist(),
    }
    if y == "expected_concussions":
        point["y_expected_concussions"] = float(per_test.sum())
    if "score_final" in summary:
        point["score"] = summary["score_final"]
    return point


def non_dominated(points: list[dict]) -> list[bool]:
    """For each point, whether no other feasible point has both a smaller or equal
    ``x`` and ``y_mean``, one of them strictly (smaller is better for both)."""
    flags = []
    for p in points:
        dominated = any(
            q is not p
            and q["feasible"]
            and q["x"] <= p["x"]
            and q["y_mean"] <= p["y_mean"]
            and (q["x"] < p["x"] or q["y_mean"] < p["y_mean"])
            for q in points
        )
        flags.append(p["feasible"] and not dominated)
    return flags


def pareto_front(
    settings: StudySettings,
    x: str,
    y: str,
    values: list[float],
    progress: Callable[[str], None] = lambda line: None,
    start: Callable | None = None,
    region_names: tuple[str, ...] | None = None,
) -> tuple[list[dict], list[DesignStudy]]:
    """The front's points at ``values`` of ``x`` (in the order given: from the loosest
    to the tightest warm-starts best), and each point's study. ``start`` (and a liner's
    ``region_names``) give the first point's design as in
    :func:`~helmetopt.optimize.problem.build_problem`."""
    if len(values) < 2:
        raise InputError(f"a Pareto front needs at least 2 points, got {len(values)}")
    if settings.design.liner and start is None and region_names is None:
        region_names = closed_form_liner()[1]  # the default liner's, which the first point starts from
    points, studies, previous = [], [], None
    for i, value in enumerate(values):
        progress(f"pareto point {i + 1}/{len(values)}: {x} = {value:g} {X_UNITS[x]}".rstrip())
        begin = _warm_start(previous) if previous is not None else _rebounded(start, settings.design.liner)
        study = run_study(point_settings(settings, x, value, y), begin, None, progress, region_names)
        points.append(pareto_point(study, x, value, y))
        studies.append(study)
        previous = study
    for point, flag in zip(points, non_dominated(points)):
        point["non_dominated"] = flag
    return points, studies
