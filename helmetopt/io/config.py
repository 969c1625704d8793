"""TOML configuration of ``helmetopt optimize``: parsing and checking only.

Sections ``[scenario]``, ``[scenarios.<name>]``, ``[design]``, ``[objective]``,
``[constraints]``, ``[robust]``, ``[optimizer]``, ``[output]``, each parsed into the
settings type of the layer that reads it (:class:`~helmetopt.scenarios.settings.ScenarioSettings`, the others in
:mod:`helmetopt.optimize.settings`, which gives every key's meaning and default), together a
:class:`~helmetopt.optimize.settings.StudySettings`; a missing key takes the default. Any
bad entry (unknown key, wrong type, D_min > D_max, non-positive area, unknown objective)
raises a one-line :class:`~helmetopt._validate.InputError` that names the key.

Named scenarios: an objective term ``"<scenario>.<term>"`` or a ``[constraints]`` key
``"<scenario>.<limit>"`` reads the scenario of that name (a ``[scenarios.<name>]`` table,
or the default ``certification``); prefixed with the main scenario's name (``nfl``) it is
the plain one (:func:`_scenario_prefixed`).
"""

import dataclasses
import math
import typing
from pathlib import Path

from .._plausibility import implausible_config
from .._schema import load_json, load_toml
from .._validate import InputError
from ..constants import IMPACT_MODELS
from ..metrics.risk import RISK_FUNCTIONS
from ..models.head import HEADS
from ..optimize.constraints import LIMIT_KEYS
from ..optimize.liner_design import DEFAULT_STROKE_BOUNDS_M
from ..optimize.objectives import AGGREGATIONS, TERMS, Exposure
from ..optimize.parameters import TRAINABLE_GROUPS
from ..optimize.scenario_set import split_name
from ..optimize.settings import (
    DEFAULT_CERTIFICATION,
    MAIN_SCENARIO_NAMES,
    NAMED_SCENARIO_KEYS,
    DesignSettings,
    NamedScenarioSettings,
    StudySettings,
)
from ..scenarios.settings import ScenarioSettings
from .config_schema import check_config_table, check_settings, refuse_no_op
from .design import MAX_DESIGN_BYTES

