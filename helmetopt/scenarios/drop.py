"""Drop impact: a head at speed v0 onto a pad backed by a rigid wall (paper Fig. 6-7).

The impact phase ends by an event when the head's centre of mass stops or rebounds
(its velocity falls to ``stop_speed_fraction * v0``); a free-response window follows
with the pad still in contact (compression only), so that a brain-skull peak after the
head has stopped is not missed. Energy is tracked by integrating the pad's work and
the head's internal dissipation alongside the state.

The rebound is a third solve, from the stop event on, that ends when the skull leaves
the pad (its stroke returns to 0, after which every pad's force is 0) or at
``rebound_horizon_s`` after the stop if it never does. The coefficient of restitution
is the head's centre-of-mass speed away from the pad at that moment over the impact
speed. The sampled histories (impact plus free response) do not depend on it. No
gravity acts in this model, during contact or after it.
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from .._smooth import smooth_max
from .._validate import require_positive
from ..constants import STANDARD_GRAVITY_M_S2  # noqa: F401  (re-exported)
from ..metrics.kinematics import hic15, hic36
from ..models.head import AbstractHead
from ..models.pads.base import AbstractPad, BottomingContact, pad_bottomed_out
from ..solvers import AbstractAdaptiveImpactSolver, ImpactSegment, Tsit5Solver

DROP_HORIZON_S = 1.0
"""The longest an impact phase may run [s] before the drop reports that the head never
stopped: far beyond any helmet's stop (tens of milliseconds)."""


class DropSolverSettings(NamedTuple):
    """Output samples, the solver's relative/absolute tolerances [m, m/s, J] and its step
    limit per solve of a drop (a solve that reaches it reports a solver failure)."""

    num_samples: int
    rtol: float
    atol: float
    max_steps: int = 65536

    def solver(self) -> Tsit5Solver:
        """The adaptive solver of these settings for :class:`DropImpact`: horizon
        :data:`DROP_HORIZON_S`, its segments started from diffrax's own first-step
        estimate."""
        return Tsit5Solver(
            duration_s=DROP_HORIZON_S,
            num_samples=self.num_samples,
            rtol=self.rtol,
            atol=self.atol,
            initial_step_s=None,
            max_steps=self.max_steps,
        )


REPORTING_DROP_SETTINGS = DropSolverSettings(num_samples=2048, rtol=1e-9, atol=1e-12)
"""For a drop that is solved once and reported (:class:`DropImpact`'s defaults,
``helmetopt drop``): tight, since it costs one forward solve."""

TRAINING_DROP_SETTINGS = DropSolverSettings(num_samples=1024, rtol=1e-8, atol=1e-11, max_steps=4096)
"""For the design optimiser's drops (:class:`~helmetopt.optimize.batches.DropBatch`, the
config's ``[scenario]``), each solved and differentiated at every step: looser, for
speed. The two sets are not interchangeable; docs/model.md section 9 gives the
difference they make to the metrics. The step limit is lower because the reverse pass
carries dense-output buffers of ``max_steps`` entries per solve, so the limit, not the
steps taken, sets the cost of a gradient; docs/model.md section 9 gives the step counts
it covers. Within :data:`~helmetopt.solvers.adaptive.FULL_CHECKPOINT_MAX_STEPS`, the
reverse pass keeps every step's loop state and recomputes none."""

PAD_PIECE_DROP_SETTINGS = DropSolverSettings(num_samples=1024, rtol=1e-7, atol=1e-10)
"""For the pad pieces' drop tests (:mod:`~helmetopt.scenarios.pad_drop`, paper Figs. 7-8),
which compare pad technologies' force-stroke curves and restitution."""


