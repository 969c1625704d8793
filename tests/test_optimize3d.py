"""The optimiser on the 3-D impactor model (docs/model.md section 16.11): ``MatrixBatch``
with ``model = "3d"`` behind the batch contract, the ``[scenario] model`` setting and
``optimize --model``, and the planar path left as it was.

The 3-D step compiles slowly (minutes on a busy two-core host), so the slow tests share
one module fixture: one oblique test (location C at 7.4 m/s) on the 3-D model's training
solve over the whole 30 ms record at 10 kHz (WHOLE: at a quarter of its steps) and a
four-knot design, whose value-and-gradient program serves the gradient check and the
optimisation step alike (the loop's own compiled evaluation)."""

import contextlib
import dataclasses
import io
import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from directional import steepest_slopes
from user_matrix import user_matrix

from helmetopt.cli import main
from helmetopt.io.config import config_from_dict
from helmetopt.models.head import HYBRID_III_HEAD_MASS_KG
from helmetopt.optimize.batches import MatrixBatch
from helmetopt.optimize.constraints import DesignConstraints
from helmetopt.optimize.loop import OptimizerSettings, design_metrics, evaluate_merit, merit_inputs, optimize
from helmetopt.optimize.objectives import DesignObjective, Mean
from helmetopt.optimize.parameters import trainable_filter
from helmetopt.optimize.problem import initial_design
from helmetopt.optimize.settings import DEFAULT_OBJECTIVE_TERMS, DesignSettings, StudySettings
from helmetopt.scenarios.impact_models import Matrix3DModel
from helmetopt.scenarios.impactor3d_build import pads_on_elements
from helmetopt.scenarios.impactor3d_score import TRAINING_SOLVER_3D
from helmetopt.scenarios.matrix import BATCH_SOLVER, MatrixMetrics, load_test_matrix
from helmetopt.solvers import FixedStepRK4Solver

SHORT = FixedStepRK4Solver(duration_s=0.015, num_samples=151, steps_per_sample=4)
"""A short fixed-step 3-D solve for tests whose compile must stay small (tests/test_optimize_liner.py):
the first 15 ms (the peaks of a 7.4 m/s strike lie inside) at 25 us steps, four times
FIXED_STEP_SOLVER_3D's, well inside RK4's stability limit for the liner's end stop
(|h w| < 2.8 at w ~ 1e4 rad/s); a gradient check holds for the discrete map at any stable
step. The gradient test below runs the default training solver over the whole record
instead: the end-stop transient, where the adaptive solver's gradient goes wrong, comes
after 15 ms."""

WHOLE = FixedStepRK4Solver(duration_s=0.03, num_samples=301, steps_per_sample=4)
"""The default training solver's record (TRAINING_SOLVER_3D: 30 ms, 301 samples; the
liner's end-stop transient in its last milliseconds) at :data:`SHORT`'s 25 us step, a
quarter of its steps: inside RK4's stability limit as :data:`SHORT` is, and reverse mode
is the exact derivative of the discrete map at any stable step, so the gradient check
and the Adam step hold as on the default at a quarter of the run time (the scan's trip
count; the compiled program is as large)."""


def _run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as stop:
            code = stop.code
    return code, out.getvalue(), err.getvalue()


@dataclasses.dataclass(frozen=True)
class Problem3D:
    batch: MatrixBatch
    design: object
    spec: object
    objective: DesignObjective
    constraints: DesignConstraints

    def merit(self, design):
        """The loop's compiled evaluation at ``design`` (no constraints: merit = objective)."""
        trainable, frozen = eqx.partition(design, self.spec)
        multipliers, penalty = merit_inputs(np.zeros(0), 1.0)
        return evaluate_merit(trainable, frozen, self.objective, self.constraints, multipliers, penalty, self.batch)


@pytest.fixture(scope="module")
def problem3d(tmp_path_factory):
    matrix = load_test_matrix(user_matrix(tmp_path_factory.mktemp("matrix3d"), speeds="[7.4]", locations=("C",)))
    batch = eqx.tree_at(lambda b: b.solver, MatrixBatch(matrix, model="3d"), WHOLE)
    design = initial_design(DesignSettings(num_knots=4), batch, HYBRID_III_HEAD_MASS_KG)
    spec = trainable_filter(design, DesignSettings().train)
    objective = DesignObjective(DEFAULT_OBJECTIVE_TERMS, Mean().test_weights(batch), Mean())
    constraints = DesignConstraints()
    metrics = design_metrics(design, spec, objective, constraints, batch)
    return Problem3D(batch, design, spec, objective.calibrated(metrics, design, batch), constraints)


