"""Optimising one helmet, a liner (docs/model.md section 16.9, docs/liner.md): the liner
batch scores a :class:`LinerDesign` on the 3-D model with its dampers on every test's
liner; gradients through the shared dampers match central differences; an Adam step
lowers the objective; the written liner design reads back and restarts a run bitwise;
the configuration and the command line refuse what a liner cannot do with one line.

The slow tests share one module fixture: two oblique tests (C and F at 7.4 m/s), a
15 ms record at 25 us RK4 steps (the fixed-step solve whose reverse mode matches central
differences, as tests/test_optimize3d.py), the default liner on four knots."""

import json
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_errors import exit_2_one_line
from directional import steepest_slopes
from test_optimize3d import SHORT, Problem3D  # its short fixed-step 3-D solve (15 ms, 25 us steps)
from user_matrix import user_matrix

from helmetopt import InputError
from helmetopt.cli._studies import study_record
from helmetopt.io.config import config_from_dict
from helmetopt.io.liner_design import default_liner_design, liner_text, read_any_design
from helmetopt.io.results import write_design
from helmetopt.optimize.constraints import DesignConstraints
from helmetopt.optimize.liner_design import (
    DEFAULT_STROKE_BOUNDS_M,
    closed_form_liner,
    closed_form_regions,
    liner_trainable_filter,
)
from helmetopt.optimize.loop import OptimizerSettings, design_metrics, optimize, step_trace_count
from helmetopt.optimize.objectives import DesignObjective, Mean
from helmetopt.optimize.pareto import pareto_front
from helmetopt.optimize.problem import liner_batch
from helmetopt.optimize.settings import DEFAULT_OBJECTIVE_TERMS, DesignSettings, StudySettings
from helmetopt.scenarios.impactor3d_liner import Liner3DModel
from helmetopt.scenarios.matrix import HeadKinematics, load_test_matrix


@pytest.fixture(scope="module")
def liner_problem(tmp_path_factory):
    matrix = load_test_matrix(user_matrix(tmp_path_factory.mktemp("liner"), speeds="[7.4]", locations=("C", "F")))
    liner, _ = closed_form_liner(num_knots=4)
    batch = eqx.tree_at(lambda b: b.solver, liner_batch(StudySettings(), matrix, liner), SHORT)
    spec = liner_trainable_filter(liner, DesignSettings().train)
    objective = DesignObjective(DEFAULT_OBJECTIVE_TERMS, Mean().test_weights(batch), Mean())
    metrics = design_metrics(liner, spec, objective, DesignConstraints(), batch)
    return Problem3D(batch, liner, spec, objective.calibrated(metrics, liner, batch), DesignConstraints())


@pytest.mark.slow
def test_the_liner_gradient_through_shared_dampers_matches_central_differences(liner_problem):
    """The default objective's derivative along the steepest-descent direction of the
    liner's region parameters (schedules, area scales, strokes; each moves every damper of
    its region, and each test loads dampers of several regions) by reverse mode through
    the fixed-step RK4 solve equals the central difference of the same compiled program
    (1e-3 relative: the quotient's truncation at h = 1e-2 is ~h^2). Regions of both
    tests' engaged dampers carry gradient: at least two regions have a non-zero one, and
    the geometry and damper map have none (frozen)."""
    p = liner_problem
    grad = p.merit(p.design).grad
    assert grad.positions_m is None and grad.axes is None and grad.damper_region is None
    per_region = np.abs(np.asarray(grad.regions.raw_log_area_steps)).sum(axis=1)
    assert np.sum(per_region > 1e-6 * per_region.max()) >= 2, per_region
    norm, central = steepest_slopes(p.merit, p.design, p.spec)
    assert central == pytest.approx(norm, rel=1e-3)  # d/dh J(x + h g/|g|) = |g|


@pytest.mark.slow
def test_an_adam_step_lowers_the_liner_objective(liner_problem):
    """Two Adam steps of the loop (rate 0.01) on the liner: the start is calibrated to the
    sum of the weights, the first step lowers the objective, the geometry never moves."""
    p = liner_problem
    settings = OptimizerSettings(
        adam_iterations=2, learning_rate=0.01, warmup_iterations=0, final_learning_fraction=1.0
    )
    result = optimize(p.design, p.spec, p.objective, p.batch, settings)
    objectives = [row["objective"] for row in result.history]
    assert objectives[0] == pytest.approx(sum(DEFAULT_OBJECTIVE_TERMS.values()), rel=1e-9)
    assert objectives[1] < objectives[0]
    for name in ("positions_m", "axes", "damper_region"):
        assert np.array_equal(np.asarray(getattr(result.design, name)), np.asarray(getattr(p.design, name)))


