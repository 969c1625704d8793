"""From a study's settings to a design problem: batch, starting design, trainable subset,
calibrated objective, constraints, and the closed-form design to compare against."""

import dataclasses
from collections.abc import Callable

import numpy as np

from .._validate import InputError
from ..models.head import HYBRID_III_HEAD_MASS_KG
from ..models.pads.orifice import default_knot_fractions
from ..scenarios.certification import DropCertification
from ..scenarios.impact_models import DESIGN_SHELL
from ..scenarios.impactor3d_liner import Liner3DModel, liner_shear, with_strikes3d
from ..scenarios.matrix import TestMatrix, load_test_matrix
from ..scenarios.sampling import sample_impacts, with_random_impacts
from ..scenarios.sampling3d import Impact3DDistribution, sample_impacts3d
from ..scenarios.settings import ScenarioSettings
from .batches import AbstractImpactBatch, DropBatch, MatrixBatch
from .constraints import LIMIT_KEYS, DesignConstraints, ScenarioCeiling
from .liner_design import (
    LinerDesign,
    closed_form_knot_areas,
    closed_form_liner,
    closed_form_regions,
    drop_design,
    liner_trainable_filter,
)
from .loop import design_metrics
from .objectives import DesignObjective
from .parameters import DamperDesign, trainable_filter
from .scenario_set import (
    AbstractScenario,
    CertificationScenario,
    ImpactScenario,
    ScenarioBatch,
    ScenarioSet,
    split_name,
)
from .settings import NAMED_SCENARIO_KEYS, DesignSettings, NamedScenarioSettings, StudySettings

STOP_SPEED_RATIO = 1.0e-3
"""The drop scenario ends the impact at this fraction of v0 (DropImpact's default)."""


@dataclasses.dataclass(frozen=True)
class DesignProblem:
    """Everything :func:`~helmetopt.optimize.loop.optimize` needs, and the paper's
    closed-form design (eq. 7 on the same knots and strokes) as the reference.

    A liner study (``[design] liner``) has :class:`~helmetopt.optimize.liner_design.LinerDesign`
    designs (``design``, ``spec``, ``closed_form``: the default liner) and ``names``, its
    regions' names (a per-location study's are the batch's locations: :attr:`design_names`).

    ``batch`` is the main scenario; ``scenarios`` the named ones that an objective term
    or a constraint reads (drop certification by default). The optimiser evaluates
    them together: pass :attr:`training_batch` to ``optimize``."""

    batch: AbstractImpactBatch
    design: DamperDesign | LinerDesign
    spec: DamperDesign | LinerDesign
    objective: DesignObjective
    constraints: DesignConstraints
    closed_form: DamperDesign | LinerDesign
    scenarios: ScenarioSet = ScenarioSet()
    training: AbstractImpactBatch | None = None
    names: tuple[str, ...] = ()

    @property
    def design_names(self) -> tuple[str, ...]:
        """The names of the design's locations: a liner's regions, else the batch's locations."""
        return self.names or self.batch.location_names

    def drop_dampers(self, design: DamperDesign | LinerDesign) -> DamperDesign:
        """The dampers a drop (certification, the force-stroke plot) falls onto, one per
        :attr:`design_names`: a per-location design's own, a liner's regions each carrying
        its dampers' share of the head (:func:`~helmetopt.optimize.liner_design.drop_design`)."""
        return drop_design(design, liner_share(self.batch))

    @property
    def training_batch(self) -> AbstractImpactBatch:
        """The batch the optimiser evaluates: the main one with the named scenarios
        (:func:`training_batch`)."""
        return self.batch if self.training is None else self.training


def liner_share(batch: AbstractImpactBatch):
    """What one damper of a liner batch's liner carries of the head (``A_e / A_engaged``;
    :class:`~helmetopt.scenarios.impactor3d_liner.Liner3DModel`), None for another batch."""
    impactor = getattr(batch, "impactor", None)
    return impactor.share if isinstance(impactor, Liner3DModel) else None


def liner_batch(settings: StudySettings, matrix: TestMatrix, liner: LinerDesign) -> MatrixBatch:
    """The tests of ``matrix`` on the 3-D model with ``liner``'s dampers (its geometry;
    the pads are the design's, put on when it is scored), followed by ``[robust] samples``
    random 3-D strikes of ``[robust] seed`` (:func:`~helmetopt.scenarios.sampling3d.sample_impacts3d`:
    speeds from ``[robust]``'s distribution, points and travels by its ASSUMED draw)."""
    r = settings.robust
    strikes = sample_impacts3d(r.samples, r.seed, Impact3DDistribution(r.distribution())) if r.samples else None
    rows = matrix if strikes is None else with_strikes3d(matrix, strikes)
    model = Liner3DModel.build(rows, liner.elements(*liner_shear()), DESIGN_SHELL, matrix, strikes)
    return MatrixBatch(rows, settings.objective.risk_function, model=model)


