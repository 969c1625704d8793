"""Augmented Lagrangian method with an L-BFGS inner solver (optax), in pure JAX.

Minimises ``f(z)`` subject to ``h(z) = 0`` and ``g(z) <= 0`` (Nocedal & Wright,
Numerical Optimization, 2nd ed., sec. 17.4, with the inequality form of Rockafellar's
shifted penalty). The outer loop has a fixed trip count; the inner loop stops on a small
gradient, so a converged case costs one gradient per outer iteration.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
from jaxtyping import Array, Float

from .._smooth import positive_part_squared


class ConstrainedResult(eqx.Module):
    """Solution, multipliers and the largest constraint violation (same units as h, g)."""

    z: Float[Array, " n"]
    equality_multipliers: Float[Array, " p"]
    inequality_multipliers: Float[Array, " q"]
    max_violation: Float[Array, ""]


class AugmentedLagrangian(eqx.Module):
    """Outer multiplier updates around ``inner_iterations`` L-BFGS steps.

    The penalty grows by ``penalty_growth`` whenever the violation has not shrunk to a
    quarter of its previous value (Nocedal & Wright, Framework 17.3).
    """

    outer_iterations: int = eqx.field(static=True, default=30)
    inner_iterations: int = eqx.field(static=True, default=200)
    initial_penalty: float = eqx.field(static=True, default=10.0)
    penalty_growth: float = eqx.field(static=True, default=4.0)
    max_penalty: float = eqx.field(static=True, default=1e7)
    gradient_tolerance: float = eqx.field(static=True, default=1e-10)

    def minimise(
        self,
        objective: Callable[[Array], Array],
        constraints: Callable[[Array], tuple[Array, Array]],
        z0: Float[Array, " n"],
    ) -> ConstrainedResult:
        """Run the method from ``z0``; ``constraints(z)`` returns the vectors ``(h, g)``."""
        h0, g0 = constraints(z0)
        lam, mu = jnp.zeros_like(h0), jnp.zeros_like(g0)

        def violation(z):
            h, g = constraints(z)
            return jnp.maximum(jnp.max(jnp.abs(h)), jnp.max(jnp.maximum(g, 0.0)))

        def outer(carry, _):
            z, lam, mu, rho, previous = carry

            def lagrangian(z):
                h, g = constraints(z)
                shifted = positive_part_squared(g + mu / rho) - (mu / rho) ** 2
                return objective(z) + lam @ h + 0.5 * rho * (h @ h) + 0.5 * rho * jnp.sum(shifted)

            z = self._inner(lagrangian, z)
            h, g = constraints(z)
            lam = lam + rho * h
            mu = jnp.maximum(mu + rho * g, 0.0)
            current = jnp.maximum(jnp.max(jnp.abs(h)), jnp.max(jnp.maximum(g, 0.0)))
            rho = jnp.where(current > 0.25 * previous, jnp.minimum(rho * self.penalty_growth, self.max_penalty), rho)
            return (z, lam, mu, rho, current), None

        start = (z0, lam, mu, jnp.asarray(self.initial_penalty), violation(z0))
        (z, lam, mu, _, _), _ = jax.lax.scan(outer, start, None, length=self.outer_iterations)
        return ConstrainedResult(z, lam, mu, violation(z))

    def _inner(self, fun, z):
        """L-BFGS (zoom line search) until the gradient norm is below ``gradient_tolerance``
        or ``inner_iterations`` steps; a vmapped call stops with its slowest case."""
        optimiser = optax.lbfgs()
        value_and_grad = optax.value_and_grad_from_state(fun)

        def step(carry):
            z, state = carry
            value, grad = value_and_grad(z, state=state)
            updates, state = optimiser.update(grad, state, z, value=value, grad=grad, value_fn=fun)
            following = optax.apply_updates(z, updates)
            # A converged line search can return non-finite steps; keep the last good point.
            return jnp.where(jnp.all(jnp.isfinite(following)), following, z), state

        def running(carry):
            _, state = carry
            count = optax.tree_utils.tree_get(state, "count")
            gradient = optax.tree_utils.tree_norm(optax.tree_utils.tree_get(state, "grad"))
            return (count == 0) | ((count < self.inner_iterations) & (gradient >= self.gradient_tolerance))

        z, _ = jax.lax.while_loop(running, step, (z, optimiser.init(z)))
        return z
