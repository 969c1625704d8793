"""TOML configuration of ``helmetopt optimize``: every option, its default, and checks.

Sections ``[scenario]``, ``[design]``, ``[objective]``, ``[constraints]``, ``[robust]``,
``[optimizer]``, ``[output]``; a missing key takes the default below. Any bad entry (unknown key, wrong type, D_min >
D_max, non-positive area, unknown objective) raises a one-line
:class:`~helmetopt._validate.InputError` that names the key.
"""

import dataclasses
import hashlib
import json
import math
import tomllib
import typing
from pathlib import Path

from .._plausibility import implausible_config
from .._validate import InputError
from ..constants import PAPER_SPEEDS_M_S
from ..metrics.risk import RISK_FUNCTIONS
from ..models.head import HEADS, HYBRID_III_HEAD_MASS_KG
from ..models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2
from ..optimize.constraints import DesignConstraints
from ..optimize.loop import OptimizerSettings
from ..optimize.objectives import AGGREGATIONS, TERMS, AbstractAggregation, Exposure
from ..optimize.parameters import TRAINABLE_GROUPS
from ..optimize.problem import scenario_head
from ..scenarios.certification import (
    CERTIFICATION_HEADS,
    CERTIFICATION_SPEEDS_M_S,
    SEVERITY_INDEX_LIMIT,
    DropCertification,
)
from ..scenarios.drop import TRAINING_DROP_SETTINGS
from ..scenarios.sampling import ImpactDistribution

SCENARIOS = ("drop", "matrix")
SCENARIO_KEYS = {
    "drop": ("kind", "head", "rigid_mass_kg", "speeds_m_s", "num_samples", "rtol", "atol", "peak_sharpness"),
    "matrix": ("kind", "matrix"),
}
"""Scenario kind -> the ``[scenario]`` keys it reads; a config that gives another is
refused, never ignored (the matrix reads its speeds, heads and solver from its file and
the matrix solvers)."""
CERTIFICATION_KEYS = (
    "certification_severity_index_max",
    "certification_peak_accel_max_g",
    "certification_heads",
    "certification_speeds_m_s",
)
MATRIX_ONLY = {"robust": None, "objective": ("risk_function",), "constraints": CERTIFICATION_KEYS}
"""Keys only the matrix scenario reads, by section (None: the whole section)."""
INITIAL_SCHEDULES = ("near_constant", "closed_form")


@dataclasses.dataclass(frozen=True)
class ScenarioConfig:
    """Which impacts score the design. ``matrix``: the 24-test NFL linear-impactor
    matrix (8 locations x 3 speeds, THIM head), or the test-matrix file ``matrix``
    names (the layout of ``helmetopt/data/nfl_test_matrix.toml``; a relative path is
    taken from the config file's folder; ``optimize --matrix`` sets it). ``drop``:
    ``head`` (of ``rigid_mass_kg`` when rigid) at each speed [m/s] onto the pad backed by
    a rigid wall; ``num_samples``, ``rtol``, ``atol`` go to its solver;
    ``peak_sharpness`` is the smooth peak force's sharpness. A key of the other kind is
    refused (:data:`SCENARIO_KEYS`): the matrix's speeds are its file's."""

    kind: str = "matrix"
    matrix: str = ""
    head: str = "thim-ap"
    rigid_mass_kg: float = HYBRID_III_HEAD_MASS_KG
    speeds_m_s: tuple[float, ...] = PAPER_SPEEDS_M_S
    num_samples: int = TRAINING_DROP_SETTINGS.num_samples
    rtol: float = TRAINING_DROP_SETTINGS.rtol
    atol: float = TRAINING_DROP_SETTINGS.atol
    peak_sharpness: float = 200.0


@dataclasses.dataclass(frozen=True)
class DesignConfig:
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


DEFAULT_OBJECTIVE_TERMS = {"expected_concussions": 1.0, "damage": 4.0, "combined_metric": 1.0, "hic15": 1.0}
"""The main job's objective, a product decision (README, *The default objective*):
expected concussions (Rowson 2012, rotational acceleration), mean DAMAGE (the NFL's
strain predictor), the paper's Combined Metric and mean HIC15, each scaled by its
closed-form value. DAMAGE weighs 4 because it is the hardest headline measure to move;
HIC15 is there because without it the rotational terms buy their gains with a little
HIC15, and the HIC15 risk function would rise above the closed form's (docs/model.md
section 14 gives the measured trade-offs)."""


