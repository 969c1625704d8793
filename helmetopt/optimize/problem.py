"""From a study's settings to a design problem: batch, starting design, trainable subset,
calibrated objective, constraints, and the closed-form design to compare against."""

import dataclasses
from collections.abc import Callable

import numpy as np

from .._validate import InputError
from ..models.head import HYBRID_III_HEAD_MASS_KG
from ..models.pads.orifice import ConstantForceOrifice, default_knot_fractions, sampled_area_m2
from ..scenarios.matrix import load_test_matrix
from ..scenarios.sampling import with_random_impacts
from ..scenarios.settings import ScenarioSettings
from .batches import AbstractImpactBatch, DropBatch, MatrixBatch
from .constraints import DesignConstraints
from .loop import design_metrics
from .objectives import DesignObjective
from .parameters import DamperDesign, trainable_filter
from .settings import DesignSettings, StudySettings

STOP_SPEED_RATIO = 1.0e-3
"""The drop scenario ends the impact at this fraction of v0 (DropImpact's default)."""


@dataclasses.dataclass(frozen=True)
class DesignProblem:
    """Everything :func:`~helmetopt.optimize.loop.optimize` needs, and the paper's
    closed-form design (eq. 7 on the same knots and strokes) as the reference."""

    batch: AbstractImpactBatch
    design: DamperDesign
    spec: DamperDesign
    objective: DesignObjective
    constraints: DesignConstraints
    closed_form: DamperDesign


def build_batch(settings: StudySettings) -> AbstractImpactBatch:
    """The drop batch, or the test matrix (the built-in 24 tests, or the file ``[scenario]
    matrix`` names; followed by ``[robust] samples`` random impacts) the ``[scenario]``
    section names."""
    s, r = settings.scenario, settings.robust
    if s.kind == "matrix":
        matrix = load_test_matrix(s.matrix or None)
        if r.samples:
            matrix = with_random_impacts(matrix, r.samples, r.seed, r.distribution())
        return MatrixBatch(matrix, settings.objective.risk_function)
    if s.kind != "drop":
        raise InputError(f"unknown [scenario] kind {s.kind!r}; choose one of: drop, matrix")
    return DropBatch(s.head_model(), s.speeds_m_s, s.num_samples, s.rtol, s.atol, s.peak_sharpness)


def design_head_mass_kg(scenario: ScenarioSettings) -> float:
    """Mass [kg] the starting schedules are sized for: the drop head, or the Hybrid III
    head on the matrix (as the paper's liquid helmet)."""
    sizing = {"drop": lambda: float(scenario.head_model().total_mass_kg), "matrix": lambda: HYBRID_III_HEAD_MASS_KG}
    if scenario.kind not in sizing:
        raise InputError(f"unknown [scenario] kind {scenario.kind!r}; choose one of: {', '.join(sizing)}")
    return sizing[scenario.kind]()


def near_constant_areas(
    design_settings: DesignSettings, head_mass_kg: float, stroke_m: float, fractions: np.ndarray
) -> np.ndarray:
    """Knot areas [m^2] ``A_0 exp(-taper s/D)`` with a floor at the last knot.

    A constant area A stops a rigid mass M at ``s = M A^2 ln(1/r) / k_h`` (velocity ratio
    r; docs/model.md section 3: ``v/v0 = exp(-(k_h/M) s / A^2)``); ``A_0`` puts that stop at
    ``initial_stop_fraction`` of the stroke unless ``initial_area_m2`` is given.
    """
    k_h = design_settings.hydraulic_constant_N_s2_m2
    stop = design_settings.initial_stop_fraction * stroke_m
    full = design_settings.initial_area_m2 or np.sqrt(k_h * stop / (head_mass_kg * np.log(1 / STOP_SPEED_RATIO)))
    areas = full * np.exp(-design_settings.taper * fractions)
    areas[-1] = design_settings.floor_fraction * full
    return areas


def closed_form_areas(
    design_settings: DesignSettings, head_mass_kg: float, stroke_m: float, fractions: np.ndarray
) -> np.ndarray:
    """Paper eq. 7 (constant force on a rigid head of this mass) sampled at the knots."""
    orifice = ConstantForceOrifice.for_head(head_mass_kg, design_settings.hydraulic_constant_N_s2_m2, stroke_m)
    return np.asarray(sampled_area_m2(orifice, np.asarray(fractions) * stroke_m, stroke_m))


INITIAL_AREAS = {"near_constant": near_constant_areas, "closed_form": closed_form_areas}


def initial_design(d: DesignSettings, batch: AbstractImpactBatch, head_mass_kg: float) -> DamperDesign:
    """The starting design the ``[design]`` settings ``d`` describe (``initial``)."""
    num_locations = len(batch.location_names)
    stroke = d.initial_stroke_m or 0.5 * (d.min_stroke_m + d.max_stroke_m)
    fractions = default_knot_fractions(d.num_knots)
    areas = INITIAL_AREAS[d.initial](d, head_mass_kg, stroke, fractions)
    regions = np.arange(num_locations) if d.per_region else np.zeros(num_locations, dtype=int)
    num_regions = num_locations if d.per_region else 1
    return DamperDesign.from_knot_areas(
        fractions,
        np.tile(areas, (num_regions, 1)),
        d.hydraulic_constant_N_s2_m2,
        np.full(num_locations, stroke),
        (d.min_stroke_m, d.max_stroke_m),
        regions,
    )


def build_problem(
    settings: StudySettings, start: Callable[[tuple[str, ...], tuple[float, float]], DamperDesign] | None = None
) -> DesignProblem:
    """Batch, starting design, trainable filter and initial-value-scaled objective.

    ``start(location_names, stroke_bounds_m)`` gives the starting design instead of the
    configured one; it is required when the settings name a design file (``[design]
    init``): ``start = read_design(path).starting_design`` (:mod:`helmetopt.io.design`).
    """
    batch = build_batch(settings)
    d = settings.design
    if start is not None:
        design = start(batch.location_names, (d.min_stroke_m, d.max_stroke_m))
    elif d.init:
        raise InputError(
            f"config [design] init = {d.init!r} names a starting design: pass "
            "start=helmetopt.io.design.read_design(path).starting_design to build_problem"
        )
    else:
        design = initial_design(d, batch, design_head_mass_kg(settings.scenario))
    spec = trainable_filter(design, d.train)
    o = settings.objective
    aggregation = o.aggregation()
    objective = DesignObjective(o.terms, aggregation.test_weights(batch), aggregation)
    objective.require_computable(batch)  # before the slow trace below
    constraints = settings.constraints.build(settings.scenario.kind)
    constraints.require_computable(batch.metric_names)
    # The optimisation step's own compiled evaluation, so that calibrating compiles
    # nothing the first iteration does not reuse.
    objective = objective.calibrated(design_metrics(design, spec, objective, constraints, batch), design, batch)
    closed_form = initial_design(
        dataclasses.replace(d, initial="closed_form", per_region=False), batch, design_head_mass_kg(settings.scenario)
    )
    return DesignProblem(batch, design, spec, objective, constraints, closed_form)