class DropTrajectory(eqx.Module):
    """Time histories of one drop impact on a uniform grid, plus end-of-run energies.

    Forces [N] and accelerations [g] are magnitudes (positive while decelerating).
    ``head_accel_g`` is the centre-of-mass deceleration F/M (what a rigid-head
    accelerometer reads); ``skull_accel_g`` is THIM's struck mass alone.
    ``max_relative_displacement_m`` is max |x_b - x_s| located between samples by
    Newton's method on the dense solution (see :func:`_refined_peak_magnitude`).
    Rebound (its own solve, after the samples' window): ``rebound_speed_m_s`` is the
    centre of mass's speed away from the pad [m/s] at ``rebound_end_s`` [s], the time the
    skull left the pad if ``separated``, else the end of ``rebound_horizon_s``;
    ``restitution`` is that speed over the impact speed (in [0, 1] by energy, up to the
    solver's tolerance). Both are NaN if the rebound solve failed (step limit).
    """

    time_s: Float[Array, " t"]
    force_N: Float[Array, " t"]
    stroke_m: Float[Array, " t"]
    stroke_rate_m_s: Float[Array, " t"]
    head_velocity_m_s: Float[Array, " t"]
    relative_displacement_m: Float[Array, " t"]
    max_relative_displacement_m: Float[Array, ""]
    spring_deflection_m: Float[Array, " t"]
    head_accel_g: Float[Array, " t"]
    skull_accel_g: Float[Array, " t"]
    impact_duration_s: Float[Array, ""]
    initial_energy_J: Float[Array, ""]
    pad_work_J: Float[Array, ""]
    brain_dissipated_J: Float[Array, ""]
    residual_energy_J: Float[Array, ""]
    stroke_used_m: Float[Array, ""]
    bottomed_out: Bool[Array, ""]
    solver_succeeded: Bool[Array, ""]
    impact_ended: Bool[Array, ""]
    rebound_speed_m_s: Float[Array, ""]
    restitution: Float[Array, ""]
    separated: Bool[Array, ""]
    rebound_end_s: Float[Array, ""]


def _refined_peak_magnitude(
    signal_at, frozen_signal_at, time_s: Float[Array, " t"], samples: Float[Array, " t"]
) -> Float[Array, ""]:
    """max_t |signal(t)|, refined from the best sample by two Newton steps on d/dt = 0.

    The sample grid moves with the impact duration, so a plain max over samples would
    carry a gradient from the grid sliding under the peak (a sampling artefact of
    ~1e-3 relative). At an interior peak the envelope theorem says the derivative of
    the max is the signal's own derivative at a fixed peak time, so the refined time is
    held constant under differentiation. A peak at the end of the window keeps its
    time's dependence on the parameters, as it should.

    No derivative ever flows through the Newton steps, so they run on
    ``frozen_signal_at``, the same signal of a solution held constant
    (``lax.stop_gradient``): an outer derivative then traces none of them. Each step's
    slope and curvature come from one nested forward-mode pass (the signal maps a time
    to a number).
    """
    magnitude = jnp.abs(samples)
    index = jnp.argmax(magnitude)
    grid = jax.lax.stop_gradient(time_s)

    def slope_and_curvature(t):
        def slope(u):
            return jax.jvp(frozen_signal_at, (u,), (jnp.ones_like(u),))[1]

        return jax.jvp(slope, (t,), (jnp.ones_like(t),))

    lower = grid[jnp.maximum(index - 1, 0)]
    upper = grid[jnp.minimum(index + 1, grid.shape[0] - 1)]
    peak_time = grid[index]
    for _ in range(2):
        rate, curvature = slope_and_curvature(peak_time)
        peak_time = jnp.clip(peak_time - rate / jnp.where(curvature == 0, 1.0, curvature), lower, upper)
    interior = (index > 0) & (index < time_s.shape[0] - 1)
    peak_time = jnp.where(interior, peak_time, time_s[index])
    return jnp.abs(signal_at(peak_time))


def _joined_state_at(impact: ImpactSegment, free: ImpactSegment, end_s: Float[Array, ""]):
    """The state at a time [s] of the impact segment up to ``end_s``, of the free response after it."""

    def state_at(t):
        during = impact.state_at(jnp.minimum(t, end_s))
        after = free.state_at(jnp.maximum(t, end_s))
        return jax.tree.map(lambda a, b: jnp.where(t <= end_s, a, b), during, after)

    return state_at


