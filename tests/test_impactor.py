"""Conservation laws of the planar linear-impactor model."""

import equinox as eqx
import jax.numpy as jnp
import pytest

import helmetopt  # noqa: F401
from helmetopt.models.facemask import FacemaskPath
from helmetopt.models.head import THIM
from helmetopt.models.pads import FoamPad
from helmetopt.scenarios.impactor import ImpactorRig, LinearImpactor
from helmetopt.scenarios.impactor_solve import ImpactorSolver, simulate_impact

TIGHT = ImpactorSolver(rtol=1e-10, atol=1e-13, num_samples=301, max_steps=200_000)
RAM_KG, SPEED = 14.2, 9.3


def make_impactor(rotational_stiffness=60.0, rotational_damping=1.0, eccentricity=0.04, facemask_fraction=0.5):
    rig = ImpactorRig(*map(jnp.asarray, [RAM_KG, 17.7, 5e4, 200.0, rotational_stiffness, rotational_damping, 0.022]))
    return LinearImpactor(
        rig,
        THIM.anterior_posterior(),
        FoamPad(8e-3, 4e5, 0.038),
        FacemaskPath(2e5, 0.3),
        jnp.asarray(eccentricity),
        jnp.asarray(facemask_fraction),
    )


@pytest.fixture(scope="module")
def run():
    impactor = make_impactor()
    return impactor, eqx.filter_jit(simulate_impact)(impactor, SPEED, TIGHT)


def test_solver_succeeds_and_the_ram_is_decelerated(run):
    impactor, trajectory = run
    assert bool(trajectory.solver_succeeded)
    assert float(trajectory.contact_force_N.max()) > 0.0
    # The ram (head frame: moving at -v0) has given up speed to the head and carriage.
    assert -SPEED < float(trajectory.final_state.ram_velocity_m_s) < 0.0


def test_linear_momentum_is_conserved(run):
    impactor, trajectory = run
    p0 = impactor.momentum_kg_m_s(trajectory.initial_state)
    assert float(p0) == pytest.approx(-RAM_KG * SPEED, rel=1e-15)
    assert float(impactor.momentum_kg_m_s(trajectory.final_state)) == pytest.approx(float(p0), rel=1e-9)


def test_energy_balance_closes(run):
    impactor, trajectory = run
    y = trajectory.final_state
    initial = 0.5 * RAM_KG * SPEED**2
    accounted = impactor.mechanical_energy_J(y) + y.contact_work_J + y.neck_dissipated_J + y.brain_dissipated_J
    assert float(impactor.mechanical_energy_J(trajectory.initial_state)) == pytest.approx(initial, rel=1e-15)
    assert float(accounted) == pytest.approx(initial, rel=1e-8)
    # Every dissipation channel is active and none is negative.
    assert float(y.neck_dissipated_J) > 0 and float(y.brain_dissipated_J) > 0 and float(y.contact_work_J) > 0


def test_angular_impulse_equals_moment_of_the_contact_impulse():
    """Free rotation (no neck torque): I w(T) = -e * integral F dt = -e m_r (v_r(T) - v_r(0))."""
    impactor = make_impactor(rotational_stiffness=0.0, rotational_damping=0.0)
    trajectory = eqx.filter_jit(simulate_impact)(impactor, SPEED, TIGHT)
    y = trajectory.final_state
    contact_impulse = RAM_KG * (y.ram_velocity_m_s + SPEED)
    expected = -0.04 * contact_impulse / 0.022
    assert float(y.angular_velocity_rad_s) == pytest.approx(float(expected), rel=1e-8)


def test_centric_impact_does_not_rotate_the_head():
    impactor = make_impactor(eccentricity=0.0)
    trajectory = eqx.filter_jit(simulate_impact)(impactor, SPEED, ImpactorSolver(num_samples=101))
    assert float(jnp.max(jnp.abs(trajectory.angular_velocity_rad_s))) == 0.0
