"""The optimisation loop: one trace of the step, progress, checkpoint resume, errors."""

import dataclasses
import json

import numpy as np
import pytest
from design_problem import SETTINGS, small_problem

from helmetopt import InputError
from helmetopt.io.config import config_from_dict
from helmetopt.optimize.checkpoint import OptimizationInterrupted
from helmetopt.optimize.loop import optimize, step_trace_count
from helmetopt.optimize.problem import build_problem


def _run(problem, settings=SETTINGS, **kwargs):
    design, spec, objective, batch = problem
    return optimize(design, spec, objective, batch, settings, **kwargs)


@pytest.mark.slow
def test_step_is_traced_once_and_objective_decreases():
    design, spec, objective, batch = small_problem()
    # This test's own traces of the step (counted by the traced function): 0 when an
    # earlier test of this process already traced this problem's step, else 1; never more.
    before = step_trace_count()
    lines = []
    first = _run((design, spec, objective, batch), progress=lines.append)
    assert step_trace_count() - before <= 1  # eight Adam iterations, at most one trace
    assert step_trace_count() >= 1  # and the count sees a trace: this process traced the step
    # Another start point of the same shapes (a different stroke) must reuse the trace.
    shifted = dataclasses.replace(design, stroke_logit=design.stroke_logit + 0.3)
    _run((shifted, spec, objective, batch))
    assert step_trace_count() - before <= 1
    # So must another learning rate, warmup and iteration count: the rate is an array.
    other = dataclasses.replace(SETTINGS, adam_iterations=2, learning_rate=0.02, warmup_iterations=1)
    _run((design, spec, objective, batch), other)
    assert step_trace_count() - before <= 1
    assert first.iterations == SETTINGS.adam_iterations
    values = [row["objective"] for row in first.history]
    assert values[0] == pytest.approx(1.1, rel=1e-12)  # calibrated: sum of the weights
    assert first.objective_final < 0.9 * values[0]
    assert first.objective_final == min(values)
    assert len(lines) == SETTINGS.adam_iterations and "objective" in lines[0] and "|grad|" in lines[0]
    # Every design the optimiser reaches stays inside the stroke bounds.
    stroke = float(first.design.max_stroke_m()[0])
    assert 0.035 <= stroke <= 0.040


def test_learning_rate_warms_up_then_decays_by_a_cosine_to_its_floor():
    """Warmup from the floor (final_learning_fraction of the peak) to the peak over
    warmup_iterations, then 0.5 (1 + cos(pi k / K)) of the span down to the floor at the
    schedule's horizon, and flat past it (an extended run)."""
    settings = dataclasses.replace(SETTINGS, learning_rate=0.1, warmup_iterations=4, final_learning_fraction=0.1)
    floor, peak, horizon = 0.01, 0.1, 20
    assert settings.learning_rate_at(0, horizon) == pytest.approx(floor, rel=1e-12)
    assert settings.learning_rate_at(2, horizon) == pytest.approx(0.5 * (floor + peak), rel=1e-12)
    assert settings.learning_rate_at(4, horizon) == pytest.approx(peak, rel=1e-12)
    k, span = 8 - 4, horizon - 4
    expected = floor + (peak - floor) * 0.5 * (1 + np.cos(np.pi * k / span))
    assert settings.learning_rate_at(8, horizon) == pytest.approx(expected, rel=1e-12)
    assert settings.learning_rate_at(horizon, horizon) == pytest.approx(floor, rel=1e-12)
    assert settings.learning_rate_at(horizon + 7, horizon) == pytest.approx(floor, rel=1e-12)


class _Interrupt(Exception):
    pass


def _interrupt_after_five(line):
    """Progress callback that stops the run after iteration 4 (checkpoint at 3)."""
    if line.startswith("adam iter    4"):
        raise _Interrupt


@pytest.mark.slow
def test_resumed_run_equals_uninterrupted_run(tmp_path):
    problem = small_problem()
    reference = _run(problem)
    checkpoint = tmp_path / "checkpoint.npz"

    with pytest.raises(_Interrupt):
        _run(problem, checkpoint=checkpoint, fingerprint="abc", progress=_interrupt_after_five)
    assert checkpoint.exists()  # saved at iteration 3
    lines = []
    resumed = _run(problem, checkpoint=checkpoint, fingerprint="abc", progress=lines.append)
    assert lines[0].startswith("resumed") and "iteration 3" in lines[0]
    assert [r["objective"] for r in resumed.history] == [r["objective"] for r in reference.history]
    np.testing.assert_array_equal(resumed.design.raw_log_area_steps, reference.design.raw_log_area_steps)
    np.testing.assert_array_equal(resumed.design.stroke_logit, reference.design.stroke_logit)


