"""Autodiff gradients of the design objective against central finite differences."""

import equinox as eqx
import pytest
from design_problem import small_problem

from helmetopt.optimize.constraints import DesignConstraints
from helmetopt.optimize.loop import design_metrics, objective_gradient


@pytest.mark.slow
def test_gradient_matches_central_differences():
    design, spec, objective, batch = small_problem()
    gradient = objective_gradient(design, spec, objective, batch)

    def value(d):
        """The objective from the same compiled evaluation as the gradient (no second compile)."""
        return objective.value(design_metrics(d, spec, objective, DesignConstraints(), batch), d, batch)

    h = 1e-5
    checks = [
        ("raw_log_area_steps", (0, 0), gradient.raw_log_area_steps[0, 0]),
        ("raw_log_area_steps", (0, 2), gradient.raw_log_area_steps[0, 2]),
        ("log_full_area_m2", (0,), gradient.log_full_area_m2[0]),
        ("stroke_logit", (0,), gradient.stroke_logit[0]),
    ]
    for field, index, analytic in checks:

        def shifted(delta, field=field, index=index):
            leaf = getattr(design, field)
            return eqx.tree_at(lambda d: getattr(d, field), design, leaf.at[index].add(delta))

        numeric = (float(value(shifted(h))) - float(value(shifted(-h)))) / (2 * h)
        assert float(analytic) == pytest.approx(numeric, rel=2e-4, abs=1e-7), field
    # Frozen groups get no gradient: k_h is not trained by this spec.
    assert gradient.log_hydraulic_constant is None