@dataclasses.dataclass(frozen=True)
class ObjectiveConfig:
    """``terms``: objective name -> weight. ``aggregate``: mean, worst (smooth max with
    ``worst_case_sharpness``) or exposure (mean weighted by ``location_weights`` [one per
    location] times ``speed_weights`` [one per distinct speed, increasing]).
    ``risk_function``: the risk curve of ``expected_concussions`` (matrix only)."""

    terms: dict = dataclasses.field(default_factory=lambda: dict(DEFAULT_OBJECTIVE_TERMS))
    aggregate: str = "mean"
    risk_function: str = "rowson2012_rotational"
    worst_case_sharpness: float = 50.0
    location_weights: tuple[float, ...] = ()
    speed_weights: tuple[float, ...] = ()

    def aggregation(self) -> AbstractAggregation:
        """The aggregation ``aggregate`` names, with this section's options (the one
        place the name is parsed)."""
        return AGGREGATIONS[self.aggregate].from_config(self)


@dataclasses.dataclass(frozen=True)
class ConstraintsConfig:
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

    def certification(self, scenario_kind: str) -> DropCertification | None:
        """The drop-certification protocol these keys give (the matrix scenario only: a
        drop study is a certification drop already)."""
        if scenario_kind != "matrix" or not (
            self.certification_severity_index_max or self.certification_peak_accel_max_g
        ):
            return None
        return DropCertification.standard(
            self.certification_heads,
            self.certification_speeds_m_s,
            severity_index_limit=self.certification_severity_index_max or None,
            peak_accel_limit_g=self.certification_peak_accel_max_g or None,
        )

    def build(self, scenario_kind: str = "matrix") -> DesignConstraints:
        return DesignConstraints(
            hic15_ceiling=self.hic15_max or None,
            peak_force_ceiling_N=self.peak_force_max_N or None,
            min_orifice_area_m2=self.min_orifice_area_mm2 * 1e-6 or None,
            mps95_ceiling=self.mps95_max or None,
            certification=self.certification(scenario_kind),
            solver_margin=self.solver_margin,
        )


_DISTRIBUTION = ImpactDistribution()


@dataclasses.dataclass(frozen=True)
class RobustConfig:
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
    median_speed_m_s: float = _DISTRIBUTION.median_speed_m_s
    log_speed_sd: float = _DISTRIBUTION.log_speed_sd
    min_speed_m_s: float = _DISTRIBUTION.min_speed_m_s
    max_speed_m_s: float = _DISTRIBUTION.max_speed_m_s

    def distribution(self) -> ImpactDistribution:
        return ImpactDistribution(self.median_speed_m_s, self.log_speed_sd, self.min_speed_m_s, self.max_speed_m_s)


@dataclasses.dataclass(frozen=True)
class OutputConfig:
    """``checkpoint``: save and resume ``checkpoint.npz`` in the output directory;
    ``plots``: write the PNG figures; ``compare_helmets``: report the conventional
    helmets (foam, cone, air, beam) beside the design on the matrix (each compiles its
    program on a machine's first run, about 35 s, then loads it)."""

    checkpoint: bool = True
    plots: bool = True
    compare_helmets: bool = True


@dataclasses.dataclass(frozen=True)
class Config:
    scenario: ScenarioConfig = ScenarioConfig()
    design: DesignConfig = DesignConfig()
    objective: ObjectiveConfig = ObjectiveConfig()
    constraints: ConstraintsConfig = ConstraintsConfig()
    robust: RobustConfig = RobustConfig()
    optimizer: OptimizerSettings = OptimizerSettings()
    output: OutputConfig = OutputConfig()

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def fingerprint(self) -> str:
        """Hash of everything that changes the path of the optimisation: not the output
        options, and not the iteration counts or the log and checkpoint periods
        (:data:`RESUMABLE_KEYS`), so that a checkpoint can be resumed with more
        iterations (see :mod:`helmetopt.optimize.loop`)."""
        relevant = {k: v for k, v in self.as_dict().items() if k != "output"}
        relevant["optimizer"] = {k: v for k, v in relevant["optimizer"].items() if k not in RESUMABLE_KEYS}
        # The starting design's and the test matrix's contents, not only their file names.
        for key, path in (("init_sha256", self.design.init), ("matrix_sha256", self.scenario.matrix)):
            if path:
                try:
                    relevant[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
                except OSError:
                    relevant[key] = None
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]


