"""Fixed-step classical Runge-Kutta (RK4) for a contact model with nonlinear dynamics.

The 3-D impactor (docs/model.md section 16) is nonlinear in its state (rotations, the
moving contact geometry), so the exponential DIRK's matrices do not apply, and the
adaptive Tsit5 solve compiles slowly: a while loop of stages inside a while loop of
steps, with the step controller, the interpolation onto the sample grid and, under
``vmap``, every lane masked until the slowest test ends. This solver is the classical
fourth-order method of Kutta (1901; Hairer, Norsett and Wanner, *Solving Ordinary
Differential Equations I*, 2nd ed., 1993, sec. II.1, Table 1.2)::

    k1 = f(y),  k2 = f(y + h k1 / 2),  k3 = f(y + h k2 / 2),  k4 = f(y + h k3)
    y+ = y + h (k1 + 2 k2 + 2 k3 + k4) / 6

with ``steps_per_sample`` equal steps between uniform samples. The program is one
``lax.scan`` over the sample intervals around one over their steps around one over the
four evaluations (each evaluation point is ``y + h (p k + q S)`` with ``k`` the latest
derivative and ``S`` the running weighted sum, so one stage body serves all four and
the right-hand side is traced once). The last evaluation of a step is at its end,
``f(y+)``, which is the next step's ``k1`` (first same as last), so a step costs four
evaluations; the first sample interval runs with ``h = 0`` to produce ``f(y0)`` in
the same loop. Reverse mode differentiates the scans with each step checkpointed
(``jax.checkpoint``): the backward pass stores one state per step and recomputes the
step's stages.

An explicit method has a stability bound, ``h |lambda| <= 2.78`` on the real axis; the
step is set by a convergence study against an rtol 1e-10 Tsit5 reference
(benchmarks/RESULTS.md, 3-D impactor), and a step beyond the bound shows as a
non-finite final state (``succeeded`` false). The states are observed at the samples
only (after the loop, vectorised), so peaks (``maxima``) are over the samples, as for
the adaptive solver. :meth:`solve_with_rates` hands the observation the derivative
carried at each sample, so observing accelerations costs no evaluation of the model.
"""

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._validate import require_positive
from .base import AbstractImpactSolver, ImpactSolution, require_count

_STAGES = np.array(
    [
        # p (latest derivative), q (running sum), w (weight of this evaluation in the sum)
        [0.5, 0.0, 2.0],
        [0.5, 0.0, 2.0],
        [1.0, 0.0, 1.0],
        [0.0, 1.0 / 6.0, 0.0],
    ]
)
"""The four evaluations of a step: at ``y + h (p k + q S)``, then ``S += w k``, with
``S = k1`` at the step's start. The first three are Kutta's ``k2, k3, k4``; the fourth
is at ``y + h (k1 + 2 k2 + 2 k3 + k4) / 6 = y+`` and gives the next step's ``k1``."""


class FixedStepRK4Solver(AbstractImpactSolver):
    """Classical RK4 (module docstring): ``num_samples`` uniform samples over
    ``duration_s`` [s] (the first at first contact, t = 0), ``steps_per_sample`` equal
    steps between samples. Every state leaf is integrated, energy accumulators
    included. ``succeeded`` is false where the final state is not finite (a step past
    the stability bound)."""

    scheme: ClassVar[str] = "classical RK4, fixed step"
    duration_s: float = eqx.field(static=True, default=0.03)
    num_samples: int = eqx.field(static=True, default=301)
    steps_per_sample: int = eqx.field(static=True, default=10)

    def __check_init__(self):
        require_positive("FixedStepRK4Solver duration_s [s]", self.duration_s, "the default is 0.03")
        require_count("FixedStepRK4Solver num_samples", self.num_samples, minimum=2)
        require_count("FixedStepRK4Solver steps_per_sample", self.steps_per_sample)

    @property
    def step_s(self) -> float:
        """The fixed step [s]."""
        return self.duration_s / ((self.num_samples - 1) * self.steps_per_sample)

    def sample_times_s(self) -> np.ndarray:
        """Uniform sample times [s] from 0 to ``duration_s`` (a NumPy constant under jit)."""
        return np.linspace(0.0, self.duration_s, self.num_samples)

    def record(self) -> dict:
        return super().record() | {"step_s": self.step_s}

    def _integrate(self, model, y0):
        """The states and their derivatives at :meth:`sample_times_s` (flat, leading
        axis: time), the final flat state, and the unraveller."""
        flat0, unravel = ravel_pytree(y0)
        stages = jnp.asarray(_STAGES, dtype=flat0.dtype)

        def rate(z):
            return ravel_pytree(model.vector_field(0.0, unravel(z), None))[0]

        @jax.checkpoint
        def step(carry, h):
            y, k = carry

            def evaluation(stage_carry, coefficients):
                _, k, total = stage_carry
                p, q, w = coefficients
                z = y + h * (p * k + q * total)
                k = rate(z)
                return (z, k, total + w * k), None

            (y_next, k_next, _), _ = jax.lax.scan(evaluation, (y, k, k), stages)
            return (y_next, k_next), None

        def interval(carry, h):
            carry, _ = jax.lax.scan(step, carry, jnp.full(self.steps_per_sample, h, dtype=flat0.dtype))
            return carry, carry

        # The first interval has h = 0: its steps leave y0 in place and give f(y0), the
        # first real step's k1, with no evaluation outside the loop (which would trace
        # the right-hand side a second time).
        steps = np.concatenate([np.zeros(1), np.full(self.num_samples - 1, self.step_s)])
        (final, _), (states, rates) = jax.lax.scan(
            interval, (flat0, jnp.zeros_like(flat0)), jnp.asarray(steps, dtype=flat0.dtype)
        )
        return states, rates, final, unravel

    def solve_with_rates(self, model, y0, observe):
        """:meth:`solve` with the derivative at each sample, which the integration
        carries (the last evaluation of each step)."""
        states, rates, final, unravel = self._integrate(model, y0)

        def observed(z, dz):
            y = unravel(z)
            forces = model.contact_forces_N(model.contact_strokes_m(y), model.contact_rates_m_s(y))
            return observe(y, unravel(dz), forces)

        samples = jax.vmap(observed)(states, rates)
        return ImpactSolution(
            final_state=unravel(final),
            samples=samples,
            maxima=jax.tree.map(lambda leaf: jnp.max(leaf, axis=0), samples),
            succeeded=jnp.all(jnp.isfinite(final)),
            newton_residual=jnp.zeros(()),  # explicit: no Newton iterations
        )

    def solve(self, model, y0, observe):
        return self.solve_with_rates(model, y0, lambda y, dy_dt, forces: observe(y, forces))
