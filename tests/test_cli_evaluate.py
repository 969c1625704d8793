"""``helmetopt evaluate``: output consistent with the metrics, one-line errors."""

import json
from pathlib import Path

import numpy as np
import pytest
from png_file import is_png
from readme_examples import run_commands
from user_matrix import user_matrix

from helmetopt.cli import main


def run_cli(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exit_:
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *fragments):
    assert code == 2
    assert "Traceback" not in err and err.count("\n") == 1 and err.startswith("helmetopt: error: ")
    for fragment in fragments:
        assert fragment in err


@pytest.fixture(scope="module")
def beam_run(tmp_path_factory):
    """``evaluate --helmet beam --json --plot DIR --against beam --kinematics DIR/kinematics``:
    the JSON, the plot folder and what the command handed to
    :func:`helmetopt.io.plots.plot_location_bars` (which still draws). ``--against beam``
    reuses the compiled program (one for the five built-in helmets)."""
    import contextlib
    import io
    from unittest import mock

    from helmetopt.io import plots

    folder = tmp_path_factory.mktemp("evaluate_plot")
    drawn = {}

    def record(path, ticks, series, metrics, title):
        drawn.update(ticks=ticks, series=series, metrics=metrics)
        real(path, ticks, series, metrics, title)

    real = plots.plot_location_bars
    buffer = io.StringIO()
    argv = ["evaluate", "--helmet", "beam", "--json", "--plot", str(folder), "--against", "beam"]
    argv += ["--kinematics", str(folder / "kinematics")]
    with mock.patch.object(plots, "plot_location_bars", record), contextlib.redirect_stdout(buffer):
        assert main(argv) == 0
    return json.loads(buffer.getvalue()), folder, drawn


@pytest.fixture(scope="module")
def beam_json(beam_run):
    return beam_run[0]


def _location_means(rows, metric):
    """Per location, in order of first appearance, the mean of ``metric`` over its rows."""
    locations = list(dict.fromkeys(row["location"] for row in rows))
    return [np.mean([row[metric] for row in rows if row["location"] == name]) for name in locations]


@pytest.mark.slow
def test_kinematics_export_is_the_strain_network_s_record(beam_run, capsys):
    """One J211 CSV per test, named {location}_{speed:g}.csv, that ``metrics --csv`` reads
    back to the MPS95 ``evaluate`` reported for that test (the same record, window and
    rate), with the angular acceleration columns it was fed."""
    payload, folder, _ = beam_run
    files = sorted(path.name for path in (folder / "kinematics").iterdir())
    expected = sorted(f"{row['location']}_{row['speed_m_s']:g}.csv" for row in payload["tests"])
    assert files == expected and len(files) == 24
    assert sorted(Path(p).name for p in payload["kinematics_files"]) == expected
    header = (folder / "kinematics" / "F_9.3.csv").read_text().splitlines()[0]
    assert header == ("time_s,ax_g,ay_g,az_g,wx_rad_s,wy_rad_s,wz_rad_s,alphax_rad_s2,alphay_rad_s2,alphaz_rad_s2")
    for location in ("F", "C"):
        row = next(r for r in payload["tests"] if r["location"] == location and r["speed_m_s"] == 9.3)
        assert main(["metrics", "--csv", str(folder / "kinematics" / f"{location}_9.3.csv"), "--json"]) == 0
        measured = json.loads(capsys.readouterr().out)
        assert measured["angular_accel_source"] == "measured"
        assert measured["mps95"] == pytest.approx(row["mps95"], rel=1e-12)
        assert measured["csdm15"] == pytest.approx(row["csdm15"], rel=1e-12)
        assert measured["peak_angular_velocity_rad_s"] == pytest.approx(row["peak_angular_velocity_rad_s"], rel=1e-12)
        assert measured["peak_linear_accel_g"] == pytest.approx(row["peak_linear_accel_g"], rel=1e-12)


@pytest.mark.slow
def test_plot_draws_per_location_means_of_the_reported_tests(beam_run):
    payload, folder, drawn = beam_run
    png = folder / "evaluate.png"
    assert payload["plot_file"] == str(png)
    assert is_png(png, min_bytes=20_000)
    assert drawn["ticks"] == [
        "A (facemask)",
        "AP (facemask)",
        "B (facemask)",
        "C (shell)",
        "D (shell)",
        "F (shell)",
        "R (shell)",
        "UT (facemask)",
    ]
    assert list(drawn["series"]) == ["beam", "beam (2)"]
    assert drawn["metrics"] == ["mps95", "damage", "peak_angular_accel_rad_s2", "hic15"]
    for metric in drawn["metrics"]:
        expected = _location_means(payload["tests"], metric)
        for name in drawn["series"]:
            np.testing.assert_allclose(drawn["series"][name][metric], expected, rtol=1e-12)