def test_a_written_liner_reads_back_and_restarts_bitwise(tmp_path):
    """``optimize``'s liner design.json (the start file's dampers with a trained liner,
    the summary and the config beside them) reads back as a liner design with the same
    dampers and regions, and ``--init`` of it starts the next run from the same physical
    design (areas, k_h, strokes to 1e-13 relative: the file holds knot strokes and areas,
    not the raw parameters), and from then on from the same parameters, bitwise."""
    start = default_liner_design()
    config = config_from_dict({"design": {"liner": True}})
    bounds = (config.design.min_stroke_m, config.design.max_stroke_m)
    liner = start.starting_liner(bounds)
    # A trained-looking liner: every region's schedule, scale and stroke moved differently.
    r = liner.num_regions
    liner = eqx.tree_at(
        lambda d: (d.regions.raw_log_area_steps, d.regions.log_full_area_m2, d.regions.stroke_logit),
        liner,
        (
            liner.regions.raw_log_area_steps + 0.1 * jnp.arange(r)[:, None] / 3,
            liner.regions.log_full_area_m2 - 0.07 * jnp.arange(r) / 7,
            liner.regions.stroke_logit + jnp.linspace(-0.3, 0.4, r),
        ),
    )
    path = tmp_path / "design.json"
    write_design(path, study_record(liner, start.region_names, start), {"objective_final": 1.5}, config.as_dict())
    read = read_any_design(path)
    assert read.damper_ids == start.damper_ids and read.region_names == start.region_names
    assert json.loads(path.read_text())["format"] == "helmetopt-design/2"
    restarted = read.starting_liner(bounds)
    for name, written, back in zip(
        ("areas", "k_h", "stroke"),
        (liner.knot_areas_m2(), liner.hydraulic_constant_N_s2_m2(), liner.max_stroke_m()),
        (restarted.knot_areas_m2(), restarted.hydraulic_constant_N_s2_m2(), restarted.max_stroke_m()),
    ):
        np.testing.assert_allclose(np.asarray(back), np.asarray(written), rtol=1e-13, atol=0, err_msg=name)
    # The file holds knot strokes and areas, not the raw parameters, so the first trip
    # is exact to round-off; from then on it is a fixed point: a resumed run's start is
    # the design it read, bitwise.
    again = tmp_path / "again.json"
    write_design(again, study_record(restarted, read.region_names, read), {}, config.as_dict())
    for a, b in zip(jax.tree.leaves(read_any_design(again).starting_liner(bounds)), jax.tree.leaves(restarted)):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_a_liner_study_is_configured_on_the_3d_model_with_the_liner_s_bounds(tmp_path):
    """``[design] liner = true`` (or a liner ``[design] init``) runs the 3-D model with
    the default liner's stroke bounds unless the config sets its own; a per-location
    start's keys, the planar model and the drop scenario are refused with one line; a
    per-location study's fingerprint is the one it had before the key existed; the default
    start's closed-form reference (eq. 7 for each region's stroke) is the default liner."""
    liner = config_from_dict({"design": {"liner": True}})
    assert liner.scenario.model == "3d" and (liner.design.min_stroke_m, liner.design.max_stroke_m) == (
        DEFAULT_STROKE_BOUNDS_M
    )
    own = config_from_dict({"design": {"liner": True, "min_stroke_m": 0.032, "max_stroke_m": 0.041}})
    assert (own.design.min_stroke_m, own.design.max_stroke_m) == (0.032, 0.041)
    (tmp_path / "liner.json").write_text(liner_text(default_liner_design()))
    assert config_from_dict({"design": {"init": str(tmp_path / "liner.json")}}).design.liner
    for table, fragment in (
        ({"design": {"liner": True, "initial_stroke_m": 0.037}}, "[design] initial_stroke_m does not apply"),
        ({"design": {"liner": True}, "scenario": {"model": "planar"}}, "a liner is optimised on the 3-D model"),
        ({"design": {"liner": True}, "scenario": {"kind": "drop"}}, "a liner is optimised on the NFL matrix"),
        ({"design": {"liner": False, "init": str(tmp_path / "liner.json")}}, "= false, but the run starts"),
    ):
        with pytest.raises(InputError) as error:
            config_from_dict(table)
        assert fragment in str(error.value) and "\n" not in str(error.value)
    assert StudySettings().fingerprint() == config_from_dict({}).fingerprint()
    # The default start's closed-form reference (eq. 7 per region) is the default liner.
    default, _ = closed_form_liner()
    reference = closed_form_regions(default, 0.4, DesignSettings().num_knots)
    for a, b in zip(jax.tree.leaves(reference), jax.tree.leaves(default)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)
    assert liner.fingerprint() != config_from_dict({"scenario": {"model": "3d"}}).fingerprint()


