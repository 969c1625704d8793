"""Fixed-step exponential DIRK for a linear body with a few stiff nonlinear contacts.

Every impact model in helmetopt is linear (THIM, rigid bodies, neck springs and
dampers) except its contacts (pads, shell springs, facemask), and the pad is what makes
explicit schemes crawl: a velocity-squared damper on a 0.25-0.45 kg skull has a damping
rate ``2F / (m v)`` that grows without bound as the head comes to rest, so explicit
Runge-Kutta needs steps of a few microseconds near the stop.

The scheme treats the linear part exactly and the contact forces implicitly. By the
variation-of-constants formula, ``y(t + h) = e^{hA} y(t) + int_0^h e^{(h - r)A} B F dr``;
approximating ``F`` by its values at two stage times gives an exponential Runge-Kutta
method (Hochbruck and Ostermann, Acta Numerica 19, 2010, sec. 2). Here the stages are
those of Alexander's SDIRK2 (SIAM J. Numer. Anal. 14, 1977): ``c = (gamma, 1)``,
``gamma = 1 - 1/sqrt(2)``, each stage implicit in its own contact forces::

    Y1 = e^{gamma h A} y + gamma h phi1(gamma h A) B F1,     F1 = F(C Y1)
    y+ = e^{hA} y + h (b1(hA) B F1 + b2(hA) B F2),           F2 = F(C y+)
    b1 = (phi1 - phi2) / (1 - gamma),  b2 = (phi2 - gamma phi1) / (1 - gamma)

``b1 + b2 = phi1`` and ``gamma b1 + b2 = phi2`` are the stiff order-2 conditions
(ibid., sec. 2.3), and the scheme reduces to SDIRK2 as ``A -> 0``: L-stable and stiffly
accurate in the contacts, so the stiff damper neither limits the step nor chatters at
the stop. Unlike a splitting of the body's motion from the contacts (Strang), the two
are solved together within each stage, so there is no splitting error between them
(which dominated on the NFL matrix: benchmarks/RESULTS.md, accuracy). The step count is fixed, so a vmapped batch does
the same work for every case and reverse-mode autodiff is a plain scan.
"""

import functools
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float, PyTree

from .._validate import InputError, require_positive
from .base import AbstractImpactSolver, ImpactPeaks, ImpactSolution, Observe, require_count
from .matrix_exponential import augmented_exponential

_SDIRK_GAMMA = 1.0 - 2.0**-0.5
"""Alexander's two-stage SDIRK (1977): L-stable, stiffly accurate, second order."""


def _minor_determinants(entries: list[list]) -> Callable[[tuple[int, ...], tuple[int, ...]], Array]:
    """``det(rows, columns)``: the determinant of the square submatrix of ``entries`` (a
    K x K matrix as nested lists of scalars) on those rows and columns, by Laplace
    expansion along its first row; the empty matrix's determinant is 1, so a 1 x 1
    system's cofactor needs no special case.

    Each minor is expanded once and reused: the determinant and the K^2 cofactors of the
    adjugate share most of their minors, and expanding each afresh traces ~K! products
    per cofactor (thousands of operations per solve at K = 4), which XLA would merge
    again only after paying to trace, lower and optimise them.
    """
    cache = {}

    def det(rows: tuple[int, ...], columns: tuple[int, ...]):
        if not rows:
            return 1.0
        if (rows, columns) not in cache:
            cache[rows, columns] = sum(
                (-1) ** j * entries[rows[0]][column] * det(rows[1:], columns[:j] + columns[j + 1 :])
                for j, column in enumerate(columns)
            )
        return cache[rows, columns]

    return det


def _adjugate_and_determinant(matrix: Float[Array, "k k"]) -> tuple[list[list], Array]:
    """``adj(M)`` of a tiny K x K matrix as nested lists of scalar entries, each a signed
    cofactor, and ``det(M)``."""
    k = matrix.shape[0]
    det = _minor_determinants([[matrix[i, j] for j in range(k)] for i in range(k)])
    every = tuple(range(k))

    def without(index):
        return every[:index] + every[index + 1 :]

    adjugate = [[(-1) ** (i + j) * det(without(j), without(i)) for j in range(k)] for i in range(k)]
    return adjugate, det(every, every)