def _skull_acceleration_m_s2(head: AbstractHead, state, force_N) -> Float[Array, ""]:
    """d(skull velocity)/dt [m/s^2] along the head's own vector field."""
    return jax.jvp(head.skull_velocity_m_s, (state,), (head.vector_field(state, force_N),))[1]


class DropImpact(eqx.Module):
    """A head, a pad and a rigid wall behind it, solved by an adaptive impact solver.

    ``solver`` integrates every phase
    (:meth:`~helmetopt.solvers.AbstractAdaptiveImpactSolver.solve_segment`: its
    tolerances on the state [m, m/s, J], step limit per phase and first step); its
    ``num_samples`` points cover impact and free response uniformly from its
    ``first_sample_s``, and its ``duration_s`` caps the impact phase (the settings'
    :meth:`DropSolverSettings.solver` makes one). ``rebound_horizon_s`` [s] caps the
    rebound solve after the stop (see the module docstring). With ``solve_rebound``
    false the rebound is not solved and its fields are NaN (``separated`` false): for
    callers that never read it, such as the design optimiser, since differentiating the
    drop traces every solve in it even where XLA later drops the unused one.

    The drop is also a contact model (:mod:`helmetopt.solvers.base`): state
    ``(head state, pad work [J], brain dissipation [J])``, one contact (the pad and its
    bottoming out on the skull), so any impact solver integrates it
    (:mod:`~helmetopt.scenarios.drop_fast` gives it to the fixed-step one).
    """

    head: AbstractHead
    pad: AbstractPad
    bottoming: BottomingContact = eqx.field(default_factory=BottomingContact)
    free_response_s: float = eqx.field(static=True, default=0.02)
    stop_speed_fraction: float = eqx.field(static=True, default=1e-3)
    solver: AbstractAdaptiveImpactSolver = REPORTING_DROP_SETTINGS.solver()
    rebound_horizon_s: float = eqx.field(static=True, default=0.5)
    solve_rebound: bool = eqx.field(static=True, default=True)

    def contact_force_N(self, stroke_m: ArrayLike, stroke_rate_m_s: ArrayLike) -> Float[Array, "*n"]:
        """Force [N] on the skull at pad compression ``stroke_m`` [m] and its rate
        [m/s]: the pad plus its bottoming-out contact."""
        return self.pad.force_N(stroke_m, stroke_rate_m_s) + self.bottoming.force_N(stroke_m - self.pad.max_stroke_m)

    def bottomed_out(self, stroke_used_m: ArrayLike) -> Bool[Array, "*n"]:
        """Whether the pad bottomed out at this stroke used [m]: any use of the end stop
        counts (no onset allowance), since a drop damper too small for its head stops it
        micrometres past the stroke at a large force, its orifice closing (docs/model.md
        section 3)."""
        return pad_bottomed_out(stroke_used_m, self.pad.max_stroke_m, onset_allowance_m=0.0)

    def _pad_force_N(self, head_state):
        return self.contact_force_N(self.head.skull_position_m(head_state), self.head.skull_velocity_m_s(head_state))

    # The contact model (helmetopt.solvers.base).

    def vector_field(self, t, y, args):
        """Time derivative of ``(head state, pad work, brain dissipation)``."""
        return self.dynamics(y, self.contact_forces_N(self.contact_strokes_m(y), self.contact_rates_m_s(y)))

    def dynamics(self, y, forces_N: Float[Array, " 1"]):
        """The derivative under a given pad force [N]: linear in the head's state and
        the force; the energies' rates are the only nonlinear part."""
        head_state, _, _ = y
        force = forces_N[0]
        return (
            self.head.vector_field(head_state, force),
            force * self.head.skull_velocity_m_s(head_state),
            self.head.dissipation_power_W(head_state),
        )

    def contact_strokes_m(self, y) -> Float[Array, " 1"]:
        """The pad's stroke [m]: the skull's position."""
        return self.head.skull_position_m(y[0])[None]

    def contact_rates_m_s(self, y) -> Float[Array, " 1"]:
        """The pad's stroke rate [m/s]: the skull's velocity."""
        return self.head.skull_velocity_m_s(y[0])[None]

    def contact_forces_N(self, strokes_m: Float[Array, " 1"], rates_m_s: Float[Array, " 1"]) -> Float[Array, " 1"]:
        """The pad's force [N] with its bottoming out (:meth:`contact_force_N`)."""
        return self.contact_force_N(strokes_m[0], rates_m_s[0])[None]

    def energy_accumulators(self, y) -> tuple:
        """The pad's work and the brain's dissipation [J]. (Its leaves are not
        annotated as arrays: the solvers call it on marker trees, and ``eqx.tree_at``
        on wrapped leaves.)"""
        return y[1], y[2]

    def initial_state(self, speed_m_s: ArrayLike):
        """The state at first contact at ``speed_m_s`` [m/s]: no energy spent yet."""
        speed = jnp.asarray(speed_m_s, dtype=float)
        zero = jnp.zeros_like(speed)
        return (self.head.initial_state(speed), zero, zero)

    def simulate(self, speed_m_s: ArrayLike) -> DropTrajectory:
        """Simulate an impact at ``speed_m_s`` [m/s] (> 0)."""
        require_positive("impact speed [m/s]", speed_m_s, "drop tests use 3-10 m/s")
        speed = jnp.asarray(speed_m_s, dtype=float)
        head = self.head
        y0 = self.initial_state(speed)
        stop_speed = self.stop_speed_fraction * speed

        def still_closing(y):
            return head.centre_of_mass_velocity_m_s(y[0]) - stop_speed

        impact = self.solver.solve_segment(self, y0, 0.0, self.solver.duration_s, still_closing)
        t_end_impact = impact.end_time_s
        y_end_impact = impact.final_state
        free = self.solver.solve_segment(self, y_end_impact, t_end_impact, t_end_impact + self.free_response_s)

        def in_contact(y):
            return head.skull_position_m(y[0])

        if self.solve_rebound:
            # From the stop, not from the free response's end, so that a separation
            # within the free-response window is found too.
            rebound = self.solver.solve_segment(
                self, y_end_impact, t_end_impact, t_end_impact + self.rebound_horizon_s, in_contact
            )
            # The pad only pushes, so the centre of mass's velocity never rises again:
            # its speed away from the pad at separation is the rebound speed.
            rebound_speed = jnp.maximum(-head.centre_of_mass_velocity_m_s(rebound.final_state[0]), 0.0)
            separated_pad = rebound.stopped
            rebound_speed = jnp.where(rebound.succeeded, rebound_speed, jnp.nan)
            rebound_end = rebound.end_time_s
        else:
            rebound_speed = rebound_end = jnp.full_like(speed, jnp.nan)
            separated_pad = jnp.zeros_like(speed, dtype=bool)

        time = jnp.linspace(self.solver.first_sample_s, t_end_impact + self.free_response_s, self.solver.num_samples)

        state_at = _joined_state_at(impact, free, t_end_impact)

        head_states = jax.vmap(lambda t: state_at(t)[0])(time)
        relative = jax.vmap(head.relative_displacement_m)(head_states)
        frozen = jax.tree.map(
            lambda leaf: jax.lax.stop_gradient(leaf) if eqx.is_array(leaf) else leaf, (impact, free, t_end_impact)
        )
        frozen_state_at = _joined_state_at(*frozen)
        peak_relative = _refined_peak_magnitude(
            lambda t: head.relative_displacement_m(state_at(t)[0]),
            lambda t: head.relative_displacement_m(frozen_state_at(t)[0]),
            time,
            relative,
        )
        force = jax.vmap(self._pad_force_N)(head_states)
        skull_velocity = jax.vmap(head.skull_velocity_m_s)(head_states)
        skull_decel = jax.vmap(lambda s, f: -_skull_acceleration_m_s2(head, s, f))(head_states, force)
        y_final = free.final_state
        # A terminating event ends the impact; reaching the horizon without it means
        # the head never stopped (reported, never returned as numbers).
        impact_ended = impact.stopped
        ok = impact.succeeded & free.succeeded
        # The rebound is kept out of ``ok``, so that a forward caller that never reads it
        # never runs its solve: XLA drops it as dead code.
        stroke = jax.vmap(head.skull_position_m)(head_states)
        g = STANDARD_GRAVITY_M_S2
        return DropTrajectory(
            time_s=time,
            force_N=force,
            stroke_m=stroke,
            stroke_rate_m_s=skull_velocity,
            head_velocity_m_s=jax.vmap(head.centre_of_mass_velocity_m_s)(head_states),
            relative_displacement_m=relative,
            max_relative_displacement_m=peak_relative,
            spring_deflection_m=jax.vmap(head.spring_deflection_m)(head_states),
            head_accel_g=force / (head.total_mass_kg * g),
            skull_accel_g=skull_decel / g,
            impact_duration_s=t_end_impact,
            initial_energy_J=head.mechanical_energy_J(y0[0]),
            pad_work_J=y_final[1],
            brain_dissipated_J=y_final[2],
            residual_energy_J=head.mechanical_energy_J(y_final[0]),
            stroke_used_m=jnp.max(stroke),
            bottomed_out=self.bottomed_out(jnp.max(stroke)),
            solver_succeeded=ok,
            impact_ended=impact_ended,
            rebound_speed_m_s=rebound_speed,
            restitution=rebound_speed / speed,
            separated=separated_pad,
            rebound_end_s=rebound_end,
        )


