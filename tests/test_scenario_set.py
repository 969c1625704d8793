"""Problems over several named scenarios at once: the TOML syntax and its default
mapping, the one-line refusals, and the gradient of an objective and constraints over
the NFL matrix, drop certification and random impacts together against central
differences."""

import dataclasses
import json

import equinox as eqx
import jax
import numpy as np
import pytest
from user_matrix import user_matrix

from helmetopt._validate import InputError
from helmetopt.cli import main
from helmetopt.cli._report import objective_term_label, recorded_config, recorded_protocol
from helmetopt.io.config import config_from_dict
from helmetopt.optimize.loop import evaluate_merit, merit_inputs
from helmetopt.optimize.problem import build_problem
from helmetopt.optimize.scenario_set import CertificationScenario, ImpactScenario
from helmetopt.scenarios.certification import CERTIFICATION_SPEEDS_M_S

NEW_SYNTAX_DEFAULT = {
    "scenarios": {
        "certification": {
            "kind": "drop_certification",
            "heads": ["rigid", "thim-ap"],
            "speeds_m_s": list(CERTIFICATION_SPEEDS_M_S),
        }
    },
    "objective": {
        "terms": {"nfl.expected_concussions": 1.0, "nfl.damage": 4.0, "nfl.combined_metric": 1.0, "hic15": 1.0}
    },
    "constraints": {"certification.severity_index_max": 1200.0},
}
"""The built-in study written with named scenarios: the certification table in place of
the ``certification_*`` keys, the main scenario's terms prefixed with its name."""


def test_the_default_keys_are_the_default_named_scenarios():
    """The built-in study is the main scenario ``nfl`` plus drop certification named
    ``certification`` with its Severity Index limit; written with named scenarios it is
    the same study (same terms in the same order, same protocol and limits, same
    fingerprint but for the section that says how it was written)."""
    default, explicit = config_from_dict({}), config_from_dict(NEW_SYNTAX_DEFAULT)
    assert default.main_scenario == "nfl" and list(default.named_scenarios()) == ["certification"]
    assert default.scenario_limits() == {"certification": {"severity_index_max": 1200.0}}
    assert explicit.scenario_limits() == default.scenario_limits()
    assert list(explicit.objective.terms.items()) == list(default.objective.terms.items())
    assert config_from_dict({"constraints": {"nfl.hic15_max": 300.0}}).constraints.hic15_max == 300.0
    (mine,), (theirs,) = default.named_scenarios().values(), explicit.named_scenarios().values()
    assert mine == theirs
    a, b = default.certification(), explicit.certification()
    assert a.head_names == b.head_names and float(a.severity_index_limit) == float(b.severity_index_limit) == 1200
    np.testing.assert_array_equal(a.speeds_m_s, b.speeds_m_s)
    # The config a design file records reads back as the same settings, and its
    # certification is the run's.
    metadata = json.loads(json.dumps({"config": explicit.as_dict()}))  # as design.json holds it
    recorded = recorded_config(metadata)
    assert recorded.scenarios == explicit.scenarios and recorded.scenario_limits() == explicit.scenario_limits()
    assert recorded_protocol(metadata)[0].head_names == ("rigid", "thim-ap")


@pytest.mark.parametrize(
    ("table", "names"),
    [
        ({"objective": {"terms": {"rnd.hic15": 1.0}}}, ("'rnd'", "nfl, certification", "[scenarios.rnd]")),
        ({"constraints": {"rnd.hic15_max": 900.0}}, ("'rnd'", "nfl, certification")),
        ({"constraints": {"certification.hic_max": 900.0}}, ("hic_max", "severity_index_max")),
        ({"scenarios": {"random": {"kind": "random_impacts", "heads": ["rigid"]}}}, ("heads", "samples, seed")),
        ({"scenarios": {"nfl": {"kind": "matrix"}}}, ("[scenarios.nfl]", "main scenario")),
        ({"scenarios": {"x": {"kind": "drop"}}}, ("'drop'", "matrix, drop_certification, random_impacts")),
        ({"constraints": {"certification_heads": ["rigid"]}, "scenarios": {"certification": {"kind": "matrix"}}}, ()),
        ({"constraints": {"certification_severity_index_max": 1000.0, "certification.severity_index_max": 900}}, ()),
        ({"objective": {"terms": {"hic15": 1.0, "nfl.hic15": 1.0}}}, ("given twice",)),
        ({"scenario": {"kind": "drop"}, "scenarios": {"c": {"kind": "drop_certification"}}}, ("matrix scenario only",)),
        ({"scenario": {"kind": "drop"}, "constraints": {"certification.severity_index_max": 1.0}}, ("drop",)),
    ],
)
def test_a_bad_scenario_name_or_key_is_one_line_naming_it(table, names):
    with pytest.raises(InputError) as error:
        config_from_dict(table)
    message = str(error.value)
    assert "\n" not in message and all(name in message for name in names), message


