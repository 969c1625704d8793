"""Drop certification: the Severity Index of constant-force stops against the closed
form, the closed-form design passing at every location with both heads, gradients of
the certification constraints against central differences, and the config keys."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helmetopt.constants import STANDARD_GRAVITY_M_S2
from helmetopt.io.config import config_from_dict
from helmetopt.models.head import HYBRID_III_HEAD_MASS_KG, build_head
from helmetopt.models.pads import FluidDamper
from helmetopt.optimize.constraints import DesignConstraints, ScenarioCeiling
from helmetopt.optimize.parameters import DamperDesign
from helmetopt.optimize.scenario_set import CertificationScenario, ScenarioSet
from helmetopt.scenarios.certification import (
    CERTIFICATION_SPEEDS_M_S,
    SEVERITY_INDEX_LIMIT,
    DropCertification,
    certification_drops,
)
from helmetopt.scenarios.result_checks import NEWTON_RESIDUAL_LIMIT

STROKE_M = 0.04


@pytest.fixture(scope="module")
def rigid_drops():
    """The paper's constant-force damper (eq. 7) at 40 mm under the rigid Hybrid III
    head, at every certification speed."""
    speeds = jnp.asarray(CERTIFICATION_SPEEDS_M_S)
    pads = jax.vmap(lambda s: FluidDamper.constant_force(HYBRID_III_HEAD_MASS_KG, s))(jnp.full(speeds.shape, STROKE_M))
    return speeds, jax.jit(lambda p: certification_drops(build_head("rigid"), p, speeds))(pads)


def test_protocol_speeds_are_free_falls_from_the_standard_s_heights():
    heights_in = np.array([24.0, 36.0, 48.0, 60.0])
    expected = np.sqrt(2 * STANDARD_GRAVITY_M_S2 * heights_in * 0.0254)
    np.testing.assert_allclose(CERTIFICATION_SPEEDS_M_S, expected, rtol=1e-12)
    assert 5.4 < CERTIFICATION_SPEEDS_M_S[-1] < 5.5  # "up to about 5.5 m/s"


def test_a_constant_force_stop_has_the_closed_form_severity_index(rigid_drops):
    """The eq. 7 damper stops the head at every speed with the constant deceleration
    a = v^2 / (2 D) over t = 2 D / v (claim 2), so SI = (a/g)^2.5 t; the model's soft
    contact onset and the 10 kHz trapezoid stay within 3 %."""
    speeds, drops = rigid_drops
    for i, speed in enumerate(np.asarray(speeds)):
        accel_g = speed**2 / (2 * STROKE_M * STANDARD_GRAVITY_M_S2)
        assert float(drops.peak_linear_accel_g[i]) == pytest.approx(accel_g, rel=0.03)
        assert float(drops.severity_index[i]) == pytest.approx(accel_g**2.5 * 2 * STROKE_M / speed, rel=0.03)
        assert float(drops.stroke_used_m[i]) == pytest.approx(STROKE_M, rel=0.01)
        assert not bool(drops.bottomed_out[i]) and bool(drops.solver_succeeded[i])


def _design(strokes_m=(0.036, 0.0399)) -> DamperDesign:
    """A one-region design on two locations: the eq. 7 schedule's knots for the head."""
    damper = FluidDamper.constant_force(HYBRID_III_HEAD_MASS_KG, 0.04)
    fractions = np.linspace(0.0, 1.0, 6)
    areas = np.asarray(jax.vmap(damper.area_m2)(jnp.asarray(fractions[:-1] * 0.04)))
    areas = np.r_[areas, 0.05 * areas[-1]][None, :]
    return DamperDesign.from_knot_areas(
        fractions, areas, float(damper.hydraulic_constant_N_s2_m2), list(strokes_m), (0.035, 0.040), [0, 0]
    )


def test_every_drop_is_labelled_and_the_closed_form_design_passes():
    protocol = DropCertification.standard()
    design = _design()
    drops = eqx.filter_jit(lambda d: protocol.evaluate(d.pads, d.num_locations))(design)
    labels = protocol.labels(("A", "B"))
    assert len(labels) == protocol.num_drops(2) == 2 * 2 * 4 == drops.severity_index.shape[0]
    assert labels[0] == "A @ 3.46 m/s, rigid" and labels[-1] == "B @ 5.47 m/s, thim-ap"
    assert np.all(np.asarray(drops.severity_index) < SEVERITY_INDEX_LIMIT)
    # Faster drops are harder; the same damper on the thinner location (36 mm) is harder still.
    si = np.asarray(drops.severity_index).reshape(2, 2, 4)
    assert np.all(np.diff(si, axis=2) > 0) and np.all(si[:, 0] > si[:, 1])
    # Its one Newton iteration per stage converges with margin (the result checks' limit).
    assert np.all(np.asarray(drops.newton_residual) < NEWTON_RESIDUAL_LIMIT / 5)


