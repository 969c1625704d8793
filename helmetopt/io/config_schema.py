"""The schema of ``helmetopt optimize``'s TOML configuration: every key of every section,
its type and the range it must lie in, with the unit and the reason (physical or
numeric), in one place (:data:`CONFIG_SCHEMA`), and the rules across keys that refuse a
run that can do nothing (:func:`refuse_no_op`).

A layer on top of :mod:`helmetopt.io.config`: the parsed table is checked against
:data:`CONFIG_SCHEMA` (types, ranges, unknown keys with the nearest name) before it is
turned into :class:`~helmetopt.optimize.settings.StudySettings`, whose own checks
(choices, the relations between keys) then run. The configuration reference
(docs/configuration.md) lists the ranges from :func:`reference_rows`.
"""

import dataclasses
import typing

from .._schema import Bound, Field, Table, check_table
from .._schema import reference_rows as schema_reference_rows
from .._validate import InputError
from ..constants import IMPACT_MODELS, TRAINING_SOLVERS_3D
from ..optimize.parameters import TRAINABLE_GROUPS
from ..optimize.settings import StudySettings

MAX_SPEEDS = 32
MAX_RANDOM_IMPACTS = 10**6
"""Most random impacts (numeric: each is a simulation in every iteration, or in the
validation)."""
_SEED = Bound(0, 2**32 - 1, "", "numeric", "NumPy and JAX seeds are 32-bit unsigned integers")
_WEIGHT = Bound(0.0, 1e6, "[-]", "numeric", "weights are relative; 1e6 drowns every other")
_SPEED = Bound.plausible("speed_m_s")
_STROKE = Bound.plausible("stroke_m")
_ITERATIONS = Bound(0, 10**7, "", "numeric", "days of compute at the default problem size")
_PERIOD = Bound(1, 10**7, "iterations", "numeric", "a period in iterations, at most the longest run")

