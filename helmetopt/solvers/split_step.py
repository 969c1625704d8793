"""Fixed-step Strang splitting for a linear body with a few stiff nonlinear contacts.

Every impact model in helmetopt is linear (THIM, rigid bodies, neck springs and
dampers) except its contacts (pads, shell springs, facemask), and the pad is what makes
explicit schemes crawl: a velocity-squared damper on a 0.25-0.45 kg skull has a damping
rate ``2F / (m v)`` that grows without bound as the head comes to rest, so explicit
Runge-Kutta needs steps of a few microseconds near the stop. Splitting removes that:

- the linear flow ``dy/dt = A y`` is propagated exactly, ``y <- expm(A h) y``;
- the contacts act as impulses ``J`` along the columns of ``B`` (``y <- y + B J``),
  with their rates ``w = C_w y`` advanced by an L-stable implicit scheme (SDIRK2,
  Newton per stage) at frozen strokes: second order, no step limit from the dampers,
  no chatter at the stop.

Strang's symmetric ordering (half linear step, kick, half linear step) makes the
scheme second order; ``benchmarks/bench_accuracy.py`` measures the error against an
rtol 1e-10 adaptive reference. The step count is fixed, so a vmapped batch does the
same work for every case and reverse-mode autodiff is a plain scan.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from jax.scipy.linalg import expm
from jaxtyping import Array, Float, PyTree

_SDIRK_GAMMA = 1.0 - 2.0**-0.5
"""Alexander's two-stage SDIRK (1977): L-stable, stiffly accurate, second order."""


def _determinant(entries: list[list]) -> Array:
    """Laplace expansion along the first row (K <= 3 here: at most 6 products); the
    empty matrix's determinant is 1, so a 1 x 1 system's cofactor needs no special case."""
    if not entries:
        return 1.0
    return sum(
        (-1) ** j * entries[0][j] * _determinant([row[:j] + row[j + 1 :] for row in entries[1:]])
        for j in range(len(entries))
    )


def _solve_small(matrix: Float[Array, "k k"], rhs: Float[Array, " k"]) -> Float[Array, " k"]:
    """Cramer's rule on scalar entries, ``x = adj(M) b / det(M)``, for a tiny K x K system.

    LAPACK calls under ``vmap`` cost far more than the arithmetic at K <= 3, and on
    scalar entries everything is elementwise over the batch. One divide in all: XLA
    keeps a divide with several users as a kernel of its own, so Gaussian elimination's
    2K divides split a step into dozens of small kernels. The kick's matrix is
    ``I + G D`` with ``G = C M^-1 C^T`` symmetric positive semi-definite and ``D >= 0``
    diagonal, so ``det = det(I + G D) >= 1``: no division by a small number.
    """
    k = rhs.shape[0]
    a = [[matrix[i, j] for j in range(k)] for i in range(k)]

    def minor(row, column):
        return [r[:column] + r[column + 1 :] for i, r in enumerate(a) if i != row]

    cofactor_sums = [
        sum((-1) ** (i + j) * _determinant(minor(j, i)) * rhs[j] for j in range(k))
        for i in range(k)
    ]
    return jnp.stack(cofactor_sums) / _determinant(a)


def _fused_matvec(matrix: Float[Array, "m n"], vector: Float[Array, " n"]) -> Float[Array, " m"]:
    """``matrix @ vector`` as a broadcast product and sum: under ``vmap`` a batched
    ``dot`` of a few rows is one library call per use, while this fuses with its
    neighbours (the kick's small products then cost a fraction of a kernel each)."""
    return jnp.sum(matrix * vector[None, :], axis=1)