@jax.custom_jvp
def _solve_held(matrix: Float[Array, "k k"], rhs: Float[Array, " k"]) -> Float[Array, " k"]:
    """``stop_gradient(M)^-1 b`` for a tiny K x K system: the matrix is held constant in
    derivatives (a Newton step's Jacobian: at the root its derivative multiplies a zero
    residual), the right-hand side is not.

    Cramer's rule on scalar entries, ``x = adj(M) b / det(M)``: LAPACK calls under
    ``vmap`` cost far more than the arithmetic at K <= 4, and on scalar entries
    everything is elementwise over the batch. One divide in all: XLA keeps a divide with
    several users as a kernel of its own, so Gaussian elimination's 2K divides split a
    step into dozens of small kernels. A stage's Newton matrix is ``I + D G`` to first
    order in the step, with ``G ~ c h C M^-1 C^T`` symmetric positive semi-definite and
    ``D = df/dw >= 0`` diagonal, so ``det >= 1`` up to the small stroke terms: no
    division by a small number.
    """
    adjugate, determinant = _adjugate_and_determinant(matrix)
    k = rhs.shape[0]
    return jnp.stack([sum(adjugate[i][j] * rhs[j] for j in range(k)) for i in range(k)]) / determinant


@_solve_held.defjvp
def _solve_held_jvp(primals, tangents):
    # Under differentiation the inverse is formed once and both the value and the
    # tangent are products with it, so reverse mode transposes one K x K product per
    # solve instead of Cramer's rule on scalar entries, which is cheaper to run and to
    # compile (benchmarks/RESULTS.md).
    # The matrix's tangent is dropped: the function holds it constant by definition.
    matrix, rhs = primals
    _, rhs_tangent = tangents
    adjugate, determinant = _adjugate_and_determinant(jax.lax.stop_gradient(matrix))
    inverse = jnp.stack([jnp.stack(row) for row in adjugate]) / determinant
    return _fused_matvec(inverse, rhs), _fused_matvec(inverse, rhs_tangent)


def _fused_matvec(matrix: Float[Array, "m n"], vector: Float[Array, " n"]) -> Float[Array, " m"]:
    """``matrix @ vector`` as a broadcast product and sum, for a Newton iteration's
    K x K products: under ``vmap`` a batched ``dot`` is one library call per use, while
    this fuses with its neighbours (each product then costs a fraction of a kernel)."""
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
        the fixed-step solver runs the very equations the adaptive solver runs. Returns the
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

    @classmethod
    def from_model(cls, model, example_state: PyTree) -> tuple["LinearContactSystem", Callable[[Array], PyTree]]:
        """:meth:`from_dynamics` of a contact model (:mod:`helmetopt.solvers.base`)."""
        num_contacts = jax.eval_shape(model.contact_strokes_m, example_state).shape[0]
        return cls.from_dynamics(
            model.dynamics,
            model.contact_strokes_m,
            model.contact_rates_m_s,
            model.contact_forces_N,
            example_state,
            num_contacts=num_contacts,
        )


def _embedding(live: np.ndarray, flat0: Float[Array, " m"], unflatten: Callable[[Array], PyTree]):
    """``y -> unflatten(flat0 with y at the indices live)``, built from slices and a
    concatenation (static runs of ``live``) rather than a scatter, so that XLA folds the
    unread entries away inside the step loop."""
    runs, start = [], 0
    for index in range(1, live.size + 1):
        if index == live.size or live[index] != live[index - 1] + 1:
            runs.append((int(live[start]), int(live[index - 1]) + 1, start))
            start = index

    def full(y):
        pieces, position = [], 0
        for first, end, offset in runs:
            pieces += [flat0[position:first], y[offset : offset + end - first]]
            position = end
        pieces.append(flat0[position:])
        return unflatten(jnp.concatenate([piece.astype(y.dtype) for piece in pieces]))

    return full


