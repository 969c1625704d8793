"""Rigid head on the paper's constant-force fluid damper: F = M v0^2 / (2D) (eq. 7)."""

import numpy as np
import pytest
from reference_drops import simulate as _simulate

import helmetopt as ho
from helmetopt.scenarios.drop import REPORTING_DROP_SETTINGS

STROKE_M = 0.040
MASS_KG = ho.HYBRID_III_HEAD_MASS_KG


def _drop(pad, speed_m_s):
    return _simulate(ho.DropImpact(ho.RigidHead(MASS_KG), pad), speed_m_s)


@pytest.fixture(scope="module")
def simulate():
    pad = ho.FluidDamper.constant_force(MASS_KG, STROKE_M)
    return lambda speed_m_s: _drop(pad, speed_m_s)


@pytest.mark.slow
@pytest.mark.parametrize("speed_m_s", [5.5, 7.4, 9.3])
def test_constant_force_at_every_speed(simulate, speed_m_s):
    trajectory = simulate(speed_m_s)
    assert bool(trajectory.solver_succeeded) and bool(trajectory.impact_ended)
    closed_form_N = MASS_KG * speed_m_s**2 / (2 * STROKE_M)
    force = np.asarray(trajectory.force_N)
    stroke = np.asarray(trajectory.stroke_m)
    assert force.max() == pytest.approx(closed_form_N, rel=0.01)
    mid_stroke = (stroke > 0.1 * STROKE_M) & (stroke < 0.9 * STROKE_M)
    plateau = force[mid_stroke]
    assert plateau.size > 100
    assert (plateau.max() - plateau.min()) / closed_form_N < 0.02
    assert float(trajectory.stroke_used_m) == pytest.approx(STROKE_M, rel=0.02)
    assert not bool(trajectory.bottomed_out)


@pytest.mark.slow
def test_velocity_follows_sqrt_law(simulate):
    """v(s) = v0 sqrt(1 - s/D) under constant deceleration (docs/model.md section 3)."""
    speed = 7.4
    trajectory = simulate(speed)
    stroke = np.asarray(trajectory.stroke_m)
    rate = np.asarray(trajectory.stroke_rate_m_s)
    during = (np.asarray(trajectory.time_s) <= float(trajectory.impact_duration_s)) & (stroke < 0.9 * STROKE_M)
    expected = speed * np.sqrt(1 - stroke[during] / STROKE_M)
    np.testing.assert_allclose(rate[during], expected, atol=0.01 * speed)


@pytest.mark.slow
def test_undersized_orifice_schedule_bottoms_out_without_nan():
    """A damper sized for half the head mass cannot stop it: it bottoms out, and the
    stiff contact still gives finite numbers and a flag."""
    pad = ho.FluidDamper.constant_force(0.5 * MASS_KG, STROKE_M)
    trajectory = _drop(pad, 9.3)
    assert bool(trajectory.solver_succeeded)
    assert bool(trajectory.bottomed_out)
    assert np.all(np.isfinite(np.asarray(trajectory.force_N)))
    assert float(trajectory.stroke_used_m) > STROKE_M


@pytest.mark.slow
def test_a_drop_past_its_step_limit_reports_a_solver_failure():
    """The step limit (lower for the optimiser's drops, TRAINING_DROP_SETTINGS) ends a
    solve that needs more steps as a failure, not as a truncated result: this drop takes
    176 steps to stop the head (docs/model.md section 9). The limited drop has no rebound
    solve (its own compile, two solves instead of three): ``solver_succeeded`` is the
    impact's and the free response's, never the rebound's."""
    pad = ho.FluidDamper.constant_force(MASS_KG, STROKE_M)
    solver = REPORTING_DROP_SETTINGS._replace(max_steps=64).solver()
    limited = _simulate(ho.DropImpact(ho.RigidHead(MASS_KG), pad, solver=solver, solve_rebound=False), 7.4)
    assert not bool(limited.solver_succeeded)
    assert bool(_drop(pad, 7.4).solver_succeeded)