class LinearContactSystem(eqx.Module):
    """``dy/dt = A y + B F(s, w)`` with strokes ``s = C_s y`` and rates ``w = C_w y``.

    ``contact_forces_N(s, w)`` gives the K contacts' forces [N] (each compression only,
    bottoming included), contact k's depending on its own ``s_k, w_k`` only; column k
    of ``B`` is the state change per unit impulse of contact k [state units / (N s)].
    """

    state_matrix: Float[Array, "n n"]
    impulse_matrix: Float[Array, "n k"]
    stroke_matrix: Float[Array, "k n"]
    rate_matrix: Float[Array, "k n"]
    contact_forces_N: Callable[[Array, Array], Array]

    @classmethod
    def from_dynamics(
        cls,
        dynamics: Callable[[PyTree, Array], PyTree],
        strokes_m: Callable[[PyTree], Array],
        stroke_rates_m_s: Callable[[PyTree], Array],
        contact_forces_N: Callable[[Array, Array], Array],
        example_state: PyTree,
        num_contacts: int,
    ) -> tuple["LinearContactSystem", Callable[[Array], PyTree]]:
        """Read ``A``, ``B``, ``C_s``, ``C_w`` off a model written as ``dynamics(y, F)``.

        ``dynamics`` must be linear in the state and in the K contact forces ``F`` [N]
        (every helmetopt head and rig is); its exact Jacobians are those matrices, so
        the split solver runs the very equations the adaptive solver runs. Returns the
        system on the flattened state and the function that unflattens a state.
        """
        flat, unflatten = ravel_pytree(example_state)
        zero_state = jnp.zeros_like(flat)
        zero_forces = jnp.zeros(num_contacts)

        def flat_dynamics(y, forces):
            return ravel_pytree(dynamics(unflatten(y), forces))[0]

        return (
            cls(
                state_matrix=jax.jacfwd(flat_dynamics)(zero_state, zero_forces),
                impulse_matrix=jax.jacfwd(flat_dynamics, argnums=1)(zero_state, zero_forces),
                stroke_matrix=jax.jacfwd(lambda y: strokes_m(unflatten(y)))(zero_state),
                rate_matrix=jax.jacfwd(lambda y: stroke_rates_m_s(unflatten(y)))(zero_state),
                contact_forces_N=contact_forces_N,
            ),
            unflatten,
        )


