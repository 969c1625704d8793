"""The batch drop path (fixed-step solver) against the adaptive drop it replaces in sweeps."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from reference_drops import TIGHT_DROP_SOLVER, simulate

import helmetopt as ho
from helmetopt.scenarios import DROP_BATCH_SOLVER, drop_peaks_batch, drop_peaks_fixed_step
from helmetopt.solvers import ExponentialDIRKSolver


@pytest.mark.slow
def test_drop_peaks_converge_at_least_at_second_order_to_the_tight_adaptive_drop():
    # The lateral THIM (0.25 kg skull, ~1 ms ringing period) is the stiffer of the two,
    # and the fastest drop the stiffest case (the 5.5 m/s case behaves the same; it is
    # left out to keep the suite inside its time budget). Peaks over the step grid also
    # carry the grid's own sampling error (a ringing peak between two steps), so the
    # ratio of errors per halving is not a clean 4: at least 3.5 is asked.
    speed_m_s = 9.3
    head = ho.THIM.lateral()
    drop = ho.DropImpact(head, ho.FluidDamper.constant_force(head.total_mass_kg, 0.04), solver=TIGHT_DROP_SOLVER)
    reference = simulate(drop, speed_m_s)  # tests/test_exponential_dirk.py's reference
    window_s = float(reference.time_s[-1])  # the same window: the brain-skull offset creeps
    spring_errors = []
    for step_s in [5.0e-5, 2.5e-5]:  # the batch default (and its Newton iterations), and half of it
        steps = int(round(window_s / step_s)) // 2 * 2
        solver = ExponentialDIRKSolver(window_s / steps, steps, 2, DROP_BATCH_SOLVER.newton_iterations)
        peaks = drop_peaks_fixed_step(drop, speed_m_s, solver)
        spring_errors.append(
            float(peaks.max_spring_deflection_m) / float(jnp.max(jnp.abs(reference.spring_deflection_m))) - 1
        )
        relative_error = float(peaks.max_relative_displacement_m) / float(reference.max_relative_displacement_m) - 1
        assert abs(relative_error) < 1e-3  # the batch solver's 0.1 % budget (bench_accuracy)
        assert float(peaks.stroke_used_m) == pytest.approx(float(reference.stroke_used_m), rel=1e-4)
    assert abs(spring_errors[0]) < 1e-3
    assert abs(spring_errors[0] / spring_errors[1]) > 3.5


def test_batched_rigid_head_feels_the_closed_form_constant_force_at_every_speed(monkeypatch):
    # Paper claim 2 in one batched call: A_o ~ sqrt(D - s) gives F = M v0^2 / (2 D) at
    # every speed (0.25 % above it by the schedule's design margin, our choice). Chunks
    # of 4 drops: one whole chunk and a remainder of 2, so both parts of the batch
    # layout must put each speed's drop back in its place.
    monkeypatch.setattr("helmetopt.scenarios.drop_fast.DROP_CHUNK", 4)
    head = ho.RigidHead(4.54)
    drop = ho.DropImpact(head, ho.FluidDamper.constant_force(head.total_mass_kg, 0.04))
    speeds = jnp.linspace(4.0, 9.3, 6)
    peaks = eqx.filter_jit(drop_peaks_batch)(drop, speeds)
    expected = 4.54 * np.asarray(speeds) ** 2 / (2 * 0.04 * (1 - 2.5e-3))
    np.testing.assert_allclose(np.asarray(peaks.peak_force_N), expected, rtol=2e-3)
    np.testing.assert_allclose(np.asarray(peaks.stroke_used_m), 0.04, rtol=5e-3)
    assert not bool(np.any(np.asarray(peaks.bottomed_out)))
    assert bool(np.all(np.asarray(peaks.solver_succeeded)))
