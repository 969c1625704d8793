"""The adaptive reference solver: Tsit5 with a PID step controller (diffrax).

Choice (docs/model.md section 9): a fixed horizon with no events and outputs on a fixed
uniform grid. Without events every case runs the same span, so a vmapped batch wastes
no iterations waiting on a terminating root find, and each case keeps its own adaptive
step (the batched while-loop masks the finished ones). Every force law is C1, so the
controller takes no kink-induced steps. The default tolerances (rtol 1e-7, atol 1e-10 on
m, m/s, J) hold energy and momentum to ~1e-6 relative; tests tighten them to check the
model itself. A scenario whose span depends on the solution (the drop, which stops when
the head does) solves segments ending at events instead (:meth:`Tsit5Solver.solve_segment`).
"""

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float

from .._validate import InputError, require_nonnegative, require_positive
from .base import AbstractAdaptiveImpactSolver, ImpactSegment, ImpactSolution, require_count

EVENT_ROOT_FINDER = optx.Newton(rtol=1e-10, atol=1e-12)
"""Locates a stop event within a step of the dense solution: far tighter than the
solver's own error, so an event's time carries no error of its own."""


FULL_CHECKPOINT_MAX_STEPS = 4096
"""A solve whose step limit is at most this keeps every step's loop state for reverse
mode (diffrax's ``RecursiveCheckpointAdjoint`` with ``checkpoints = max_steps``), so the
backward pass recomputes no step: the optimiser's training drops
(:data:`~helmetopt.scenarios.drop.TRAINING_DROP_SETTINGS`) compile and run their value
and gradient faster, at the same values to round-off (benchmarks/RESULTS.md, "The drop's
reverse pass"), for ``max_steps`` copies of the loop's carry (a few dozen floats a lane
and segment); with as many checkpoints as steps, equinox's checkpointed loop also skips
its checkpoint-placement logic. Above it, diffrax's default (about sqrt(2 max_steps)
checkpoints, 90 for 4096 steps, the steps between them recomputed) bounds the memory
instead: a limit of 16,384 with every step kept would hold an estimated ~1 GB for the
3-D model's 24 tests."""


TOLERANCE_RANGES = {"rtol": (1e-14, 1e-3), "atol": (1e-300, 1e-6)}
"""The tolerances [-, and m, m/s, J] a solver may be built with, ``low <= value <= high``.
An rtol under 1e-14 is within ~50 float64 ulps, which no step controller meets (the
step limit ends the solve); over 1e-3 a peak may move by a percent. An atol over 1e-6
(1 um, 1 um/s, 1 uJ) lets the controller step over the end stop's 0.2 mm onset and the
few-mm strokes of an impact: at 1e10 the head passes through a 40 mm damper."""


