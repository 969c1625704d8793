"""Pareto fronts by the epsilon-constraint method on a rigid-head drop: every point
respects the energy bound ``F >= M v^2 / (2 D)``, thicker dampers give lower forces,
and the whole front reuses one compiled optimisation step."""

import json

import numpy as np
import pytest

from helmetopt.cli.main import main
from helmetopt.models.head import HYBRID_III_HEAD_MASS_KG
from helmetopt.optimize.loop import step_trace_count
from helmetopt.optimize.pareto import non_dominated

SPEEDS_M_S = (5.5, 7.4)


def test_non_dominated_points_are_those_no_feasible_point_beats_on_both_axes():
    points = [
        {"x": 1.0, "y_mean": 5.0, "feasible": True},
        {"x": 2.0, "y_mean": 3.0, "feasible": True},
        {"x": 2.5, "y_mean": 3.5, "feasible": True},  # beaten by x = 2 on both
        {"x": 3.0, "y_mean": 1.0, "feasible": False},  # infeasible: never on the front
        {"x": 3.0, "y_mean": 2.0, "feasible": True},
    ]
    assert non_dominated(points) == [True, True, False, False, True]


@pytest.mark.slow
def test_stroke_front_obeys_the_energy_bound_and_reuses_the_compiled_step(tmp_path, capsys):
    config = tmp_path / "front.toml"
    config.write_text(
        f"""
[scenario]
kind = "drop"
head = "rigid"
speeds_m_s = {list(SPEEDS_M_S)}
num_samples = 256
[design]
num_knots = 5
[optimizer]
adam_iterations = 12
warmup_iterations = 3
log_every = 50
[output]
plots = false
checkpoint = false
"""
    )
    out = tmp_path / "front"
    args = ["pareto", "--config", str(config), "--x", "stroke", "--y", "peak_force", "--points", "3"]
    args += ["--from", "0.045", "--to", "0.030", "--out", str(out), "--json"]
    before = step_trace_count()
    assert main(args) == 0
    assert step_trace_count() - before <= 1  # three points, one trace of the step
    summary = json.loads(capsys.readouterr().out)
    strokes = [p["x"] for p in summary["points"]]
    assert strokes == pytest.approx([0.045, 0.0375, 0.030])
    for point in summary["points"]:
        assert point["max_stroke_m"] == pytest.approx([point["x"]])  # the point's stroke is held fixed
        bound = np.mean([HYBRID_III_HEAD_MASS_KG * v**2 / (2 * point["x"]) for v in SPEEDS_M_S])
        assert point["y_mean"] >= bound  # no damper beats a constant force
        assert point["y_mean"] <= 1.5 * bound  # and the optimiser gets near it
    forces = [p["y_mean"] for p in summary["points"]]
    assert forces[0] < forces[1] < forces[2]  # thinner dampers, higher forces
    assert all(p["non_dominated"] for p in summary["points"])
    on_disk = json.loads((out / "pareto.json").read_text())
    assert on_disk["points"][1]["y_mean"] == summary["points"][1]["y_mean"]
    assert (out / "pareto.png").stat().st_size > 0 and len((out / "pareto.csv").read_text().splitlines()) == 4
    design = json.loads((out / "design_point_2.json").read_text())
    assert design["max_stroke_m"] == pytest.approx(0.030)


def test_stroke_given_in_millimetres_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["pareto", "--x", "stroke", "--from", "45", "--to", "30", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert "metres" in capsys.readouterr().err