def test_a_named_scenario_s_term_is_labelled_with_its_scenario():
    assert objective_term_label("certification.severity_index", "mean") == "certification: mean Gadd SI"
    assert objective_term_label("random.hic15", "exposure") == "random: mean HIC15"  # exposure: the main's
    assert objective_term_label("hic15", "worst") == "worst HIC15"


def test_a_metric_the_scenario_lacks_is_exit_2_naming_the_scenario_s_terms(tmp_path, capsys):
    """``certification.damage`` (drop certification has no brain) and
    ``"certification.mps95_max"`` are refused before anything is traced, naming what the
    scenario does compute."""
    config = tmp_path / "bad.toml"
    config.write_text('[objective]\nterms = {hic15 = 1.0, "certification.damage" = 1.0}\n')
    err = _refused(capsys, config, tmp_path / "out")
    assert "'certification.damage'" in err and "severity_index" in err and "scenario 'certification'" in err
    config.write_text('[constraints]\n"certification.mps95_max" = 0.3\n')
    err = _refused(capsys, config, tmp_path / "out")
    assert "'certification.mps95'" in err and "severity_index_max" in err


def _refused(capsys, config, out) -> str:
    """``helmetopt optimize --config config`` exits 2 with one error line after its
    first progress line (the check needs the scenarios built: no trace yet)."""
    with pytest.raises(SystemExit) as stop:
        main(["optimize", "--config", str(config), "--out", str(out)])
    err = capsys.readouterr().err
    progress, error = err.splitlines()
    assert stop.value.code == 2 and progress.startswith("optimize: scoring") and "Traceback" not in err, err
    assert error.startswith("helmetopt: error: "), err
    return error


SPEED_M_S = CERTIFICATION_SPEEDS_M_S[-1]


def _three_scenarios(folder) -> dict:
    """One NFL location at one speed, certified by the rigid head at 5.47 m/s, with two
    random impacts; 3 knots; terms and ceilings in all three scenarios."""
    table = {
        "scenario": {"matrix": str(user_matrix(folder, speeds="[7.4]", locations=("C",)))},
        "scenarios": {
            "certification": {"kind": "drop_certification", "heads": ["rigid"], "speeds_m_s": [SPEED_M_S]},
            "random": {"kind": "random_impacts", "samples": 2, "seed": 5},
        },
        "design": {"num_knots": 3},
        "objective": {"terms": {"nfl.combined_metric": 1.0, "certification.severity_index": 0.5, "random.hic15": 1.0}},
        "constraints": {"hic15_max": 1.0e4, "certification.severity_index_max": 1.0e4, "random.hic15_max": 1.0e4},
        "robust": {"validation_samples": 0},
    }
    return table


@pytest.fixture(scope="module")
def three_scenarios(tmp_path_factory):
    folder = tmp_path_factory.mktemp("three")
    return folder, build_problem(config_from_dict(_three_scenarios(folder)))


def _merit(problem, design, multipliers):
    trainable, frozen = eqx.partition(design, problem.spec)
    mu, rho = merit_inputs(multipliers, 1.0)
    return evaluate_merit(trainable, frozen, problem.objective, problem.constraints, mu, rho, problem.training_batch)