@pytest.mark.slow
def test_more_iterations_extend_a_checkpoint(tmp_path):
    """A run resumed with more iterations continues from its checkpoint: the first 8
    rows are the 8-iteration run's, 4 more follow, and Adam's schedule stays the one of
    the run that started (so an interrupted run and a finished one extend alike)."""
    problem = small_problem()
    finished, interrupted = tmp_path / "finished.npz", tmp_path / "interrupted.npz"
    short = _run(problem, checkpoint=finished, fingerprint="abc")
    with pytest.raises(_Interrupt):
        _run(problem, checkpoint=interrupted, fingerprint="abc", progress=_interrupt_after_five)
    longer = dataclasses.replace(SETTINGS, adam_iterations=12)
    lines = []
    extended = _run(problem, longer, checkpoint=finished, fingerprint="abc", progress=lines.append)
    assert lines[0].startswith("resumed") and "iteration 8" in lines[0] and "4 more to run" in lines[0]
    assert extended.iterations == 12 and [r["iteration"] for r in extended.history] == list(range(12))
    assert [r["objective"] for r in extended.history[:8]] == [r["objective"] for r in short.history]
    assert extended.objective_final <= short.objective_final
    from_interrupted = _run(problem, longer, checkpoint=interrupted, fingerprint="abc")
    assert [r["objective"] for r in from_interrupted.history] == [r["objective"] for r in extended.history]
    np.testing.assert_array_equal(from_interrupted.design.raw_log_area_steps, extended.design.raw_log_area_steps)
    # Resuming the same count again runs nothing and returns the same result.
    again = _run(problem, longer, checkpoint=finished, fingerprint="abc")
    assert again.history == extended.history
    # Fewer iterations than the checkpoint has run is an error, not a silent longer result.
    with pytest.raises(InputError, match="past adam_iterations .* = 5; ask for at least 12"):
        _run(problem, dataclasses.replace(SETTINGS, adam_iterations=5), checkpoint=finished, fingerprint="abc")


@pytest.mark.slow
def test_corrupt_or_foreign_checkpoint_is_an_error(tmp_path):
    problem = small_problem()
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="corrupt"):
        _run(problem, checkpoint=corrupt)
    good = tmp_path / "good.npz"
    with pytest.raises(_Interrupt):  # same settings as the other tests: no new trace
        _run(problem, checkpoint=good, fingerprint="one", progress=_interrupt_after_five)
    with pytest.raises(InputError, match="another configuration"):
        _run(problem, checkpoint=good, fingerprint="two")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(InputError, match="corrupt"):
        _run(problem, checkpoint=truncated, fingerprint="one")


def _ctrl_c_after_five(line):
    """Progress callback that presses Ctrl-C after iteration 4 (the fifth)."""
    if line.startswith("adam iter    4"):
        raise KeyboardInterrupt


@pytest.mark.slow
def test_ctrl_c_saves_the_last_completed_iteration_and_a_resume_repeats_the_run(tmp_path):
    problem = small_problem()
    reference = _run(problem)
    checkpoint = tmp_path / "checkpoint.npz"
    with pytest.raises(OptimizationInterrupted) as stop:
        _run(problem, checkpoint=checkpoint, fingerprint="abc", progress=_ctrl_c_after_five)
    assert stop.value.iteration == 5 and stop.value.checkpoint == checkpoint and stop.value.phase == "optimising"
    lines = []
    resumed = _run(problem, checkpoint=checkpoint, fingerprint="abc", progress=lines.append)
    assert lines[0].startswith("resumed") and "iteration 5;" in lines[0]  # not the periodic save at 3
    assert [r["objective"] for r in resumed.history] == [r["objective"] for r in reference.history]
    np.testing.assert_array_equal(resumed.design.raw_log_area_steps, reference.design.raw_log_area_steps)
    with pytest.raises(OptimizationInterrupted) as stop:  # without a checkpoint it says so
        _run(problem, progress=_ctrl_c_after_five)
    assert stop.value.iteration == 5 and stop.value.checkpoint is None