@pytest.mark.slow
def test_the_3d_objective_gradient_matches_central_differences(problem3d):
    """The derivative of the default objective (expected concussions, DAMAGE, CM, HIC15,
    each from its smooth stand-in) along the steepest-descent direction in the trainable
    parameters (orifice knots, area scale, stroke), by reverse mode through the 3-D
    model's fixed-step RK4 training solve of the whole record (:data:`WHOLE`), equals the
    central difference of the same compiled program. The record's last milliseconds hold
    the liner's end-stop transient, through
    which the adaptive ``SOLVER_3D``'s gradient is biased (docs/model.md section 16.8).
    Tolerance 1e-3 relative: the truncation error of the central quotient at h = 1e-3 is
    ~h^2 = 1e-6 of a map with O(1) curvature, its round-off ~1e-12, and a fixed step adds
    no step-control jumps."""
    p = problem3d
    norm, central = steepest_slopes(p.merit, p.design, p.spec, step=1e-3)
    assert central == pytest.approx(norm, rel=1e-3)  # d/dh J(x + h g/|g|) = |g|


@pytest.mark.slow
def test_an_optimisation_step_on_the_3d_model_lowers_the_objective(problem3d):
    """Adam steps of the optimiser's loop (constant rate 0.01) on the 3-D batch: the
    objective after the first step is below the start's (calibrated to the sum of the
    weights, 7), and the returned design is no worse than that."""
    p = problem3d
    settings = OptimizerSettings(
        adam_iterations=2, learning_rate=0.01, warmup_iterations=0, final_learning_fraction=1.0
    )
    result = optimize(p.design, p.spec, p.objective, p.batch, settings, constraints=p.constraints)
    objectives = [row["objective"] for row in result.history]
    assert objectives[0] == pytest.approx(sum(DEFAULT_OBJECTIVE_TERMS.values()), rel=1e-9)
    assert objectives[1] < objectives[0]
    assert float(p.merit(result.design).objective) <= objectives[1]


def test_the_3d_batch_reports_with_its_training_solver_and_takes_the_longest_stroke(problem3d_cheap):
    """The 3-D batch trains and reports by one solver (TRAINING_SOLVER_3D by default; no planar
    reporting solver to swap in), names its model, carries it to other matrices (random
    impacts), and bounds each test's stroke by the longest location's (the deepest
    liner element may be another region's); the planar batch swaps in its reporting
    solver and bounds each test by its own location's stroke."""
    matrix, batch = problem3d_cheap
    assert batch.model == "3d" and batch.solver is TRAINING_SOLVER_3D and batch.for_reporting() is batch
    assert batch.on(matrix).model == "3d"
    strokes = np.array([0.030, 0.045])
    assert batch.stroke_limits_m(strokes).tolist() == [0.045] * matrix.num_tests
    planar = MatrixBatch(matrix)
    assert planar.model == "planar" and planar.solver is BATCH_SOLVER
    assert planar.for_reporting().solver is not BATCH_SOLVER and planar.for_reporting().model == "planar"
    assert planar.stroke_limits_m(strokes).tolist() == strokes[np.asarray(matrix.location_index)].tolist()


@pytest.fixture(scope="module")
def problem3d_cheap(tmp_path_factory):
    """A two-location matrix and its 3-D batch, built and never simulated (no compile)."""
    matrix = load_test_matrix(user_matrix(tmp_path_factory.mktemp("cheap3d"), locations=("C", "F")))
    return matrix, MatrixBatch(matrix, model="3d")


def test_the_planar_fingerprint_is_the_one_before_the_model_setting(monkeypatch):
    """A planar study's fingerprint hashes what it hashed before ``[scenario] model``
    existed (so its checkpoints resume): the same as with the key taken out of the
    settings; a 3-D study's differs."""
    from helmetopt.optimize import settings as settings_module

    planar = StudySettings()
    three_d = config_from_dict({"scenario": {"model": "3d"}})
    fingerprints = planar.fingerprint(), three_d.fingerprint()
    as_dict = settings_module.StudySettings.as_dict

    def without_model(self):
        table = as_dict(self)
        del table["scenario"]["model"]
        return table

    monkeypatch.setattr(settings_module.StudySettings, "as_dict", without_model)
    assert planar.fingerprint() == fingerprints[0]
    assert fingerprints[1] != fingerprints[0]


