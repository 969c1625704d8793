"""Design constraints: ceilings on every test and a manufacturing floor on the orifice.

Each constraint is a residual ``g <= 0``, dimensionless (scaled by its limit) so that one
penalty weight suits them all (docs/model.md section 14):

- ``hic15``: the HIC15 of each test at most ``hic15_ceiling``:
  ``g_t = HIC15_t / ceiling - 1 + solver_margin``;
- ``peak_force``: the peak force on the head of each test at most
  ``peak_force_ceiling_N``: ``g_t = F_t / ceiling - 1 + solver_margin``;
- ``mps95``: the brain strain (MPS95, the KTH-trained network) of each test at most
  ``mps95_ceiling`` (matrix scenarios only): ``g_t = MPS95_t / ceiling - 1 + solver_margin``;
- ``<scenario>.<ceiling>`` (:class:`ScenarioCeiling`): a ceiling on every row of a named
  scenario (:mod:`helmetopt.optimize.scenario_set`), e.g. ``certification.severity_index``:
  every drop of the drop-certification protocol (each head at each speed onto each
  location's damper) within the Severity Index limit, or ``random.hic15`` on a set of
  random impacts: ``g_r = value_r / limit - 1 + solver_margin``; the scenario is
  simulated from the design itself, beside the batch;
- ``min_orifice_area``: the smallest orifice area of each region's schedule (its floor,
  the last knot: the schedule never rises) at least ``min_orifice_area_m2``:
  ``g_r = 1 - A_floor,r / A_min``.

``solver_margin`` keeps the simulated ceilings a little inside their limits while
training, because the optimiser's solver and the reporting solver differ by up to about
0.1 % in peak metrics (``benchmarks/bench_accuracy.py``); the area is exact, so it has
none. The per-location stroke bounds ``[D_min, D_max]`` hold by construction (the
stroke is a sigmoid between them, :mod:`helmetopt.optimize.parameters`); they are
reported beside the others, never violated.

The optimiser enforces the residuals with an augmented Lagrangian
(:func:`~helmetopt.optimize.auglag.inequality_penalty`, multipliers updated in
:mod:`helmetopt.optimize.loop`).
"""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import InputError
from .liner_design import Design
from .scenario_set import CertificationScenario, ScenarioSet, certification_metrics  # noqa: F401  (public here)

CEILING_METRICS = {
    "hic15": "hic15",
    "peak_force": "peak_force_N",
    "mps95": "mps95",
    "severity_index": "severity_index",
    "peak_accel": "peak_linear_accel_g",
}
"""Ceiling constraint name -> the exact per-row metric it bounds (every batch has HIC15
and the peak force; MPS95 needs head rotation, so only the matrix has it; the Severity
Index and the peak acceleration are drop certification's)."""

CEILING_UNITS = {"hic15": "", "peak_force": "N", "mps95": "", "severity_index": "", "peak_accel": "g"}

LIMIT_KEYS = {
    "hic15_max": "hic15",
    "peak_force_max_N": "peak_force",
    "mps95_max": "mps95",
    "severity_index_max": "severity_index",
    "peak_accel_max_g": "peak_accel",
}
"""``[constraints]`` key (``hic15_max``, or ``<scenario>.severity_index_max`` on a named
scenario) -> the ceiling it sets."""

ACTIVE_TOLERANCE = 0.01
"""A constraint is reported active when its value is within this fraction of its limit
(on the scale of the solver margin, so that a ceiling the optimiser pressed against
counts) or its multiplier is positive."""


def _optional_limit(value) -> Float[Array, ""] | None:
    return None if value is None else jnp.asarray(value, dtype=float)


class ScenarioCeiling(eqx.Module):
    """A ceiling ``limit`` on the metric of ``ceiling`` (a key of :data:`CEILING_METRICS`)
    in every one of the ``rows`` rows of the named ``scenario``; its row name is
    ``<scenario>.<ceiling>``."""

    scenario: str = eqx.field(static=True)
    ceiling: str = eqx.field(static=True)
    rows: int = eqx.field(static=True)
    limit: Float[Array, ""] = eqx.field(converter=_optional_limit)

    def __check_init__(self):
        if self.ceiling not in CEILING_METRICS:
            raise InputError(f"constraint {self.name!r}: choose a ceiling of {', '.join(CEILING_METRICS)}")
        if not (math.isfinite(float(self.limit)) and float(self.limit) > 0):
            raise InputError(f"constraint {self.name} must be a finite number > 0 (or absent), got {float(self.limit)}")

    @property
    def name(self) -> str:
        return f"{self.scenario}.{self.ceiling}"

    @property
    def metric(self) -> str:
        """The metric's key in a scenario batch's metrics."""
        return f"{self.scenario}.{CEILING_METRICS[self.ceiling]}"


