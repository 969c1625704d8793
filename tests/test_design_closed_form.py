"""Closed-form validation: from a near-constant orifice, minimising the peak force on a
rigid head at 5.5/7.4/9.3 m/s with D fixed recovers the constant-force optimum
``A_o ~ sqrt(D - s)``, ``F = M v0^2 / (2D)`` (paper eq. 7).

As ``experiments/closed_form_validation.py`` (10 knots, 600 Adam iterations) with 256
output samples instead of 512; fewer knots or iterations (8 knots, 300-350 iterations)
left the force 3-12% uneven. The suite's slowest test (about 1.5 min alone).

Its compiled step is tests/design_problem.py's (tests/conftest.py SHARED_COMPILES): the
study is :func:`closed_form_settings`' with the stroke trained within the bounds (D, D)
and a stroke term of weight 0, so that the two problems have one program. Both change
nothing: the stroke ``D_min + 0 * sigmoid(logit)`` is D with a gradient of exactly 0,
on which Adam's update is exactly 0, and a zero-weight term adds 0 to the objective
and its gradient; the iterates are those of the plain study.
"""

import dataclasses

import numpy as np
import pytest

from helmetopt.optimize.closed_form_check import closed_form_settings, constant_force_errors
from helmetopt.optimize.loop import optimize
from helmetopt.optimize.problem import build_problem


@pytest.mark.slow
def test_optimiser_recovers_the_constant_force_schedule():
    config = closed_form_settings(knots=10, iterations=600, num_samples=256)
    config = dataclasses.replace(
        config,
        design=dataclasses.replace(config.design, train=(*config.design.train, "stroke")),
        objective=dataclasses.replace(config.objective, terms={**config.objective.terms, "stroke": 0.0}),
    )
    problem = build_problem(config)
    start = constant_force_errors(problem.design, problem.batch)
    assert min(start["peak_ratio"]) > 5  # the near-constant start is far from the optimum
    result = optimize(problem.design, problem.spec, problem.objective, problem.training_batch, config.optimizer)
    assert float(result.design.max_stroke_m()[0]) == float(problem.design.max_stroke_m()[0])  # D stayed fixed
    errors = constant_force_errors(result.design, problem.batch)
    assert max(errors["flatness"]) < 0.03  # flat within 3% over 10-90% of the stroke
    np.testing.assert_allclose(errors["peak_ratio"], 1.0, atol=0.02)  # M v0^2 / (2D) within 2%
    # The schedule's shape is sqrt(D - s): knot areas over the closed form stay within
    # 10% of one another up to 90% of the stroke (the floor region is the designer's).
    fractions = np.asarray(errors["knot_fractions"])
    ratio = np.asarray(errors["schedule_ratio"])[fractions <= 0.9]
    assert np.ptp(ratio) < 0.10