def test_plot_labels_name_the_metric_with_its_unit():
    from helmetopt.io.plots import metric_label

    assert metric_label("peak_angular_accel_rad_s2") == "peak alpha [rad/s$^2$]"  # the reports' name
    assert metric_label("hic15") == "HIC15 [-]" and metric_label("new_metric") == "new metric"


def test_plots_name_each_quantity_as_the_objective_and_the_report_do():
    """One name per quantity: each objective term's report name (``mean DAMAGE``'s
    ``DAMAGE``) opens the axis label of the metric it aggregates."""
    from helmetopt.cli.optimize import TERM_LABELS
    from helmetopt.io.plots import metric_label

    metric_of = {"damage": "damage", "hic15": "hic15", "angular_acceleration": "peak_angular_accel_rad_s2"}
    metric_of |= {"peak_force": "peak_force_N", "relative_displacement": "max_relative_displacement_m"}
    metric_of |= {"mps95": "mps95", "csdm15": "csdm15", "combined_metric": "combined_metric"}
    metric_of |= {"expected_concussions": "concussion_risk", "stroke": "stroke_used_m"}
    for term, metric in metric_of.items():
        name = TERM_LABELS[term].split(" [")[0].replace("stroke", "stroke used")
        assert metric_label(metric).startswith(name), (term, metric_label(metric))


def test_against_without_plot_is_refused(capsys):
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "beam", "--against", "foam")
    assert_one_line_error(code, err, "--against names the helmets of the plot; give --plot DIR")


@pytest.mark.slow
def test_json_has_one_row_per_test_and_a_consistent_combined_metric(beam_json):
    rows = beam_json["tests"]
    assert len(rows) == 24
    assert [r["location"] for r in rows[::3]] == ["A", "AP", "B", "C", "D", "F", "R", "UT"]
    assert [r["speed_m_s"] for r in rows[:3]] == [5.5, 7.4, 9.3]
    for key in (
        "peak_linear_accel_g",
        "hic15",
        "peak_angular_accel_rad_s2",
        "peak_angular_velocity_rad_s",
        "bric",
        "damage",
        "max_relative_displacement_m",
    ):
        assert all(np.isfinite(r[key]) and r[key] > 0 for r in rows), key
    cm = np.mean(
        [
            r["peak_angular_accel_rad_s2"] / 4127 + r["peak_angular_velocity_rad_s"] / 38.0 + r["hic15"] / 208
            for r in rows
        ]
    )
    assert beam_json["combined_metric"] == pytest.approx(cm, rel=1e-12)
    # The reporting solver, named with its step.
    assert beam_json["solver"]["name"] == "ExponentialDIRKSolver" and beam_json["solver"]["step_s"] == 1.25e-5


@pytest.mark.slow
def test_json_expected_concussions_carry_bands_only_where_published(beam_json):
    expected = beam_json["expected_concussions"]
    assert expected["rowson2012_rotational"]["ci95"] is None  # covariance not published
    for name in ("rowson_duma2013_linear", "rowson_duma2013_rotational", "rowson_duma2013_hic15"):
        low, high = expected[name]["ci95"]
        assert low <= expected[name]["expected"] <= high
    hand = sum(1 / (1 + np.exp(-(-12.531 + 0.0020 * r["peak_angular_accel_rad_s2"]))) for r in beam_json["tests"])
    assert expected["rowson2012_rotational"]["expected"] == pytest.approx(hand, rel=1e-12)


def test_unknown_helmet(capsys):
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "kevlar")
    assert_one_line_error(code, err, "unknown helmet 'kevlar'", "foam, cone, air, beam, liquid")


def test_unknown_location(capsys):
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "foam", "--location", "Z")
    assert_one_line_error(code, err, "unknown location 'Z'", "A, AP, B, C, D, F, R, UT")


