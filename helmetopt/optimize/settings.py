"""The settings of a design study, one frozen dataclass per concern, as
:func:`~helmetopt.optimize.problem.build_problem` and
:func:`~helmetopt.optimize.study.run_study` consume them.

Each is plain data with its defaults; :mod:`helmetopt.io.config` parses a TOML file's
sections (``[scenario]``, ``[scenarios.<name>]``, ``[design]``, ``[objective]``, ``[constraints]``,
``[robust]``, ``[optimizer]``, ``[output]``) into them and checks every value, so
settings built here by hand are checked only as far as the code that reads them checks.
"""

import dataclasses
import hashlib
import json
from pathlib import Path

from ..constants import IMPACT_MODELS
from ..models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2
from ..scenarios.certification import (
    CERTIFICATION_HEADS,
    CERTIFICATION_SPEEDS_M_S,
    SEVERITY_INDEX_LIMIT,
    DropCertification,
)
from ..scenarios.sampling import ImpactDistribution
from ..scenarios.settings import ScenarioSettings
from .constraints import LIMIT_KEYS, DesignConstraints
from .loop import OptimizerSettings
from .objectives import AGGREGATIONS, AbstractAggregation


@dataclasses.dataclass(frozen=True)
class DesignSettings:
    """The starting design and its bounds.

    ``near_constant``: areas ``A_0 exp(-taper s/D)`` on the knots, with ``A_0`` (or
    ``initial_area_m2``) the constant area that stops a rigid head of the scenario's mass
    at ``initial_stop_fraction`` of the stroke, and the last knot at
    ``floor_fraction * A_0``. ``closed_form``: paper eq. 7 sampled at the knots.
    ``per_region``: one schedule and k_h per location instead of one for the helmet.
    ``train``: the parameter groups the optimiser may change.
    ``init``: a design file (``design.json`` of an earlier run, or any file
    :func:`helmetopt.io.design.read_design` reads) to start from instead; its knots,
    regions, k_h, areas and strokes replace ``num_knots``, ``initial``,
    ``initial_area_m2``, ``initial_stop_fraction``, ``taper``, ``floor_fraction``,
    ``hydraulic_constant_N_s2_m2``, ``initial_stroke_m`` and ``per_region``, and its
    strokes must lie inside the bounds. ``helmetopt optimize --init FILE`` sets it.
    ``liner``: optimise one helmet, a liner of dampers at positions on the head
    (:class:`~helmetopt.optimize.liner_design.LinerDesign`; matrix scenario, 3-D model
    only): every region's schedule and stroke over every test, each test loading the
    dampers its geometry presses; the start is the default liner
    (:func:`~helmetopt.optimize.liner_design.closed_form_liner` on ``num_knots`` knots)
    or ``init``'s liner (a per-location design maps onto the default layout), and its
    stroke bounds default to the default liner's, 30-45 mm
    (docs/model.md section 16.9). ``helmetopt optimize --liner`` sets it, and so does an
    ``init`` that is a liner design.
    """

    num_knots: int = 8
    initial: str = "closed_form"
    initial_area_m2: float = 0.0
    initial_stop_fraction: float = 0.8
    taper: float = 1.0
    floor_fraction: float = 0.02
    hydraulic_constant_N_s2_m2: float = DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2
    min_stroke_m: float = 0.035
    max_stroke_m: float = 0.040
    initial_stroke_m: float = 0.0
    per_region: bool = False
    train: tuple[str, ...] = ("schedule", "area_scale", "stroke")
    init: str = ""
    liner: bool = False


DEFAULT_OBJECTIVE_TERMS = {"expected_concussions": 1.0, "damage": 4.0, "combined_metric": 1.0, "hic15": 1.0}
"""The main job's objective, a product decision (README, *The default objective*):
expected concussions (Rowson 2012, rotational acceleration), mean DAMAGE (the NFL's
strain predictor), the paper's Combined Metric and mean HIC15, each scaled by its
closed-form value. DAMAGE weighs 4 because it is the hardest headline measure to move;
HIC15 is there because without it the rotational terms buy their gains with a little
HIC15, and the HIC15 risk function would rise above the closed form's (docs/model.md
section 14 gives the measured trade-offs)."""