def test_the_planar_batch_evaluates_as_before(problem3d_cheap, monkeypatch):
    """The planar batch's metrics are, bitwise, :func:`evaluate_matrix`'s on the batch
    solver (the planar path behind the model contract computes what it computed): the
    batch hands its matrix, the pads and ``BATCH_SOLVER`` to ``evaluate_matrix``, as
    they are, and returns every field it got back unchanged (checked with a stand-in
    that records its arguments and returns arbitrary metrics, so that the claim holds
    for any pads, and nothing is simulated: evaluate_matrix itself is tested in
    tests/test_matrix.py)."""
    from helmetopt.scenarios import impact_models
    from helmetopt.scenarios.helmets import helmet_pads

    matrix, _ = problem3d_cheap
    rng = np.random.default_rng(3)
    returned = MatrixMetrics(
        **{
            name: jnp.asarray(rng.uniform(0.5, 2.0, matrix.num_tests) > 1.0)
            if name in ("strain_out_of_distribution", "bottomed_out", "solver_succeeded")
            else jnp.asarray(rng.uniform(0.5, 2.0, matrix.num_tests))
            for name in MatrixMetrics.__dataclass_fields__
        }
    )
    calls = []
    monkeypatch.setattr(impact_models, "evaluate_matrix", lambda *args: calls.append(args) or returned)
    batch, pads = MatrixBatch(matrix), helmet_pads("liquid", matrix)
    metrics = batch.evaluate(pads)
    ((given_matrix, given_pads, solver),) = calls
    assert given_matrix is batch.matrix and given_pads is pads and solver is BATCH_SOLVER
    for name in MatrixMetrics.__dataclass_fields__:
        assert np.array_equal(np.asarray(metrics[name]), np.asarray(getattr(returned, name))), name


def test_the_model_setting_is_checked():
    """``[scenario] model``: an unknown name is refused naming the valid ones; the drop
    scenario has no 3-D model (refused in a file and in settings made in Python)."""
    from helmetopt._validate import InputError
    from helmetopt.io.config import validate
    from helmetopt.scenarios.settings import ScenarioSettings

    with pytest.raises(InputError, match=r"\[scenario\] model .*2d.*choose one of: planar, 3d"):
        config_from_dict({"scenario": {"model": "2d"}})
    with pytest.raises(InputError, match=r"\[scenario\] model = '3d' needs the matrix scenario"):
        config_from_dict({"scenario": {"kind": "drop", "model": "3d"}})
    with pytest.raises(InputError, match=r"\[scenario\] model does not apply to kind = \"drop\""):
        config_from_dict({"scenario": {"kind": "drop", "model": "planar"}})
    with pytest.raises(InputError, match=r"\[scenario\] model = '3d' needs the matrix scenario"):
        validate(StudySettings(scenario=ScenarioSettings(kind="drop", model="3d")))
    assert config_from_dict({"scenario": {"model": "3d"}}).scenario.model == "3d"


def test_the_3d_training_solver_setting_picks_the_batch_solver(tmp_path):
    """``[scenario] solver_3d`` picks the solver a 3-D study's batch differentiates (the
    default is the batch's own default, ``TRAINING_SOLVER_3D``); an unknown name, or the
    key on the planar model (where it would do nothing), is refused naming the fix; a
    3-D study's fingerprint depends on it, a planar one's does not carry it."""
    from helmetopt._validate import InputError
    from helmetopt.optimize.problem import build_batch
    from helmetopt.scenarios.impactor3d_score import TRAINING_SOLVERS_3D

    path = str(user_matrix(tmp_path, locations=("C",)))
    chosen = config_from_dict({"scenario": {"model": "3d", "solver_3d": "tsit5", "matrix": path}})
    assert build_batch(chosen).solver is TRAINING_SOLVERS_3D["tsit5"]
    assert StudySettings().scenario.solver_3d == "rk4" and TRAINING_SOLVERS_3D["rk4"] is TRAINING_SOLVER_3D
    assert TRAINING_SOLVERS_3D["tsit5"].rtol <= 1e-8  # the rtol whose gradient converged (docs/model.md 16.8)
    with pytest.raises(InputError, match=r"\[scenario\] solver_3d .*euler.*choose one of: rk4, tsit5"):
        config_from_dict({"scenario": {"model": "3d", "solver_3d": "euler"}})
    with pytest.raises(InputError, match=r"solver_3d = 'tsit5' applies to the 3-D model only"):
        config_from_dict({"scenario": {"solver_3d": "tsit5"}})
    assert chosen.fingerprint() != config_from_dict({"scenario": {"model": "3d", "matrix": path}}).fingerprint()
    assert config_from_dict({"scenario": {"solver_3d": "rk4"}}).fingerprint() == StudySettings().fingerprint()


def test_optimize_refuses_what_the_3d_path_cannot_do(tmp_path):
    """``optimize --model``: with a drop study, or on a matrix location without 3-D
    strike geometry, one line and exit 2, before anything compiles."""
    drop = tmp_path / "drop.toml"
    drop.write_text('[scenario]\nkind = "drop"\n')
    code, _, err = _run("optimize", "--config", str(drop), "--model", "3d", "--out", str(tmp_path / "a"))
    assert code == 2 and '--model 3d does not apply to [scenario] kind = "drop"' in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    path = user_matrix(tmp_path, locations=("F",), edit=lambda text: text.replace('name = "F"', 'name = "Q"'))
    code, _, err = _run("optimize", "--matrix", str(path), "--model", "3d", "--out", str(tmp_path / "b"))
    assert code == 2 and "location 'Q' has no 3-D strike geometry" in err and "Traceback" not in err


