"""Augmented Lagrangian method with a damped Newton inner solver, in pure JAX.

Minimises ``f(z)`` subject to ``h(z) = 0`` and ``g(z) <= 0`` (Nocedal & Wright,
Numerical Optimization, 2nd ed., sec. 17.4, with the inequality form of Rockafellar's
shifted penalty). It is meant for small problems (tens of variables, e.g. the force
OCP's 42): the inner loop forms the exact Hessian of the augmented Lagrangian and takes
Newton steps. A first-order inner solver is a poor fit there: near the optimum many
epigraph and bound constraints are active at once, the penalty term ``rho J^T J`` makes
the augmented Lagrangian stiff and piecewise quadratic, and L-BFGS still had gradient
norms of ~1e-3 after 200 steps, so the multiplier updates stalled. Newton settles each
active set in a few steps. Both loops stop on convergence; a vmapped batch runs until its
slowest case stops.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._smooth import positive_part_squared


def inequality_penalty(
    residuals: Float[Array, " q"], multipliers: Float[Array, " q"], penalty: Float[ArrayLike, ""]
) -> Float[Array, ""]:
    """The augmented Lagrangian's term for ``g <= 0`` (Rockafellar's shifted penalty;
    N&W sec. 17.4): ``(rho/2) sum(max(0, g + mu/rho)^2 - (mu/rho)^2)``. C1 in ``g``;
    zero at ``g = 0`` for any ``mu``; its gradient is ``max(0, mu + rho g)``, the
    multiplier estimate that :func:`updated_multipliers` keeps."""
    shift = multipliers / penalty
    return 0.5 * penalty * jnp.sum(positive_part_squared(residuals + shift) - shift**2)


def updated_multipliers(
    residuals: Float[ArrayLike, " q"], multipliers: Float[ArrayLike, " q"], penalty: Float[ArrayLike, ""]
) -> Float[Array, " q"]:
    """First-order multiplier update for ``g <= 0`` (N&W sec. 17.4): ``max(0, mu + rho g)``."""
    return jnp.maximum(multipliers + penalty * residuals, 0.0)


class ConstrainedResult(eqx.Module):
    """Solution, multipliers and the largest constraint violation (same units as h, g)."""

    z: Float[Array, " n"]
    equality_multipliers: Float[Array, " p"]
    inequality_multipliers: Float[Array, " q"]
    max_violation: Float[Array, ""]


class AugmentedLagrangian(eqx.Module):
    """Outer multiplier updates around up to ``inner_iterations`` damped Newton steps.

    The penalty grows by ``penalty_growth`` whenever the violation has not shrunk to a
    quarter of its previous value (Nocedal & Wright, Framework 17.3), unless it is
    already below ``violation_tolerance``: raising it further only stiffens the inner
    problem. The method stops after ``outer_iterations``, or once the violation is below
    ``violation_tolerance`` and the inner loop has converged (Newton decrement
    ``g^T H^-1 g`` below ``decrement_tolerance``, in the units of ``f``): the test of N&W
    Algorithm 17.4, with the decrement for the gradient norm. The tolerances suit problems
    scaled so that ``f``, ``z`` and the constraints are of order one.
    """

    outer_iterations: int = eqx.field(static=True, default=30)
    inner_iterations: int = eqx.field(static=True, default=50)
    initial_penalty: float = eqx.field(static=True, default=10.0)
    penalty_growth: float = eqx.field(static=True, default=4.0)
    max_penalty: float = eqx.field(static=True, default=1e7)
    violation_tolerance: float = eqx.field(static=True, default=1e-9)
    decrement_tolerance: float = eqx.field(static=True, default=1e-12)
    # Eigenvalues below this fraction of the largest count as this in the decrement, so
    # that a direction in which f is flat does not keep a converged loop running.
    curvature_floor: float = eqx.field(static=True, default=1e-10)

    def minimise(
        self,
        objective: Callable[[Array], Array],
        constraints: Callable[[Array], tuple[Array, Array]],
        z0: Float[Array, " n"],
    ) -> ConstrainedResult:
        """Run the method from ``z0``; ``constraints(z)`` returns the vectors ``(h, g)``."""
        h0, g0 = constraints(z0)

        def violation(h, g):
            return jnp.maximum(jnp.max(jnp.abs(h)), jnp.max(jnp.maximum(g, 0.0)))

        def outer(carry):
            z, lam, mu, rho, previous, count, _ = carry

            def lagrangian(z):
                h, g = constraints(z)
                return objective(z) + lam @ h + 0.5 * rho * (h @ h) + inequality_penalty(g, mu, rho)

            z, decrement = self._inner(lagrangian, z)
            h, g = constraints(z)
            lam = lam + rho * h
            mu = updated_multipliers(g, mu, rho)
            current = violation(h, g)
            stalled = (current > 0.25 * previous) & (current > self.violation_tolerance)
            rho = jnp.where(stalled, jnp.minimum(rho * self.penalty_growth, self.max_penalty), rho)
            done = (current <= self.violation_tolerance) & (decrement <= self.decrement_tolerance)
            return z, lam, mu, rho, current, count + 1, done

        def running(carry):
            *_, count, done = carry
            return (count < self.outer_iterations) & ~done

        start = (
            z0,
            jnp.zeros_like(h0),
            jnp.zeros_like(g0),
            jnp.asarray(self.initial_penalty),
            violation(h0, g0),
            0,
            jnp.asarray(False),
        )
        z, lam, mu, *_ = jax.lax.while_loop(running, outer, start)
        return ConstrainedResult(z, lam, mu, violation(*constraints(z)))

    def _inner(self, fun, z):
        """Modified Newton (N&W sec. 3.4: the Hessian's eigenvalues by magnitude, so a
        saddle is left, not approached) with Levenberg-Marquardt damping in place of a
        line search: a step that fails the Armijo test is retried with 16x the damping,
        an accepted one quarters it. Returns the point and its last Newton decrement."""
        gradient, hessian = jax.grad(fun), jax.hessian(fun)

        def step(carry):
            z, value, damping, count, _ = carry
            grad = gradient(z)
            curvature, basis = jnp.linalg.eigh(hessian(z))
            curvature = jnp.abs(curvature)
            largest = jnp.max(curvature)
            projected = basis.T @ grad
            decrement = jnp.sum(projected**2 / jnp.maximum(curvature, self.curvature_floor * largest))
            direction = -basis @ (projected / (curvature + damping * largest))
            trial = fun(z + direction)
            # Written so that a non-finite trial (t_f overflowing, say) is rejected.
            accepted = trial <= value + 1e-4 * (grad @ direction)
            return (
                jnp.where(accepted, z + direction, z),
                jnp.where(accepted, trial, value),
                jnp.where(accepted, jnp.maximum(damping / 4, 1e-12), 16 * damping),
                count + 1,
                decrement,
            )

        def running(carry):
            *_, count, decrement = carry
            return (count < self.inner_iterations) & (decrement > self.decrement_tolerance)

        # The damping is relative to the largest curvature: 1e-6 starts as almost pure Newton.
        start = (z, fun(z), jnp.asarray(1e-6), 0, jnp.asarray(jnp.inf))
        z, _, _, _, decrement = jax.lax.while_loop(running, step, start)
        return z, decrement