def _accumulate(newton: tuple[Array, Array], correction_N: Array, forces_N: Array) -> tuple[Array, Array]:
    """The running sums over the steps of each contact's end-stage Newton correction and
    of its |force| [N] (contacts on the first axis), with one step's added."""
    remainder, force = newton
    return remainder + correction_N, force + jnp.abs(forces_N)


def _newton_residual(remainder_N: Array, force_N: Array) -> Array:
    """The run's Newton residual [-]: the impulse of the end stages' unconverged remainder
    (Newton's estimate of their force errors) relative to the contacts' impulse, both
    summed over the contacts and steps (0 without contact). Per case: contacts on the
    first axis, a batch's cases on the last."""
    total = jnp.sum(force_N, axis=0)
    return jnp.sum(remainder_N, axis=0) / jnp.maximum(total, jnp.finfo(total.dtype).tiny)


class ExponentialDIRKSolver(AbstractImpactSolver):
    """The exponential SDIRK2 scheme (module docstring) with ``num_steps`` fixed steps of
    ``step_s`` [s].

    Defaults: 50 us steps over 40 ms; observations every 2 steps (10 kHz, the SAE J211
    minimum for head acceleration); two Newton iterations per stage, started from the
    latest forces known (the step's start for the first stage, the first stage's for the
    end). Only the last iteration is differentiated (the
    implicit-function-theorem derivative), so more iterations cost forward time only.
    ``first_stage_newton_iterations`` (default: ``newton_iterations``) sets the first
    stage's own count: its forces enter the step's end only through the second stage's
    solve and the weight ``b1``, so an unconverged remainder there costs less accuracy
    than one in the second stage (benchmarks/RESULTS.md, throughput).

    ``num_steps`` must be a multiple of ``save_every``, so that the samples and the
    peaks cover the same steps; every count is at least 1.

    The iteration count is fixed, so each solve reports how far its iterations stopped
    from the root, ``newton_residual`` (:func:`_newton_residual`; the result checks
    refuse a run above ``helmetopt.scenarios.result_checks.NEWTON_RESIDUAL_LIMIT``).
    """

    scheme: ClassVar[str] = "exponential SDIRK2, fixed step"
    step_s: float = eqx.field(static=True, default=5.0e-5)
    num_steps: int = eqx.field(static=True, default=800)
    save_every: int = eqx.field(static=True, default=2)
    newton_iterations: int = eqx.field(static=True, default=2)
    first_stage_newton_iterations: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        require_positive("ExponentialDIRKSolver step_s [s]", self.step_s, "the default is 5e-5")
        require_count("ExponentialDIRKSolver num_steps", self.num_steps)
        require_count("ExponentialDIRKSolver save_every", self.save_every)
        if self.num_steps % self.save_every != 0:
            raise InputError(
                f"ExponentialDIRKSolver num_steps {self.num_steps} is not a multiple of save_every "
                f"{self.save_every}: the last {self.num_steps % self.save_every} steps would be neither sampled "
                "nor in the sampled peaks; choose num_steps a multiple of save_every"
            )
        require_count("ExponentialDIRKSolver newton_iterations", self.newton_iterations)
        if self.first_stage_newton_iterations is not None:
            require_count("ExponentialDIRKSolver first_stage_newton_iterations", self.first_stage_newton_iterations)

    @property
    def horizon_s(self) -> float:
        """Simulated time [s]."""
        return self.step_s * self.num_steps

    def sample_times_s(self) -> np.ndarray:
        """Times [s] of the observations returned by :meth:`integrate`: the end of the
        first step of each block of ``save_every``.

        A NumPy array on purpose: it stays a compile-time constant under ``jit``, so
        metrics such as HIC can bound their window search by the known spacing.
        """
        steps = np.arange(self.num_steps // self.save_every) * self.save_every
        return (steps + 1.0) * self.step_s

    def _stage_forces(
        self,
        system: LinearContactSystem,
        strokes_m,
        rates_m_s,
        stroke_gain,
        rate_gain,
        guess_N,
        iterations: int,
        measured: bool,
    ):
        """Solve ``F = f(s0 + P_s F, w0 + P_w F)`` for one stage's K contact forces [N]
        with ``iterations`` Newton steps; returns the forces and, if ``measured``, the
        size of the correction one more Newton step would make to them [N] (Newton's
        estimate of their error; no derivative; else None).

        ``strokes_m``, ``rates_m_s`` are the stage's strokes and rates without its own
        forces, ``stroke_gain`` and ``rate_gain`` (``P_s``, ``P_w``, K x K) their response
        per newton of the stage's forces. The stroke response is tiny (``~h^2 / 2m``), so
        the strokes are taken at the guess and the force's stroke dependence is
        linearised about it: the stroke-only parts of the force laws (the orifice area,
        the contact onsets) are then evaluated once per stage instead of once per
        iteration, at a cost of ``f_ss (P_s dF)^2 / 2``, far below the step's error.
        """
        guess = jax.lax.stop_gradient(guess_N)
        strokes = strokes_m + _fused_matvec(stroke_gain, guess)
        ones = jnp.ones_like(strokes)

        def newton_step(forces):
            rates = rates_m_s + _fused_matvec(rate_gain, forces)
            # Each contact's force depends on its own stroke and rate only, so two JVPs
            # give the diagonals of df/ds and df/dw. Each differentiates one argument
            # only: a zero tangent passed as an array would be pushed through the other
            # argument's branch of every force law (XLA keeps float products with zero).
            value, by_stroke = jax.jvp(lambda s: system.contact_forces_N(s, rates), (strokes,), (ones,))
            _, by_rate = jax.jvp(lambda w: system.contact_forces_N(strokes, w), (rates,), (ones,))
            model = value + by_stroke * _fused_matvec(stroke_gain, forces - guess)
            # At the root the derivative of the Jacobian drops out (it multiplies a zero
            # residual), so the solve holds it constant: no second derivatives in reverse.
            jacobian = jnp.eye(forces.shape[0]) - by_stroke[:, None] * stroke_gain - by_rate[:, None] * rate_gain
            return forces - _solve_held(jacobian, forces - model), (by_stroke, jacobian)

        def correction(forces, by_stroke, jacobian):
            # The update one more Newton step would make, with the last step's Jacobian:
            # Newton's estimate of the returned forces' error. The bare residual would
            # overstate it by the Jacobian, huge where the damper is stiff (at the stop,
            # on the end stop), and the last update measures the previous iterate.
            rates = rates_m_s + _fused_matvec(rate_gain, forces)
            model = system.contact_forces_N(strokes, rates) + by_stroke * _fused_matvec(stroke_gain, forces - guess)
            return jnp.abs(_solve_held(jacobian, forces - model))

        # Started from the latest forces known, two iterations are converged
        # far below the step's error (docs/model.md section 9). The residual is concave
        # and increasing in a damper's force, so after the first iterate Newton climbs
        # to the root monotonically; a guess that overshoots into the unloaded region
        # (zero force and slope) is sent back to zero force in one step.
        forces = guess
        for _ in range(iterations - 1):
            forces = jax.lax.stop_gradient(newton_step(forces)[0])
        # The last step from the (gradient-free) near-converged root carries the
        # implicit-function-theorem derivative, so reverse mode skips the earlier ones.
        final, (by_stroke, jacobian) = newton_step(forces)
        if not measured:
            return final, None
        return final, jax.lax.stop_gradient(correction(final, by_stroke, jacobian))

    def _step_operators(self, system: LinearContactSystem) -> tuple[Array, Array, Array, Array, Array]:
        """The step's matrices, formed once per solve: the products of ``y`` with the
        propagator and the two stages' contact readings, stacked; the stages' contact
        gains per newton of their own forces (first stage; the end's from the first
        stage's forces and from its own); and the end state's gains from both stages'
        forces."""
        h = self.step_s
        gamma = _SDIRK_GAMMA
        state, impulse = system.state_matrix, system.impulse_matrix
        stage_propagator, stage_impulse = augmented_exponential(state, impulse, gamma * h, with_phi2=False)
        propagator, phi1_impulse, phi2_impulse = augmented_exponential(state, impulse, h, with_phi2=True)
        first_weight = (phi1_impulse - phi2_impulse) / (1.0 - gamma)
        second_weight = (phi2_impulse - gamma * phi1_impulse) / (1.0 - gamma)
        contacts = jnp.concatenate([system.stroke_matrix, system.rate_matrix])
        # The contacts see the state only through C_s and C_w: fold them into the
        # propagators once, so a stage reads its strokes and rates off y directly. The
        # products with y, with the first stage's forces and with both stages' forces
        # are stacked into one matrix each: three batched dots per step, which beat
        # broadcast sums on the 16-state impactor, the batch path's main user, though
        # not on the 5-state drop (benchmarks/RESULTS.md).
        from_state = jnp.concatenate([propagator, contacts @ stage_propagator, contacts @ propagator])
        from_forces = jnp.concatenate([first_weight, second_weight], axis=1)
        return from_state, contacts @ stage_impulse, contacts @ first_weight, contacts @ second_weight, from_forces

    def _step(self, system: LinearContactSystem, operators, y, forces_N):
        """One step from ``y``, where the contact forces are ``forces_N`` [N]: the next
        state, both stages' contact forces [N] and the Newton correction still due to
        the end stage's forces [N] (:meth:`_stage_forces`).

        ``y`` is one state ``[n]`` or a batch ``[n, N]`` of N cases sharing the system,
        the batch on the last axis (the forces then ``[K, N]``), so that each stage's
        elementwise work runs along contiguous rows."""
        from_state, first_gains, carried_gains, second_gains, from_forces = operators
        n, k = system.impulse_matrix.shape
        first_iterations = (
            self.newton_iterations if self.first_stage_newton_iterations is None else self.first_stage_newton_iterations
        )
        # Only the end stage's residual is measured (docs/model.md section 9, Newton
        # convergence): its forces are the step's result (stiffly accurate), while the
        # first stage's remainder reaches the step's end through the end stage's
        # implicit solve, which absorbs most of it.
        stages = [
            functools.partial(self._stage_forces, iterations=count, measured=measured)
            for count, measured in ((first_iterations, False), (self.newton_iterations, True))
        ]
        if y.ndim == 2:
            stages = [jax.vmap(stage, in_axes=(None, -1, -1, None, None, -1), out_axes=-1) for stage in stages]
        first_stage_forces, second_stage_forces = stages
        from_y = from_state @ y
        first_contacts, end_contacts = from_y[n : n + 2 * k], from_y[n + 2 * k :]
        # Each stage's Newton iterations start from the latest forces known, those
        # gamma h before it (the step's start for the first stage, the first stage for
        # the end): closer in time than the previous step's same stage, a step before.
        first, _ = first_stage_forces(
            system, first_contacts[:k], first_contacts[k:], first_gains[:k], first_gains[k:], forces_N
        )
        end_contacts = end_contacts + carried_gains @ first
        second, residual = second_stage_forces(
            system, end_contacts[:k], end_contacts[k:], second_gains[:k], second_gains[k:], first
        )
        # Stiffly accurate: the second stage is the step's end, so its forces are the
        # contact forces at the next state.
        return from_y[:n] + from_forces @ jnp.concatenate([first, second]), (first, second), residual

    def integrate(
        self,
        system: LinearContactSystem,
        y0: Float[Array, " n"],
        observe: Callable[[Array, Array], PyTree],
    ) -> tuple[Float[Array, " n"], PyTree, PyTree]:
        """Integrate from ``y0``; ``observe(y, forces_N)`` is a pytree of scalars of the
        state at a step's end and the contact forces there.

        Returns the final state, ``observe`` at the end of every ``save_every``-th step
        (times :meth:`sample_times_s`), and the maximum of each observed scalar over every
        step of each block, so that peaks keep the full step resolution.
        """
        return self._integrate(system, y0, observe)[:3]

    def _integrate(self, system: LinearContactSystem, y0, observe):
        """:meth:`integrate`, and the run's Newton residual (:func:`_newton_residual`)."""
        operators = self._step_operators(system)

        def one_step(carry, _):
            y, forces, newton = carry
            y_next, (_, end_forces), residual = self._step(system, operators, y, forces)
            return (y_next, end_forces, _accumulate(newton, residual, end_forces)), (y_next, end_forces)

        # One scan over every step, observed afterwards: a scan of blocks around an
        # unrolled scan of steps hands XLA the step body (the bulk of the program) once
        # per unrolled step and again in reverse mode, and observing inside the loop
        # runs the observation once per step instead of vectorised over all steps.
        blocks = self.num_steps // self.save_every
        no_force = jnp.zeros(system.impulse_matrix.shape[1], dtype=y0.dtype)
        (y, _, newton), (ys, forces) = jax.lax.scan(
            one_step, (y0, no_force, (no_force, no_force)), None, length=blocks * self.save_every
        )
        observed = jax.tree.map(
            lambda leaf: leaf.reshape(blocks, self.save_every, *leaf.shape[1:]), jax.vmap(observe)(ys, forces)
        )
        samples = jax.tree.map(lambda leaf: leaf[:, 0], observed)
        block_maxima = jax.tree.map(lambda leaf: jnp.max(leaf, axis=1), observed)
        return y, samples, block_maxima, _newton_residual(*newton)

    def integrate_maxima(
        self,
        system: LinearContactSystem,
        y0: Float[Array, " n *batch"],
        observe: Callable[[Array, Array], PyTree],
    ) -> tuple[Float[Array, " n *batch"], PyTree]:
        """Integrate from ``y0`` and keep only the maximum of each scalar of
        ``observe(y, forces_N)`` (as in :meth:`integrate`) over every step's end.

        ``y0`` is one state ``[n]`` or a batch ``[n, N]`` of N cases sharing the system
        (the batch on the last axis; ``observe`` still sees one case, and each maximum is
        then ``[N]``). The maxima ride in the scan's carry: nothing per step is stored,
        where :meth:`integrate` writes every step's state and forces out and reads them
        back. Returns the final state and the maxima.
        """
        return self._integrate_maxima(system, y0, observe)[:2]

    def _integrate_maxima(self, system: LinearContactSystem, y0, observe):
        """:meth:`integrate_maxima`, and the Newton residual of each case (:func:`_newton_residual`)."""
        operators = self._step_operators(system)
        watch = observe if y0.ndim == 1 else jax.vmap(observe, in_axes=-1)
        no_force = jnp.zeros((system.impulse_matrix.shape[1], *y0.shape[1:]), dtype=y0.dtype)
        shapes = jax.eval_shape(watch, y0, no_force)
        lowest = jax.tree.map(lambda leaf: jnp.full(leaf.shape, -jnp.inf, leaf.dtype), shapes)

        def one_step(carry, _):
            y, forces, maxima, newton = carry
            y_next, (_, end_forces), residual = self._step(system, operators, y, forces)
            maxima = jax.tree.map(jnp.maximum, maxima, watch(y_next, end_forces))
            return (y_next, end_forces, maxima, _accumulate(newton, residual, end_forces)), None

        # Two steps per loop iteration run faster on the batched drop, whose step is
        # small, at the price of tracing and compiling the step twice
        # (benchmarks/RESULTS.md, throughput).
        (y, _, maxima, newton), _ = jax.lax.scan(
            one_step, (y0, no_force, lowest, (no_force, no_force)), None, length=self.num_steps, unroll=2
        )
        return y, maxima, _newton_residual(*newton)

    def _reduced(self, model, y0: PyTree) -> tuple[LinearContactSystem, np.ndarray, Callable[[Array], PyTree]]:
        """The model's linear system without its energy accumulators, the flat indices
        it keeps, and the map from a reduced flat state back to the model's pytree.

        The accumulators' rows of A and B are zero (their rates are quadratic) and no
        rate reads them, so they are left out of the propagated map: smaller
        propagators, the same numbers. They keep ``y0``'s value in what ``observe``
        sees."""
        system, unflatten = LinearContactSystem.from_model(model, y0)
        flat0 = ravel_pytree(y0)[0]
        unmarked = jax.tree.map(lambda leaf: np.zeros(np.shape(leaf)), y0)
        marked = eqx.tree_at(model.energy_accumulators, unmarked, replace_fn=np.ones_like)
        live = np.flatnonzero(np.concatenate([np.ravel(leaf) for leaf in jax.tree.leaves(marked)]) == 0)
        system = eqx.tree_at(
            lambda s: (s.state_matrix, s.impulse_matrix, s.stroke_matrix, s.rate_matrix),
            system,
            (
                system.state_matrix[np.ix_(live, live)],
                system.impulse_matrix[live],
                system.stroke_matrix[:, live],
                system.rate_matrix[:, live],
            ),
        )

        return system, live, _embedding(live, flat0, unflatten)

    @staticmethod
    def _without_accumulators(model, state: PyTree) -> PyTree:
        """``state`` with NaN in the energy accumulators, which this solver does not
        integrate: no wrong number where a caller reads them."""
        not_integrated = jax.tree.map(lambda leaf: jnp.full_like(leaf, jnp.nan), model.energy_accumulators(state))
        return eqx.tree_at(model.energy_accumulators, state, not_integrated)

    def solve(self, model, y0: PyTree, observe: Observe) -> ImpactSolution:
        """:meth:`integrate` on a contact model's pytree state, the maxima over every
        step. Contact forces are those at each step's end (the scheme is stiffly accurate). The energy accumulators are
        not integrated (they are not linear in the state): ``final_state`` carries NaN
        there rather than a wrong number."""
        system, live, full = self._reduced(model, y0)
        flat0 = ravel_pytree(y0)[0]
        final, samples, block_maxima, residual = self._integrate(
            system, flat0[live], lambda y, forces: observe(full(y), forces)
        )
        return ImpactSolution(
            final_state=self._without_accumulators(model, full(final)),
            samples=samples,
            maxima=jax.tree.map(lambda leaf: jnp.max(leaf, axis=0), block_maxima),
            succeeded=jnp.all(jnp.isfinite(final)),
            newton_residual=residual,
        )

    def peaks(self, model, y0: PyTree, observe: Observe) -> ImpactPeaks:
        """:meth:`integrate_maxima` on a contact model's pytree state: the maxima over
        every step's end (energy accumulators as in :meth:`solve`)."""
        system, live, full = self._reduced(model, y0)
        flat0 = ravel_pytree(y0)[0]
        final, maxima, residual = self._integrate_maxima(
            system, flat0[live], lambda y, forces: observe(full(y), forces)
        )
        return ImpactPeaks(
            final_state=self._without_accumulators(model, full(final)),
            maxima=maxima,
            succeeded=jnp.all(jnp.isfinite(final)),
            newton_residual=residual,
        )

    def batch_peaks(self, model, y0: PyTree, observe: Observe) -> ImpactPeaks:
        """:meth:`peaks` of a batch sharing ``model`` (leading batch axis), run as one
        batch of flat states with the cases on the last axis (:meth:`integrate_maxima`):
        every elementwise operation of a step then runs along contiguous memory, and
        the matrices are applied to the whole batch at once."""
        one = jax.tree.map(lambda leaf: leaf[0], y0)
        system, live, _ = self._reduced(model, one)
        # One embedding for the whole batch, so the accumulators read NaN in what
        # observe sees (each case's own initial value is not carried).
        flat_one, unflatten = ravel_pytree(one)
        dead = np.setdiff1d(np.arange(flat_one.shape[0]), live)
        full = _embedding(live, flat_one.at[dead].set(jnp.nan), unflatten)
        flat = jax.vmap(lambda y: ravel_pytree(y)[0][live], out_axes=-1)(y0)
        final, maxima, residual = self._integrate_maxima(system, flat, lambda y, forces: observe(full(y), forces))
        return ImpactPeaks(
            final_state=jax.vmap(lambda y: self._without_accumulators(model, full(y)), in_axes=-1)(final),
            maxima=maxima,
            succeeded=jnp.all(jnp.isfinite(final), axis=0),
            newton_residual=residual,
        )
