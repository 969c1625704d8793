"""CasADi/IPOPT reference for :class:`~helmetopt.optimize.ocp.ForceOCP` (extra ``[casadi]``).

The same transcription as the JAX solver: ZOH forces over ``N`` intervals of a free
``t_f`` (``T = opti.variable()``, ``dt = T / N``), the exact THIM step, the same free
window, an epigraph variable for the max, and the same scaling. The step
``expm(M dt)`` with symbolic ``dt`` is a scaling-and-squaring Taylor polynomial of the
balanced augmented matrix, accurate to rounding for every ``dt`` within the time bounds
(Moler & Van Loan, SIAM Rev. 45(1), 2003, method 3). Opti stack, IPOPT, ``expand``.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._validate import InputError
from ..solvers.matrix_exponential import TAYLOR_NORM, TAYLOR_ORDER
from .ocp import ForceOCP, ImpactCase, OCPSolution
from .zoh import balanced_augmented_matrix, free_response_map, simulate_zoh


def _casadi():
    try:
        import casadi
    except ImportError:
        raise InputError("--solver casadi needs CasADi: pip install 'helmetopt[casadi]'") from None
    return casadi


def _symbolic_expm(ca, matrix: np.ndarray, dt, dt_max: float):
    """``expm(matrix * dt)`` for a numeric matrix and a symbolic ``dt <= dt_max``."""
    squarings = max(0, math.ceil(math.log2(np.linalg.norm(matrix, 1) * dt_max / TAYLOR_NORM)))
    scaled = matrix / 2.0**squarings
    term = np.eye(matrix.shape[0])
    result = ca.DM(term)
    for order in range(1, TAYLOR_ORDER + 1):
        term = term @ scaled / order
        result = result + ca.DM(term) * dt**order
    for _ in range(squarings):
        result = ca.mtimes(result, result)
    return result


def solve_casadi(problem: ForceOCP, case: ImpactCase, ipopt_options: dict | None = None) -> OCPSolution:
    """Solve one (unbatched) case with IPOPT from the constant-force guess."""
    ca = _casadi()
    head = case.head
    problem = problem.linear_objective(head)  # one compiled _numeric_inputs and _summarise for every objective
    n = problem.num_intervals
    speed, stroke = float(case.speed_m_s), float(case.stroke_m)
    force_scale, time_scale = float(case.constant_force_N), float(case.stopping_time_s)
    numeric = {name: np.asarray(value) for name, value in _numeric_inputs(problem, case).items()}
    reference = float(numeric["reference_m"])
    state_scale = numeric["state_scale"]
    size = head.state_size
    low, high = problem.final_time_bounds
    augmented, t = numeric["augmented"], numeric["balancing"]

    opti = ca.Opti()
    force = opti.variable(n)  # F / F_c
    final_time = opti.variable()  # t_f / (2 D / v0)
    bound = opti.variable()  # epigraph: objective / its constant-force value
    states = opti.variable(size, n + 1)  # state / state_scale(D, v0)

    step = _symbolic_expm(ca, augmented, final_time * time_scale / n, high * time_scale / n)
    # Back from balanced to scaled-state coordinates: x_scaled = diag(1/scale) diag(1/t) x_balanced.
    to_scaled = 1.0 / (state_scale * t)
    a_d = ca.diag(ca.DM(to_scaled)) @ step[:size, :size] @ ca.diag(ca.DM(1.0 / to_scaled))
    b_d = ca.diag(ca.DM(to_scaled)) @ step[:size, size] * force_scale

    opti.subject_to(states[:, 0] == numeric["initial_state"] / state_scale)
    for k in range(n):
        opti.subject_to(states[:, k + 1] == a_d @ states[:, k] + b_d * force[k])

    measure_row = numeric["measure_row"]
    node_samples = ca.mtimes(ca.DM((measure_row * state_scale)[None, :]), states) / reference
    free_rows = np.einsum("i,mij,j->mj", measure_row, numeric["free_map"], state_scale)
    free_samples = ca.mtimes(ca.DM(free_rows), states[:, n]) / reference
    samples = problem.formulation.sampled(node_samples.T, free_samples)
    stopped_row = numeric["stopped_row"]
    opti.subject_to(ca.mtimes(ca.DM((stopped_row * state_scale / speed)[None, :]), states[:, n]) == 0)
    for constraint in problem.formulation.force_constraints(force):
        opti.subject_to(constraint <= 0)
    samples = ca.vertcat(*samples)
    opti.subject_to(opti.bounded(-bound, samples, bound))
    stroke_row = numeric["stroke_row"] * state_scale / stroke
    opti.subject_to(opti.bounded(0, ca.mtimes(ca.DM(stroke_row[None, :]), states[:, 1:]), 1))
    opti.subject_to(opti.bounded(low, final_time, high))
    opti.minimize(bound)

    guess = numeric["guess"]
    opti.set_initial(force, np.ones(n))
    opti.set_initial(final_time, 1.0)
    opti.set_initial(bound, 1.0)
    opti.set_initial(states, (guess / state_scale).T)
    options = {"print_level": 0, "sb": "yes", "max_iter": 3000, "tol": 1e-10, **(ipopt_options or {})}
    opti.solver("ipopt", {"expand": True, "print_time": False}, options)
    try:
        solution = opti.solve()
        succeeded = True
    except RuntimeError:  # IPOPT did not converge: report its last iterate, flagged
        solution = opti.debug
        succeeded = False
    force_N = np.asarray(solution.value(force)).reshape(n) * force_scale
    result = _summarise(problem, case, jax.numpy.asarray(force_N), solution.value(final_time) * time_scale)
    return eqx.tree_at(lambda r: r.converged, result, result.converged & succeeded)


@eqx.filter_jit
def _summarise(problem: ForceOCP, case: ImpactCase, force_N, final_time_s) -> OCPSolution:
    return problem.summarise(case, force_N, final_time_s)


@eqx.filter_jit
def _numeric_inputs(problem: ForceOCP, case: ImpactCase) -> dict:
    """Every numeric array the transcription needs, in one compiled call (computed op by
    op, each small JAX operation would compile on its own)."""
    head = case.head
    augmented, balancing = balanced_augmented_matrix(head)
    n = problem.num_intervals
    return {
        "reference_m": problem.constant_force_objective_m(case),
        "state_scale": head.state_scale(case.stroke_m, case.speed_m_s),
        "augmented": augmented,
        "balancing": balancing,
        "initial_state": head.initial_state(case.speed_m_s),
        "measure_row": head.linear_row(lambda state: problem.objective.measure_m(head, state)),
        "free_map": free_response_map(head, problem.free_response_s, problem.free_samples),
        "stopped_row": head.linear_row(lambda state: problem.formulation.stopped_velocity_m_s(head, state)),
        "stroke_row": head.linear_row(head.skull_position_m),
        "guess": simulate_zoh(head, case.speed_m_s, jnp.full(n, case.constant_force_N), case.stopping_time_s),
    }