MAX_KNOTS = 64
"""Most knots of an orifice schedule: far more than a smooth monotone schedule needs,
and each adds a trained parameter per region."""
MAX_SAMPLES = 100_000
"""Most output samples of an adaptive drop (memory grows with them)."""
MAX_ITERATIONS = 10**7
"""Most optimiser iterations (days of compute at the default problem size)."""

RESUMABLE_KEYS = ("adam_iterations", "lbfgs_iterations", "log_every", "checkpoint_every")
"""``[optimizer]`` keys that a resumed run may change: they say how far to run and how
often to report, not where the run goes."""


def _coerce(key: str, value, kind):
    """``value`` as the field type ``kind``, or an error naming ``key``."""
    origin = typing.get_origin(kind)
    if origin is tuple:
        if not isinstance(value, list):
            raise InputError(f"config {key} must be a list, got {value!r}")
        item = typing.get_args(kind)[0]
        return tuple(_coerce(f"{key}[{i}]", v, item) for i, v in enumerate(value))
    if kind is dict:
        if not isinstance(value, dict):
            raise InputError(f"config {key} must be a table, e.g. {{name = 1.0}}, got {value!r}")
        return {name: _coerce(f"{key}.{name}", weight, float) for name, weight in value.items()}
    if kind is bool:
        if not isinstance(value, bool):
            raise InputError(f"config {key} must be true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"config {key} must be an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"config {key} must be a finite number, got {value!r}")
        return float(value)
    if not isinstance(value, str):
        raise InputError(f"config {key} must be a string, got {value!r}")
    return value