@dataclasses.dataclass(frozen=True)
class ObjectiveSettings:
    """``terms``: objective name -> weight; ``"<scenario>.<term>"`` reads a named
    scenario (:class:`NamedScenarioSettings`), a plain term (or one prefixed with
    :attr:`StudySettings.main_scenario`) the main one. ``aggregate``: mean, worst (smooth max with
    ``worst_case_sharpness``) or exposure (mean weighted by ``location_weights`` [one per
    location] times ``speed_weights`` [one per distinct speed, increasing]).
    ``risk_function``: the risk curve of ``expected_concussions`` (matrix only)."""

    terms: dict[str, float] = dataclasses.field(default_factory=lambda: dict(DEFAULT_OBJECTIVE_TERMS))
    aggregate: str = "mean"
    risk_function: str = "rowson2012_rotational"
    worst_case_sharpness: float = 50.0
    location_weights: tuple[float, ...] = ()
    speed_weights: tuple[float, ...] = ()

    def aggregation(self) -> AbstractAggregation:
        """The aggregation ``aggregate`` names, with these options (the one place the
        name is parsed)."""
        return AGGREGATIONS[self.aggregate].from_options(
            worst_case_sharpness=self.worst_case_sharpness,
            location_weights=self.location_weights,
            speed_weights=self.speed_weights,
        )


@dataclasses.dataclass(frozen=True)
class ConstraintSettings:
    """Limits on the design; 0 switches one off. ``hic15_max``: HIC15 ceiling on every
    training impact; ``peak_force_max_N``: ceiling on the peak force on the head [N];
    ``min_orifice_area_mm2``: smallest orifice area a machinist can make [mm^2], on
    every region's schedule; ``mps95_max``: ceiling on the brain strain MPS95 of every
    training impact (the KTH-trained network; matrix only); drop certification (matrix
    only, on by default; :mod:`helmetopt.scenarios.certification`): every location's
    damper dropped on by each of ``certification_heads`` at each of
    ``certification_speeds_m_s`` must keep its Gadd Severity Index within
    ``certification_severity_index_max`` and, if > 0, its peak acceleration within
    ``certification_peak_accel_max_g`` [g] (both 0: certification off);
    ``solver_margin``: how far inside the ceilings training keeps them (relative), to
    cover the optimiser's solver against the reporting one
    (:mod:`helmetopt.optimize.constraints`). The stroke bounds are ``[design]
    min_stroke_m`` and ``max_stroke_m``."""

    hic15_max: float = 0.0
    peak_force_max_N: float = 0.0
    min_orifice_area_mm2: float = 0.0
    mps95_max: float = 0.0
    certification_severity_index_max: float = SEVERITY_INDEX_LIMIT
    certification_peak_accel_max_g: float = 0.0
    certification_heads: tuple[str, ...] = CERTIFICATION_HEADS
    certification_speeds_m_s: tuple[float, ...] = CERTIFICATION_SPEEDS_M_S
    solver_margin: float = DesignConstraints.solver_margin
    scenario_limits: dict[str, float] = dataclasses.field(default_factory=dict)
    """``<scenario>.<key>`` -> limit, a ceiling on a named scenario's rows (``key`` one of
    :data:`~helmetopt.optimize.constraints.LIMIT_KEYS`; 0: off): the TOML's quoted keys,
    ``"certification.severity_index_max" = 1200``."""

    def build(self, scenario_ceilings: tuple = ()) -> DesignConstraints:
        """The constraints, with the named scenarios' ``scenario_ceilings`` (they need
        the scenarios' rows: :func:`~helmetopt.optimize.problem.scenario_ceilings`)."""
        return DesignConstraints(
            scenario_ceilings=scenario_ceilings,
            hic15_ceiling=self.hic15_max or None,
            peak_force_ceiling_N=self.peak_force_max_N or None,
            min_orifice_area_m2=self.min_orifice_area_mm2 * 1e-6 or None,
            mps95_ceiling=self.mps95_max or None,
            solver_margin=self.solver_margin,
        )


_DISTRIBUTION = ImpactDistribution()


@dataclasses.dataclass(frozen=True, kw_only=True)
class _ImpactDistributionKeys:
    """The four keys of a random-impact distribution (:class:`ImpactDistribution`)."""

    median_speed_m_s: float = _DISTRIBUTION.median_speed_m_s
    log_speed_sd: float = _DISTRIBUTION.log_speed_sd
    min_speed_m_s: float = _DISTRIBUTION.min_speed_m_s
    max_speed_m_s: float = _DISTRIBUTION.max_speed_m_s

    def distribution(self) -> ImpactDistribution:
        return ImpactDistribution(self.median_speed_m_s, self.log_speed_sd, self.min_speed_m_s, self.max_speed_m_s)