BOUNDS: dict[tuple[str, str], Bound] = {
    ("scenario", "rigid_mass_kg"): Bound.plausible("mass_kg"),
    ("scenario", "speeds_m_s"): _SPEED,
    ("scenario", "num_samples"): Bound(64, 100_000, "", "numeric", "fewer miss the peaks; memory grows with them"),
    ("scenario", "rtol"): Bound(
        1e-12,
        1e-3,
        "[-]",
        "numeric",
        "below 1e-12 the steps fall under float64 resolution over an impact; above 1e-3 the peaks are off by percent",
    ),
    ("scenario", "atol"): Bound(
        1e-16,
        1e-6,
        "m, m/s",
        "numeric",
        "the states are strokes of ~1e-2 m and speeds of ~10 m/s; 1e-6 already allows a micrometre of error",
    ),
    ("scenario", "peak_sharpness"): Bound(
        1.0, 1e4, "[-]", "numeric", "below 1 the smooth peak is a mean; above 1e4 its gradient is a hard max's"
    ),
    ("design", "num_knots"): Bound(3, 64, "", "numeric", "a monotone cubic needs 3; each adds a trained parameter"),
    ("design", "initial_area_m2"): Bound.plausible("orifice_area_m2"),
    ("design", "initial_stop_fraction"): Bound(0.0, 1.0, "[-]", "physical", "a share of the stroke", low_open=True),
    ("design", "taper"): Bound(
        1e-3, 20.0, "[-]", "numeric", "areas A0 exp(-taper s/D): at 20 the last knot is 2e-9 of the first"
    ),
    ("design", "floor_fraction"): Bound(1e-6, 0.999, "[-]", "physical", "an area ratio in (0, 1)"),
    ("design", "hydraulic_constant_N_s2_m2"): Bound.plausible("hydraulic_constant_N_s2_m2"),
    ("design", "min_stroke_m"): _STROKE,
    ("design", "max_stroke_m"): _STROKE,
    ("design", "initial_stroke_m"): _STROKE,
    ("objective", "terms"): _WEIGHT,
    ("objective", "worst_case_sharpness"): Bound(
        0.1, 1e4, "[-]", "numeric", "below 0.1 the smooth max is a mean; above 1e4 its gradient is a hard max's"
    ),
    ("objective", "location_weights"): _WEIGHT,
    ("objective", "speed_weights"): _WEIGHT,
    ("constraints", "hic15_max"): Bound(0.0, 1e4, "[-]", "physical", "HIC15 of survivable impacts is under 3000"),
    ("constraints", "peak_force_max_N"): Bound(0.0, 1e6, "N", "physical", "a head takes 5-20 kN; 1e6 N bounds nothing"),
    ("constraints", "min_orifice_area_mm2"): Bound(
        0.0, 1e3, "mm^2", "physical", "a helmet damper's orifices are a few mm^2"
    ),
    ("constraints", "mps95_max"): Bound(0.0, 1.0, "[-]", "physical", "a strain; concussive impacts are 0.1-0.5"),
    ("constraints", "certification_severity_index_max"): Bound(
        0.0, 1e5, "[-]", "physical", "standards set 1200 to 1500"
    ),
    ("constraints", "certification_peak_accel_max_g"): Bound(0.0, 1e4, "g", "physical", "standards set 150-300 g"),
    ("constraints", "certification_speeds_m_s"): _SPEED,
    ("constraints", "scenario_limits"): Bound(
        0.0, 1e6, "[-]", "physical", "a limit of the metric its key names, in that metric's unit (0: off)"
    ),
    ("constraints", "solver_margin"): Bound(0.0, 0.49, "[-]", "numeric", "a relative margin below one half"),
    ("robust", "samples"): Bound(0, MAX_RANDOM_IMPACTS, "", "numeric", "each is a simulation per iteration"),
    ("robust", "seed"): _SEED,
    ("robust", "validation_samples"): Bound(0, MAX_RANDOM_IMPACTS, "", "numeric", "each is a simulation after the run"),
    ("robust", "validation_seed"): _SEED,
    ("robust", "median_speed_m_s"): _SPEED,
    ("robust", "log_speed_sd"): Bound.plausible("log_speed_sd"),
    ("robust", "min_speed_m_s"): _SPEED,
    ("robust", "max_speed_m_s"): _SPEED,
    ("optimizer", "adam_iterations"): _ITERATIONS,
    ("optimizer", "lbfgs_iterations"): _ITERATIONS,
    ("optimizer", "warmup_iterations"): _ITERATIONS,
    ("optimizer", "learning_rate"): Bound(
        1e-8, 10.0, "[-]", "numeric", "steps in the unconstrained parameters, which are O(1)"
    ),
    ("optimizer", "final_learning_fraction"): Bound(1e-6, 1.0, "[-]", "numeric", "a share of the learning rate"),
    ("optimizer", "tolerance"): Bound(
        1e-15, 1.0, "[-]", "numeric", "a relative change of the objective, over float64 resolution"
    ),
    ("optimizer", "patience"): _PERIOD,
    ("optimizer", "log_every"): _PERIOD,
    ("optimizer", "checkpoint_every"): _PERIOD,
    ("optimizer", "multiplier_every"): _PERIOD,
    ("optimizer", "constraint_penalty"): Bound(
        1e-8, 1e8, "[-]", "numeric", "a penalty on O(1) violations; past 1e8 it swamps the objective"
    ),
    ("optimizer", "penalty_growth"): Bound(1.0, 100.0, "[-]", "numeric", "a factor per stalled update"),
    ("optimizer", "max_penalty"): Bound(1e-8, 1e12, "[-]", "numeric", "the cap of the penalty"),
}
"""``(section, key)`` -> the range of its values (of each entry, for lists and tables).
``[design] initial_area_m2`` and ``initial_stroke_m`` take 0 for "automatic"."""
OFF = {("design", "initial_area_m2"), ("design", "initial_stroke_m")}
"""Keys whose 0 means "automatic", outside their range."""
SLIPS = {
    "rigid_mass_kg": "mass_kg",
    "speeds_m_s": "speed_m_s",
    "min_stroke_m": "stroke_m",
    "max_stroke_m": "stroke_m",
    "initial_stroke_m": "stroke_m",
    "median_speed_m_s": "speed_m_s",
    "min_speed_m_s": "speed_m_s",
    "max_speed_m_s": "speed_m_s",
    "certification_speeds_m_s": "speed_m_s",
}
"""Keys whose unit slips (mm for m, km/h for m/s) are hinted."""
LIST_SIZES = {
    "speeds_m_s": (1, MAX_SPEEDS),
    "certification_speeds_m_s": (1, MAX_SPEEDS),
    "certification_heads": (1, 8),
    "heads": (1, 8),
    "train": (0, len(TRAINABLE_GROUPS)),
    "location_weights": (0, 256),
    "speed_weights": (0, MAX_SPEEDS),
}
_CHOICES = {
    ("design", "train"): TRAINABLE_GROUPS,
    ("scenario", "model"): IMPACT_MODELS,
    ("scenario", "solver_3d"): TRAINING_SOLVERS_3D,
}
"""Choices the schema checks; the others (heads, terms, which may name a scenario,
aggregations) are checked with the settings, where their lists live."""
_BY_NAME = {name: bound for (section, name), bound in BOUNDS.items() if section in ("robust", "scenario")}


def _field(section: str, name: str, hint) -> Field:
    """The :class:`Field` of ``[section] name``, whose settings type is ``hint``; a key
    of a named scenario takes the range of the key of that name elsewhere."""
    bound = BOUNDS.get((section, name), _BY_NAME.get(name) if section == "scenarios" else None)
    if (section, name) in OFF and bound is not None:
        bound = dataclasses.replace(bound, off=0.0)
    many = None
    if typing.get_origin(hint) is tuple:
        many, hint = LIST_SIZES.get(name, (0, 256)), typing.get_args(hint)[0]
    kind = "table" if typing.get_origin(hint) is dict else {int: "int", float: "float", bool: "bool"}.get(hint, "str")
    return Field(
        name, kind, bound=bound, many=many, slips=SLIPS.get(name, ""), choices=_CHOICES.get((section, name), ())
    )


