"""Baselines at matched accuracy: scipy and an implicit Diffrax solver scored by the
same metric code as the fixed-step solver.

- :class:`TabulatedSolver` hands states computed elsewhere (scipy's, at the fixed-step
  solver's sample times) to helmetopt's scoring, so every baseline's peak metrics come
  from identical code on an identical grid and differ only by integration error.
- :class:`Kvaerno5Solver` is naive Diffrax with an implicit solver: Kvaerno5 (ESDIRK,
  order 5, Newton on the full state) and a PID step controller.
- :func:`scipy_ladder` runs a scipy method down :data:`_common.RTOL_LADDER` until its
  worst peak-metric error is at most a target.
"""

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from _common import RTOL_LADDER, ladder_result, scipy_loop, worst_relative_error
from jaxtyping import Array, Float

from helmetopt.solvers import AbstractImpactSolver, ExponentialDIRKSolver, ImpactSolution, LinearContactSystem


class TabulatedSolver(AbstractImpactSolver):
    """Not a solver: returns the given flat states (one row per sample time of ``grid``)
    as the solution, observed like :class:`helmetopt.solvers.Tsit5Solver` observes
    its own (forces from the contact law at each state)."""

    scheme: ClassVar[str] = "tabulated states (a baseline's)"
    states: Float[Array, "t n"]
    grid: ExponentialDIRKSolver = eqx.field(static=True)

    def sample_times_s(self):
        return self.grid.sample_times_s()

    def solve(self, model, y0, observe):
        _, unflatten = LinearContactSystem.from_model(model, y0)
        states = jax.vmap(unflatten)(self.states)

        def observed(y):
            return observe(y, model.contact_forces_N(model.contact_strokes_m(y), model.contact_rates_m_s(y)))

        return ImpactSolution(
            final_state=jax.tree.map(lambda leaf: leaf[-1], states),
            samples=jax.vmap(observed)(states),
            maxima=jax.tree.map(lambda leaf: jnp.max(leaf, axis=0), jax.vmap(observed)(states)),
            succeeded=jnp.all(jnp.isfinite(self.states)),
            newton_residual=jnp.zeros(()),  # tabulated: no Newton iterations here
        )


class Kvaerno5Solver(AbstractImpactSolver):
    """Diffrax Kvaerno5 with a PID controller at ``rtol`` (atol = ``atol_over_rtol * rtol``),
    output on ``grid``'s sample times, from t = 0 to ``grid.horizon_s``."""

    scheme: ClassVar[str] = "Kvaerno5, adaptive"
    grid: ExponentialDIRKSolver = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol_over_rtol: float = eqx.field(static=True, default=1e-2)
    max_steps: int = eqx.field(static=True, default=16384)

    def sample_times_s(self):
        return self.grid.sample_times_s()

    def solve(self, model, y0, observe):
        solution = diffrax.diffeqsolve(
            diffrax.ODETerm(model.vector_field),
            diffrax.Kvaerno5(),
            t0=0.0,
            t1=self.grid.horizon_s,
            dt0=1e-6,
            y0=y0,
            stepsize_controller=diffrax.PIDController(rtol=self.rtol, atol=self.atol_over_rtol * self.rtol),
            saveat=diffrax.SaveAt(ts=jnp.asarray(self.sample_times_s())),
            max_steps=self.max_steps,
            throw=False,
        )

        def observed(y):
            return observe(y, model.contact_forces_N(model.contact_strokes_m(y), model.contact_rates_m_s(y)))

        return ImpactSolution(
            final_state=jax.tree.map(lambda leaf: leaf[-1], solution.ys),
            samples=jax.vmap(observed)(solution.ys),
            maxima=jax.tree.map(lambda leaf: jnp.max(leaf, axis=0), jax.vmap(observed)(solution.ys)),
            succeeded=solution.result == diffrax.RESULTS.successful,
            newton_residual=jnp.zeros(()),  # its Newton iterations are under its error control
        )


def scipy_ladder(
    problems, horizon_s: float, t_eval, score, reference: dict, target_error: float, method: str, ladder=RTOL_LADDER
) -> dict:
    """Run ``method`` at each rtol of ``ladder`` (loosest first), scoring the states with
    ``score(list of (t, n) arrays) -> dict of arrays``, until the worst relative error
    against ``reference`` is at most ``target_error``. Returns the errors tried, the
    chosen rtol, whether it matched and the prepared loop at that rtol."""
    errors = {}
    for rtol in ladder:
        loop = scipy_loop(problems, horizon_s, t_eval=t_eval, method=method, rtol=rtol)
        _, _, states = loop()
        errors[rtol] = worst_relative_error(score(states), reference)
        print(f"{method} rtol {rtol:.0e}: worst peak-metric error {errors[rtol]:.2e}", flush=True)
        if errors[rtol] <= target_error:
            break
    result = ladder_result(errors, target_error)
    rtol = result["rtol"]
    return {
        **result,
        # Matched at the loosest rung: a looser tolerance might match too.
        "loosest_rung": rtol == max(ladder),
        "loop": loop if rtol == list(errors)[-1] else scipy_loop(problems, horizon_s, t_eval, method, rtol),
    }