def build_batch(settings: StudySettings, liner: LinerDesign | None = None) -> AbstractImpactBatch:
    """The drop batch, or the test matrix (the built-in 24 tests, or the file ``[scenario]
    matrix`` names; followed by ``[robust] samples`` random impacts) the ``[scenario]``
    section names; with ``liner`` (a liner study), the matrix with that liner
    (:func:`liner_batch`)."""
    s, r = settings.scenario, settings.robust
    if s.kind == "matrix":
        matrix = load_test_matrix(s.matrix or None)
        if liner is not None:
            return liner_batch(settings, matrix, liner)
        if r.samples:
            matrix = with_random_impacts(matrix, r.samples, r.seed, r.distribution())
        return MatrixBatch(matrix, settings.objective.risk_function, model=s.model)
    if s.kind != "drop":
        raise InputError(f"unknown [scenario] kind {s.kind!r}; choose one of: drop, matrix")
    return DropBatch(s.head_model(), s.speeds_m_s, s.num_samples, s.rtol, s.atol, s.peak_sharpness)


def named_scenario(
    name: str, named: NamedScenarioSettings, batch: AbstractImpactBatch, limits: dict[str, float]
) -> AbstractScenario:
    """The scenario ``[scenarios.<name>]`` describes, on the main ``batch``'s locations
    (impacts by its model, solver and risk function; ``limits``: its set limits, by
    ``[constraints]`` key)."""
    if named.kind == "drop_certification":
        si, accel = limits.get("severity_index_max"), limits.get("peak_accel_max_g")
        own = {"severity_index_limit": si, "peak_accel_limit_g": accel} if si or accel else {}
        protocol = DropCertification.standard(named.heads, named.speeds_m_s, **own)
        return CertificationScenario(protocol, liner_share(batch))  # a liner: each region's damper, its share
    if named.kind == "random_impacts":
        impacts = sample_impacts(batch.matrix, named.samples, named.seed, named.distribution())
        return ImpactScenario(batch.on(impacts))
    if named.kind != "matrix":
        kinds = ", ".join(NAMED_SCENARIO_KEYS)
        raise InputError(f"config [scenarios.{name}] kind = {named.kind!r}; choose one of: {kinds}")
    other = batch.on(load_test_matrix(named.matrix or None))
    if other.location_names != batch.location_names:
        raise InputError(
            f"config [scenarios.{name}] matrix has locations {', '.join(other.location_names)}; the design's are "
            f"{', '.join(batch.location_names)} (the main matrix's): give a matrix on the same locations"
        )
    return ImpactScenario(other)


def build_scenarios(settings: StudySettings, batch: AbstractImpactBatch) -> ScenarioSet:
    """The named scenarios that an objective term or a set limit reads (only those are
    simulated), in the order of :meth:`~helmetopt.optimize.settings.StudySettings.named_scenarios`."""
    named = settings.named_scenarios()
    used = set(settings.scenario_limits()) | {split_name(term)[0] for term in settings.objective.terms}
    for name in sorted(used - set(named) - {None}):
        raise InputError(
            f"config names scenario {name!r}, which is not defined; the scenarios are: "
            f"{', '.join((settings.main_scenario, *named))} (define it in a [scenarios.{name}] table)"
        )
    limits = settings.scenario_limits()
    return ScenarioSet(
        {name: named_scenario(name, s, batch, limits.get(name, {})) for name, s in named.items() if name in used}
    )


def training_batch(settings: StudySettings, batch: AbstractImpactBatch, scenarios: ScenarioSet) -> AbstractImpactBatch:
    """``batch`` with ``scenarios`` beside it (``batch`` itself without any): random
    impacts over the main matrix's locations join its call (the same draw as
    :func:`named_scenario`'s: impacts ``0 .. samples - 1`` of the seed), the others run
    apart."""
    if not scenarios.scenarios:
        return batch
    joined, rows = batch, []
    impactor = getattr(batch, "impactor", None)
    # A liner batch's random 3-D strikes are its last rows: rows joined after them would
    # be rebuilt as location strikes, so its other random impacts run apart.
    strikes = isinstance(impactor, Liner3DModel) and impactor.first_strike < batch.num_tests
    for name, named in settings.named_scenarios().items():
        if name in scenarios.scenarios and named.kind == "random_impacts" and not strikes:
            matrix = with_random_impacts(joined.matrix, named.samples, named.seed, named.distribution())
            rows.append((name, joined.num_tests, matrix.num_tests))
            joined = batch.on(matrix)
    return ScenarioBatch(batch, scenarios, joined if rows else None, tuple(rows))