def _section(section: str, cls) -> Table:
    if typing.get_origin(cls) is dict:  # named tables, e.g. [scenarios.<name>]
        return Table(section, each=_section(section, typing.get_args(cls)[1]))
    hints = typing.get_type_hints(cls)
    return Table(section, tuple(_field(section, f.name, hints[f.name]) for f in dataclasses.fields(cls)))


CONFIG_SCHEMA = Table(
    "config", tables=tuple(_section(name, cls) for name, cls in typing.get_type_hints(StudySettings).items())
)
"""Every key of the configuration, by section, as :class:`~helmetopt.optimize.settings.StudySettings` has them."""


def check_config_table(table, where: str = "config") -> None:
    """:class:`InputError` at the first entry of a parsed configuration that breaks
    :data:`CONFIG_SCHEMA`. (``[design] init`` and ``[scenario] matrix`` name files that
    their readers take only when regular and of bounded size; a recorded configuration
    whose files have moved is still read.)"""
    check_table(table, CONFIG_SCHEMA, where)


def check_settings(config: StudySettings) -> None:
    """Every value of ``config`` (settings from a file or built in Python) against
    :data:`CONFIG_SCHEMA`: the one place the ranges are checked, whichever way the
    settings were made. Raise :class:`InputError` naming ``[section] key``."""
    for table in CONFIG_SCHEMA.tables:
        section = getattr(config, table.name)
        if table.each is not None:  # named tables ([scenarios.<name>]): each one's own fields
            for name, item in section.items():
                for field in table.each.fields:
                    field.check(getattr(item, field.name), f"[{table.name}.{name}] {field.name}")
            continue
        for field in table.fields:
            field.check(getattr(section, field.name), f"[{table.name}] {field.name}")


def refuse_no_op(config: StudySettings) -> None:
    """:class:`InputError` with the reason if the run could change nothing: every
    objective weight 0, nothing to train, or an exposure aggregation whose location or
    speed weights are all 0 (no impact counts)."""
    d, o = config.design, config.objective
    if o.terms and not any(weight > 0 for weight in o.terms.values()):
        raise InputError(
            f"config [objective] terms = {dict(o.terms)} are all weighted 0: the run would optimise nothing; "
            "give one a weight > 0"
        )
    if not d.train:
        raise InputError(
            f"config [design] train is empty: nothing would be trained; give some of {', '.join(TRAINABLE_GROUPS)}"
        )
    if set(d.train) == {"stroke"} and d.min_stroke_m == d.max_stroke_m:
        raise InputError(
            f'config [design] train = ["stroke"] with min_stroke_m = max_stroke_m = {d.min_stroke_m:g} m: the '
            "stroke is fixed, so nothing would be trained; widen the bounds or train more groups"
        )
    if o.aggregate == "exposure":
        for key in ("location_weights", "speed_weights"):
            weights = getattr(o, key)
            if weights and not any(w > 0 for w in weights):
                raise InputError(
                    f"config [objective] {key} are all 0: no impact would count in the exposure mean; "
                    "give one a weight > 0"
                )


def reference_rows() -> list[str]:
    """The configuration's rows of docs/configuration.md (:func:`helmetopt._schema.reference_rows`)."""
    return schema_reference_rows(CONFIG_SCHEMA)


def reference_markdown() -> str:
    """The range tables of docs/configuration.md: the configuration, the test matrix, the
    design file and the liner design file (``python -m helmetopt.io.config_schema``
    prints them)."""
    from ..scenarios.matrix_schema import MATRIX_SCHEMA
    from . import drop_csv, signals
    from .design import DESIGN_SCHEMA
    from .liner_design import LINER_SCHEMA

    csv_rows = ["| column | range (basis: why) |", "| --- | --- |"]
    for what, columns, interval in (
        ("metrics", {k: c.bound for k, c in signals.COLUMN_BOUNDS.items()}, signals.SAMPLE_INTERVAL),
        ("fit-pad", drop_csv.COLUMN_BOUNDS, drop_csv.SAMPLE_INTERVAL),
    ):
        for name, bound in {**columns, "sample interval": interval}.items():
            shown = f"`*{name}`" if name.startswith("_") else f"`{name}`"
            csv_rows.append(f"| {what} {shown} | {bound.text()} ({bound.basis}: {bound.why}) |")
    parts = [
        ("Configuration (`--config FILE.toml`)", reference_rows()),
        ("Test matrix (`--matrix FILE.toml`)", schema_reference_rows(MATRIX_SCHEMA)),
        ("Design file (`--design FILE.json`)", schema_reference_rows(DESIGN_SCHEMA, json_style=True)),
        ("Liner design file (`--design LINER.json`)", schema_reference_rows(LINER_SCHEMA, json_style=True)),
        ("CSV records (`metrics --csv`, `fit-pad`)", csv_rows),
    ]
    return "\n\n".join(f"### {title}\n\n" + "\n".join(rows) for title, rows in parts) + "\n"


if __name__ == "__main__":
    print(reference_markdown(), end="")