def test_optimize_refuses_what_a_liner_cannot_take(tmp_path, capsys):
    """``optimize --liner`` with a fixed stroke for every location, or on the planar
    model: one line, exit 2, before anything compiles; a liner batch refuses a
    per-location design and the reverse (the scoring paths never mix)."""
    line = exit_2_one_line(capsys, ["optimize", "--liner", "--stroke", "0.038", "--out", str(tmp_path / "a")])
    assert "a liner's regions have their own" in line
    line = exit_2_one_line(capsys, ["optimize", "--liner", "--model", "planar", "--out", str(tmp_path / "b")])
    assert "a liner is optimised on the 3-D model" in line
    matrix = load_test_matrix(user_matrix(tmp_path, locations=("C",)))
    liner, _ = closed_form_liner(num_knots=4)
    batch = liner_batch(StudySettings(), matrix, liner)
    assert isinstance(batch.impactor, Liner3DModel) and batch.model == "3d"
    from helmetopt.optimize.batches import MatrixBatch
    from helmetopt.optimize.problem import initial_design

    per_location = initial_design(DesignSettings(), MatrixBatch(matrix), 4.54)
    with pytest.raises(InputError, match="a liner design is scored by a liner's batch"):
        batch.evaluate_design(per_location)
    with pytest.raises(InputError, match="a liner design is scored by a liner's batch"):
        MatrixBatch(matrix, model="3d").evaluate_design(liner)


def test_a_mapped_liner_is_certified_on_its_per_location_design_s_dampers(tmp_path):
    """A liner's drop certification drops each region's damper carrying its share of the
    head (k_h / share, docs/model.md section 16.9): for a per-location design mapped onto
    the liner (k_h x share per damper) those are the per-location design's own dampers,
    region by region (schedule, k_h and stroke to 1e-12), so both are certified alike."""
    from test_liner_design import _per_location_file

    from helmetopt.io.design import read_design
    from helmetopt.io.liner_design import liner_from_design_file
    from helmetopt.scenarios.impactor3d_build import element_share, load_impactor3d_data
    from helmetopt.scenarios.matrix import pad_for_test

    matrix = load_test_matrix()
    design_file = read_design(_per_location_file(tmp_path / "design.json", regions=[0, 0, 1, 1, 2, 2, 3, 3]))
    mapped = liner_from_design_file(design_file)
    dropped = mapped.liner.drop_dampers(element_share(matrix, load_impactor3d_data()))
    region_pads = dropped.pads(jnp.arange(mapped.liner.num_regions))
    assert mapped.liner.num_regions >= 2
    for r, name in enumerate(mapped.region_names):
        first = matrix.location_names.index(name.split("-")[0])
        own = pad_for_test(design_file.design.pads(jnp.asarray([first])), 0)
        for a, b in zip(jax.tree.leaves(pad_for_test(region_pads, r)), jax.tree.leaves(own)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=0, err_msg=name)


def test_a_pareto_front_of_a_liner_warm_starts_its_regions_and_keeps_its_geometry():
    """A front over the stroke moves a liner's region strokes inside each point's bounds
    (onto them, for one fixed stroke) and nothing else: the dampers' positions, axes,
    regions and the schedules' areas stay as they were."""
    from helmetopt.optimize.pareto import _rebounded, _warm_start_from

    liner, _ = closed_form_liner()
    fixed = _rebounded(None, liner=True)(("C",), (0.038, 0.038))
    assert np.asarray(fixed.max_stroke_m()).tolist() == [0.038] * liner.num_regions
    moved = _warm_start_from(liner)(("C",), (0.036, 0.039))
    strokes = np.asarray(moved.max_stroke_m())
    assert np.all((strokes > 0.036) & (strokes < 0.039)) and np.ptp(strokes) > 0
    for name in ("positions_m", "axes", "damper_region"):
        assert np.array_equal(np.asarray(getattr(moved, name)), np.asarray(getattr(liner, name)))
    np.testing.assert_allclose(np.asarray(moved.knot_areas_m2()), np.asarray(liner.knot_areas_m2()), rtol=1e-12)


