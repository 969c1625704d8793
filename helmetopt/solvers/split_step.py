"""Fixed-step Strang splitting for a linear body with one stiff nonlinear contact.

Every impact model in helmetopt is linear (THIM, rigid bodies, neck springs and
dampers) except the pad force, and the pad is what makes explicit schemes crawl: a
velocity-squared damper on a 0.25-0.45 kg skull has a damping rate ``2F / (m v)`` that
grows without bound as the head comes to rest, so explicit Runge-Kutta needs steps of a
few microseconds near the stop. Splitting the two removes that limit:

- the linear flow ``dy/dt = A y`` is propagated exactly, ``y <- expm(A h) y``;
- the pad acts as an impulse ``J = h F(s, w_mid)`` along ``b`` (``y <- y + b J``) with
  the contact rate ``w`` solved implicitly at the step midpoint by Newton's method
  (implicit midpoint: A-stable, second order, no step limit from the damper).

Strang's symmetric ordering (half linear step, kick, half linear step) makes the
scheme second order; ``benchmarks/bench_accuracy.py`` measures the error against an
rtol 1e-10 adaptive reference. The step count is fixed, so a vmapped batch does the
same work for every case and reverse-mode autodiff is a plain scan.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.scipy.linalg import expm
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float, PyTree


class LinearContactSystem(eqx.Module):
    """``dy/dt = A y + b F(s, w)`` with stroke ``s = c_s . y`` and rate ``w = c_w . y``.

    ``contact_force_N(s, w)`` [N] is the pad's compression-only force, bottoming
    included; ``b`` is the state change per unit impulse [state units / (N s)], so
    ``c_w . b < 0`` (the pad slows its own compression).
    """

    state_matrix: Float[Array, "n n"]
    impulse_vector: Float[Array, " n"]
    stroke_vector: Float[Array, " n"]
    rate_vector: Float[Array, " n"]
    contact_force_N: Callable[[Array, Array], Array]

    @classmethod
    def from_dynamics(
        cls,
        dynamics: Callable[[PyTree, Array], PyTree],
        stroke_m: Callable[[PyTree], Array],
        stroke_rate_m_s: Callable[[PyTree], Array],
        contact_force_N: Callable[[Array, Array], Array],
        example_state: PyTree,
    ) -> tuple["LinearContactSystem", Callable[[Array], PyTree]]:
        """Read ``A``, ``b``, ``c_s``, ``c_w`` off a model written as ``dynamics(y, F)``.

        ``dynamics`` must be linear in the state and in the contact force ``F`` [N]
        (every helmetopt head and rig is); its exact Jacobians are those matrices, so
        the split solver runs the very equations the adaptive solver runs. Returns the
        system on the flattened state and the function that unflattens a state.
        """
        flat, unflatten = ravel_pytree(example_state)
        zero_state = jnp.zeros_like(flat)

        def flat_dynamics(y, force):
            return ravel_pytree(dynamics(unflatten(y), force))[0]

        state_matrix = jax.jacfwd(flat_dynamics)(zero_state, jnp.zeros(()))
        impulse_vector = jax.jacfwd(flat_dynamics, argnums=1)(zero_state, jnp.zeros(()))
        stroke_vector = jax.grad(lambda y: stroke_m(unflatten(y)))(zero_state)
        rate_vector = jax.grad(lambda y: stroke_rate_m_s(unflatten(y)))(zero_state)
        system = cls(state_matrix, impulse_vector, stroke_vector, rate_vector, contact_force_N)
        return system, unflatten


class SplitStepSolver(eqx.Module):
    """Strang splitting with ``num_steps`` fixed steps of ``step_s`` [s].

    Defaults: 25 us steps (max |x_b - x_s| within ~0.1 % of an rtol 1e-10 reference at
    9.3 m/s on the closed-form damper, see ``benchmarks/bench_accuracy.py``) over 40 ms;
    observations every 4 steps (10 kHz, ample for HIC and DAMAGE).
    """

    step_s: float = eqx.field(static=True, default=2.5e-5)
    num_steps: int = eqx.field(static=True, default=1600)
    save_every: int = eqx.field(static=True, default=4)
    newton_iterations: int = eqx.field(static=True, default=3)

    @property
    def horizon_s(self) -> float:
        """Simulated time [s]."""
        return self.step_s * self.num_steps

    def sample_times_s(self) -> Float[Array, " k"]:
        """Times [s] of the observations returned by :meth:`integrate`."""
        steps = jnp.arange(self.num_steps // self.save_every) * self.save_every
        return (steps + 0.5) * self.step_s

    def _kick(self, system: LinearContactSystem, y):
        """Implicit-midpoint contact impulse; returns the new state and the force [N]."""
        stroke = system.stroke_vector @ y
        rate_before = system.rate_vector @ y
        rate_per_impulse = system.rate_vector @ system.impulse_vector
        h = self.step_s

        def residual(rate_after):
            midpoint = 0.5 * (rate_before + rate_after)
            return rate_after - rate_before - rate_per_impulse * h * system.contact_force_N(stroke, midpoint)

        # Explicit-Euler guess, then Newton on the scalar residual (monotone for any pad
        # whose force grows with compression rate, so it converges from either side).
        rate_after = rate_before + rate_per_impulse * h * system.contact_force_N(stroke, rate_before)
        for _ in range(self.newton_iterations):
            value, slope = jax.jvp(residual, (rate_after,), (jnp.ones_like(rate_after),))
            rate_after = rate_after - value / slope
        force = system.contact_force_N(stroke, 0.5 * (rate_before + rate_after))
        return y + system.impulse_vector * (h * force), force

    def integrate(
        self,
        system: LinearContactSystem,
        y0: Float[Array, " n"],
        observe: Callable[[Array, Array], PyTree],
    ) -> tuple[Float[Array, " n"], PyTree, PyTree]:
        """Integrate from ``y0``; ``observe(y, force_N)`` is a pytree of scalars.

        Returns the final state, ``observe`` at every ``save_every``-th step (times
        :meth:`sample_times_s`), and the maximum of each observed scalar over every step
        of each block, so that peaks keep the full step resolution.
        """
        # Merged Strang steps: z = expm(A h/2) y is the state just before each kick,
        # and z <- expm(A h) K(z) advances it by one full step.
        # JAX's default cap of 16 squarings returns NaN once |A h| exceeds ~3e5 (stiff
        # custom heads); more squarings cost nothing at ordinary stiffness.
        half = expm(system.state_matrix * (0.5 * self.step_s), max_squarings=48)
        full = half @ half

        def one_step(z, _):
            kicked, force = self._kick(system, z)
            return full @ kicked, (z, force)

        def saved_block(z, _):
            z, (zs, forces) = jax.lax.scan(one_step, z, None, length=self.save_every)
            observed = jax.vmap(observe)(zs, forces)
            first = jax.tree.map(lambda leaf: leaf[0], observed)
            return z, (first, jax.tree.map(lambda leaf: jnp.max(leaf, axis=0), observed))

        blocks = self.num_steps // self.save_every
        z, (samples, block_maxima) = jax.lax.scan(saved_block, half @ y0, None, length=blocks)
        return jnp.linalg.solve(half, z), samples, block_maxima