@pytest.mark.slow
def test_certification_residual_gradients_match_central_differences():
    """d g / d theta of the certification residuals (the rigid head at 5.47 m/s) in the
    last knot's area step and the stroke: autodiff against central differences on the
    same compiled program (the residuals are smooth in both). The solver differentiates
    its one Newton iteration per stage by the implicit function theorem, the derivative of
    the converged stage, not of the unconverged iterate, so the two differ by the
    iteration's remainder: 2.6e-4 relative when measured; 1e-3 allowed."""
    scenarios = ScenarioSet(
        {
            "certification": CertificationScenario(
                DropCertification.standard(("rigid",), (CERTIFICATION_SPEEDS_M_S[-1],))
            )
        }
    )
    design = _design()
    rows = scenarios.scenarios["certification"].num_rows(design.num_locations)
    constraints = DesignConstraints(
        scenario_ceilings=(ScenarioCeiling("certification", "severity_index", rows, 150.0),)
    )

    def squares(d):
        return jnp.sum(constraints.residuals(scenarios.evaluate(d), d) ** 2)

    # One compiled program for the gradient and the differences (its gradient is dropped
    # at the shifted designs: cheaper than compiling a forward pass of its own).
    value_and_grad = eqx.filter_jit(eqx.filter_value_and_grad(squares))
    value = lambda d: value_and_grad(d)[0]  # noqa: E731
    gradient = value_and_grad(design)[1]
    h = 1e-5
    for field, index in (("raw_log_area_steps", (0, 3)), ("stroke_logit", (1,))):

        def shifted(delta, field=field, index=index):
            leaf = getattr(design, field)
            return eqx.tree_at(lambda d: getattr(d, field), design, leaf.at[index].add(delta))

        numeric = (float(value(shifted(h))) - float(value(shifted(-h)))) / (2 * h)
        assert abs(numeric) > 1e-6
        assert float(getattr(gradient, field)[index]) == pytest.approx(numeric, rel=1e-3), field


def test_certification_is_on_by_default_for_the_matrix_and_refused_for_a_drop():
    matrix = config_from_dict({})
    protocol = matrix.certification()
    assert protocol.head_names == ("rigid", "thim-ap") and float(protocol.severity_index_limit) == 1200.0
    assert config_from_dict({"constraints": {"certification_severity_index_max": 0}}).certification() is None
    with pytest.raises(Exception, match="applies to the matrix scenario only"):
        config_from_dict({"scenario": {"kind": "drop"}, "constraints": {"certification_heads": ["rigid"]}})
    with pytest.raises(Exception, match=r"certification_heads\[1\]"):
        config_from_dict({"constraints": {"certification_heads": ["rigid", "thim-xx"]}})


@pytest.mark.slow
def test_a_bottoming_drop_as_reported_passes_the_result_checks_within_its_newton_bound():
    """A 20 mm damper under the side THIM at 10 m/s bottoms out. Solved as a report solves
    it (the scenario's reporting protocol), no result check refuses it (so a design that
    bottoms is reported infeasible, not refused as a solver failure), and every peak is
    within its measured ``newton_residual`` of eight iterations' (the first-order bound the
    measure states on the velocity change, hence on the peak force and stroke). The Severity
    Index and HIC15 weight the end stop's spike, where the remainder sits, more than the
    impulse does: they are held to twice the step's own error (1e-3), which is what the
    limit allows the iterations to add at most. Measured: residual 1.1e-3, SI 1.0e-3 off,
    HIC15 4.5e-4, peak force and stroke 8e-6 and less; one iteration reads 6.7e-2 there, its
    SI 1.0e-2 off (docs/model.md section 9, Newton convergence)."""
    from helmetopt.scenarios.result_checks import result_problems
    from helmetopt.solvers import ExponentialDIRKSolver

    scenario = CertificationScenario(DropCertification.standard(("thim-lr",), (10.0,))).for_reporting()
    solver, head = scenario.protocol.solver, scenario.protocol.heads[0]
    converged = ExponentialDIRKSolver(solver.step_s, solver.num_steps, solver.save_every, newton_iterations=8)
    pads = jax.vmap(lambda stroke: FluidDamper.constant_force(head.total_mass_kg, stroke))(jnp.array([0.02]))
    speeds = scenario.protocol.speeds_m_s
    reported, reference = (eqx.filter_jit(certification_drops)(head, pads, speeds, s) for s in (solver, converged))
    assert bool(reported.bottomed_out[0])
    metrics = {name: np.asarray(getattr(reported, name)) for name in reported.__dataclass_fields__}
    energy_J = 0.5 * float(head.total_mass_kg) * 10.0**2
    assert result_problems(metrics, ["10 m/s"], max_stroke_m=0.02, impact_energy_J=energy_J) == []
    residual = float(reported.newton_residual[0])
    assert 0.0 < residual < NEWTON_RESIDUAL_LIMIT / 5
    for name, bound in (
        ("peak_force_N", residual),
        ("stroke_used_m", residual),
        ("severity_index", 2e-3),
        ("hic15", 2e-3),
    ):
        error = abs(float(getattr(reported, name)[0]) / float(getattr(reference, name)[0]) - 1)
        assert error <= bound, name