@pytest.mark.parametrize(
    "change, named",
    [
        (lambda header: "{not json", "JSONDecodeError"),
        (lambda header: [1, 2], "not a JSON object"),
        (lambda header: {**header, "phase": "sgd"}, "header phase = 'sgd'"),
        (lambda header: {**header, "iteration": "3"}, "header iteration = '3'"),
        (lambda header: {**header, "adam_iterations": -1}, "header adam_iterations = -1"),
        (lambda header: {**header, "best_value": None}, "header best_value = None"),
        (lambda header: {**header, "history": [{"iteration": 0}]}, "header history"),
        (None, "NaN or infinite parameters"),
    ],
)
@pytest.mark.slow
def test_checkpoint_header_and_parameters_are_checked_field_by_field(tmp_path, change, named):
    good = tmp_path / "good.npz"
    with pytest.raises(OptimizationInterrupted):
        _run(small_problem(), checkpoint=good, fingerprint="abc", progress=_ctrl_c_after_five)
    with np.load(good) as data:
        arrays = dict(data)
    header = json.loads(str(arrays["header"]))
    if change is None:
        arrays["leaf_0"] = np.full_like(arrays["leaf_0"], np.nan)
    else:
        changed = change(header)
        arrays["header"] = np.asarray(changed if isinstance(changed, str) else json.dumps(changed))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    before = bad.read_bytes()
    with pytest.raises(InputError, match=f"checkpoint {bad} is corrupt") as error:
        _run(small_problem(), checkpoint=bad, fingerprint="abc")
    assert named in str(error.value) and str(error.value).endswith("delete it or use --no-resume")
    assert "\n" not in str(error.value) and bad.read_bytes() == before  # refused, left unchanged


def test_objective_term_the_scenario_cannot_compute_is_an_error():
    """Refused from the batch's declared metric names, before the drop is traced (this
    took ~9 s of tracing when the error came from the traced objective)."""
    config = config_from_dict(
        {"scenario": {"kind": "drop", "head": "thim-ap", "num_samples": 256}, "objective": {"terms": {"damage": 1.0}}}
    )
    with pytest.raises(InputError, match="'damage' needs metric 'smooth_damage'"):
        build_problem(config)


@pytest.mark.parametrize("kind", ["drop", "matrix"])
def test_a_batch_declares_the_metrics_it_evaluates(kind):
    """``metric_names`` are exactly the keys ``evaluate`` returns (its shapes, from a trace
    that runs nothing), and hold every smooth metric an objective term reads there."""
    import equinox as eqx
    import jax

    from helmetopt.optimize.objectives import TERM_METRICS, term_metric
    from helmetopt.optimize.problem import build_batch, design_head_mass_kg, initial_design

    config = config_from_dict({"scenario": {"kind": kind, "head": "rigid"}} if kind == "drop" else {})
    batch = build_batch(config)
    design = initial_design(config.design, batch, design_head_mass_kg(config.scenario))
    shapes = eqx.filter_eval_shape(batch.evaluate, design.pads(batch.location_index))
    assert sorted(shapes) == sorted(batch.metric_names)
    assert all(leaf.shape == (batch.num_tests,) for leaf in jax.tree.leaves(shapes))
    readable = {
        "drop": {"peak_force", "hic15", "relative_displacement"},
        "matrix": set(TERM_METRICS) - {"peak_force", "severity_index"},
    }[kind]
    assert {term for term in TERM_METRICS if term_metric(term, batch.metric_names)} == readable
    # A smooth_ metric is a smooth stand-in, never an exact one under a smooth name.
    assert term_metric("hic15", batch.metric_names) == {"drop": "hic15", "matrix": "smooth_hic15"}[kind]


def test_an_unknown_scenario_kind_is_refused_not_taken_for_the_drop_or_the_matrix():
    """The scenario registries (the batch, the sizing head) refuse a kind they do not
    build, as the config does, for callers that build a problem without the config."""
    import dataclasses

    from helmetopt.optimize.problem import build_batch, design_head_mass_kg
    from helmetopt.optimize.settings import StudySettings

    settings = StudySettings()
    sled = dataclasses.replace(settings.scenario, kind="sled")  # settings built in Python, not by the config
    with pytest.raises(InputError, match="unknown \\[scenario\\] kind 'sled'; choose one of: drop, matrix"):
        build_batch(dataclasses.replace(settings, scenario=sled))
    with pytest.raises(InputError, match="unknown \\[scenario\\] kind 'sled'"):
        design_head_mass_kg(sled)