class Tsit5Solver(AbstractAdaptiveImpactSolver):
    """Tsit5 with a PID controller: the output grid, tolerances, step budget and first
    step.

    :meth:`solve` gives ``num_samples`` uniform samples from ``first_sample_s`` [s] to
    the horizon ``duration_s`` [s] (integration always starts at first contact, t = 0).
    :meth:`solve_segment` takes its span from the caller and gives a dense solution
    instead; it reads ``rtol``, ``atol``, ``initial_step_s`` (None: diffrax's own
    first-step estimate) and ``max_steps`` (per segment). A solve that reaches
    ``max_steps`` reports a failure (``succeeded`` false), never an exception.
    """

    scheme: ClassVar[str] = "Tsit5, adaptive"
    duration_s: float = eqx.field(static=True, default=0.03)
    num_samples: int = eqx.field(static=True, default=1201)
    first_sample_s: float = eqx.field(static=True, default=0.0)
    rtol: float = eqx.field(static=True, default=1e-7)
    atol: float = eqx.field(static=True, default=1e-10)
    initial_step_s: float | None = eqx.field(static=True, default=1e-6)
    max_steps: int = eqx.field(static=True, default=16384)

    def __check_init__(self):
        require_positive("Tsit5Solver duration_s [s]", self.duration_s)
        require_count("Tsit5Solver num_samples", self.num_samples)
        require_nonnegative("Tsit5Solver first_sample_s [s]", self.first_sample_s)
        if self.first_sample_s > self.duration_s:
            raise InputError(
                f"Tsit5Solver first_sample_s {self.first_sample_s!r} s is past duration_s {self.duration_s!r} s; "
                "sample inside the horizon"
            )
        for name, default in (("rtol", "1e-7"), ("atol", "1e-10")):
            value = getattr(self, name)
            require_positive(f"Tsit5Solver {name}", value, f"{default} is the default")
            low, high = TOLERANCE_RANGES[name]
            if not low <= value <= high:
                raise InputError(
                    f"Tsit5Solver {name} = {value:g} is outside the range a solver resolves an impact with, "
                    f"{low:g} to {high:g} (the default is {default}); see solvers.adaptive.TOLERANCE_RANGES"
                )
        if self.initial_step_s is not None:
            require_positive("Tsit5Solver initial_step_s [s]", self.initial_step_s, "or None for diffrax's estimate")
        require_count("Tsit5Solver max_steps", self.max_steps)

    def sample_times_s(self) -> Float[Array, " t"]:
        return jnp.linspace(self.first_sample_s, self.duration_s, self.num_samples)

    def _diffeqsolve(self, model, y0, t0_s, t1_s, saveat: diffrax.SaveAt, event: diffrax.Event | None):
        return diffrax.diffeqsolve(
            diffrax.ODETerm(model.vector_field),
            diffrax.Tsit5(),
            t0=t0_s,
            t1=t1_s,
            dt0=self.initial_step_s,
            y0=y0,
            stepsize_controller=diffrax.PIDController(rtol=self.rtol, atol=self.atol),
            saveat=saveat,
            event=event,
            max_steps=self.max_steps,
            adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=self._checkpoints()),
            throw=False,
        )

    def _checkpoints(self) -> int | None:
        """Reverse mode's stored loop states: every step's up to
        :data:`FULL_CHECKPOINT_MAX_STEPS`, else diffrax's default (None)."""
        return self.max_steps if self.max_steps <= FULL_CHECKPOINT_MAX_STEPS else None

    def solve(self, model, y0, observe):
        solution = self._diffeqsolve(model, y0, 0.0, self.duration_s, diffrax.SaveAt(ts=self.sample_times_s()), None)
        states = solution.ys

        def observed(y):
            return observe(y, model.contact_forces_N(model.contact_strokes_m(y), model.contact_rates_m_s(y)))

        samples = jax.vmap(observed)(states)
        return ImpactSolution(
            final_state=jax.tree.map(lambda leaf: leaf[-1], states),
            samples=samples,
            maxima=jax.tree.map(lambda leaf: jnp.max(leaf, axis=0), samples),
            succeeded=solution.result == diffrax.RESULTS.successful,
            newton_residual=jnp.zeros(()),  # explicit: no Newton iterations
        )

    def solve_segment(self, model, y0, t0_s, t1_s, stop=None):
        event = None
        if stop is not None:
            # direction=False: only a crossing from above ends the segment.
            event = diffrax.Event(lambda t, y, args, **kwargs: stop(y), root_finder=EVENT_ROOT_FINDER, direction=False)
        solution = self._diffeqsolve(model, y0, t0_s, t1_s, diffrax.SaveAt(t1=True, dense=True), event)
        stopped = solution.result == diffrax.RESULTS.event_occurred
        return ImpactSegment(
            end_time_s=solution.ts[-1],
            final_state=jax.tree.map(lambda leaf: leaf[-1], solution.ys),
            succeeded=stopped | (solution.result == diffrax.RESULTS.successful),
            stopped=stopped,
            dense=solution,
        )