class DesignConstraints(eqx.Module):
    """Limits of a design study; ``None`` switches a constraint off.

    ``hic15_ceiling`` [-], ``peak_force_ceiling_N`` [N] and ``mps95_ceiling`` [strain]
    bound every test;
    ``min_orifice_area_m2`` [m^2] bounds every region's smallest orifice area;
    ``scenario_ceilings`` bound named scenarios' rows (drop certification's Severity
    Index, by default). The limits are arrays, so that a study that moves one (a Pareto
    front) reuses the compiled step; which constraints are on is part of the structure.
    """

    hic15_ceiling: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    peak_force_ceiling_N: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    min_orifice_area_m2: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    mps95_ceiling: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    scenario_ceilings: tuple[ScenarioCeiling, ...] = ()
    solver_margin: float = eqx.field(static=True, default=0.005)

    def __check_init__(self):
        for name in ("hic15_ceiling", "peak_force_ceiling_N", "min_orifice_area_m2", "mps95_ceiling"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(float(value)) and float(value) > 0):
                raise InputError(f"constraint {name} must be a finite number > 0 (or absent), got {float(value)}")
        if not 0 <= self.solver_margin < 0.5:
            raise InputError(f"constraint solver_margin must be in [0, 0.5), got {self.solver_margin}")

    def ceilings(self) -> dict[str, Float[Array, ""]]:
        """Active ceiling name -> limit (in the metric's unit)."""
        limits = {"hic15": self.hic15_ceiling, "peak_force": self.peak_force_ceiling_N, "mps95": self.mps95_ceiling}
        return {name: limit for name, limit in limits.items() if limit is not None}

    @property
    def is_empty(self) -> bool:
        return not self.ceilings() and self.min_orifice_area_m2 is None and not self.scenario_ceilings

    def require_computable(self, metric_names: tuple[str, ...]) -> None:
        """:class:`InputError` naming the first ceiling on a metric the scenario lacks."""
        for name in self.ceilings():
            if CEILING_METRICS[name] not in metric_names:
                raise InputError(
                    f"constraint {name!r} needs metric {CEILING_METRICS[name]!r}, which this scenario does not "
                    "compute (MPS95 needs head rotation: use the matrix scenario)"
                )
        for ceiling in self.scenario_ceilings:
            if ceiling.metric not in metric_names:
                prefix = ceiling.scenario + "."
                mine = [key for key, name in LIMIT_KEYS.items() if prefix + CEILING_METRICS[name] in metric_names]
                raise InputError(
                    f"constraint {ceiling.name!r} needs metric {ceiling.metric!r}, which scenario "
                    f"{ceiling.scenario!r} does not compute; its limits: {', '.join(mine) or 'none'}"
                )

    def residuals(self, metrics: dict, design: Design) -> Float[Array, " c"]:
        """Every residual, in the order of :meth:`layout` (empty without constraints)."""
        parts = [
            metrics[CEILING_METRICS[name]] / limit - 1.0 + self.solver_margin for name, limit in self.ceilings().items()
        ]
        if self.min_orifice_area_m2 is not None:
            parts.append(1.0 - design.knot_areas_m2()[:, -1] / self.min_orifice_area_m2)
        parts += [
            metrics[ceiling.metric] / ceiling.limit - 1.0 + self.solver_margin for ceiling in self.scenario_ceilings
        ]
        return jnp.concatenate(parts) if parts else jnp.zeros(0)

    def layout(self, num_tests: int, num_regions: int, num_locations: int = 0) -> dict[str, slice]:
        """Constraint name -> its slice of :meth:`residuals` (``num_locations`` is unused:
        each scenario ceiling knows its rows)."""
        sizes = {name: num_tests for name in self.ceilings()}
        if self.min_orifice_area_m2 is not None:
            sizes["min_orifice_area"] = num_regions
        for ceiling in self.scenario_ceilings:
            sizes[ceiling.name] = ceiling.rows
        layout, start = {}, 0
        for name, size in sizes.items():
            layout[name] = slice(start, start + size)
            start += size
        return layout

    def count(self, num_tests: int, num_regions: int, num_locations: int = 0) -> int:
        return sum(s.stop - s.start for s in self.layout(num_tests, num_regions, num_locations).values())

    def report(
        self,
        metrics: dict,
        design: Design,
        multipliers: np.ndarray | None = None,
        location_names: tuple[str, ...] | None = None,
        scenarios: ScenarioSet | None = None,
    ) -> list[dict]:
        """One row per constraint: the worst value over its tests or regions, the
        limit, feasibility (``value`` within the limit, without the solver margin) and
        whether it is active; with ``multipliers`` (the optimiser's, one per residual),
        their largest and the index of the binding test or region. ``metrics`` are the
        reported (exact) ones; the stroke bounds come first. A named scenario's row
        (``scenarios``: the problem's, simulated here by their reporting solvers) names
        its ``scenario`` and its worst row (``worst_row``, labels from
        ``location_names``); a drop-certification row lists every drop too
        (``drops``: label, value, limit, passed; ``worst_drop``)."""
        rows = [self._stroke_row(design)]
        num_tests = int(np.asarray(metrics[CEILING_METRICS["hic15"]]).shape[0])
        layout = self.layout(num_tests, design.num_regions, design.num_locations)
        for name, limit in self.ceilings().items():
            values = np.asarray(metrics[CEILING_METRICS[name]])
            worst = int(np.argmax(values))
            rows.append(
                _row(
                    name,
                    float(values[worst]),
                    float(limit),
                    "max",
                    CEILING_UNITS[name],
                    worst,
                    multipliers,
                    layout[name],
                )
            )
        rows += self._scenario_rows(design, multipliers, layout, location_names, scenarios)
        if self.min_orifice_area_m2 is not None:
            floors = np.asarray(design.knot_areas_m2()[:, -1])
            worst = int(np.argmin(floors))
            rows.append(
                _row(
                    "min_orifice_area",
                    float(floors[worst]),
                    float(self.min_orifice_area_m2),
                    "min",
                    "m2",
                    worst,
                    multipliers,
                    layout["min_orifice_area"],
                )
            )
        return rows

    def _scenario_rows(self, design, multipliers, layout, location_names, scenarios) -> list[dict]:
        if not self.scenario_ceilings:
            return []
        if scenarios is None:
            raise InputError("constraints on named scenarios need the scenarios to report them (scenarios=...)")
        names = location_names or tuple(f"location {i}" for i in range(design.num_locations))
        bounded = dict.fromkeys(ceiling.scenario for ceiling in self.scenario_ceilings)
        metrics = {name: scenarios.scenarios[name].reported(design) for name in bounded}  # each simulated once
        rows = []
        for ceiling in self.scenario_ceilings:
            scenario = scenarios.scenarios[ceiling.scenario]
            labels = scenario.labels(names)
            values = np.asarray(metrics[ceiling.scenario][CEILING_METRICS[ceiling.ceiling]])
            limit = float(ceiling.limit)
            worst = int(np.argmax(values))
            unit = CEILING_UNITS[ceiling.ceiling]
            row = _row(ceiling.name, float(values[worst]), limit, "max", unit, worst, multipliers, layout[ceiling.name])
            row |= {"scenario": ceiling.scenario, "worst_row": labels[worst]}
            if isinstance(scenario, CertificationScenario):
                row["worst_drop"] = labels[worst]
                row["drops"] = [
                    {"drop": label, "value": float(v), "limit": limit, "passed": bool(v <= limit)}
                    for label, v in zip(labels, values)
                ]
            rows.append(row)
        return rows

    @staticmethod
    def _stroke_row(design: Design) -> dict:
        stroke = np.asarray(design.max_stroke_m())
        low, high = float(design.min_stroke_m), float(design.max_stroke_bound_m)
        span = max(high - low, 1e-12)
        at_bound = (stroke - low <= ACTIVE_TOLERANCE * span) | (high - stroke <= ACTIVE_TOLERANCE * span)
        return {
            "name": "stroke",
            "kind": "bounds",
            "unit": "m",
            "value": stroke.tolist(),
            "limit": [low, high],
            "feasible": bool(np.all((stroke >= low) & (stroke <= high))),
            "active": bool(np.any(at_bound)) and high > low,
            "active_locations": np.flatnonzero(at_bound).tolist() if high > low else [],
            "enforced_by": "reparameterisation (sigmoid between the bounds)",
        }


def _row(name, value, limit, kind, unit, worst, multipliers, where: slice) -> dict:
    feasible = value <= limit if kind == "max" else value >= limit
    near = abs(value - limit) <= ACTIVE_TOLERANCE * limit
    row = {
        "name": name,
        "kind": kind,
        "unit": unit,
        "value": value,
        "limit": limit,
        "feasible": bool(feasible),
        "worst_index": worst,
        "enforced_by": "augmented Lagrangian",
    }
    if multipliers is not None:
        mine = np.asarray(multipliers)[where]
        row["multipliers"] = mine.tolist()
        row["max_multiplier"] = float(mine.max()) if mine.size else 0.0
        near = near or row["max_multiplier"] > 0
    row["active"] = bool(near)
    return row


def worst_violation(rows: list[dict]) -> dict | None:
    """The infeasible row with the largest relative violation, or None if all hold."""
    infeasible = [r for r in rows if not r["feasible"]]
    if not infeasible:
        return None

    def relative(r):
        if r["kind"] == "bounds":
            return 1.0
        return abs(r["value"] - r["limit"]) / r["limit"]

    return max(infeasible, key=relative)
