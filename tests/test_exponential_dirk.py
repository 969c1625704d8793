"""The fixed-step exponential DIRK solver: second-order convergence and agreement with Diffrax."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.linalg import expm as _expm
from reference_drops import TIGHT_DROP_SOLVER, simulate

import helmetopt as ho
from helmetopt.scenarios.drop_fast import head_on_pad_system
from helmetopt.solvers import ExponentialDIRKSolver

HORIZON_S = 0.02


def expm(matrix):
    return _expm(matrix, max_squarings=48)


def _thim_on_linear_pad(stiffness_N_m, damping_N_s_m):
    """THIM on a linear spring-damper pad (no compression-only clipping), whose exact
    solution is one matrix exponential of the combined linear system."""
    head = ho.THIM.lateral()
    system = head_on_pad_system(head, lambda s, w: stiffness_N_m * s + damping_N_s_m * w)
    combined = system.state_matrix + system.impulse_matrix @ (
        stiffness_N_m * system.stroke_matrix + damping_N_s_m * system.rate_matrix
    )
    return head, system, combined


@pytest.mark.slow
def test_linear_pad_matches_exact_solution_with_second_order_convergence():
    head, system, combined = _thim_on_linear_pad(2.0e5, 300.0)
    y0 = head.initial_state(6.0)
    exact = expm(combined * HORIZON_S) @ y0
    errors = []
    for steps in [200, 400, 800]:
        solver = ExponentialDIRKSolver(step_s=HORIZON_S / steps, num_steps=steps, save_every=1)
        final, _, _ = solver.integrate(system, y0, lambda y, f: f)
        errors.append(float(jnp.linalg.norm(final - exact) / jnp.linalg.norm(exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 3e-3  # 25 us steps: 2.7e-6 after 20 ms of ringing (Strang splitting: 0.17 %)
    np.testing.assert_allclose(orders, 2.0, atol=0.15)


@pytest.mark.slow
def test_observations_are_states_at_step_ends():
    head, system, combined = _thim_on_linear_pad(2.0e5, 300.0)
    y0 = head.initial_state(6.0)
    solver = ExponentialDIRKSolver(step_s=HORIZON_S / 800, num_steps=800, save_every=4)
    _, samples, _ = solver.integrate(system, y0, lambda y, f: y[0])
    times = np.asarray(solver.sample_times_s())
    exact = np.array([float((expm(combined * t) @ y0)[0]) for t in times[::20]])
    np.testing.assert_allclose(np.asarray(samples)[::20], exact, atol=1e-4 * np.abs(exact).max())


@eqx.filter_jit
def _fixed_step_peaks(drop, speed_m_s):
    """Peak |x_b - x_s| [m] and pad force [N] of ``drop`` on the default fixed-step solver."""
    head, pad = drop.head, drop.pad
    system = head_on_pad_system(head, lambda s, w: pad.force_N(s, w) + drop.bottoming.force_N(s - pad.max_stroke_m))
    _, _, maxima = ExponentialDIRKSolver().integrate(
        system, head.initial_state(speed_m_s), lambda y, f: (jnp.abs(head.relative_displacement_m(y)), f[0])
    )
    return tuple(jnp.max(leaf) for leaf in maxima)


@pytest.mark.slow
@pytest.mark.parametrize("speed_m_s", [5.5, 9.3])
def test_closed_form_damper_peaks_match_tight_adaptive_reference(speed_m_s):
    head = ho.THIM.anterior_posterior()
    pad = ho.FluidDamper.constant_force(head.total_mass_kg, 0.04)
    drop = ho.DropImpact(head, pad, solver=TIGHT_DROP_SOLVER)
    # The speed as an array: both speeds (and tests/test_drop_fast.py's and
    # tests/test_energy_balance.py's THIM drops) share each compiled program.
    reference = simulate(drop, speed_m_s)
    displacement, force = _fixed_step_peaks(drop, jnp.asarray(speed_m_s))
    assert float(displacement) == pytest.approx(float(reference.max_relative_displacement_m), rel=2e-3)
    assert float(force) == pytest.approx(float(jnp.max(reference.force_N)), rel=2e-3)


@pytest.mark.slow
def test_gradient_through_fixed_step_solver_matches_finite_differences():
    # The gradient is the implicit-function-theorem derivative at the last Newton
    # iterate, checked against central differences of a converged solve. Two parts keep
    # it from being exact: the default two iterations leave the stages short of
    # convergence (~6e-5 relative in the gradient, far less in the value, 1e-5 allowed),
    # and the held Newton matrix omits the rate derivative of the linearised stroke term
    # (~3e-5, measured with eight iterations). 1.5e-4 is allowed; a wrong derivative
    # anywhere in the chain shows up at order one.
    head = ho.THIM.anterior_posterior()
    default = ExponentialDIRKSolver(num_steps=800, save_every=4)
    converged = ExponentialDIRKSolver(num_steps=800, save_every=4, newton_iterations=8)

    def peak_displacement(pad, solver):
        system = head_on_pad_system(head, pad.force_N)
        _, _, maxima = solver.integrate(system, head.initial_state(7.4), lambda y, f: head.relative_displacement_m(y))
        return jnp.max(maxima)

    pad = ho.FluidDamper.constant_force(4.54, 0.04)
    value_default, gradient = eqx.filter_jit(eqx.filter_value_and_grad(peak_displacement))(pad, default)
    value = eqx.filter_jit(peak_displacement)
    kh = float(pad.hydraulic_constant_N_s2_m2)
    step = 1e-5 * kh
    plus = eqx.tree_at(lambda p: p.hydraulic_constant_N_s2_m2, pad, kh + step)
    minus = eqx.tree_at(lambda p: p.hydraulic_constant_N_s2_m2, pad, kh - step)
    fd = float(value(plus, converged) - value(minus, converged)) / (2 * step)
    assert float(gradient.hydraulic_constant_N_s2_m2) == pytest.approx(fd, rel=1.5e-4)
    assert float(value_default) == pytest.approx(float(value(pad, converged)), rel=1e-5)


# --- Newton convergence (docs/model.md section 9; result_checks.NEWTON_RESIDUAL_LIMIT) ----


def _lateral_drop_peaks(speeds_m_s, solver):
    from helmetopt.scenarios import drop_peaks_batch

    head = ho.THIM.lateral()
    drop = ho.DropImpact(head, ho.FluidDamper.constant_force(head.total_mass_kg, 0.04))
    return eqx.filter_jit(drop_peaks_batch)(drop, jnp.asarray(speeds_m_s), solver)


@pytest.mark.slow
def test_the_default_batch_drops_pass_the_newton_check_with_margin():
    # The lateral THIM (the stiffer head) on 40 mm at up to 10 m/s, one iteration per
    # stage: the hardest of the default drops (benchmarks/RESULTS.md, Newton convergence).
    from helmetopt.scenarios import DROP_BATCH_SOLVER
    from helmetopt.scenarios.result_checks import NEWTON_RESIDUAL_LIMIT

    peaks = _lateral_drop_peaks(np.linspace(3.0, 10.0, 8), DROP_BATCH_SOLVER)
    residual = np.asarray(peaks.newton_residual)
    assert np.all(residual > 0.0)  # measured: one iteration leaves a remainder
    assert np.all(residual < NEWTON_RESIDUAL_LIMIT / 5)


@pytest.mark.slow
def test_an_unconverged_solve_is_flagged_and_its_answer_is_off_against_the_converged_one():
    """One Newton iteration at 4x the default step on a 9.3 m/s stop: the residual
    flags it, and its peaks are off by far more than the step's own 0.1 % against the
    same step converged (eight iterations), whose residual passes."""
    from helmetopt.scenarios.result_checks import NEWTON_RESIDUAL_LIMIT, result_problems

    step_s, steps = 2.0e-4, 175
    short = _lateral_drop_peaks([9.3], ExponentialDIRKSolver(step_s, steps, 1, newton_iterations=1))
    converged = _lateral_drop_peaks([9.3], ExponentialDIRKSolver(step_s, steps, 1, newton_iterations=8))
    assert float(short.newton_residual[0]) > 10 * NEWTON_RESIDUAL_LIMIT
    assert float(converged.newton_residual[0]) < 1e-6 * NEWTON_RESIDUAL_LIMIT
    error = float(short.max_relative_displacement_m[0]) / float(converged.max_relative_displacement_m[0]) - 1
    assert abs(error) > 5e-3
    problems = result_problems({"newton_residual": np.asarray(short.newton_residual)}, ["9.3 m/s"])
    assert len(problems) == 1 and "Newton iterations did not converge" in problems[0]
    assert result_problems({"newton_residual": np.asarray(converged.newton_residual)}, ["9.3 m/s"]) == []