def test_optimize_init_starts_the_run_from_the_liner_or_the_mapped_design(tmp_path, monkeypatch):
    """``optimize --init LINER.json`` makes the run a liner's and starts it from that
    liner, bitwise, with its region names; ``--liner --init DESIGN.json`` (a per-location
    design) starts from its mapping onto the default layout (docs/liner.md section 3); no
    ``--init`` starts from the default liner. (The study itself is stood in for.)"""
    from test_liner_design import _per_location_file

    from helmetopt.cli import optimize as command
    from helmetopt.cli.main import main
    from helmetopt.io.design import read_design
    from helmetopt.io.liner_design import liner_from_design_file

    seen = {}

    def stand_in(config, start, checkpoint, progress, region_names):
        seen.update(config=config, start=start, names=region_names)
        raise KeyboardInterrupt  # stop before anything is simulated

    monkeypatch.setattr(command, "run_study", stand_in)
    liner_file = tmp_path / "liner.json"
    liner_file.write_text(liner_text(default_liner_design()))
    per_location = _per_location_file(tmp_path / "design.json")
    bounds = DEFAULT_STROKE_BOUNDS_M
    for argv, expected in (
        (["--init", str(liner_file)], read_any_design(liner_file).starting_liner(bounds)),
        (
            ["--liner", "--init", str(per_location)],
            liner_from_design_file(read_design(per_location)).starting_liner(bounds),
        ),
        (["--liner"], None),
    ):
        seen.clear()
        with pytest.raises(SystemExit):
            main(["optimize", *argv, "--out", str(tmp_path / "out")])
        assert seen["config"].design.liner and seen["config"].scenario.model == "3d"
        assert seen["names"] == ("C", "D", "F", "R")  # each shell location its own region, in all three
        if expected is None:
            assert seen["start"] is None  # build_problem's default liner
            continue
        started = seen["start"](("A",), bounds)
        for a, b in zip(jax.tree.leaves(started), jax.tree.leaves(expected)):
            assert np.array_equal(np.asarray(a), np.asarray(b))


def _stand_in_simulation(model, speed_m_s, solver):
    """The 3-D simulation's record from the struck liner with no ODE, so that a front
    compiles no 3-D step (the simulation of a liner is tested above): each element's
    force at 10 mm and 0.4 of the speed from its own pad, weighted by how far its normal
    points forward, drives a 10 ms half-sine head pulse whose metrics (HIC15, BrIC,
    DAMAGE, MPS95, ...) are computed as for a simulated record. Two scorings agree only
    if they put the same pads on the same elements."""
    arrays, static = eqx.partition(model.liner.pads, eqx.is_array)
    force = jax.vmap(lambda leaves: eqx.combine(leaves, static).force_N(0.01, 0.4 * speed_m_s))(arrays)
    weight = jnp.exp(2.0 * jnp.asarray(model.liner.normals)[:, 0])
    total = jnp.sum(weight * force) / jnp.sum(weight)  # [N]
    time_s = solver.sample_times_s()
    phase = jnp.clip(jnp.asarray(time_s) / 0.01, 0.0, 1.0)
    direction = jnp.array([1.0, 0.3, 0.1])
    accel_g = total / (4.5 * 9.81) * jnp.sin(jnp.pi * phase)[:, None] * direction
    omega = 0.2 * total / 4.5 * (1.0 - jnp.cos(jnp.pi * phase))[:, None] * direction
    alpha = 0.2 * total / 4.5 * jnp.pi / 0.01 * (jnp.sin(jnp.pi * phase) * (phase < 1.0))[:, None] * direction
    kinematics = HeadKinematics(time_s, accel_g, omega, alpha)
    stroke = 0.5 * model.liner.pads.max_stroke_m * weight / jnp.max(weight)
    peaks = {
        "element_stroke_m": stroke,
        "element_force_N": weight * force,
        "ram_cap_force_N": total,
        "relative_displacement_m": 1e-5 * total / 4.5,
        "smooth_relative_displacement_m": 1e-5 * total / 4.5,
        "succeeded": jnp.asarray(True),
        "newton_residual": jnp.asarray(0.0),
    }
    return kinematics, peaks


