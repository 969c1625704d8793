"""Exact zero-order-hold discretisation of the linear THIM (paper eq. 1).

With the force held constant over each interval, ``x_{k+1} = A_d x_k + B_d F_k`` where
``[[A_d, B_d], [0, 1]] = expm([[A, b], [0, 0]] dt)`` (Van Loan's augmented exponential):
no integration error enters the transcription. The velocities are scaled by the skull
natural frequency ``sqrt(k1/M_s)`` before the exponential, so that the matrix is
balanced; the exponential is :func:`helmetopt.solvers.matrix_exponential.expm_scaled`,
accurate to rounding, which the CasADi reference expands symbolically.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..models.head import THIM
from ..solvers.matrix_exponential import augmented_exponential, expm_scaled


def _balanced_state_matrices(head: THIM) -> tuple[Float[Array, "5 5"], Float[Array, " 5"], Float[Array, " 5"]]:
    """``(T A T^-1, T b, T)``: THIM's linear model in balanced coordinates ``T x`` with
    velocities in units of the skull frequency ``sqrt(k1/M_s)`` [1/s]."""
    a, b = head.state_matrices()
    omega = jnp.sqrt(head.k1_N_m / head.skull_mass_kg)
    t = 1.0 / head.state_scale(1.0, omega)
    return a * t[:, None] / t[None, :], t * b, t


def balanced_augmented_matrix(head: THIM) -> tuple[Float[Array, "6 6"], Float[Array, " 5"]]:
    """``(M, T)``: Van Loan's ``[[A, b], [0, 0]]`` in balanced coordinates (for the CasADi
    reference's symbolic exponential)."""
    a, b, t = _balanced_state_matrices(head)
    n = head.state_size
    return jnp.zeros((n + 1, n + 1)).at[:n, :n].set(a).at[:n, n].set(b), t


def zoh_matrices(head: THIM, dt_s: ArrayLike) -> tuple[Float[Array, "5 5"], Float[Array, " 5"]]:
    """``(A_d, B_d)`` of the exact ZOH map over one interval of ``dt_s`` [s]:
    ``A_d = e^{A dt}``, ``B_d = dt phi1(A dt) b``."""
    a, b, t = _balanced_state_matrices(head)
    propagator, impulse = augmented_exponential(a, b[:, None], dt_s, with_phi2=False, exponential=expm_scaled)
    return propagator * t[None, :] / t[:, None], impulse[:, 0] / t


def simulate_zoh(
    head: THIM, speed_m_s: ArrayLike, force_N: Float[Array, " n"], final_time_s: ArrayLike
) -> Float[Array, "n+1 5"]:
    """States at the ``n + 1`` nodes of ``n`` equal intervals over ``[0, t_f]`` under the
    held forces ``force_N`` [N], starting at first contact with speed ``speed_m_s``."""
    a_d, b_d = zoh_matrices(head, final_time_s / force_N.shape[0])

    def step(state, force):
        following = a_d @ state + b_d * force
        return following, following

    x0 = head.initial_state(speed_m_s)
    _, states = jax.lax.scan(step, x0, force_N)
    return jnp.concatenate([x0[None], states])


def free_response_map(head: THIM, window_s: float, num_samples: int) -> Float[Array, "m 5 5"]:
    """Maps ``P_j`` with ``x(t_f + j h) = P_j x(t_f)``, ``h = window_s / num_samples``:
    the force-free response (the pad has let go), exact like the impact phase. It does
    not depend on the force, so an optimiser computes it once."""
    a_d, _ = zoh_matrices(head, window_s / num_samples)

    def step(power, _):
        following = a_d @ power
        return following, following

    _, powers = jax.lax.scan(step, jnp.eye(head.state_size), None, length=num_samples)
    return powers


class EnergyPartition(eqx.Module):
    """Where the head's initial kinetic energy went by the end of the impact [fractions].

    ``force``: work absorbed by the pad force; ``brain_dampers``: dissipated in c1, c2;
    ``residual``: kinetic plus elastic energy left in the head. They sum to 1.
    """

    force: Float[Array, ""]
    brain_dampers: Float[Array, ""]
    residual: Float[Array, ""]


def energy_partition(head: THIM, states: Float[Array, "m 5"], force_N: Float[Array, " m-1"]) -> EnergyPartition:
    """Exact partition for ZOH forces: the work of a held force over an interval is the
    force times the skull's travel; dissipation closes the balance."""
    initial = head.mechanical_energy_J(states[0])
    work = jnp.sum(force_N * jnp.diff(jax.vmap(head.skull_position_m)(states)))
    residual = head.mechanical_energy_J(states[-1])
    return EnergyPartition(
        force=work / initial,
        brain_dampers=(initial - work - residual) / initial,
        residual=residual / initial,
    )


def constant_force_N(head: THIM, speed_m_s: ArrayLike, stroke_m: ArrayLike) -> Float[Array, ""]:
    """``M v0^2 / (2 D)`` [N]: stops the whole head's centre of mass in exactly ``D``
    after ``2 D / v0`` (the paper's optimum for a rigid head)."""
    return head.total_mass_kg * jnp.asarray(speed_m_s) ** 2 / (2 * jnp.asarray(stroke_m))


def constant_force_partition(head: THIM, speed_m_s: ArrayLike, stroke_m: ArrayLike) -> EnergyPartition:
    """Energy partition at ``t_f = 2 D / v0`` under the constant force (one exact step)."""
    force = constant_force_N(head, speed_m_s, stroke_m)[None]
    states = simulate_zoh(head, speed_m_s, force, 2 * jnp.asarray(stroke_m) / jnp.asarray(speed_m_s))
    return energy_partition(head, states, force)
