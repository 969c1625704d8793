"""Closed-form validation: from a near-constant orifice, minimising the peak force on a
rigid head at 5.5/7.4/9.3 m/s with D fixed recovers the constant-force optimum
``A_o ~ sqrt(D - s)``, ``F = M v0^2 / (2D)`` (paper eq. 7).

As ``experiments/closed_form_validation.py`` (10 knots, 600 Adam iterations) with 256
output samples instead of 512; fewer knots or iterations (8 knots, 300-350 iterations)
left the force 3-12% uneven. The suite's slowest test (about 1.5 min alone).
"""

import numpy as np
import pytest

from helmetopt.optimize.closed_form_check import closed_form_settings, constant_force_errors
from helmetopt.optimize.loop import optimize
from helmetopt.optimize.problem import build_problem


@pytest.mark.slow
def test_optimiser_recovers_the_constant_force_schedule():
    config = closed_form_settings(knots=10, iterations=600, num_samples=256)
    problem = build_problem(config)
    start = constant_force_errors(problem.design, problem.batch)
    assert min(start["peak_ratio"]) > 5  # the near-constant start is far from the optimum
    result = optimize(problem.design, problem.spec, problem.objective, problem.training_batch, config.optimizer)
    errors = constant_force_errors(result.design, problem.batch)
    assert max(errors["flatness"]) < 0.03  # flat within 3% over 10-90% of the stroke
    np.testing.assert_allclose(errors["peak_ratio"], 1.0, atol=0.02)  # M v0^2 / (2D) within 2%
    # The schedule's shape is sqrt(D - s): knot areas over the closed form stay within
    # 10% of one another up to 90% of the stroke (the floor region is the designer's).
    fractions = np.asarray(errors["knot_fractions"])
    ratio = np.asarray(errors["schedule_ratio"])[fractions <= 0.9]
    assert np.ptp(ratio) < 0.10
