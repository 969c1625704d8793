"""The adaptive reference solver: Tsit5 with a PID step controller (diffrax).

Choice (docs/model.md section 9): a fixed horizon with no events and outputs on a fixed
uniform grid. Without events every case runs the same span, so a vmapped batch wastes
no iterations waiting on a terminating root find, and each case keeps its own adaptive
step (the batched while-loop masks the finished ones). Every force law is C1, so the
controller takes no kink-induced steps. The default tolerances (rtol 1e-7, atol 1e-10 on
m, m/s, J) hold energy and momentum to ~1e-6 relative; tests tighten them to check the
model itself.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .base import AbstractImpactSolver, ImpactSolution


class Tsit5Solver(AbstractImpactSolver):
    """Integration settings: horizon [s], output samples, tolerances, step budget.

    Outputs are ``num_samples`` uniform samples from ``first_sample_s`` [s] to the
    horizon ``duration_s`` [s] (integration always starts at first contact, t = 0).
    """

    duration_s: float = eqx.field(static=True, default=0.03)
    num_samples: int = eqx.field(static=True, default=1201)
    first_sample_s: float = eqx.field(static=True, default=0.0)
    rtol: float = eqx.field(static=True, default=1e-7)
    atol: float = eqx.field(static=True, default=1e-10)
    initial_step_s: float = eqx.field(static=True, default=1e-6)
    max_steps: int = eqx.field(static=True, default=16384)

    def sample_times_s(self):
        return jnp.linspace(self.first_sample_s, self.duration_s, self.num_samples)

    def solve(self, model, y0, observe):
        solution = diffrax.diffeqsolve(
            diffrax.ODETerm(model.vector_field),
            diffrax.Tsit5(),
            t0=0.0,
            t1=self.duration_s,
            dt0=self.initial_step_s,
            y0=y0,
            stepsize_controller=diffrax.PIDController(rtol=self.rtol, atol=self.atol),
            saveat=diffrax.SaveAt(ts=self.sample_times_s()),
            max_steps=self.max_steps,
            throw=False,
        )
        states = solution.ys

        def observed(y):
            return observe(y, model.contact_forces_N(model.contact_strokes_m(y), model.contact_rates_m_s(y)))

        return ImpactSolution(
            final_state=jax.tree.map(lambda leaf: leaf[-1], states),
            samples=jax.vmap(observed)(states),
            succeeded=solution.result == diffrax.RESULTS.successful,
        )
