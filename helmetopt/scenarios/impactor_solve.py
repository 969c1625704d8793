"""Solving the linear-impactor model: solver settings kept apart from the physics.

Choice (docs/model.md section 9): a fixed horizon with no events, Tsit5 with a PID step
controller and outputs on a fixed uniform grid. Without events every test runs the same
span, so a vmapped batch of 24 tests wastes no iterations waiting on a terminating
root find, and each test keeps its own adaptive step (the batched while-loop masks the
finished ones). Every force law is C1, so the controller takes no kink-induced steps.
The default tolerances (rtol 1e-7, atol 1e-10 on m, m/s, J) hold energy and momentum
to ~1e-6 relative; tests tighten them to check the model itself.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from .impactor import ImpactorState, LinearImpactor


class ImpactorSolver(eqx.Module):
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


class ImpactTrajectory(eqx.Module):
    """Time histories on the uniform output grid, and the states at both ends.

    Along-line quantities are signed in the head frame (+ towards the ram); forces are
    the pad's push on the head (>= 0).
    """

    time_s: Float[Array, " t"]
    stroke_m: Float[Array, " t"]
    contact_force_N: Float[Array, " t"]
    pad_force_N: Float[Array, " t"]
    head_accel_m_s2: Float[Array, " t"]
    angular_velocity_rad_s: Float[Array, " t"]
    angular_accel_rad_s2: Float[Array, " t"]
    relative_displacement_m: Float[Array, " t"]
    initial_state: ImpactorState
    final_state: ImpactorState
    solver_succeeded: Bool[Array, ""]


def simulate_impact(
    impactor: LinearImpactor, speed_m_s: ArrayLike, solver: ImpactorSolver = ImpactorSolver()
) -> ImpactTrajectory:
    """Integrate one impact at ram speed ``speed_m_s`` [m/s] over the solver's horizon."""
    y0 = impactor.initial_state(speed_m_s)
    times = jnp.linspace(solver.first_sample_s, solver.duration_s, solver.num_samples)
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(impactor.vector_field),
        diffrax.Tsit5(),
        t0=0.0,
        t1=solver.duration_s,
        dt0=solver.initial_step_s,
        y0=y0,
        stepsize_controller=diffrax.PIDController(rtol=solver.rtol, atol=solver.atol),
        saveat=diffrax.SaveAt(ts=times),
        max_steps=solver.max_steps,
        throw=False,
    )
    states = solution.ys
    along = lambda fn: jax.vmap(fn)(states)  # noqa: E731  (one map per output history)
    return ImpactTrajectory(
        time_s=times,
        stroke_m=along(impactor.stroke_m),
        contact_force_N=along(impactor.contact_force_N),
        pad_force_N=along(impactor.pad_force_N),
        head_accel_m_s2=along(impactor.head_accel_m_s2),
        angular_velocity_rad_s=states.angular_velocity_rad_s,
        angular_accel_rad_s2=along(impactor.angular_accel_rad_s2),
        relative_displacement_m=along(lambda y: impactor.head.relative_displacement_m(y.head)),
        initial_state=y0,
        final_state=jax.tree.map(lambda leaf: leaf[-1], states),
        solver_succeeded=solution.result == diffrax.RESULTS.successful,
    )