@pytest.mark.slow
def test_a_pareto_front_of_a_liner_writes_liner_designs_that_evaluate_scores_as_the_front(tmp_path, monkeypatch):
    """``pareto --liner`` over two fixed strokes (one test, F at 7.4 m/s; one Adam
    iterations a point; the simulation a stand-in, :func:`_stand_in_simulation`, for the
    study and for ``evaluate`` alike): each point's file is a liner design with the
    default liner's dampers and regions that reads back to the point's optimised design
    (areas, k_h, strokes to 1e-12: the file holds knot strokes and areas; the geometry
    exactly), every region at the point's stroke; ``evaluate --design`` of it gives the
    front's expected concussions, combined metric and mean MPS95 (1e-9: the same record
    scored by another program, batched another way); ``export-lsdyna`` writes every
    damper of it; both points run one compiled step."""
    from test_liner_commands import _run

    from helmetopt.cli import evaluate, pareto
    from helmetopt.scenarios import impactor3d_score

    monkeypatch.setitem(impactor3d_score.TRAINING_SOLVERS_3D, "rk4", SHORT)
    monkeypatch.setattr(impactor3d_score, "SOLVER_3D", SHORT)
    monkeypatch.setattr(impactor3d_score, "simulate_impact3d", _stand_in_simulation)
    # The file's other protocols (drop certification, closed form) are evaluate's own, tested there.
    monkeypatch.setattr(evaluate, "design_report", lambda *args: {})
    fronts = []
    monkeypatch.setattr(pareto, "pareto_front", lambda *a: fronts.append(pareto_front(*a)) or fronts[-1])
    matrix = user_matrix(tmp_path, speeds="[7.4]", locations=("F",))
    config = tmp_path / "front.toml"
    config.write_text(
        "[constraints]\ncertification_severity_index_max = 0  # no drops: the front's numbers alone\n"
        "[optimizer]\nwarmup_iterations = 0  # the second iterate moves, and is the best one\n"
    )
    words = ["pareto", "--liner", "--config", config, "--matrix", matrix, "--points", 2, "--iterations", 2]
    before = step_trace_count()
    code, out, err = _run(*words, "--from", 0.040, "--to", 0.036, "--out", tmp_path / "front", "--json")
    assert code == 0, err
    assert step_trace_count() - before <= 1  # the warm-started liner keeps its structure: one step for both
    front = json.loads(out)
    assert front["solver"] == SHORT.record() and len(front["points"]) == 2
    ((points, studies),) = fronts
    default = default_liner_design()
    for i, (point, study) in enumerate(zip(front["points"], studies)):
        assert point["design_file"] == str(tmp_path / "front" / f"design_point_{i}.json")
        assert json.loads(Path(point["design_file"]).read_text())["format"] == "helmetopt-design/2"
        read, trained = read_any_design(point["design_file"]), study.result.design
        assert study.result.objective_final < study.result.objective_initial  # optimised: not the start
        assert read.damper_ids == default.damper_ids and read.region_names == default.region_names
        assert point["max_stroke_m"] == [point["x"]] * read.liner.num_regions
        for name in ("knot_areas_m2", "hydraulic_constant_N_s2_m2", "max_stroke_m"):
            written, back = getattr(trained, name)(), getattr(read.liner, name)()
            np.testing.assert_allclose(np.asarray(back), np.asarray(written), rtol=1e-12, atol=0, err_msg=name)
        for name in ("positions_m", "axes", "damper_region"):
            assert np.array_equal(np.asarray(getattr(read.liner, name)), np.asarray(getattr(trained, name)))
        code, out, err = _run("evaluate", "--helmet", "liquid", "--design", point["design_file"], "--matrix", matrix,
                              "--json", "--no-helmets")  # fmt: skip
        assert code == 0, err
        scored = json.loads(out)
        assert scored["model"] == "3d" and scored["solver"] == SHORT.record()
        expected = scored["expected_concussions"]["rowson2012_rotational"]["expected"]
        assert point["y_expected_concussions"] == pytest.approx(expected, rel=1e-9)
        assert point["score"]["combined_metric"] == pytest.approx(scored["combined_metric"], rel=1e-9)
        assert point["score"]["mean_mps95"] == pytest.approx(scored["tests"][0]["mps95"], rel=1e-9)
    code, out, err = _run("export-lsdyna", front["points"][1]["design_file"], "-o", tmp_path / "liner.k", "--json")
    assert code == 0, err
    assert len(json.loads(out)["dampers"]) == len(default.damper_ids)
