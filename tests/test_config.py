"""Config loading: defaults, overrides, and one-line errors that name the bad key."""

import pytest

from helmetopt import InputError
from helmetopt.io.config import config_from_dict, load_config, validate
from helmetopt.optimize.closed_form_check import closed_form_settings
from helmetopt.optimize.settings import StudySettings


def test_missing_sections_take_the_defaults_and_given_keys_override_them():
    config = config_from_dict({"design": {"num_knots": 6}, "optimizer": {"learning_rate": 0.01}})
    assert config.design.num_knots == 6
    assert config.optimizer.learning_rate == 0.01
    assert config.design.min_stroke_m == StudySettings().design.min_stroke_m == 0.035
    assert config.design.max_stroke_m == 0.040
    assert config.optimizer.adam_iterations == StudySettings().optimizer.adam_iterations


def test_fingerprint_changes_with_the_problem_but_not_with_output_options():
    base = config_from_dict({})
    assert base.fingerprint() == config_from_dict({"output": {"plots": False}}).fingerprint()
    assert base.fingerprint() != config_from_dict({"design": {"num_knots": 5}}).fingerprint()
    # How far to run and how often to report do not change where the run goes, so a
    # checkpoint can be resumed with more iterations.
    longer = {"adam_iterations": 200, "lbfgs_iterations": 5, "log_every": 1, "checkpoint_every": 7}
    assert base.fingerprint() == config_from_dict({"optimizer": longer}).fingerprint()
    assert base.fingerprint() != config_from_dict({"optimizer": {"learning_rate": 0.01}}).fingerprint()


def test_settings_built_in_python_pass_the_config_checks():
    """The closed-form check builds its study's settings without a file: they must be
    settings a config file could give (every value in range, of the parsed types)."""
    settings = closed_form_settings(knots=10, iterations=600, num_samples=256)
    assert validate(settings) is settings
    assert settings.scenario.kind == "drop" and settings.design.min_stroke_m == settings.design.max_stroke_m
    with pytest.raises(InputError, match=r"\[design\] num_knots = 2 is outside \[3, 64\]"):
        validate(closed_form_settings(knots=2, iterations=1))


@pytest.mark.parametrize(
    "table, key",
    [
        ({"design": {"num_knot": 6}}, "num_knot"),
        ({"solver": {}}, "[solver]"),
        ({"design": {"min_stroke_m": 0.05, "max_stroke_m": 0.04}}, "min_stroke_m"),
        ({"design": {"initial_area_m2": -1e-5}}, "initial_area_m2"),
        ({"design": {"floor_fraction": 0.0}}, "floor_fraction"),
        ({"design": {"hydraulic_constant_N_s2_m2": 0.0}}, "hydraulic_constant_N_s2_m2"),
        ({"objective": {"terms": {"comfort": 1.0}}}, "terms"),
        ({"objective": {"aggregate": "median"}}, "aggregate"),
        ({"objective": {"aggregate": "exposure", "speed_weights": [1.0]}}, "speed_weights"),
        ({"design": {"train": ["everything"]}}, "train"),
        ({"optimizer": {"adam_iterations": "ten"}}, "adam_iterations"),
        ({"scenario": {"speeds_m_s": [5.5, -1.0]}}, "speeds_m_s"),
        # Found by experiments/fuzz_cli.py: a knot count of 1e20 passed and overflowed later.
        ({"design": {"num_knots": 10**20}}, "num_knots = 1e+20 is outside [3, 64]"),
        ({"scenario": {"num_samples": 10**9}}, "num_samples = 1000000000 is outside [64, 100000]"),
        ({"optimizer": {"adam_iterations": 10**12}}, "adam_iterations = 1000000000000 is outside [0, 10000000]"),
        ({"design": {"hydraulic_constant_N_s2_m2": 1e300}}, "hydraulic_constant_N_s2_m2 = 1e+300 is outside"),
    ],
)
def test_bad_entries_give_one_line_errors_naming_the_key(table, key):
    with pytest.raises(InputError) as error:
        config_from_dict(table)
    message = str(error.value)
    assert key in message
    assert "\n" not in message


def test_toml_file_round_trip_and_bad_toml(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text('[scenario]\nkind = "drop"\nhead = "rigid"\n[objective]\nterms = {peak_force = 1.0}\n')
    config = load_config(good)
    assert config.scenario.head == "rigid"
    assert config.objective.terms == {"peak_force": 1.0}
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(InputError, match="not found"):
        load_config(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    "table, refused",
    [
        # The case: the matrix reads its speeds from its file, so these were ignored.
        (
            {"scenario": {"kind": "matrix", "speeds_m_s": [6.0, 8.0]}},
            '[scenario] speeds_m_s does not apply to kind = "matrix"',
        ),
        ({"scenario": {"head": "rigid"}}, '[scenario] head does not apply to kind = "matrix"'),
        ({"scenario": {"kind": "drop", "matrix": "my.toml"}}, '[scenario] matrix does not apply to kind = "drop"'),
        (
            {"scenario": {"kind": "drop", "rigid_mass_kg": 5.0, "head": "thim-ap"}},
            'rigid_mass_kg does not apply to head = "thim-ap"',
        ),
        (
            {"scenario": {"kind": "drop"}, "robust": {"validation_seed": 3}},
            '[robust] validation_seed does not apply to [scenario] kind = "drop"',
        ),
        (
            {
                "scenario": {"kind": "drop"},
                "objective": {"terms": {"peak_force": 1.0}, "risk_function": "rowson2012_rotational"},
            },
            "[objective] risk_function does not apply",
        ),
    ],
)
def test_a_key_the_scenario_does_not_read_is_refused_not_ignored(table, refused):
    with pytest.raises(InputError) as error:
        config_from_dict(table)
    message = str(error.value)
    assert refused in message and "\n" not in message
    kind = table["scenario"].get("kind", "matrix")
    if "reads:" in message:  # the keys that do apply, named
        assert message.endswith(
            {
                "matrix": "reads: kind, matrix, model, solver_3d",
                "drop": "reads: kind, head, rigid_mass_kg, speeds_m_s, num_samples, rtol, atol, peak_sharpness",
            }[kind]
        )


def test_the_keys_each_scenario_reads_are_accepted(tmp_path):
    drop = {"kind": "drop", "head": "rigid", "rigid_mass_kg": 5.0, "speeds_m_s": [4.0], "num_samples": 256}
    assert config_from_dict({"scenario": drop}).scenario.rigid_mass_kg == 5.0
    # A relative matrix file is the config file's neighbour, wherever the command runs.
    (tmp_path / "runs").mkdir()
    path = tmp_path / "runs" / "config.toml"
    path.write_text('[scenario]\nkind = "matrix"\nmatrix = "mine.toml"\n')
    assert load_config(path).scenario.matrix == str(tmp_path / "runs" / "mine.toml")