def test_design_file_of_the_wrong_shape(capsys, tmp_path):
    path = tmp_path / "design.json"
    path.write_text(
        json.dumps(
            {
                "knot_stroke_m": [[0.0, 0.02, 0.035]] * 3,
                "area_m2": [[3e-5, 2e-5, 1e-6]] * 3,
                "k_h": 0.002,
                "max_stroke_m": 0.035,
            }
        )
    )
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "liquid", "--design", str(path))
    assert_one_line_error(code, err, "knot_stroke_m has shape [3, 3]", "[8 locations, n_knots]")


def test_design_file_missing_keys(capsys, tmp_path):
    path = tmp_path / "design.json"
    path.write_text(json.dumps({"k_h": 0.002}))
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "liquid", "--design", str(path))
    assert_one_line_error(code, err, "lacks knot_stroke_m, area_m2, max_stroke_m")


def test_design_file_with_a_conventional_helmet(capsys, tmp_path):
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "foam", "--design", str(tmp_path / "x.json"))
    assert_one_line_error(code, err, "use it with --helmet liquid")


def test_solver_record_names_fixed_step_and_adaptive_solvers():
    from helmetopt.scenarios.matrix import BATCH_SOLVER, REPORTING_SOLVER
    from helmetopt.solvers import Tsit5Solver

    assert BATCH_SOLVER.record()["step_s"] == 5e-5 and REPORTING_SOLVER.record()["step_s"] == 1.25e-5
    adaptive = Tsit5Solver(rtol=1e-10).record()
    assert adaptive["name"] == "Tsit5Solver" and adaptive["scheme"] == "Tsit5, adaptive"
    assert adaptive["step_s"] is None and adaptive["rtol"] == 1e-10


@pytest.mark.slow
def test_compare_reports_evaluate_s_numbers_and_their_differences(beam_json, capsys, tmp_path):
    code, out, _ = run_cli(capsys, "compare", "beam", "beam", "--json", "--plot", str(tmp_path))
    assert code == 0
    compared = json.loads(out)
    png = tmp_path / "compare.png"
    assert compared["plot_file"] == str(png) and is_png(png)
    assert compared["designs"] == ["beam", "beam (2)"]
    summary = compared["summary"]["beam"]
    assert summary["combined_metric"] == beam_json["combined_metric"]
    assert summary["mean_damage"] == pytest.approx(np.mean([row["damage"] for row in beam_json["tests"]]), rel=1e-12)
    assert summary["mean_hic15"] == pytest.approx(np.mean([row["hic15"] for row in beam_json["tests"]]), rel=1e-12)
    for risk, value in summary["expected_concussions"].items():
        assert value == beam_json["expected_concussions"][risk]["expected"]
    difference = compared["difference_percent"]["beam (2)"]
    assert difference["combined_metric"] == 0.0 and set(difference["expected_concussions"].values()) <= {0.0, None}
    assert compared["direction"]["beam (2)"]["combined_metric"] == "equal"
    assert len(compared["tests"]) == 24


def test_compare_difference_is_relative_to_the_first():
    from helmetopt.cli.compare import difference_percent

    assert difference_percent(3.0, 2.0) == pytest.approx(50.0)
    assert difference_percent(-1.0, -2.0) == pytest.approx(50.0)  # closer to zero from below: an increase
    assert difference_percent(1.0, 0.0) is None


def test_compare_rejects_an_entry_that_is_neither_file_nor_helmet(capsys):
    code, _, err = run_cli(capsys, "compare", "beam", "no_such_design.json")
    assert_one_line_error(code, err, "'no_such_design.json' is neither a design file, a fit.json nor a built-in helmet")


USER_SPEEDS_M_S = (9.3, 7.4, 5.5)
LOCATIONS = ("A", "AP", "B", "C", "D", "F", "R", "UT")
USER_TESTS = [(location, speed) for location in LOCATIONS for speed in USER_SPEEDS_M_S]


@pytest.fixture(scope="module")
def user_matrix_run(tmp_path_factory):
    """``evaluate --helmet beam --matrix FILE --json`` on the built-in file with its
    speeds in the user's order (:data:`USER_SPEEDS_M_S`): the file and the JSON. Its
    24 tests and eight locations are the built-in's shapes and names, so the program
    is ``beam_run``'s (a cut matrix compiles one of its own: the subsets of
    tests/user_matrix.py are read by optimize's, the liners' and the 3-D tests)."""
    import contextlib
    import io

    path = user_matrix(tmp_path_factory.mktemp("user_matrix"), speeds=str(list(USER_SPEEDS_M_S)), locations=LOCATIONS)
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["evaluate", "--helmet", "beam", "--matrix", str(path), "--json"]) == 0
    return path, json.loads(buffer.getvalue())


