"""Conservation laws of the planar linear-impactor model."""

import equinox as eqx
import jax.numpy as jnp
import pytest

import helmetopt  # noqa: F401
from helmetopt.models.head import THIM
from helmetopt.models.lossy_spring import LossySpring
from helmetopt.models.neck import HybridIIIHeadNeck, NeckBendingLaw, PlanarNeck, SagittalNeck
from helmetopt.models.pads import FoamPad
from helmetopt.scenarios.impactor import ImpactorRig, LinearImpactor
from helmetopt.scenarios.impactor_solve import simulate_impact
from helmetopt.solvers import Tsit5Solver

TIGHT = Tsit5Solver(rtol=1e-10, atol=1e-13, num_samples=301, max_steps=200_000)
RAM_KG, SHELL_KG, CARRIAGE_KG, SPEED, INERTIA = 14.2, 0.5, 17.7, 9.3, 0.022
HYBRID_III = HybridIIIHeadNeck.from_toml()


def free_joint_neck(oc_lever_m: float) -> HybridIIIHeadNeck:
    """The Hybrid III head-neck with no bending resistance and the OC at this lever (a
    strong float64 like the file's, so that every impactor here runs one compiled solve)."""
    free = NeckBendingLaw(0.0, 0.0, 0.0, 1.0)
    neck = eqx.tree_at(lambda h: (h.sagittal, h.lateral), HYBRID_III, (SagittalNeck(free, free), free))
    return eqx.tree_at(lambda h: h.oc_below_cg_m, neck, jnp.asarray(oc_lever_m, dtype=float))


def make_impactor(head_neck=HYBRID_III, eccentricity=0.04, facemask_fraction=0.5, flexion_sign=-1.0):
    return LinearImpactor(
        ImpactorRig(RAM_KG, SHELL_KG, CARRIAGE_KG),
        THIM.anterior_posterior(),
        PlanarNeck(head_neck, 0.0, flexion_sign),
        FoamPad(8e-3, 4e5, 0.038),
        LossySpring(3e5, 0.5),
        LossySpring(2e5, 0.3),
        jnp.asarray(eccentricity),
        jnp.asarray(facemask_fraction),
    )


@pytest.fixture(scope="module")
def run():
    impactor = make_impactor()
    return impactor, eqx.filter_jit(simulate_impact)(impactor, SPEED, TIGHT)


@pytest.mark.slow
def test_solver_succeeds_and_the_ram_is_decelerated(run):
    impactor, trajectory = run
    assert bool(trajectory.solver_succeeded)
    assert float(trajectory.contact_force_N.max()) > 0.0
    # The ram (head frame: moving at -v0) has given up speed to the head and carriage.
    assert -SPEED < float(trajectory.final_state.ram_velocity_m_s) < 0.0


@pytest.mark.slow
def test_linear_momentum_is_conserved(run):
    impactor, trajectory = run
    p0 = impactor.momentum_kg_m_s(trajectory.initial_state)
    assert float(p0) == pytest.approx(-RAM_KG * SPEED, rel=1e-15)
    assert float(impactor.momentum_kg_m_s(trajectory.final_state)) == pytest.approx(float(p0), rel=1e-9)


@pytest.mark.slow
def test_energy_balance_closes(run):
    impactor, trajectory = run
    y = trajectory.final_state
    initial = 0.5 * RAM_KG * SPEED**2
    accounted = impactor.mechanical_energy_J(y) + y.contact_work_J + y.neck_dissipated_J + y.brain_dissipated_J
    assert float(impactor.mechanical_energy_J(trajectory.initial_state)) == pytest.approx(initial, rel=1e-15)
    assert float(accounted) == pytest.approx(initial, rel=1e-8)
    # Every dissipation channel is active and none is negative.
    assert float(y.neck_dissipated_J) > 0 and float(y.brain_dissipated_J) > 0 and float(y.contact_work_J) > 0


@pytest.mark.slow
@pytest.mark.parametrize("oc_lever_m", [0.0, 0.065])
def test_angular_impulse_equals_moments_of_the_contact_and_neck_impulses(oc_lever_m):
    """Free bending joint: I w(T) = -e J_contact + L J_neck. The contact impulse on the
    head is the momentum the ram and shell lost, m_r (v_r(T) + v0) + m_h v_h(T); the
    neck's is minus the momentum the carriage gained, -m_c v_c(T)."""
    impactor = make_impactor(free_joint_neck(oc_lever_m))
    trajectory = eqx.filter_jit(simulate_impact)(impactor, SPEED, TIGHT)
    y = trajectory.final_state
    contact_impulse = RAM_KG * (y.ram_velocity_m_s + SPEED) + SHELL_KG * y.shell_velocity_m_s
    neck_impulse = -CARRIAGE_KG * y.carriage_velocity_m_s
    expected = (-0.04 * contact_impulse + oc_lever_m * neck_impulse) / INERTIA
    assert float(y.angular_velocity_rad_s) == pytest.approx(float(expected), rel=1e-8)
    if oc_lever_m:
        assert abs(float(oc_lever_m * neck_impulse)) > 0.1 * abs(float(0.04 * contact_impulse))


@pytest.mark.slow
def test_centric_impact_rotates_the_head_only_through_the_oc_lever():
    """With the line through the CG, the head turns only because the neck holds it
    below the CG: not at all with the OC at the CG, and top-away-from-the-ram (theta
    > 0, the neck's shear force pulls the OC towards the ram) with it below. On the
    tight solver of the other tests, whose compiled solve this shares (the zero is exact
    at any tolerance: no moment acts at all)."""
    at_cg = make_impactor(free_joint_neck(0.0), eccentricity=0.0)
    trajectory = eqx.filter_jit(simulate_impact)(at_cg, SPEED, TIGHT)
    assert float(jnp.max(jnp.abs(trajectory.angular_velocity_rad_s))) == 0.0
    below = make_impactor(eccentricity=0.0)
    trajectory = eqx.filter_jit(simulate_impact)(below, SPEED, TIGHT)
    omega = trajectory.angular_velocity_rad_s
    assert float(jnp.max(omega)) > 5.0 and float(jnp.max(omega)) > 10 * float(jnp.max(-omega))