class DropSummary(eqx.Module):
    """Scalar results of one drop impact (SI units, accelerations in g)."""

    peak_force_N: Float[Array, ""]
    peak_accel_g: Float[Array, ""]
    stroke_used_m: Float[Array, ""]
    duration_s: Float[Array, ""]
    max_relative_displacement_m: Float[Array, ""]
    smooth_max_relative_displacement_m: Float[Array, ""]
    max_spring_deflection_m: Float[Array, ""]
    hic15: Float[Array, ""]
    hic36: Float[Array, ""]
    initial_energy_J: Float[Array, ""]
    pad_work_J: Float[Array, ""]
    brain_dissipated_J: Float[Array, ""]
    residual_energy_J: Float[Array, ""]
    bottomed_out: Bool[Array, ""]
    solver_succeeded: Bool[Array, ""]
    impact_ended: Bool[Array, ""]
    rebound_speed_m_s: Float[Array, ""]
    restitution: Float[Array, ""]
    separated: Bool[Array, ""]
    rebound_end_s: Float[Array, ""]


def summarise(trajectory: DropTrajectory) -> DropSummary:
    """Peaks, HIC15/36 of the head-CG deceleration, and the exact and smooth (for
    gradients) maximum of |x_b - x_s| over impact and free response."""
    relative = jnp.abs(trajectory.relative_displacement_m)
    return DropSummary(
        peak_force_N=jnp.max(trajectory.force_N),
        peak_accel_g=jnp.max(trajectory.head_accel_g),
        stroke_used_m=trajectory.stroke_used_m,
        duration_s=trajectory.impact_duration_s,
        max_relative_displacement_m=trajectory.max_relative_displacement_m,
        smooth_max_relative_displacement_m=smooth_max(relative),
        max_spring_deflection_m=jnp.max(jnp.abs(trajectory.spring_deflection_m)),
        hic15=hic15(trajectory.time_s, trajectory.head_accel_g),
        hic36=hic36(trajectory.time_s, trajectory.head_accel_g),
        initial_energy_J=trajectory.initial_energy_J,
        pad_work_J=trajectory.pad_work_J,
        brain_dissipated_J=trajectory.brain_dissipated_J,
        residual_energy_J=trajectory.residual_energy_J,
        bottomed_out=trajectory.bottomed_out,
        solver_succeeded=trajectory.solver_succeeded,
        impact_ended=trajectory.impact_ended,
        rebound_speed_m_s=trajectory.rebound_speed_m_s,
        restitution=trajectory.restitution,
        separated=trajectory.separated,
        rebound_end_s=trajectory.rebound_end_s,
    )