NAMED_SCENARIO_KEYS = {
    "matrix": ("kind", "matrix"),
    "drop_certification": ("kind", "heads", "speeds_m_s"),
    "random_impacts": ("kind", "samples", "seed", "median_speed_m_s", "log_speed_sd", "min_speed_m_s", "max_speed_m_s"),
}
"""Named scenario kind -> the ``[scenarios.<name>]`` keys it reads (others are refused)."""
MAIN_SCENARIO_NAMES = {"matrix": "nfl", "drop": "drop"}
"""``[scenario] kind`` -> the main scenario's name (its terms and limits may be written
plain or with this prefix)."""
DEFAULT_CERTIFICATION = "certification"
"""The name of the drop certification that ``[constraints] certification_*`` set."""


@dataclasses.dataclass(frozen=True)
class NamedScenarioSettings(_ImpactDistributionKeys):
    """One ``[scenarios.<name>]`` table: a protocol scored beside the main scenario
    (matrix studies only). ``drop_certification``: each of ``heads`` dropped at each of
    ``speeds_m_s`` [m/s] onto every location's damper (its pass limits are
    ``[constraints] "<name>.severity_index_max"`` and ``"<name>.peak_accel_max_g"``).
    ``random_impacts``: ``samples`` impacts drawn with ``seed`` over the main matrix's
    locations, speeds log-normal with ``median_speed_m_s`` and ``log_speed_sd`` truncated
    to ``[min_speed_m_s, max_speed_m_s]`` (:mod:`helmetopt.scenarios.sampling`).
    ``matrix``: the test-matrix file ``matrix`` (the built-in NFL matrix if empty), with
    the main matrix's locations. Each kind reads only its keys
    (:data:`NAMED_SCENARIO_KEYS`)."""

    kind: str = "drop_certification"
    matrix: str = ""
    heads: tuple[str, ...] = CERTIFICATION_HEADS
    speeds_m_s: tuple[float, ...] = CERTIFICATION_SPEEDS_M_S
    samples: int = 64
    seed: int = 3

    def as_table(self) -> dict:
        """The keys its kind reads, as a TOML table gives them."""
        return {key: getattr(self, key) for key in NAMED_SCENARIO_KEYS.get(self.kind, ("kind",))}


@dataclasses.dataclass(frozen=True)
class RobustSettings(_ImpactDistributionKeys):
    """Impacts beyond the 24 tests (matrix scenario only). ``samples`` random impacts,
    drawn with ``seed`` from the sweep's distribution (log-normal speed with
    ``median_speed_m_s`` and ``log_speed_sd``, truncated to ``[min_speed_m_s,
    max_speed_m_s]``; locations uniform; :mod:`helmetopt.scenarios.sampling`), join the
    training set (0: train on the 24 tests only). ``validation_samples`` impacts drawn
    with ``validation_seed`` (another seed, so none is a training impact) score the
    optimised and the closed-form designs after the run (0: no validation; a drop
    study has none)."""

    samples: int = 0
    seed: int = 1
    validation_samples: int = 1200
    validation_seed: int = 2


@dataclasses.dataclass(frozen=True)
class OutputSettings:
    """``checkpoint``: save and resume ``checkpoint.npz`` in the output directory;
    ``plots``: write the PNG figures; ``compare_helmets``: report the conventional
    helmets (foam, cone, air, beam) beside the design on the matrix (each compiles its
    program on a machine's first run, about 35 s, then its scores are kept)."""

    checkpoint: bool = True
    plots: bool = True
    compare_helmets: bool = True


MAX_HASHED_BYTES = 64 * 2**20
"""Largest starting-design or matrix file whose contents the fingerprint hashes [bytes]
(the readers refuse larger ones)."""

RESUMABLE_KEYS = ("adam_iterations", "lbfgs_iterations", "log_every", "checkpoint_every")
"""``[optimizer]`` keys that a resumed run may change: they say how far to run and how
often to report, not where the run goes."""


