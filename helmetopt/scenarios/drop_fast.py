"""The drop impact on the fixed-step exponential DIRK solver: peaks of many drops in one call.

Same equations as :meth:`DropImpact.simulate` (the drop is itself the contact model),
over a fixed horizon instead of an event plus a free response, with every step's peaks
kept (:meth:`~helmetopt.solvers.AbstractImpactSolver.peaks`, whose fixed-step solver
sees every step).
For sweeps over speeds, heads and pads; the adaptive path stays the reference
(``tests/test_drop_fast.py`` compares the two).
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from ..models.head import AbstractHead
from ..parallel import map_batch
from ..solvers import AbstractImpactSolver, ExponentialDIRKSolver, ImpactPeaks, LinearContactSystem
from .drop import DropImpact

DROP_BATCH_SOLVER = ExponentialDIRKSolver(step_s=5.0e-5, num_steps=700, save_every=2, newton_iterations=1)
"""35 ms in 50 us steps: a constant-force stop at 5.5 m/s on 40 mm (14.5 ms) plus the
20 ms free response of :class:`DropImpact`. Peaks are over every step. One Newton
iteration per stage: from the latest forces known, the one contact's iterate is within
1.3e-5 (relative) of the converged peaks on both THIM heads at 3-10 m/s, well inside the
step's own error (~1e-4 against a tight reference; benchmarks/RESULTS.md, throughput).
For peaks that are optimised over, not reported: on a drop that bottoms out (20 mm at
8-10 m/s) its Newton residual reads up to 7e-2, above the result checks' limit: its peaks
are within 7e-4 of the converged ones, but the Severity Index of the same drop is 1 % off
(:data:`DROP_REPORTING_SOLVER`)."""
DROP_REPORTING_SOLVER = ExponentialDIRKSolver(step_s=5.0e-5, num_steps=700, save_every=2, newton_iterations=2)
""":data:`DROP_BATCH_SOLVER` with two Newton iterations per stage, for drops whose numbers
are reported (and so pass the result checks): on both THIM heads at 3-10 m/s, 20 and 40
mm, bottoming included, its Newton residual is at most 1.1e-3 (9x under the limit) and
its peaks are within 1.2e-5 of eight iterations' (the bottoming drop's Severity Index
1e-3), for 1.12-1.14x the one-iteration solver's time on a batch of drops (docs/model.md
section 9, Newton convergence)."""
DROP_CHUNK = 4096
"""Drops evaluated together per device (:func:`helmetopt.parallel.map_batch`). The drop
shares one head, so the solver's matrices are the same for the whole chunk, and a chunk
of drops on the last axis keeps the step's working set (a few arrays of the chunk's
width) in L2; 1,024 to 8,192 differ little (benchmarks/RESULTS.md, throughput)."""


class DropPeaks(eqx.Module):
    """Peak results of one drop (scalars; a leading axis for a batch); the solver's
    success and Newton residual (:class:`~helmetopt.solvers.ImpactSolution`)."""

    max_relative_displacement_m: Float[Array, "*n"]
    max_spring_deflection_m: Float[Array, "*n"]
    peak_force_N: Float[Array, "*n"]
    stroke_used_m: Float[Array, "*n"]
    bottomed_out: Bool[Array, "*n"]
    solver_succeeded: Bool[Array, "*n"]
    newton_residual: Float[Array, "*n"]


def head_on_pad_system(head: AbstractHead, contact_force_N: Callable[[Array, Array], Array]) -> LinearContactSystem:
    """The head against one contact acting on the skull, ``contact_force_N(stroke_m,
    rate_m_s)`` [N] of the skull's position and velocity, as a fixed-step solver's system."""
    return LinearContactSystem.from_dynamics(
        lambda y, forces: head.vector_field(y, forces[0]),
        lambda y: head.skull_position_m(y)[None],
        lambda y: head.skull_velocity_m_s(y)[None],
        lambda strokes, rates: contact_force_N(strokes[0], rates[0])[None],
        head.initial_state(0.0),
        num_contacts=1,
    )[0]


def peak_observations(head: AbstractHead) -> Callable[[Array, Array], tuple[Array, Array, Array, Array]]:
    """``observe(y, forces_N)`` of the head's state ``y`` and the contact forces: the
    quantities whose peaks :class:`DropPeaks` keeps, |x_b - x_s| [m], |spring deflection|
    [m], the pad force [N] and the stroke [m]."""

    def observe(y, forces):
        return (
            jnp.abs(head.relative_displacement_m(y)),
            jnp.abs(head.spring_deflection_m(y)),
            forces[0],
            head.skull_position_m(y),
        )

    return observe


def _drop_peaks(drop: DropImpact, peaks: ImpactPeaks) -> DropPeaks:
    relative, spring, force, stroke = peaks.maxima
    return DropPeaks(
        max_relative_displacement_m=relative,
        max_spring_deflection_m=spring,
        peak_force_N=force,
        stroke_used_m=stroke,
        bottomed_out=drop.bottomed_out(stroke),
        solver_succeeded=peaks.succeeded,
        newton_residual=peaks.newton_residual,
    )


def _observe_head(drop: DropImpact) -> Callable[[tuple, Array], tuple[Array, Array, Array, Array]]:
    """:func:`peak_observations` of the drop's state ``(head state, energies)``."""
    observe = peak_observations(drop.head)
    return lambda y, forces: observe(y[0], forces)


def drop_peaks_fixed_step(
    drop: DropImpact, speed_m_s: ArrayLike, solver: AbstractImpactSolver = DROP_BATCH_SOLVER
) -> DropPeaks:
    """Peaks of a drop at ``speed_m_s`` [m/s] over the solver's horizon; vmap it over
    speeds (and over the head's or pad's array leaves) for a batch."""
    return _drop_peaks(drop, solver.peaks(drop, drop.initial_state(speed_m_s), _observe_head(drop)))


def drop_peaks_batch(
    drop: DropImpact, speeds_m_s: Float[ArrayLike, " n"], solver: AbstractImpactSolver = DROP_BATCH_SOLVER
) -> DropPeaks:
    """:func:`drop_peaks_fixed_step` at every speed [m/s] (leading axis), chunked and
    split over all devices.

    The drops share one head and pad, so each chunk is one batch of a shared model
    (:meth:`~helmetopt.solvers.AbstractImpactSolver.batch_peaks`; the fixed-step solver
    runs it with the drops on the last axis)."""

    def chunk_peaks(speeds):
        return _drop_peaks(drop, solver.batch_peaks(drop, jax.vmap(drop.initial_state)(speeds), _observe_head(drop)))

    return map_batch(chunk_peaks, jnp.asarray(speeds_m_s, dtype=float), DROP_CHUNK, vectorized=True)
