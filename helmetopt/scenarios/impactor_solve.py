"""Solving the linear-impactor model: its observed histories under any impact solver.

The solver is kept apart from the physics: :func:`simulate_impact` takes any
:class:`~helmetopt.solvers.AbstractImpactSolver`, the adaptive Tsit5 reference
(:class:`~helmetopt.solvers.Tsit5Solver`) or the fixed-step exponential DIRK
(:class:`~helmetopt.solvers.ExponentialDIRKSolver`, the batch path).
"""

import equinox as eqx
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ..solvers import AbstractImpactSolver, Tsit5Solver
from .impactor import ImpactorState, LinearImpactor


class ImpactTrajectory(eqx.Module):
    """Time histories on the solver's output grid, and the states at both ends.

    Along-line quantities are signed in the head frame (+ towards the ram); forces are
    the pad's push on the head (>= 0).
    """

    time_s: Float[Array | np.ndarray, " t"]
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
    newton_residual: Float[Array, ""]


def simulate_impact(
    impactor: LinearImpactor, speed_m_s: ArrayLike, solver: AbstractImpactSolver = Tsit5Solver()
) -> ImpactTrajectory:
    """Integrate one impact at ram speed ``speed_m_s`` [m/s] over the solver's horizon."""
    y0 = impactor.initial_state(speed_m_s)

    def observe(y: ImpactorState, forces):
        return {
            "stroke_m": impactor.stroke_m(y),
            "contact_force_N": forces[0] + forces[1],
            "pad_force_N": forces[0],
            "head_accel_m_s2": impactor.head_accel_m_s2(y, forces),
            "angular_velocity_rad_s": y.angular_velocity_rad_s,
            "angular_accel_rad_s2": impactor.angular_accel_rad_s2(y, forces),
            "relative_displacement_m": impactor.head.relative_displacement_m(y.head),
        }

    solution = solver.solve(impactor, y0, observe)
    return ImpactTrajectory(
        time_s=solver.sample_times_s(),
        initial_state=y0,
        final_state=solution.final_state,
        solver_succeeded=solution.succeeded,
        newton_residual=solution.newton_residual,
        **solution.samples,
    )