@pytest.mark.slow
def test_gradients_through_three_scenarios_match_central_differences(three_scenarios):
    """d(merit)/d(theta) of an objective with a term in each of the NFL matrix, drop
    certification and random impacts, plus a ceiling in each (multipliers 0.5, penalty 1,
    the ceilings set at 1.25x their start values so that every one is in the
    augmented Lagrangian's smooth branch), against central differences of the same
    compiled program in every trained parameter. Both solvers differentiate their
    Newton stages by the implicit function theorem (the converged stage's derivative,
    not the iterate's), so the two differ by the iterations' remainder: measured
    at most 3e-4 relative (test_certification's 2.6e-4 for the drop alone); 2e-3 allowed."""
    folder, problem = three_scenarios
    assert list(problem.scenarios.scenarios) == ["certification", "random"]
    assert isinstance(problem.scenarios.scenarios["certification"], CertificationScenario)
    assert isinstance(problem.scenarios.scenarios["random"], ImpactScenario)
    # The random impacts join the matrix's call: its two rows after the one NFL test are
    # the scenario's own draw.
    joined = problem.training_batch.joined.matrix
    assert problem.training_batch.joined_rows == (("random", 1, 3),)
    np.testing.assert_array_equal(joined.speed_m_s[1:], problem.scenarios.scenarios["random"].batch.speed_m_s)
    constraints = problem.constraints
    layout = constraints.layout(1, 1)
    assert {name: s.stop - s.start for name, s in layout.items()} == {
        "hic15": 1,
        "certification.severity_index": 1,
        "random.hic15": 2,
    }
    start = _merit(problem, problem.design, np.zeros(4))
    # The calibrated objective is the sum of the weights at the start.
    assert float(start.objective) == pytest.approx(2.5, rel=1e-12)
    values = 1.0e4 * (1.0 + np.asarray(start.residuals) - constraints.solver_margin)
    limits = [1.25 * values[layout[name]].max() for name in layout]
    constraints = eqx.tree_at(lambda c: c.hic15_ceiling, constraints, limits[0])
    ceilings = tuple(eqx.tree_at(lambda c: c.limit, c, v) for c, v in zip(constraints.scenario_ceilings, limits[1:]))
    problem = dataclasses.replace(
        problem, constraints=eqx.tree_at(lambda c: c.scenario_ceilings, constraints, ceilings)
    )
    multipliers = np.full(4, 0.5)
    at = _merit(problem, problem.design, multipliers)
    # Each ceiling's worst row is in the smooth branch of max(0, g + mu/rho); no row at its kink.
    residuals = np.asarray(at.residuals)
    assert all(residuals[where].max() == pytest.approx(0.8 - 1 + 0.005) for where in layout.values())
    assert np.all(np.abs(residuals + 0.5) > 1e-3)
    h, worst = 1e-5, 0.0
    for field in ("raw_log_area_steps", "log_full_area_m2", "stroke_logit"):
        leaf = getattr(problem.design, field)
        for index in np.ndindex(leaf.shape):

            def shifted(delta, field=field, index=index):
                d = problem.design
                return eqx.tree_at(lambda d: getattr(d, field), d, getattr(d, field).at[index].add(delta))

            numeric = (
                float(_merit(problem, shifted(h), multipliers).merit)
                - float(_merit(problem, shifted(-h), multipliers).merit)
            ) / (2 * h)
            exact = float(getattr(at.grad, field)[index])
            assert abs(numeric) > 1e-4, (field, index)
            worst = max(worst, abs(exact - numeric) / abs(numeric))
            assert exact == pytest.approx(numeric, rel=2e-3), (field, index)
    print(f"largest relative difference, autodiff against central differences: {worst:.2e}")


@pytest.mark.slow
def test_the_same_problem_written_two_ways_has_the_same_values(three_scenarios):
    """The legacy keys and the named-scenario syntax give the same problem: the
    certification of ``[constraints] certification_heads``, ``certification_speeds_m_s``
    and ``certification_severity_index_max`` against a ``[scenarios.certification]``
    table with a quoted limit, and plain against ``nfl.``-prefixed terms: the objective,
    residuals and gradient at the start agree to 1e-12 (one compiled program for both)."""
    folder, problem = three_scenarios
    legacy = _three_scenarios(folder)
    legacy["scenarios"] = {"random": legacy["scenarios"]["random"]}
    legacy["objective"] = {"terms": {"combined_metric": 1.0, "certification.severity_index": 0.5, "random.hic15": 1.0}}
    legacy["constraints"] = {
        "hic15_max": 1.0e4,
        "certification_severity_index_max": 1.0e4,
        "certification_heads": ["rigid"],
        "certification_speeds_m_s": [SPEED_M_S],
        "random.hic15_max": 1.0e4,
    }
    other = build_problem(config_from_dict(legacy))
    assert list(other.scenarios.scenarios) == ["certification", "random"]
    multipliers = np.full(4, 0.5)
    a, b = _merit(problem, problem.design, multipliers), _merit(other, other.design, multipliers)
    np.testing.assert_allclose(float(b.objective), float(a.objective), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(b.residuals), np.asarray(a.residuals), rtol=1e-12)
    for x, y in zip(jax.tree.leaves(a.grad), jax.tree.leaves(b.grad)):
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-12, atol=1e-15)


def test_a_matrix_scenario_on_other_locations_is_refused_naming_both(tmp_path):
    """A named matrix scores the design's dampers by location, so it must have the main
    matrix's locations (refused before anything is traced)."""
    table = {
        "scenario": {"matrix": str(user_matrix(tmp_path, locations=("C", "F")))},
        "scenarios": {"nfl_full": {"kind": "matrix"}},
        "objective": {"terms": {"hic15": 1.0, "nfl_full.hic15": 1.0}},
    }
    with pytest.raises(
        InputError, match=r"\[scenarios.nfl_full\] matrix has locations A, AP, B, .*the design's are C, F"
    ):
        build_problem(config_from_dict(table))