SCENARIOS = ("drop", "matrix")
SCENARIO_KEYS = {
    "drop": ("kind", "head", "rigid_mass_kg", "speeds_m_s", "num_samples", "rtol", "atol", "peak_sharpness"),
    "matrix": ("kind", "matrix", "model"),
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
MATRIX_ONLY = {"robust": None, "scenarios": None, "objective": ("risk_function",), "constraints": CERTIFICATION_KEYS}
"""Keys only the matrix scenario reads, by section (None: the whole section)."""
INITIAL_SCHEDULES = ("near_constant", "closed_form")
LINER_MODEL = "3d"
"""The impactor model a liner is optimised on: only the 3-D model has damper positions."""
PER_LOCATION_START_KEYS = (
    "initial",
    "initial_area_m2",
    "initial_stop_fraction",
    "taper",
    "floor_fraction",
    "hydraulic_constant_N_s2_m2",
    "initial_stroke_m",
    "per_region",
)
"""``[design]`` keys that build a per-location start, which a liner does not read (its
start is the default liner or ``init``'s)."""


def _coerce(key: str, value, kind):
    """``value`` as the field type ``kind``, or an error naming ``key``."""
    origin = typing.get_origin(kind)
    if origin is tuple:
        if not isinstance(value, list):
            raise InputError(f"config {key} must be a list, got {value!r}")
        item = typing.get_args(kind)[0]
        return tuple(_coerce(f"{key}[{i}]", v, item) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise InputError(f"config {key} must be a table, e.g. {{name = 1.0}}, got {value!r}")
        return {name: _coerce(f"{key}.{name}", weight, typing.get_args(kind)[1]) for name, weight in value.items()}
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


def validate(config: StudySettings) -> StudySettings:
    """Check ranges (:func:`~helmetopt.io.config_schema.check_settings`, the schema's),
    choices and the relations between keys; return ``config`` unchanged if all is well."""
    check_settings(config)
    s, d, o = config.scenario, config.design, config.objective
    _choice("[scenario] kind", s.kind, SCENARIOS)
    _choice("[scenario] head", s.head, HEADS)
    for i, head in enumerate(config.constraints.certification_heads):
        _choice(f"[constraints] certification_heads[{i}]", head, HEADS)
    _require(
        len(config.constraints.certification_heads) > 0,
        "[constraints] certification_heads",
        'needs at least one head, e.g. ["rigid"] (switch certification off with certification_severity_index_max = 0)',
    )
    _require(
        len(config.constraints.certification_speeds_m_s) > 0,
        "[constraints] certification_speeds_m_s",
        "needs at least one speed [m/s]",
    )
    _require(
        len(s.speeds_m_s) > 0 and min(s.speeds_m_s) > 0,
        "[scenario] speeds_m_s",
        f"must be speeds > 0 [m/s], got {list(s.speeds_m_s)}",
    )
    _choice("[design] initial", d.initial, INITIAL_SCHEDULES)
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
    _validate_named_scenarios(config)
    for name in o.terms:
        _choice("[objective] terms", split_name(name)[1], TERMS)
    _choice("[objective] aggregate", o.aggregate, AGGREGATIONS)
    _choice("[objective] risk_function", o.risk_function, RISK_FUNCTIONS)
    if isinstance(o.aggregation(), Exposure) and not s.matrix:  # a matrix file's speeds: checked on its batch
        speeds = len(set(s.speeds_m_s))
        _require(
            len(o.speed_weights) == speeds,
            "[objective] speed_weights",
            f"needs one weight per distinct speed ({speeds}), got {len(o.speed_weights)}",
        )
    c, r = config.constraints, config.robust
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
    _require(
        s.kind == "matrix" or s.model == IMPACT_MODELS[0],
        "[scenario] model",
        f"= {s.model!r} needs the matrix scenario (the 3-D model simulates the NFL impactor, not a drop); "
        f'use model = {IMPACT_MODELS[0]!r} or kind = "matrix"',
    )
    _require(
        not d.liner or (s.kind == "matrix" and s.model == LINER_MODEL),
        "[design] liner",
        f'= true needs the matrix scenario on the 3-D model (kind = "matrix", model = "{LINER_MODEL}"), got '
        f"kind = {s.kind!r}, model = {s.model!r}",
    )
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
    _require(
        r.min_speed_m_s < r.max_speed_m_s,
        "[robust] min_speed_m_s",
        f"= {r.min_speed_m_s} must be below max_speed_m_s = {r.max_speed_m_s} [m/s]",
    )
    return config


def _known_scenario(key: str, scenario: str | None, config: StudySettings) -> None:
    """A term's or limit's scenario prefix must name a scenario of ``config``."""
    names = (config.main_scenario, *config.named_scenarios())
    if scenario is not None and scenario not in names:
        raise InputError(
            f"config {key} names scenario {scenario!r}, which is not defined; the scenarios are: {', '.join(names)} "
            f"(define it in a [scenarios.{scenario}] table)"
        )


def _validate_named_scenarios(config: StudySettings) -> None:
    """The ``[scenarios.<name>]`` tables' values, and the scenario each term and limit names."""
    r = config.robust
    for name, n in config.scenarios.items():
        key = f"[scenarios.{name}]"
        _require(name.isidentifier(), key, "needs a name of letters, digits and _ (not starting with a digit)")
        _require(name != config.main_scenario, key, "is the main scenario's name ([scenario]); choose another")
        _choice(f"{key} kind", n.kind, NAMED_SCENARIO_KEYS)
        _require(len(n.heads) > 0, f"{key} heads", 'needs at least one head, e.g. ["rigid"]')
        for i, head in enumerate(n.heads):
            _choice(f"{key} heads[{i}]", head, HEADS)
        _require(
            len(n.speeds_m_s) > 0 and min(n.speeds_m_s) > 0,
            f"{key} speeds_m_s",
            f"must be speeds > 0 [m/s], got {list(n.speeds_m_s)}",
        )
        _require(n.samples >= 1, f"{key} samples", f"must be >= 1, got {n.samples}")
        _require(
            n.kind != "random_impacts" or n.seed != r.validation_seed,
            f"{key} seed",
            f"= {n.seed} equals [robust] validation_seed: the held-out set must be drawn with another seed",
        )
        for field in ("median_speed_m_s", "log_speed_sd", "min_speed_m_s", "max_speed_m_s"):
            _require(getattr(n, field) > 0, f"{key} {field}", f"must be > 0, got {getattr(n, field)}")
        _require(
            n.min_speed_m_s < n.max_speed_m_s,
            f"{key} min_speed_m_s",
            f"= {n.min_speed_m_s} must be below max_speed_m_s = {n.max_speed_m_s} [m/s]",
        )
    c = config.constraints
    certification = config.named_scenarios().get(DEFAULT_CERTIFICATION)
    _require(
        certification is None
        or certification.kind == "drop_certification"
        or not (c.certification_severity_index_max or c.certification_peak_accel_max_g),
        f"[scenarios.{DEFAULT_CERTIFICATION}] kind",
        "must be drop_certification while [constraints] certification_severity_index_max or "
        "certification_peak_accel_max_g is set (set them to 0, or name the scenario otherwise)",
    )
    for name in config.objective.terms:
        _known_scenario(f"[objective] terms.{name}", split_name(name)[0], config)
    for key, value in config.constraints.scenario_limits.items():
        scenario, limit = split_name(key)
        _known_scenario(f'[constraints] "{key}"', scenario, config)
        _choice(f'[constraints] "{key}" limit', limit, LIMIT_KEYS)
        _require(value >= 0, f'[constraints] "{key}"', f"must be >= 0 (0: off), got {value}")


def _main_prefixed(key: str, values: dict, main: str | None) -> dict:
    """``values`` (a table of terms or limits) with keys prefixed by the main scenario's
    name ``main`` written plain; one given both ways is refused."""
    out = {}
    for name, value in values.items():
        scenario, plain = split_name(name)
        if scenario == main:
            _require(plain not in values, f'{key} "{name}"', f"is {plain} of the main scenario, given twice")
            name = plain
        out[name] = value
    return out


def _scenario_prefixed(table: dict) -> dict:
    """``table`` with the scenario-prefixed keys sorted out: a term or limit prefixed with
    the main scenario's name is its plain one; a limit prefixed with another's goes to
    ``[constraints] scenario_limits``. One given twice is refused."""
    scenario = table.get("scenario", {})
    kind = scenario.get("kind", "matrix") if isinstance(scenario, dict) else None
    main = MAIN_SCENARIO_NAMES.get(kind) if isinstance(kind, str) else None
    table = dict(table)
    objective = table.get("objective")
    if isinstance(objective, dict) and isinstance(objective.get("terms"), dict):
        table["objective"] = objective | {"terms": _main_prefixed("[objective] terms", objective["terms"], main)}
    constraints = table.get("constraints")
    if isinstance(constraints, dict):
        constraints = _main_prefixed("[constraints]", constraints, main)
        limits = constraints.get("scenario_limits") or {}
        _require(isinstance(limits, dict), "[constraints] scenario_limits", f"must be a table, got {limits!r}")
        limits = dict(limits)
        for key in [k for k in constraints if "." in k]:
            name, plain = split_name(key)
            legacy = f"certification_{plain}"
            _require(
                name != DEFAULT_CERTIFICATION or legacy not in constraints,
                f'[constraints] "{key}"',
                f"sets what {legacy} sets; give one of them",
            )
            limits[key] = constraints.pop(key)
        table["constraints"] = constraints | ({"scenario_limits": limits} if limits else {})
        named = table.get("scenarios")
        for key in ("certification_heads", "certification_speeds_m_s"):
            _require(
                not (isinstance(named, dict) and DEFAULT_CERTIFICATION in named and key in constraints),
                f"[constraints] {key}",
                f"does not apply with a [scenarios.{DEFAULT_CERTIFICATION}] table; give heads and speeds_m_s there",
            )
    return table


def _named_scenario_settings(table, folder: Path | None) -> dict[str, NamedScenarioSettings]:
    """The ``[scenarios.<name>]`` tables; a key the scenario's kind does not read is refused."""
    if not isinstance(table, dict):
        raise InputError(f"config [scenarios] must hold tables, e.g. [scenarios.certification], got {table!r}")
    named = {}
    for name, values in table.items():
        if not isinstance(values, dict) or not isinstance(values.get("kind"), str):
            raise InputError(
                f"config [scenarios.{name}] needs a kind, one of: {', '.join(NAMED_SCENARIO_KEYS)}, got {values!r}"
            )
        scenario = NamedScenarioSettings(**_section_values(NamedScenarioSettings, f"scenarios.{name}", values))
        _choice(f"[scenarios.{name}] kind", scenario.kind, NAMED_SCENARIO_KEYS)
        reads = NAMED_SCENARIO_KEYS[scenario.kind]
        for key in values:
            _require(
                key in reads,
                f"[scenarios.{name}] {key}",
                f'does not apply to kind = "{scenario.kind}"; it reads: {", ".join(reads)}',
            )
        if scenario.matrix and folder is not None and not Path(scenario.matrix).is_absolute():
            scenario = dataclasses.replace(scenario, matrix=str(folder / scenario.matrix))
        named[name] = scenario
    return named


def design_energy_force_N(scenario: ScenarioSettings, design: DesignSettings) -> float:
    """The least peak force [N] that stops the drop scenario's head from its fastest
    speed within the largest stroke: ``m v^2 / (2 D_max)``, met only by a constant force."""
    mass = float(scenario.head_model().total_mass_kg)
    return mass * max(scenario.speeds_m_s) ** 2 / (2 * design.max_stroke_m)


SECTIONS = typing.get_type_hints(StudySettings)
"""Section name -> the settings type it is parsed into: the fields of
:class:`~helmetopt.optimize.settings.StudySettings`, in their order."""


def refuse_inapplicable(table: dict, config: StudySettings) -> None:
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


def _is_liner_file(path: str) -> bool:
    """Whether ``[design] init`` names a liner design (a file that cannot be read is
    left to the design reader, which says why)."""
    from .liner_design import is_liner_record

    try:
        return is_liner_record(load_json(path, "design file", MAX_DESIGN_BYTES))
    except InputError:
        return False


def _liner_table(table: dict, liner: bool) -> dict:
    """``table`` for a liner study (``[design] liner = true``, ``liner``: the command
    line's ``--liner``, or ``[design] init`` naming a liner design): the 3-D model unless
    ``[scenario] model`` says otherwise (refused then), the default liner's stroke bounds
    unless ``[design]`` sets one, and a per-location start's keys refused."""
    design = table.get("design", {})
    if not isinstance(design, dict):
        return table
    init = design.get("init")
    implied = liner or (isinstance(init, str) and bool(init) and _is_liner_file(init))
    _require(
        not (implied and design.get("liner") is False),
        "[design] liner",
        "= false, but the run starts from a liner design (--init / [design] init) or asks for one (--liner): "
        "remove the key or give a per-location design",
    )
    if not (implied or design.get("liner") is True):
        return table
    for key in PER_LOCATION_START_KEYS:
        _require(
            key not in design,
            f"[design] {key}",
            "does not apply to a liner (its start is the default liner, or [design] init / --init LINER.json): "
            "remove it",
        )
    scenario = dict(table.get("scenario", {})) if isinstance(table.get("scenario", {}), dict) else {}
    _require(
        scenario.get("kind", "matrix") == "matrix",
        "[scenario] kind",
        f'= {scenario.get("kind")!r}: a liner is optimised on the NFL matrix (kind = "matrix")',
    )
    _require(
        scenario.get("model", LINER_MODEL) == LINER_MODEL,
        "[scenario] model",
        f"= {scenario.get('model')!r}: a liner is optimised on the 3-D model (its dampers have positions); "
        f'give model = "{LINER_MODEL}" or leave it out',
    )
    design = {"liner": True, **design}
    if "min_stroke_m" not in design and "max_stroke_m" not in design:
        design |= dict(zip(("min_stroke_m", "max_stroke_m"), DEFAULT_STROKE_BOUNDS_M))
    return table | {"scenario": scenario | {"model": LINER_MODEL}, "design": design}


def config_from_dict(table: dict, folder: Path | None = None, liner: bool = False) -> StudySettings:
    """Validated :class:`StudySettings` from a parsed TOML table (missing keys: defaults);
    ``[scenario] matrix``, when relative, is taken from ``folder`` (the config file's).
    ``liner``: optimise a liner whatever the table says (``optimize --liner``, or an
    ``--init`` that is a liner design; :func:`_liner_table`)."""
    for name in table:
        if name not in SECTIONS:
            raise InputError(f"unknown config section [{name}]; allowed: {', '.join(SECTIONS)}")
    defaults = StudySettings()
    table = _liner_table(_scenario_prefixed(table), liner)
    check_config_table(table)  # scenario-prefixed keys sorted out first
    sections = {
        name: dataclasses.replace(getattr(defaults, name), **_section_values(cls, name, table.get(name, {})))
        for name, cls in SECTIONS.items()
        if name != "scenarios"
    }
    sections["scenarios"] = _named_scenario_settings(table.get("scenarios", {}), folder)
    matrix = sections["scenario"].matrix
    if matrix and folder is not None and not Path(matrix).is_absolute():
        sections["scenario"] = dataclasses.replace(sections["scenario"], matrix=str(folder / matrix))
    config = validate(StudySettings(**sections))
    refuse_inapplicable(table, config)
    refuse_no_op(config)
    return config


def load_config(path: Path | None, liner: bool = False) -> StudySettings:
    """The settings in the TOML file at ``path``, or the built-in default; ``liner``:
    a liner study (:func:`config_from_dict`)."""
    if path is None:
        return config_from_dict({}, None, liner) if liner else validate(StudySettings())
    table = load_toml(path, "config file")
    return config_from_dict(table, Path(path).parent, liner)