def _section_values(cls, name: str, table) -> dict:
    if not isinstance(table, dict):
        raise InputError(f"config [{name}] must be a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    for key in table:
        if key not in fields:
            raise InputError(f"unknown config key [{name}] {key}; allowed: {', '.join(fields)}")
    return {key: _coerce(f"[{name}] {key}", value, hints[key]) for key, value in table.items()}


def _require(condition: bool, key: str, message: str) -> None:
    if not condition:
        raise InputError(f"config {key} {message}")


def _choice(key: str, value, allowed) -> None:
    _require(value in allowed, key, f"is {value!r}; choose one of: {', '.join(allowed)}")


def validate(config: Config) -> Config:
    """Check ranges and choices; return ``config`` unchanged if all is well."""
    s, d, o, p = config.scenario, config.design, config.objective, config.optimizer
    _choice("[scenario] kind", s.kind, SCENARIOS)
    _choice("[scenario] head", s.head, HEADS)
    for i, head in enumerate(config.constraints.certification_heads):
        _choice(f"[constraints] certification_heads[{i}]", head, HEADS)
    _require(
        len(config.constraints.certification_heads) > 0,
        "[constraints] certification_heads",
        'needs at least one head, e.g. ["rigid"] (switch certification off with certification_severity_index_max = 0)',
    )
    for i, speed in enumerate(config.constraints.certification_speeds_m_s):
        _require(speed > 0, f"[constraints] certification_speeds_m_s[{i}]", f"must be > 0 m/s, got {speed}")
    _require(
        len(config.constraints.certification_speeds_m_s) > 0,
        "[constraints] certification_speeds_m_s",
        "needs at least one speed [m/s]",
    )
    for key in ("rigid_mass_kg", "rtol", "atol", "peak_sharpness"):
        _require(getattr(s, key) > 0, f"[scenario] {key}", f"must be > 0, got {getattr(s, key)}")
    _require(
        len(s.speeds_m_s) > 0 and min(s.speeds_m_s) > 0,
        "[scenario] speeds_m_s",
        f"must be speeds > 0 [m/s], got {list(s.speeds_m_s)}",
    )
    _require(
        64 <= s.num_samples <= MAX_SAMPLES,
        "[scenario] num_samples",
        f"must be in 64..{MAX_SAMPLES}, got {s.num_samples}",
    )
    _require(3 <= d.num_knots <= MAX_KNOTS, "[design] num_knots", f"must be in 3..{MAX_KNOTS}, got {d.num_knots}")
    _choice("[design] initial", d.initial, INITIAL_SCHEDULES)
    _require(
        d.initial_area_m2 >= 0,
        "[design] initial_area_m2",
        f"must be an area > 0 [m^2] (or 0 for automatic), got {d.initial_area_m2}",
    )
    _require(
        0 < d.floor_fraction < 1, "[design] floor_fraction", f"must be an area ratio in (0, 1), got {d.floor_fraction}"
    )
    _require(
        0 < d.initial_stop_fraction <= 1,
        "[design] initial_stop_fraction",
        f"must be in (0, 1], got {d.initial_stop_fraction}",
    )
    _require(d.taper > 0, "[design] taper", f"must be > 0 (areas strictly decrease), got {d.taper}")
    _require(
        d.hydraulic_constant_N_s2_m2 > 0,
        "[design] hydraulic_constant_N_s2_m2",
        f"must be > 0, got {d.hydraulic_constant_N_s2_m2}",
    )
    _require(d.min_stroke_m > 0, "[design] min_stroke_m", f"must be > 0 [m], got {d.min_stroke_m}")
    for key, message in implausible_config(config):  # unit slips, e.g. a stroke in mm
        _require(False, key, message)
    _require(
        d.min_stroke_m <= d.max_stroke_m,
        "[design] min_stroke_m",
        f"= {d.min_stroke_m} exceeds max_stroke_m = {d.max_stroke_m}; give D_min <= D_max [m]",
    )
    if d.initial_stroke_m:
        _require(
            d.min_stroke_m < d.initial_stroke_m < d.max_stroke_m or d.min_stroke_m == d.max_stroke_m,
            "[design] initial_stroke_m",
            f"= {d.initial_stroke_m} must lie strictly inside [min_stroke_m, max_stroke_m]",
        )
    for group in d.train:
        _choice("[design] train", group, TRAINABLE_GROUPS)
    _require(len(o.terms) > 0, "[objective] terms", "is empty; give at least one, e.g. {relative_displacement = 1.0}")
    for name, weight in o.terms.items():
        _choice("[objective] terms", name, TERMS)
        _require(weight >= 0, f"[objective] terms.{name}", f"weight must be >= 0, got {weight}")
    _choice("[objective] aggregate", o.aggregate, AGGREGATIONS)
    _choice("[objective] risk_function", o.risk_function, RISK_FUNCTIONS)
    _require(
        o.worst_case_sharpness > 0, "[objective] worst_case_sharpness", f"must be > 0, got {o.worst_case_sharpness}"
    )
    if isinstance(o.aggregation(), Exposure) and not s.matrix:  # a matrix file's speeds: checked on its batch
        speeds = len(set(s.speeds_m_s))
        _require(
            len(o.speed_weights) == speeds,
            "[objective] speed_weights",
            f"needs one weight per distinct speed ({speeds}), got {len(o.speed_weights)}",
        )
    for key in ("location_weights", "speed_weights"):
        _require(all(w >= 0 for w in getattr(o, key)), f"[objective] {key}", "weights must be >= 0")
    c, r = config.constraints, config.robust
    for key in (
        "hic15_max",
        "peak_force_max_N",
        "min_orifice_area_mm2",
        "mps95_max",
        "certification_severity_index_max",
        "certification_peak_accel_max_g",
    ):
        _require(getattr(c, key) >= 0, f"[constraints] {key}", f"must be >= 0 (0: off), got {getattr(c, key)}")
    _require(0 <= c.solver_margin < 0.5, "[constraints] solver_margin", f"must be in [0, 0.5), got {c.solver_margin}")
    if s.kind == "drop" and c.peak_force_max_N:
        # A force F stops a mass m from v within D only if F D >= m v^2 / 2, whatever the damper.
        needed = design_energy_force_N(s, d)
        _require(
            c.peak_force_max_N >= needed,
            "[constraints] peak_force_max_N",
            f"= {c.peak_force_max_N:g} N cannot stop the {s.head} head from {max(s.speeds_m_s):g} m/s within "
            f"max_stroke_m = {d.max_stroke_m:g} m: any damper needs at least m v^2 / (2 D) = {needed:.4g} N; "
            "raise the ceiling or the stroke",
        )
    for key in ("samples", "validation_samples"):
        _require(getattr(r, key) >= 0, f"[robust] {key}", f"must be >= 0, got {getattr(r, key)}")
    _require(
        s.kind == "matrix" or r.samples == 0,
        "[robust] samples",
        f"= {r.samples} needs the matrix scenario (random impacts are drawn over its locations); set it to 0",
    )
    _require(
        r.samples == 0 or r.seed != r.validation_seed,
        "[robust] validation_seed",
        f"= {r.validation_seed} equals seed: the held-out set must be drawn with another seed",
    )
    for key in ("median_speed_m_s", "log_speed_sd", "min_speed_m_s", "max_speed_m_s"):
        _require(getattr(r, key) > 0, f"[robust] {key}", f"must be > 0, got {getattr(r, key)}")
    _require(
        r.min_speed_m_s < r.max_speed_m_s,
        "[robust] min_speed_m_s",
        f"= {r.min_speed_m_s} must be below max_speed_m_s = {r.max_speed_m_s} [m/s]",
    )
    for key in ("adam_iterations", "lbfgs_iterations", "warmup_iterations"):
        value = getattr(p, key)
        _require(0 <= value <= MAX_ITERATIONS, f"[optimizer] {key}", f"must be in 0..{MAX_ITERATIONS}, got {value}")
    for key in (
        "learning_rate",
        "final_learning_fraction",
        "tolerance",
        "patience",
        "log_every",
        "checkpoint_every",
        "constraint_penalty",
        "max_penalty",
        "multiplier_every",
    ):
        _require(getattr(p, key) > 0, f"[optimizer] {key}", f"must be > 0, got {getattr(p, key)}")
    _require(p.penalty_growth >= 1, "[optimizer] penalty_growth", f"must be >= 1, got {p.penalty_growth}")
    return config


def design_energy_force_N(scenario, design) -> float:
    """The least peak force [N] that stops the drop scenario's head from its fastest
    speed within the largest stroke: ``m v^2 / (2 D_max)``, met only by a constant force."""
    mass = float(scenario_head(scenario).total_mass_kg)
    return mass * max(scenario.speeds_m_s) ** 2 / (2 * design.max_stroke_m)


SECTIONS = {
    "scenario": ScenarioConfig,
    "design": DesignConfig,
    "objective": ObjectiveConfig,
    "constraints": ConstraintsConfig,
    "robust": RobustConfig,
    "optimizer": OptimizerSettings,
    "output": OutputConfig,
}


def refuse_inapplicable(table: dict, config: Config) -> None:
    """:class:`InputError` on the first key given in ``table`` (a parsed TOML table) that
    ``config``'s scenario does not read, naming the key, the kind and the keys that
    apply: a key the run would ignore is refused, never ignored."""
    kind = config.scenario.kind
    applies = SCENARIO_KEYS[kind]
    for key in table.get("scenario", {}):
        if key not in applies:
            hint = ' (its speeds are the file\'s: give matrix = "FILE.toml")' if key == "speeds_m_s" else ""
            raise InputError(
                f'config [scenario] {key} does not apply to kind = "{kind}"{hint}; '
                f"the {kind} scenario reads: {', '.join(applies)}"
            )
    scenario = table.get("scenario", {})
    if "rigid_mass_kg" in scenario and config.scenario.head != "rigid":
        raise InputError(
            f'config [scenario] rigid_mass_kg does not apply to head = "{config.scenario.head}" '
            '(THIM heads have their published masses); it applies to head = "rigid"'
        )
    if kind != "matrix":
        for section, keys in MATRIX_ONLY.items():
            for key in table.get(section, {}):
                if keys is None or key in keys:
                    raise InputError(
                        f'config [{section}] {key} does not apply to [scenario] kind = "{kind}"; '
                        f"it applies to the matrix scenario only"
                    )


def config_from_dict(table: dict, folder: Path | None = None) -> Config:
    """A validated :class:`Config` from a parsed TOML table (missing keys: defaults);
    ``[scenario] matrix``, when relative, is taken from ``folder`` (the config file's)."""
    for name in table:
        if name not in SECTIONS:
            raise InputError(f"unknown config section [{name}]; allowed: {', '.join(SECTIONS)}")
    defaults = Config()
    sections = {
        name: dataclasses.replace(getattr(defaults, name), **_section_values(cls, name, table.get(name, {})))
        for name, cls in SECTIONS.items()
    }
    matrix = sections["scenario"].matrix
    if matrix and folder is not None and not Path(matrix).is_absolute():
        sections["scenario"] = dataclasses.replace(sections["scenario"], matrix=str(folder / matrix))
    config = validate(Config(**sections))
    refuse_inapplicable(table, config)
    return config


def load_config(path: Path | None) -> Config:
    """The configuration in the TOML file at ``path``, or the built-in default."""
    if path is None:
        return validate(Config())
    try:
        table = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"config file {path} not found") from None
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"config file {path} is not valid TOML: {error}") from None
    except (OSError, UnicodeDecodeError) as error:
        reason = "not UTF-8 text" if isinstance(error, UnicodeDecodeError) else error.strerror
        raise InputError(f"cannot read config file {path}: {reason}") from None
    return config_from_dict(table, Path(path).parent)
