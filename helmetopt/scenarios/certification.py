"""Drop certification: a head form dropped onto every location's damper at the standard's
speeds, scored by the Gadd Severity Index and the peak acceleration.

A football helmet must pass drop certification before any ranking. The NOCSAE football
standard (ND002) drops a head form in the helmet onto a padded anvil from several heights
at six locations and limits the Severity Index of every drop. Its text is not reachable
here, so the protocol's values are ASSUMED from the standard's commonly quoted form
(docs/model.md section 15), each with a reason and a prior:

* drop heights 24, 36, 48 and 60 in (0.61-1.52 m), impact speeds ``sqrt(2 g h)`` =
  3.46-5.47 m/s (the issue that asked for this names "up to about 5.5 m/s");
* the Severity Index limit 1200 (prior 1000-1500: the 1973 standard's human tolerance
  limit was 1500; later editions tightened it);
* no peak-acceleration limit by default (the standard has none for football drops; a
  user may set one).

helmetopt's drop is one damper between a head and a rigid anvil (the drop of
:mod:`helmetopt.scenarios.drop`, integrated by the fixed-step solver of
:mod:`helmetopt.scenarios.drop_fast`): every location of a design is certified on its
own damper, with each head of ``heads`` (rigid Hybrid III and THIM by default), so the
same dampers that the NFL matrix scores must also stop a plain drop.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._smooth import smooth_max
from .._validate import InputError
from ..constants import STANDARD_GRAVITY_M_S2
from ..metrics.kinematics import head_injury_criteria, severity_index
from ..models.head import AbstractHead
from ..models.pads.base import AbstractPad
from ..solvers import AbstractImpactSolver
from .drop import DropImpact
from .drop_fast import DROP_BATCH_SOLVER, DROP_REPORTING_SOLVER

INCH_M = 0.0254
CERTIFICATION_DROP_HEIGHTS_M = tuple(h * INCH_M for h in (24.0, 36.0, 48.0, 60.0))
"""ASSUMED: the NOCSAE football standard's drop heights, 24/36/48/60 in (module docstring)."""
CERTIFICATION_SPEEDS_M_S = tuple(math.sqrt(2.0 * STANDARD_GRAVITY_M_S2 * h) for h in CERTIFICATION_DROP_HEIGHTS_M)
"""Impact speeds of free falls from :data:`CERTIFICATION_DROP_HEIGHTS_M` [m/s]: 3.46, 4.23, 4.89, 5.47."""
SEVERITY_INDEX_LIMIT = 1200.0
"""ASSUMED: the pass limit on every drop's Gadd Severity Index (prior 1000-1500)."""
CERTIFICATION_HEADS = ("rigid", "thim-ap")
"""Heads each location is certified with: the rigid Hybrid III head (the standard's head
form is rigid) and THIM A-P (the head the NFL matrix's frontal tests use)."""
CERTIFICATION_SOLVER = DROP_REPORTING_SOLVER
"""The solver of reported certification drops (:meth:`DropCertification.for_reporting`):
35 ms in 50 us steps, observed at 10 kHz (a fluid damper of stroke D stops a drop at v in
~2D/v, 23 ms for 40 mm at 3.46 m/s), two Newton iterations per stage, so that a design
that bottoms out passes the result checks' Newton limit and is reported infeasible,
not refused as a solver failure (docs/model.md section 9, Newton convergence)."""
CERTIFICATION_TRAINING_SOLVER = DROP_BATCH_SOLVER
"""The solver of certification drops under optimisation (:class:`DropCertification`'s
default): :data:`CERTIFICATION_SOLVER` with one Newton iteration per stage, ~1.1x
cheaper; where a drop bottoms out its Severity Index is ~1 % off the converged one (its
Newton residual then reads above the limit), where it does not its peaks are within
1.3e-5."""


class DropMetrics(eqx.Module):
    """Metrics of one certification drop (a leading axis for a batch)."""

    severity_index: Float[Array, "*n"]
    peak_linear_accel_g: Float[Array, "*n"]
    smooth_peak_linear_accel_g: Float[Array, "*n"]
    hic15: Float[Array, "*n"]
    peak_force_N: Float[Array, "*n"]
    stroke_used_m: Float[Array, "*n"]
    bottomed_out: Bool[Array, "*n"]
    solver_succeeded: Bool[Array, "*n"]
    newton_residual: Float[Array, "*n"]


def certification_drop(
    head: AbstractHead, pad: AbstractPad, speed_m_s, solver: AbstractImpactSolver = CERTIFICATION_SOLVER
) -> DropMetrics:
    """One drop of ``head`` at ``speed_m_s`` [m/s] onto ``pad`` (backed by a rigid anvil):
    the head-CG deceleration ``F / M`` [g] on the solver's samples scores it (SI over the
    whole record; peaks over every step)."""
    drop = DropImpact(head, pad)

    def observe(y, forces):
        return {"force_N": forces[0], "stroke_m": head.skull_position_m(y[0])}

    solution = solver.solve(drop, drop.initial_state(speed_m_s), observe)
    samples, maxima = solution.samples, solution.maxima
    accel_g = samples["force_N"] / (head.total_mass_kg * STANDARD_GRAVITY_M_S2)
    time_s = solver.sample_times_s()
    hic, _ = head_injury_criteria(time_s, accel_g, 0.015)
    peak_force = jnp.max(maxima["force_N"])
    stroke_used = jnp.max(maxima["stroke_m"])
    return DropMetrics(
        severity_index=severity_index(time_s, accel_g),
        peak_linear_accel_g=peak_force / (head.total_mass_kg * STANDARD_GRAVITY_M_S2),
        smooth_peak_linear_accel_g=smooth_max(accel_g),
        hic15=hic,
        peak_force_N=peak_force,
        stroke_used_m=stroke_used,
        bottomed_out=drop.bottomed_out(stroke_used),
        solver_succeeded=solution.succeeded,
        newton_residual=solution.newton_residual,
    )


