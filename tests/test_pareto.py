"""Pareto fronts by the epsilon-constraint method on a rigid-head drop: every point
respects the energy bound ``F D >= M v^2 / 2``, lower force ceilings need thicker
dampers, and the whole front reuses one compiled optimisation step."""

import json

import pytest
from ceiling_problem import ceiling_config, energy_bound_stroke_m

from helmetopt.cli.main import main
from helmetopt.optimize.loop import step_trace_count
from helmetopt.optimize.pareto import non_dominated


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
def test_force_ceiling_front_obeys_the_energy_bound_and_reuses_the_compiled_step(tmp_path, capsys):
    """The thinnest damper under each of three force ceilings F (tests/ceiling_problem.py,
    whose compiled step tests/test_constraints.py shares): each point is feasible, its
    stroke D at least the energy bound D* = M v^2 / (2 F) and within 10 % of it (a 5-knot
    schedule is nearly flat), tighter ceilings need thicker dampers, and the three
    points trace the step once at most."""
    ceilings = [5000.0, 4250.0, 3500.0]  # loosest first; D* = 24.8, 29.2, 35.4 mm
    config = ceiling_config(tmp_path, ceilings[0], 80)
    out = tmp_path / "front"
    args = ["pareto", "--config", str(config), "--x", "peak_force", "--y", "stroke", "--points", "3"]
    args += ["--from", str(ceilings[0]), "--to", str(ceilings[-1]), "--out", str(out), "--json"]
    before = step_trace_count()
    assert main(args) == 0
    assert step_trace_count() - before <= 1  # three points, one trace of the step
    summary = json.loads(capsys.readouterr().out)
    assert [p["x"] for p in summary["points"]] == pytest.approx(ceilings)
    strokes = []
    for point in summary["points"]:
        (stroke,) = point["max_stroke_m"]
        rows = {r["name"]: r for r in point["constraints"]}
        assert point["feasible"] and rows["peak_force"]["value"] <= point["x"]
        assert point["y_mean"] == pytest.approx(stroke)  # y is the stroke itself
        bound = energy_bound_stroke_m(point["x"])
        assert bound <= stroke <= 1.10 * bound  # no damper beats a constant force, and it gets near
        strokes.append(stroke)
    assert strokes[0] < strokes[1] < strokes[2]  # lower ceilings, thicker dampers
    assert all(p["non_dominated"] for p in summary["points"])
    on_disk = json.loads((out / "pareto.json").read_text())
    assert on_disk["points"][1]["y_mean"] == summary["points"][1]["y_mean"]
    assert (out / "pareto.png").stat().st_size > 0 and len((out / "pareto.csv").read_text().splitlines()) == 4
    design = json.loads((out / "design_point_2.json").read_text())
    assert design["max_stroke_m"] == pytest.approx(strokes[2])


def test_a_stroke_point_holds_the_stroke_at_its_value():
    """``--x stroke``: both stroke bounds and the start at the point's value, the objective
    the y term alone, and no held-out set."""
    from helmetopt.io.config import config_from_dict
    from helmetopt.optimize.pareto import point_settings

    config = point_settings(
        config_from_dict({"scenario": {"kind": "drop", "head": "rigid"}}), "stroke", 0.0375, "peak_force"
    )
    design = config.design
    assert design.min_stroke_m == design.max_stroke_m == design.initial_stroke_m == 0.0375
    assert config.objective.terms == {"peak_force": 1.0} and config.robust.validation_samples == 0
    assert config.constraints.peak_force_max_N == 0.0


def test_stroke_given_in_millimetres_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["pareto", "--x", "stroke", "--from", "45", "--to", "30", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert "metres" in capsys.readouterr().err


def test_a_front_whose_y_cannot_move_is_refused_before_it_runs(tmp_path, capsys):
    """``--x stroke --y stroke``: exit 2, one line, before the first point (no folder)."""
    from cli_errors import exit_2_one_line

    line = exit_2_one_line(capsys, ["pareto", "--x", "stroke", "--y", "stroke", "--out", str(tmp_path / "p")])
    assert "needs --x hic15 or peak_force" in line and not (tmp_path / "p").exists()


def test_a_stroke_point_s_file_echoes_the_point_s_bounds(tmp_path):
    """A stroke point's design holds its stroke bounds (D, D); the file echoes the point's
    settings, whose bounds are the same, so it reads back (the front's own settings, with
    other bounds, are refused beside them: a reader takes one pair)."""
    import numpy as np

    from helmetopt import InputError
    from helmetopt.io.config import config_from_dict
    from helmetopt.io.design import read_design
    from helmetopt.io.results import design_record, write_design
    from helmetopt.optimize.parameters import DamperDesign
    from helmetopt.optimize.pareto import point_settings

    config = config_from_dict({})
    fractions, areas = np.linspace(0.0, 1.0, 4), np.linspace(3e-4, 1e-5, 4)[None]
    design = DamperDesign.from_knot_areas(fractions, areas, [1.76e-6], [0.036], (0.036, 0.036), [0])
    path = tmp_path / "design_point_0.json"
    write_design(path, design_record(design, ("F",)), {}, point_settings(config, "stroke", 0.036, "mps95").as_dict())
    assert read_design(path).design.max_stroke_m().tolist() == [0.036]
    write_design(path, design_record(design, ("F",)), {}, config.as_dict())
    with pytest.raises(InputError, match="give one pair of stroke bounds"):
        read_design(path)