def test_evaluate_scores_a_design_on_the_model_it_was_optimised_on(tmp_path):
    """``evaluate --design`` takes the model from the design file's recorded config, and
    says so; ``--model`` overrides it (saying so where they differ); a file without a
    record is planar."""
    from helmetopt.cli import _progress
    from helmetopt.cli._matrix import resolved_model
    from helmetopt.io.results import design_record, write_design

    matrix = load_test_matrix()
    design = initial_design(DesignSettings(), MatrixBatch(matrix), HYBRID_III_HEAD_MASS_KG)
    recorded, bare = tmp_path / "design.json", tmp_path / "bare.json"
    write_design(
        recorded,
        design_record(design, matrix.location_names),
        {},
        config_from_dict({"scenario": {"model": "3d"}}).as_dict(),
    )
    write_design(bare, design_record(design, matrix.location_names), {}, {})
    assert json.loads(recorded.read_text())["config"]["scenario"]["model"] == "3d"
    lines = []
    with contextlib.ExitStack() as stack:
        stack.enter_context(pytest.MonkeyPatch.context()).setattr(_progress, "say", lines.append)
        assert resolved_model(None, str(recorded), "evaluate") == ("3d", "design file")
        assert resolved_model("planar", str(recorded), "evaluate") == ("planar", "--model")
        assert resolved_model(None, str(bare), "evaluate") == ("planar", "default")
        assert resolved_model(None, None, "evaluate") == ("planar", "default")
    assert len(lines) == 2 and "optimised on the 3d model" in lines[0] and "scoring it on planar" in lines[1]


def test_the_3d_model_builds_once_and_takes_traced_pads(problem3d_cheap):
    """:class:`Matrix3DModel` puts per-test pads on the liner inside a trace (the
    optimiser's step), element by element as the host-side mapping does."""
    from helmetopt.scenarios.helmets import helmet_pads
    from helmetopt.scenarios.impactor3d_build import liner_pads_from_tests, load_impactor3d_data

    matrix, batch = problem3d_cheap
    pads = helmet_pads("liquid", matrix)
    model = batch.impactor
    assert isinstance(model, Matrix3DModel)
    traced = jax.jit(lambda p: model.with_pads(p).liner.pads.hydraulic_constant_N_s2_m2)(pads)
    host = liner_pads_from_tests(pads, matrix, load_impactor3d_data()).hydraulic_constant_N_s2_m2
    assert traced.shape == (matrix.num_tests, *host.shape)
    assert np.array_equal(np.asarray(traced), np.broadcast_to(np.asarray(host), traced.shape))


def test_random_impacts_missing_a_location_take_one_pad_per_location(problem3d_cheap):
    """Random impacts over the matrix's locations (a held-out chunk) may miss one: the 3-D
    batch built on them (``on``) keeps the main matrix's ram directions and liner regions,
    refuses per-test pads, and puts a design's pad per location on the elements, the same
    pads as the per-test mapping gives on the full matrix."""
    from helmetopt.scenarios.sampling import take_tests

    matrix, batch = problem3d_cheap
    only_f = take_tests(matrix, np.flatnonzero(np.asarray(matrix.location_index) == 1))
    chunk = batch.on(only_f)
    assert not chunk.impactor.every_location and batch.impactor.every_location
    assert np.array_equal(
        np.asarray(chunk.impactor.models.geometry.direction), np.asarray(batch.impactor.models.geometry.direction)[1:]
    )
    design = initial_design(dataclasses.replace(DesignSettings(), per_region=True), batch, HYBRID_III_HEAD_MASS_KG)
    design = eqx.tree_at(lambda d: d.log_full_area_m2, design, design.log_full_area_m2 + jnp.log(jnp.array([1.0, 2.0])))
    with pytest.raises(ValueError, match="need a test at every location"):
        chunk.impactor.with_pads(design.pads(only_f.location_index))
    per_test = batch.impactor.with_pads(design.pads(matrix.location_index)).liner.pads
    per_location = chunk.impactor._with_elements(
        pads_on_elements(
            design.pads(jnp.arange(2)), np.asarray(chunk.impactor.element_locations), batch.impactor.element_share
        )
    ).liner.pads
    for a, b in zip(jax.tree.leaves(per_test), jax.tree.leaves(per_location)):
        assert np.array_equal(np.asarray(a)[: only_f.num_tests], np.asarray(b))