def certification_drops(
    head: AbstractHead, pads: AbstractPad, speeds_m_s: Float[Array, " n"], solver=CERTIFICATION_SOLVER
) -> DropMetrics:
    """:func:`certification_drop` of drop ``i`` onto pad ``i`` at speed ``i`` (``pads``
    batched along a leading axis)."""
    if jnp.ndim(speeds_m_s) != 1:
        raise InputError(f"certification speeds must be a 1-D array [m/s], got shape {jnp.shape(speeds_m_s)}")
    pad_arrays, pad_static = eqx.partition(pads, eqx.is_array)
    return jax.vmap(lambda leaves, speed: certification_drop(head, eqx.combine(leaves, pad_static), speed, solver))(
        pad_arrays, speeds_m_s
    )


def _optional_limit(value) -> Float[Array, ""] | None:
    return None if value is None else jnp.asarray(value, dtype=float)


class DropCertification(eqx.Module):
    """The protocol: each of ``heads`` dropped at each of ``speeds_m_s`` onto each of a
    design's locations; pass limits on the Severity Index and, optionally, the peak
    acceleration [g] (``None``: no limit). Drops are ordered head, location, speed.
    ``solver`` integrates them: the optimiser's one-iteration solver by default,
    :meth:`for_reporting` the reports' (:data:`CERTIFICATION_SOLVER`)."""

    heads: tuple[AbstractHead, ...]
    head_names: tuple[str, ...] = eqx.field(static=True)
    speeds_m_s: Float[Array, " s"] = eqx.field(converter=lambda v: jnp.asarray(v, dtype=float))
    # Arrays, not static: a study that moves a limit reuses the compiled step.
    severity_index_limit: Float[Array, ""] | None = eqx.field(default=SEVERITY_INDEX_LIMIT, converter=_optional_limit)
    peak_accel_limit_g: Float[Array, ""] | None = eqx.field(default=None, converter=_optional_limit)
    solver: AbstractImpactSolver = CERTIFICATION_TRAINING_SOLVER

    def __check_init__(self):
        if len(self.heads) != len(self.head_names) or not self.heads:
            raise InputError(f"drop certification needs one name per head, got {self.head_names!r}")
        if self.speeds_m_s.ndim != 1 or self.speeds_m_s.shape[0] == 0:
            raise InputError("drop certification needs at least one speed [m/s]")
        for name in ("severity_index_limit", "peak_accel_limit_g"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(float(value)) and float(value) > 0):
                raise InputError(
                    f"drop certification {name} must be a finite number > 0 (or absent), got {float(value)}"
                )
        if self.severity_index_limit is None and self.peak_accel_limit_g is None:
            raise InputError("drop certification needs a Severity Index or a peak-acceleration limit")

    @classmethod
    def standard(cls, head_names=CERTIFICATION_HEADS, speeds_m_s=CERTIFICATION_SPEEDS_M_S, **limits):
        """The protocol of the module docstring with these heads (names of
        :data:`helmetopt.constants.HEADS`) and speeds."""
        from ..models.head import build_head

        return cls(tuple(build_head(name) for name in head_names), tuple(head_names), speeds_m_s, **limits)

    def for_reporting(self) -> "DropCertification":
        """The same protocol solved as reported drops are (:data:`CERTIFICATION_SOLVER`)."""
        return dataclasses.replace(self, solver=CERTIFICATION_SOLVER)

    def location_index(self, num_locations: int) -> Array:
        """The design location of every drop of one head (location-major over speeds)."""
        return jnp.repeat(jnp.arange(num_locations), self.speeds_m_s.shape[0])

    def num_drops(self, num_locations: int) -> int:
        return len(self.heads) * num_locations * self.speeds_m_s.shape[0]

    def labels(self, location_names: tuple[str, ...]) -> list[str]:
        """``"<location> @ <speed> m/s, <head>"`` for each drop, in order."""
        return [
            f"{location} @ {speed:.2f} m/s, {head}"
            for head in self.head_names
            for location in location_names
            for speed in self.speeds_m_s.tolist()
        ]

    def evaluate(self, pads_for, num_locations: int) -> DropMetrics:
        """Every drop's metrics; ``pads_for(location_index)`` gives the design's pads for
        those locations (e.g. :meth:`~helmetopt.optimize.parameters.DamperDesign.pads`)."""
        index = self.location_index(num_locations)
        speeds = jnp.tile(self.speeds_m_s, num_locations)
        pads = pads_for(index)
        per_head = [certification_drops(head, pads, speeds, self.solver) for head in self.heads]
        return jax.tree.map(lambda *leaves: jnp.concatenate(leaves), *per_head)

    def limits(self) -> dict[str, Float[Array, ""]]:
        """The metric each set limit bounds (a :class:`DropMetrics` field) -> the limit."""
        limits = {"severity_index": self.severity_index_limit, "peak_linear_accel_g": self.peak_accel_limit_g}
        return {name: limit for name, limit in limits.items() if limit is not None}

    def margins(self, metrics: DropMetrics) -> dict[str, Float[Array, " d"]]:
        """Limit name -> each drop's value over its limit (<= 1 passes)."""
        return {name: getattr(metrics, name) / limit for name, limit in self.limits().items()}