@pytest.mark.slow
def test_a_user_matrix_gives_the_built_in_numbers_for_its_tests(beam_json, user_matrix_run):
    from helmetopt.cli.evaluate import ROW_METRICS

    path, payload = user_matrix_run
    assert payload["matrix_file"] == str(path) and payload["num_tests"] == 24
    assert [(r["location"], r["speed_m_s"]) for r in payload["tests"]] == USER_TESTS
    built_in = {(r["location"], r["speed_m_s"]): r for r in beam_json["tests"]}
    for row in payload["tests"]:
        reference = built_in[(row["location"], row["speed_m_s"])]
        for metric in ROW_METRICS:
            assert row[metric] == pytest.approx(reference[metric], rel=1e-9, abs=1e-12), (row["location"], metric)


@pytest.mark.parametrize(
    "edit,fragments",
    [
        (
            lambda t: t.replace("speeds_m_s = [9.3]", "speeds_m_s = [9.3, 0.0]"),
            ["speeds_m_s[1] = 0 is outside [0.1, 20] m/s"],
        ),
        (
            lambda t: t.replace("speeds_m_s = [9.3]", "speeds_m_s = [33]"),
            ["speeds_m_s[0] = 33 is outside [0.1, 20] m/s (physical:"],
        ),
        (lambda t: t.replace("ram_mass_kg", "ram_kg"), ["[rig] key 'ram_kg' is unknown; did you mean 'ram_mass_kg'?"]),
        (lambda t: t.replace("max_stroke_m = 0.040", "#"), ["[[location]] 1 (C) max_stroke_m is missing"]),
        (
            lambda t: t.replace("max_stroke_m = 0.040", "max_stroke_m = 40"),
            ["(C) max_stroke_m = 40 is outside [0.002, 0.15] m"],
        ),
        (
            lambda t: t.replace('region = "shell"', 'region = "visor"', 1),
            ['region is "visor"; choose one of: shell, facemask'],
        ),
        (lambda t: t.replace('name = "F"', 'name = "C"'), ["name must differ between locations"]),
        (
            lambda t: t.replace("return_fraction = 0.5", "return_fraction = 1.5"),
            ["[shell] return_fraction = 1.5 is outside [0, 1]"],
        ),
        (lambda t: t + "\nspeed = 3\n", ["key 'speed' is unknown"]),
        (lambda t: t.replace("[9.3]", "[9.3"), ["is not valid TOML"]),
    ],
)
def test_a_bad_matrix_file_is_one_line_naming_the_entry(capsys, tmp_path, edit, fragments):
    path = user_matrix(tmp_path, edit=edit)
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "beam", "--matrix", str(path))
    assert_one_line_error(code, err, str(path), *fragments)


@pytest.mark.slow
def test_compare_on_a_user_matrix_reports_evaluate_s_numbers_for_it(user_matrix_run, capsys):
    path, evaluated = user_matrix_run
    code, out, _ = run_cli(capsys, "compare", "beam", "beam", "--matrix", str(path), "--json")
    assert code == 0
    compared = json.loads(out)
    assert compared["matrix_file"] == str(path) and compared["num_tests"] == 24
    labels = [f"{location} @ {speed:g} m/s" for location, speed in USER_TESTS]
    assert [row["test"] for row in compared["tests"]] == labels
    for row, reference in zip(compared["tests"], evaluated["tests"]):
        for metric in ("damage", "hic15", "peak_angular_accel_rad_s2"):
            assert row["beam"][metric] == row["beam (2)"][metric] == reference[metric]
    summary = compared["summary"]["beam"]
    assert summary["combined_metric"] == evaluated["combined_metric"]
    assert summary["mean_damage"] == pytest.approx(np.mean([r["damage"] for r in evaluated["tests"]]), rel=1e-12)
    for risk, value in summary["expected_concussions"].items():
        assert value == evaluated["expected_concussions"][risk]["expected"]
    code, text, _ = run_cli(capsys, "compare", "beam", "beam", "--matrix", str(path))
    assert code == 0 and f"on the 24-test matrix {path}" in text and "over the 24 tests" in text