def scenario_ceilings(settings: StudySettings, scenarios: ScenarioSet, num_locations: int) -> tuple:
    """The set limits of the named scenarios, as ceilings on their rows."""
    return tuple(
        ScenarioCeiling(name, LIMIT_KEYS[key], scenarios.scenarios[name].num_rows(num_locations), limit)
        for name, limits in settings.scenario_limits().items()
        for key, limit in limits.items()
    )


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
    return closed_form_knot_areas(head_mass_kg, design_settings.hydraulic_constant_N_s2_m2, stroke_m, fractions)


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


def _liner_start(settings: StudySettings, start, region_names) -> tuple[LinerDesign, tuple[str, ...]]:
    """A liner study's starting liner and its regions' names: ``start``'s, else the
    default liner (:func:`~helmetopt.optimize.liner_design.closed_form_liner`) in the
    run's stroke bounds."""
    d = settings.design
    bounds = (d.min_stroke_m, d.max_stroke_m)
    if start is None:
        return closed_form_liner(None, None, bounds, d.num_knots)
    liner = start(load_test_matrix(settings.scenario.matrix or None).location_names, bounds)
    if not isinstance(liner, LinerDesign):
        raise InputError("a liner study ([design] liner = true) starts from a liner: start must return a LinerDesign")
    return liner, tuple(region_names or (f"region{r + 1}" for r in range(liner.num_regions)))


def build_problem(
    settings: StudySettings,
    start: Callable[[tuple[str, ...], tuple[float, float]], DamperDesign | LinerDesign] | None = None,
    region_names: tuple[str, ...] | None = None,
) -> DesignProblem:
    """Batch, starting design, trainable filter and initial-value-scaled objective.

    ``start(location_names, stroke_bounds_m)`` gives the starting design instead of the
    configured one; it is required when the settings name a design file (``[design]
    init``): ``start = read_design(path).starting_design`` (:mod:`helmetopt.io.design`).
    A liner study (``[design] liner``) starts from the default liner, or from the
    :class:`~helmetopt.optimize.liner_design.LinerDesign` that ``start`` returns
    (``LinerDesignFile.starting_liner``, :mod:`helmetopt.io.liner_design`), whose regions
    ``region_names`` names; its closed-form reference is eq. 7 for each of the start's
    regions (:func:`~helmetopt.optimize.liner_design.closed_form_regions`: the default
    liner, for the default start).
    """
    d = settings.design
    names = ()
    if d.liner:
        if start is None and d.init:
            raise InputError(
                f"config [design] init = {d.init!r} names a starting liner: pass "
                "start=helmetopt.io.liner_design.read_liner_design(path).starting_liner to build_problem"
            )
        design, names = _liner_start(settings, start, region_names)
        batch = build_batch(settings, design)
    else:
        batch = build_batch(settings)
        if start is not None:
            design = start(batch.location_names, (d.min_stroke_m, d.max_stroke_m))
        elif d.init:
            raise InputError(
                f"config [design] init = {d.init!r} names a starting design: pass "
                "start=helmetopt.io.design.read_design(path).starting_design to build_problem"
            )
        else:
            design = initial_design(d, batch, design_head_mass_kg(settings.scenario))
    spec = liner_trainable_filter(design, d.train) if d.liner else trainable_filter(design, d.train)
    o = settings.objective
    aggregation = o.aggregation()
    scenarios = build_scenarios(settings, batch)
    training = training_batch(settings, batch, scenarios)
    objective = DesignObjective(o.terms, aggregation.test_weights(batch), aggregation)
    objective.require_computable(training)  # before the slow trace below
    constraints = settings.constraints.build(scenario_ceilings(settings, scenarios, design.num_locations))
    constraints.require_computable(training.metric_names)
    # The optimisation step's own compiled evaluation, so that calibrating compiles
    # nothing the first iteration does not reuse.
    metrics = design_metrics(design, spec, objective, constraints, training)
    objective = objective.calibrated(metrics, design, training)
    if d.liner:  # eq. 7 for each of the start's regions (the default liner, for the default start)
        closed_form = closed_form_regions(design, float(liner_share(batch)), d.num_knots)
    else:
        closed_form = initial_design(
            dataclasses.replace(d, initial="closed_form", per_region=False),
            batch,
            design_head_mass_kg(settings.scenario),
        )
    return DesignProblem(batch, design, spec, objective, constraints, closed_form, scenarios, training, names)
