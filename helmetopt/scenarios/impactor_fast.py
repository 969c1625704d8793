"""The linear-impactor model on the fixed-step exponential DIRK solver (batch evaluation path).

Same equations as :func:`simulate_impact`: the rig's ``dynamics`` is linear in the
state and its three contact forces, and its Jacobians are the fixed-step solver's matrices.
:class:`~helmetopt.solvers.ExponentialDIRKSolver` has no adaptive step control and no step
limit from the stiff pad, and does identical work per test, so a vmapped batch and its
gradient are cheap. Accuracy against the adaptive reference: ``benchmarks/bench_accuracy.py``.
"""

from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree
from jaxtyping import ArrayLike

from ..solvers import ExponentialDIRKSolver, LinearContactSystem
from .impactor import LinearImpactor
from .impactor_solve import ImpactTrajectory


def impactor_system(impactor: LinearImpactor, y0) -> tuple[LinearContactSystem, Callable]:
    """The impactor as the fixed-step solver's linear system with four nonlinear laws
    (pad, facemask, shell spring, neck bending), and the unflattening of its state."""
    return LinearContactSystem.from_dynamics(
        impactor.dynamics,
        impactor.contact_strokes_m,
        impactor.contact_rates_m_s,
        impactor.contact_forces_N,
        y0,
        num_contacts=4,
    )


def simulate_impact_fixed_step(
    impactor: LinearImpactor, speed_m_s: ArrayLike, solver: ExponentialDIRKSolver
) -> ImpactTrajectory:
    """One impact at ram speed ``speed_m_s`` [m/s] over ``solver.horizon_s``.

    Contact forces are those at each step's end (the scheme is stiffly accurate). The
    energy accumulators are not integrated on this path (they are not linear in the
    state): ``final_state`` carries NaN there rather than a wrong number.
    """
    y0 = impactor.initial_state(speed_m_s)
    system, unflatten = impactor_system(impactor, y0)

    def observe(flat_state, forces):
        y = unflatten(flat_state)
        return {
            "stroke_m": impactor.stroke_m(y),
            "contact_force_N": forces[0] + forces[1],
            "pad_force_N": forces[0],
            "head_accel_m_s2": impactor.head_accel_m_s2(y, forces),
            "angular_velocity_rad_s": y.angular_velocity_rad_s,
            "angular_accel_rad_s2": impactor.angular_accel_rad_s2(y, forces),
            "relative_displacement_m": impactor.head.relative_displacement_m(y.head),
        }

    final, samples, _ = solver.integrate(system, ravel_pytree(y0)[0], observe)
    final_state = eqx.tree_at(
        lambda y: (y.contact_work_J, y.neck_dissipated_J, y.brain_dissipated_J),
        unflatten(final),
        (jnp.asarray(jnp.nan),) * 3,
    )
    return ImpactTrajectory(
        time_s=solver.sample_times_s(),
        initial_state=y0,
        final_state=final_state,
        solver_succeeded=jnp.all(jnp.isfinite(final)),
        **samples,
    )
