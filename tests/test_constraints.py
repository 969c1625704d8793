"""Design constraints: the augmented Lagrangian's penalty, the residuals and the report,
and on a rigid-head drop the constrained optimum against the energy bound
``F D >= M v^2 / 2`` (no damper stops a mass from v within D under a lower peak force)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from ceiling_problem import (
    MAX_STROKE_M,
    MIN_STROKE_M,
    ceiling_config,
    energy_bound_force_N,
    energy_bound_stroke_m,
)

from helmetopt.cli.main import main
from helmetopt.optimize.auglag import inequality_penalty, updated_multipliers
from helmetopt.optimize.constraints import DesignConstraints, worst_violation
from helmetopt.optimize.parameters import DamperDesign


def test_penalty_gradient_is_the_updated_multiplier():
    residuals = jnp.asarray([-0.3, -0.01, 0.0, 0.02, 0.5])
    multipliers = jnp.asarray([0.0, 2.0, 1.0, 0.0, 3.0])
    penalty = 10.0
    gradient = jax.grad(inequality_penalty)(residuals, multipliers, penalty)
    np.testing.assert_allclose(gradient, updated_multipliers(residuals, multipliers, penalty), rtol=1e-12)
    step = 1e-6  # central differences of a piecewise quadratic: exact up to rounding
    for i in range(residuals.shape[0]):
        e = jnp.zeros_like(residuals).at[i].set(step)
        fd = (
            inequality_penalty(residuals + e, multipliers, penalty)
            - inequality_penalty(residuals - e, multipliers, penalty)
        ) / (2 * step)
        assert float(fd) == pytest.approx(float(gradient[i]), abs=1e-6)
    # On the boundary the term vanishes whatever the multiplier: it changes no feasible optimum's value.
    assert float(inequality_penalty(jnp.zeros(3), jnp.asarray([0.0, 1.0, 5.0]), penalty)) == 0.0


def _design(floor_m2: float) -> DamperDesign:
    fractions = np.asarray([0.0, 0.5, 0.8, 1.0])
    areas = np.asarray([[6e-5, 3e-5, 1e-5, floor_m2]])
    return DamperDesign.from_knot_areas(fractions, areas, 2e3, [0.03502, 0.036], (0.035, 0.040), [0, 0])


def test_residuals_are_the_limits_relative_distance_and_the_report_names_the_worst():
    constraints = DesignConstraints(hic15_ceiling=200.0, peak_force_ceiling_N=4000.0, min_orifice_area_m2=3e-6)
    metrics = {"hic15": jnp.asarray([150.0, 210.0]), "peak_force_N": jnp.asarray([4400.0, 3000.0])}
    design = _design(2e-6)
    residuals = np.asarray(constraints.residuals(metrics, design))
    margin = constraints.solver_margin
    expected = [150 / 200 - 1 + margin, 210 / 200 - 1 + margin, 4400 / 4000 - 1 + margin, 3000 / 4000 - 1 + margin]
    np.testing.assert_allclose(residuals, [*expected, 1 - 2 / 3], rtol=1e-12)
    rows = {r["name"]: r for r in constraints.report(metrics, design, np.asarray([0, 1.5, 2.0, 0, 0.7]))}
    assert rows["hic15"]["value"] == 210.0 and rows["hic15"]["worst_index"] == 1 and not rows["hic15"]["feasible"]
    assert rows["peak_force"]["max_multiplier"] == 2.0 and rows["peak_force"]["multipliers"] == [2.0, 0.0]
    assert rows["min_orifice_area"]["value"] == pytest.approx(2e-6) and not rows["min_orifice_area"]["feasible"]
    # One stroke sits on its lower bound: the bounds are active there, and never violated.
    assert rows["stroke"]["active"] and rows["stroke"]["active_locations"] == [0] and rows["stroke"]["feasible"]
    # The area misses its limit by a third, the force by 10 %, HIC15 by 5 %.
    assert worst_violation(list(rows.values()))["name"] == "min_orifice_area"
    assert DesignConstraints().residuals(metrics, design).shape == (0,)


def test_an_mps95_ceiling_bounds_every_test_and_needs_head_rotation():
    from helmetopt.optimize.batches import DropBatch, MatrixBatch
    from helmetopt.scenarios.matrix import load_test_matrix

    constraints = DesignConstraints(mps95_ceiling=0.3)
    metrics = {"hic15": jnp.asarray([150.0, 210.0]), "mps95": jnp.asarray([0.24, 0.36])}
    margin = constraints.solver_margin
    residuals = np.asarray(constraints.residuals(metrics, _design(4e-6)))
    np.testing.assert_allclose(residuals, [0.24 / 0.3 - 1 + margin, 0.36 / 0.3 - 1 + margin], rtol=1e-12)
    rows = {r["name"]: r for r in constraints.report(metrics, _design(4e-6))}
    assert rows["mps95"]["worst_index"] == 1 and not rows["mps95"]["feasible"]
    constraints.require_computable(MatrixBatch(load_test_matrix()).metric_names)
    with pytest.raises(Exception, match="needs metric 'mps95'"):
        constraints.require_computable(DropBatch(None, [5.5]).metric_names)


def test_ceiling_below_the_energy_bound_is_refused_before_any_work(tmp_path, capsys):
    ceiling = 0.95 * energy_bound_force_N(MAX_STROKE_M)
    with pytest.raises(SystemExit) as stop:
        main(["optimize", "--config", str(ceiling_config(tmp_path, ceiling, 5)), "--out", str(tmp_path / "out")])
    assert stop.value.code == 2
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and "peak_force_max_N" in error and "m v^2 / (2 D)" in error


@pytest.mark.slow
def test_thinnest_damper_under_a_force_ceiling_approaches_the_energy_bound(tmp_path, capsys):
    """Minimising the stroke under a peak-force ceiling F: the optimum is a constant
    force F at the fastest speed, D* = M v^2 / (2 F). The optimiser must end feasible
    (checked with the reporting solver), with the ceiling active, a positive
    multiplier of the right sign, and D between D* and D* plus 10 % (a 5-knot schedule is not exactly
    flat, and D / D* is its peak over its mean force); unconstrained it would go to
    D_min, below D*. The start (the closed form at mid-bounds, 40 mm) is infeasible:
    its 5-knot schedule peaks at about twice the ceiling."""
    ceiling = 3900.0
    bound_m = energy_bound_stroke_m(ceiling)
    assert MIN_STROKE_M < bound_m < 0.5 * (MIN_STROKE_M + MAX_STROKE_M)  # binds between D_min and the start
    out = tmp_path / "feasible"
    assert main(["optimize", "--config", str(ceiling_config(tmp_path, ceiling, 80)), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    rows = {r["name"]: r for r in summary["constraints"]}
    force = rows["peak_force"]
    assert summary["constraints_feasible"] and force["feasible"] and force["value"] <= ceiling
    # Active, with a multiplier of the right sign. Not "> 0": the last multiplier update
    # sees the final iterate a little inside the solver margin and may take it to zero
    # (a change of the start at rounding level did: 7.5 -> 0.0 with the same design to
    # 1e-5); the ceiling's grip is the stroke, held above D* instead of going to D_min.
    assert force["active"] and force["max_multiplier"] >= 0
    stroke = json.loads((out / "design.json").read_text())["max_stroke_m"]
    assert bound_m <= stroke <= 1.10 * bound_m
    # An unreachable ceiling (1 % above the bound at D_max, few iterations): exit 4,
    # the least infeasible design kept apart, the violated constraint named.
    out = tmp_path / "infeasible"
    config = ceiling_config(tmp_path, 1.01 * energy_bound_force_N(MAX_STROKE_M), 3)
    with pytest.raises(SystemExit) as stop:
        main(["optimize", "--config", str(config), "--out", str(out), "--json"])
    assert stop.value.code == 4
    captured = capsys.readouterr()
    assert json.loads(captured.out)["constraints_feasible"] is False
    assert "no feasible design" in captured.err and "peak_force" in captured.err
    assert (out / "design_infeasible.json").exists() and not (out / "design.json").exists()