class SplitStepSolver(eqx.Module):
    """Strang splitting with ``num_steps`` fixed steps of ``step_s`` [s].

    Defaults: 25 us steps over 40 ms; observations every 4 steps (10 kHz, the SAE J211
    minimum for head acceleration); two Newton iterations per SDIRK stage, started from
    the previous step's rate changes. Only the last iteration is differentiated (the
    implicit-function-theorem derivative), so more iterations cost forward time only.
    """

    step_s: float = eqx.field(static=True, default=2.5e-5)
    num_steps: int = eqx.field(static=True, default=1600)
    save_every: int = eqx.field(static=True, default=4)
    newton_iterations: int = eqx.field(static=True, default=2)

    @property
    def horizon_s(self) -> float:
        """Simulated time [s]."""
        return self.step_s * self.num_steps

    def sample_times_s(self) -> np.ndarray:
        """Times [s] of the observations returned by :meth:`integrate`.

        A NumPy array on purpose: it stays a compile-time constant under ``jit``, so
        metrics such as HIC can bound their window search by the known spacing.
        """
        steps = np.arange(self.num_steps // self.save_every) * self.save_every
        return (steps + 0.5) * self.step_s

    def _kick(self, system: LinearContactSystem, coupling: Float[Array, "k k"], y, predicted_changes):
        """Contact impulses over one step from the state ``y`` before it.

        With the strokes frozen, the contact rates obey ``dw/dt = R F(s, w)`` with
        ``R = C_w B``, solved by SDIRK2. L-stability matters: near the stop the damper's
        rate constant reaches 1e6 1/s, where the (merely A-stable) implicit midpoint
        rule flips the sign of ``w`` every step and the force chatters.

        ``coupling`` is ``R`` (constant, so computed once per integration).
        ``predicted_changes`` are the two stages' rate changes of the previous step,
        Newton's starting guesses. Returns the new state, the step's mean forces [N] and
        this step's stage rate changes (the next step's guesses).
        """
        strokes = _fused_matvec(system.stroke_matrix, y)
        rates_before = _fused_matvec(system.rate_matrix, y)
        h = self.step_s

        def forces_at(rates):
            return system.contact_forces_N(strokes, rates)

        def stage(base, predicted_change):
            def newton_step(rates):
                # Each contact's force depends on its own rate only, so one JVP gives
                # the diagonal of dF/dw and the Jacobian is I - gamma h R diag(F').
                value, slopes = jax.jvp(forces_at, (rates,), (jnp.ones_like(rates),))
                residual_value = rates - base - _SDIRK_GAMMA * h * _fused_matvec(coupling, value)
                # At the root the derivative of the Jacobian drops out (it multiplies a
                # zero residual), so it is held constant: no second derivatives in reverse.
                jacobian = jax.lax.stop_gradient(
                    jnp.eye(rates.shape[0]) - _SDIRK_GAMMA * h * coupling * slopes[None, :]
                )
                return rates - _solve_small(jacobian, residual_value)

            # The rates change smoothly from step to step, so the last step's change is
            # a close guess. From it, on the 24-test matrix and all five helmets, two
            # iterations match ten to 5.6e-6 in every peak metric (three: 4e-11), far
            # below the 25 us discretisation error of ~1e-2, and the gradient is within
            # ~2e-5 of the converged stages' (three iterations: 3e-8, at ~20 % more
            # forward time); a cold start needs five, as the stiff damper near its stop
            # converges slowly from afar. A guess that overshoots into the unloaded
            # region (zero force and slope) is harmless: the next iterate is the
            # unloaded solution, to the right of the root, where the residual is convex
            # and increasing and Newton descends monotonically.
            rates = jax.lax.stop_gradient(base + predicted_change)
            for _ in range(self.newton_iterations - 1):
                rates = jax.lax.stop_gradient(newton_step(rates))
            # The last step from the (gradient-free) near-converged root carries the
            # implicit-function-theorem derivative, so reverse mode skips the earlier
            # iterations.
            rates = newton_step(rates)
            return rates, jax.lax.stop_gradient(rates - base)

        first, first_change = stage(rates_before, predicted_changes[0])
        first_forces = forces_at(first)
        second, second_change = stage(
            rates_before + (1.0 - _SDIRK_GAMMA) * h * _fused_matvec(coupling, first_forces), predicted_changes[1]
        )
        mean_forces = (1.0 - _SDIRK_GAMMA) * first_forces + _SDIRK_GAMMA * forces_at(second)
        return y + _fused_matvec(system.impulse_matrix, h * mean_forces), mean_forces, (first_change, second_change)

    def integrate(
        self,
        system: LinearContactSystem,
        y0: Float[Array, " n"],
        observe: Callable[[Array, Array], PyTree],
    ) -> tuple[Float[Array, " n"], PyTree, PyTree]:
        """Integrate from ``y0``; ``observe(y, forces_N)`` is a pytree of scalars.

        Returns the final state, ``observe`` at every ``save_every``-th step (times
        :meth:`sample_times_s`), and the maximum of each observed scalar over every step
        of each block, so that peaks keep the full step resolution.
        """
        # Merged Strang steps: z = expm(A h/2) y is the state just before each kick, and
        # z <- expm(A h) K(z) advances it by one step. JAX's default cap of 16
        # squarings returns NaN once |A h| exceeds ~3e5; more cost nothing here.
        half = expm(system.state_matrix * (0.5 * self.step_s), max_squarings=48)
        full = half @ half
        coupling = system.rate_matrix @ system.impulse_matrix

        def one_step(carry, _):
            z, predicted_changes = carry
            kicked, forces, changes = self._kick(system, coupling, z, predicted_changes)
            return (full @ kicked, changes), (z, forces)

        def saved_block(carry, _):
            # Unrolling two steps lets XLA fuse across step boundaries; four gave the same
            # forward time and a ~13 % slower gradient (dev CPU, 24-test matrix).
            carry, (zs, forces) = jax.lax.scan(one_step, carry, None, length=self.save_every, unroll=min(self.save_every, 2))
            observed = jax.vmap(observe)(zs, forces)
            first = jax.tree.map(lambda leaf: leaf[0], observed)
            return carry, (first, jax.tree.map(lambda leaf: jnp.max(leaf, axis=0), observed))

        blocks = self.num_steps // self.save_every
        no_change = jnp.zeros(system.impulse_matrix.shape[1], dtype=y0.dtype)
        (z, _), (samples, block_maxima) = jax.lax.scan(
            saved_block, (half @ y0, (no_change, no_change)), None, length=blocks
        )
        return jnp.linalg.solve(half, z), samples, block_maxima