@pytest.mark.slow
def test_the_readme_s_evaluations_run(beam_run, capsys, tmp_path, monkeypatch):
    """The README's evaluations and its comparison on a user's matrix, ``my_matrix.toml``
    the built-in file with the user's own speeds (same shape, so the same programs):
    beam's, liquid's (drawn against the four conventional helmets) and foam against air
    on the user's file, all on ``beam_run``'s program, which scores every built-in helmet."""
    from helmetopt.data_files import builtin_text

    monkeypatch.chdir(tmp_path)
    built_in = builtin_text("nfl_test_matrix.toml")
    assert "speeds_m_s = [5.5, 7.4, 9.3]" in built_in
    (tmp_path / "my_matrix.toml").write_text(built_in.replace("[5.5, 7.4, 9.3]", "[6.0, 8.0, 10.0]"))
    located, own = run_commands("helmetopt evaluate --helmet beam", capsys)
    assert [row["location"] for row in json.loads(located)["tests"]] == ["F"] * 3
    assert [_table_speeds(own).count(v) for v in ("6.0", "8.0", "10.0")] == [8, 8, 8]
    table, plotted = run_commands("helmetopt evaluate --helmet liquid", capsys)
    assert table.startswith("evaluate: liquid helmet\n") and len(_table_speeds(table)) == 24
    assert plotted == table and is_png(tmp_path / "plots" / "evaluate.png", min_bytes=20_000)
    (compared,) = run_commands("helmetopt compare foam air --matrix", capsys)
    assert compared.startswith(
        "compare: foam, air on the 24-test matrix my_matrix.toml (differences against foam, in % of foam's value)"
    )


def _table_speeds(text: str) -> list[str]:
    """The speed column of ``evaluate``'s table: the rows between its header and the
    combined metric."""
    lines = text.splitlines()
    end = next(i for i, line in enumerate(lines) if line.startswith("combined metric"))
    return [line.split()[1] for line in lines[2:end]]


def test_compare_refuses_a_bad_matrix_file_with_one_line(capsys, tmp_path):
    path = user_matrix(tmp_path, edit=lambda t: t.replace("ram_mass_kg", "ram_kg"))
    code, _, err = run_cli(capsys, "compare", "beam", "foam", "--matrix", str(path))
    assert_one_line_error(code, err, str(path), "[rig] key 'ram_kg' is unknown")


def test_a_missing_matrix_file_is_one_line(capsys, tmp_path):
    code, _, err = run_cli(capsys, "evaluate", "--helmet", "beam", "--matrix", str(tmp_path / "none.toml"))
    assert_one_line_error(code, err, "none.toml' not found")


def test_compare_says_in_words_which_entry_is_lower():
    """The issue's case: a design whose CM is 0.512 against air's 0.532. The percent is
    air's difference from the design in % of the design's value, +3.9 %: air is higher,
    which the table says in words (no bare sign), and the JSON's direction field too."""
    from helmetopt.cli.compare import MEAN_METRICS, _render, difference_percent, direction

    assert [direction(v) for v in (3.9, -0.1, 0.0, None)] == ["higher", "lower", "equal", None]
    keys = ("combined_metric", *MEAN_METRICS)
    design = dict.fromkeys(keys, 1.0) | {"combined_metric": 0.512, "expected_concussions": {"r": 2.0}}
    air = dict.fromkeys(keys, 1.0) | {"combined_metric": 0.532, "expected_concussions": {"r": 1.5}}
    diff = {key: difference_percent(air[key], design[key]) for key in keys}
    payload = {
        "designs": ["design.json", "air"],
        "reference": "design.json",
        "matrix_file": None,
        "num_tests": 24,
        "summary": {"design.json": design, "air": air},
        "difference_percent": {"air": diff | {"expected_concussions": {"r": -25.0}}},
    }
    text = _render(payload)
    assert "air vs design.json" in text and "in % of design.json's value" in text
    (cm,) = [line for line in text.splitlines() if "combined metric" in line]
    assert cm.split()[-4:] == ["0.532", "3.91", "%", "higher"] and "+" not in cm
    (risk,) = [line for line in text.splitlines() if line.strip().startswith("r ")]
    assert risk.endswith("25.00 % lower")
    (mean_hic,) = [line for line in text.splitlines() if "mean HIC15" in line]
    assert mean_hic.endswith("equal")
    payload["difference_percent"]["air"]["mean_hic15"] = -1e-4  # rounds to 0.00, still said
    (mean_hic,) = [line for line in _render(payload).splitlines() if "mean HIC15" in line]
    assert mean_hic.endswith("<0.01 % lower")