@dataclasses.dataclass(frozen=True)
class StudySettings:
    """Everything a design study reads, by section."""

    scenario: ScenarioSettings = ScenarioSettings()
    scenarios: dict[str, NamedScenarioSettings] = dataclasses.field(default_factory=dict)
    design: DesignSettings = DesignSettings()
    objective: ObjectiveSettings = ObjectiveSettings()
    constraints: ConstraintSettings = ConstraintSettings()
    robust: RobustSettings = RobustSettings()
    optimizer: OptimizerSettings = OptimizerSettings()
    output: OutputSettings = OutputSettings()

    def as_dict(self) -> dict:
        table = dataclasses.asdict(self)
        table["scenarios"] = {name: scenario.as_table() for name, scenario in self.scenarios.items()}
        return table

    @property
    def main_scenario(self) -> str:
        """The main scenario's name (``nfl`` for the matrix, ``drop``)."""
        return MAIN_SCENARIO_NAMES.get(self.scenario.kind, self.scenario.kind)

    def named_scenarios(self) -> dict[str, NamedScenarioSettings]:
        """Every named scenario beside the main one: ``[scenarios.<name>]``, and for the
        matrix the drop certification of ``[constraints] certification_heads`` and
        ``certification_speeds_m_s`` named :data:`DEFAULT_CERTIFICATION` unless a
        ``[scenarios.certification]`` table replaces it."""
        c = self.constraints
        named = {}
        if self.scenario.kind == "matrix":
            named[DEFAULT_CERTIFICATION] = NamedScenarioSettings(
                "drop_certification", heads=c.certification_heads, speeds_m_s=c.certification_speeds_m_s
            )
        return named | dict(self.scenarios)

    def scenario_limits(self) -> dict[str, dict[str, float]]:
        """Named scenario -> its set limits (``LIMIT_KEYS`` key -> limit, none 0): the
        quoted ``[constraints]`` keys, and ``certification_severity_index_max`` and
        ``certification_peak_accel_max_g`` as the default certification's."""
        c = self.constraints
        flat = {}
        if DEFAULT_CERTIFICATION in self.named_scenarios():
            flat[f"{DEFAULT_CERTIFICATION}.severity_index_max"] = c.certification_severity_index_max
            flat[f"{DEFAULT_CERTIFICATION}.peak_accel_max_g"] = c.certification_peak_accel_max_g
        limits: dict[str, dict[str, float]] = {}
        for key, value in (flat | c.scenario_limits).items():
            scenario, _, limit = key.partition(".")
            if value and limit in LIMIT_KEYS:
                limits.setdefault(scenario, {})[limit] = value
        return limits

    def certification(self) -> DropCertification | None:
        """The drop certification the constraints hold the design to, with their limits:
        the first drop-certification scenario given a Severity Index or peak-acceleration
        limit (None if none is)."""
        limits = self.scenario_limits()
        for name, scenario in self.named_scenarios().items():
            mine = limits.get(name, {})
            si, accel = mine.get("severity_index_max"), mine.get("peak_accel_max_g")
            if scenario.kind == "drop_certification" and (si or accel):
                return DropCertification.standard(
                    scenario.heads, scenario.speeds_m_s, severity_index_limit=si, peak_accel_limit_g=accel
                )
        return None

    def fingerprint(self) -> str:
        """Hash of everything that changes the path of the optimisation: not the output
        options, and not the iteration counts or the log and checkpoint periods
        (:data:`RESUMABLE_KEYS`), so that a checkpoint can be resumed with more
        iterations (see :mod:`helmetopt.optimize.loop`). It hashes the section and key
        names and values, not the class names, so the same settings keep their
        fingerprint however the classes are named."""
        relevant = {k: v for k, v in self.as_dict().items() if k != "output"}
        # A study without named scenarios keeps the fingerprint it had before they existed.
        if not relevant["scenarios"]:
            del relevant["scenarios"]
        if not relevant["constraints"]["scenario_limits"]:
            del relevant["constraints"]["scenario_limits"]
        # A per-location study keeps the fingerprint it had before liner designs existed.
        if not relevant["design"]["liner"]:
            del relevant["design"]["liner"]
        # A planar study keeps the fingerprint it had before the 3-D model existed.
        if relevant["scenario"].get("model") == IMPACT_MODELS[0]:
            del relevant["scenario"]["model"]
        relevant["optimizer"] = {k: v for k, v in relevant["optimizer"].items() if k not in RESUMABLE_KEYS}
        # The starting design's and the test matrix's contents, not only their file names.
        files = {"init_sha256": self.design.init, "matrix_sha256": self.scenario.matrix}
        named = self.scenarios.items()
        files |= {f"scenarios.{name}.matrix_sha256": s.matrix for name, s in named if s.kind == "matrix"}
        for key, path in files.items():
            if path:
                # Only a regular file of a bounded size is hashed: "/dev/zero" would never end.
                try:
                    readable = Path(path).is_file() and Path(path).stat().st_size <= MAX_HASHED_BYTES
                    relevant[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest() if readable else None
                except (OSError, ValueError):
                    relevant[key] = None
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]
