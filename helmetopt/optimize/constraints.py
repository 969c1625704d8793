"""Design constraints: ceilings on every test and a manufacturing floor on the orifice.

Each constraint is a residual ``g <= 0``, dimensionless (scaled by its limit) so that one
penalty weight suits them all (docs/model.md section 14):

- ``hic15``: the HIC15 of each test at most ``hic15_ceiling``:
  ``g_t = HIC15_t / ceiling - 1 + solver_margin``;
- ``peak_force``: the peak force on the head of each test at most
  ``peak_force_ceiling_N``: ``g_t = F_t / ceiling - 1 + solver_margin``;
- ``mps95``: the brain strain (MPS95, the KTH-trained network) of each test at most
  ``mps95_ceiling`` (matrix scenarios only): ``g_t = MPS95_t / ceiling - 1 + solver_margin``;
- ``drop_certification_<limit>``: every drop of the drop-certification protocol
  (:class:`~helmetopt.scenarios.certification.DropCertification`: each head at each speed
  onto each location's damper) within the protocol's Severity Index (and, if set,
  peak-acceleration) limit: ``g_d = value_d / limit - 1 + solver_margin``; the drops are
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
from ..scenarios.certification import DropCertification
from .parameters import DamperDesign

CEILING_METRICS = {"hic15": "hic15", "peak_force": "peak_force_N", "mps95": "mps95"}
"""Ceiling constraint name -> the exact per-test metric it bounds (every batch has HIC15
and the peak force; MPS95 needs head rotation, so only the matrix has it)."""

CEILING_UNITS = {"hic15": "", "peak_force": "N", "mps95": ""}

ACTIVE_TOLERANCE = 0.01
"""A constraint is reported active when its value is within this fraction of its limit
(on the scale of the solver margin, so that a ceiling the optimiser pressed against
counts) or its multiplier is positive."""


def _optional_limit(value) -> Float[Array, ""] | None:
    return None if value is None else jnp.asarray(value, dtype=float)


class DesignConstraints(eqx.Module):
    """Limits of a design study; ``None`` switches a constraint off.

    ``hic15_ceiling`` [-], ``peak_force_ceiling_N`` [N] and ``mps95_ceiling`` [strain]
    bound every test;
    ``min_orifice_area_m2`` [m^2] bounds every region's smallest orifice area. The
    limits are arrays, so that a study that moves one (a Pareto front) reuses the
    compiled step; which constraints are on is part of the structure.
    """

    hic15_ceiling: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    peak_force_ceiling_N: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    min_orifice_area_m2: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    mps95_ceiling: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    certification: DropCertification | None = None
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
        return not self.ceilings() and self.min_orifice_area_m2 is None and self.certification is None

    def require_computable(self, metric_names: tuple[str, ...]) -> None:
        """:class:`InputError` naming the first ceiling on a metric the scenario lacks."""
        for name in self.ceilings():
            if CEILING_METRICS[name] not in metric_names:
                raise InputError(
                    f"constraint {name!r} needs metric {CEILING_METRICS[name]!r}, which this scenario does not "
                    "compute (MPS95 needs head rotation: use the matrix scenario)"
                )

    def residuals(self, metrics: dict, design: DamperDesign) -> Float[Array, " c"]:
        """Every residual, in the order of :meth:`layout` (empty without constraints)."""
        parts = [
            metrics[CEILING_METRICS[name]] / limit - 1.0 + self.solver_margin for name, limit in self.ceilings().items()
        ]
        if self.min_orifice_area_m2 is not None:
            parts.append(1.0 - design.knot_areas_m2()[:, -1] / self.min_orifice_area_m2)
        if self.certification is not None:
            drops = self.certification.evaluate(design.pads, design.num_locations)
            parts += [ratio - 1.0 + self.solver_margin for ratio in self.certification.margins(drops).values()]
        return jnp.concatenate(parts) if parts else jnp.zeros(0)

    def certification_names(self) -> list[str]:
        """The drop-certification constraints' names, one per limit of the protocol."""
        if self.certification is None:
            return []
        return [f"drop_certification_{name}" for name in self.certification.limits()]

    def layout(self, num_tests: int, num_regions: int, num_locations: int = 0) -> dict[str, slice]:
        """Constraint name -> its slice of :meth:`residuals` (``num_locations``: the
        design's, for the drop-certification rows)."""
        sizes = {name: num_tests for name in self.ceilings()}
        if self.min_orifice_area_m2 is not None:
            sizes["min_orifice_area"] = num_regions
        for name in self.certification_names():
            sizes[name] = self.certification.num_drops(num_locations)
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
        design: DamperDesign,
        multipliers: np.ndarray | None = None,
        location_names: tuple[str, ...] | None = None,
    ) -> list[dict]:
        """One row per constraint: the worst value over its tests or regions, the
        limit, feasibility (``value`` within the limit, without the solver margin) and
        whether it is active; with ``multipliers`` (the optimiser's, one per residual),
        their largest and the index of the binding test or region. ``metrics`` are the
        reported (exact) ones; the stroke bounds come first. A drop-certification row
        lists every drop (``drops``: label, value, limit, passed; labels from
        ``location_names``)."""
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
        rows += self._certification_rows(design, multipliers, layout, location_names)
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

    def _certification_rows(self, design, multipliers, layout, location_names) -> list[dict]:
        if self.certification is None:
            return []
        drops = certification_metrics(self.certification, design)
        names = location_names or tuple(f"location {i}" for i in range(design.num_locations))
        labels = self.certification.labels(names)
        rows = []
        for name, limit in self.certification.limits().items():
            values = np.asarray(getattr(drops, name))
            worst = int(np.argmax(values))
            limit = float(limit)
            row = _row(
                f"drop_certification_{name}",
                float(values[worst]),
                limit,
                "max",
                "",
                worst,
                multipliers,
                layout[f"drop_certification_{name}"],
            )
            row["worst_drop"] = labels[worst]
            row["drops"] = [
                {"drop": label, "value": float(v), "limit": limit, "passed": bool(v <= limit)}
                for label, v in zip(labels, values)
            ]
            rows.append(row)
        return rows

    @staticmethod
    def _stroke_row(design: DamperDesign) -> dict:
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


@eqx.filter_jit
def certification_metrics(certification: DropCertification, design: DamperDesign):
    """Every certification drop of ``design`` (:meth:`DropCertification.evaluate`)."""
    return certification.evaluate(design.pads, design.num_locations)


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
