"""``helmetopt optimize`` and ``helmetopt export-lsdyna`` end to end, in process: the drop
design study (tests/design_problem.py's compiled step); the matrix study's runs are in
tests/test_cli_optimize_matrix.py."""

import json

import numpy as np
import pytest
from orifice_csv import check_orifice_schedule_csv

from helmetopt.cli.main import main
from helmetopt.io.lsdyna import parse_keyword_text
from helmetopt.models.pads.orifice import default_knot_fractions
from helmetopt.optimize.batches import force_stroke_drop
from helmetopt.scenarios.drop import TRAINING_DROP_SETTINGS
from helmetopt.solvers import solver_from_record

# Same problem as tests/design_problem.py, so the compiled step is shared (with the
# closed-form check's too: tests/test_design_closed_form.py).
CONFIG = """
[scenario]
kind = "drop"
head = "rigid"
num_samples = 256
rtol = 1e-9
atol = 1e-12
peak_sharpness = 20.0
[design]
num_knots = 10
initial_area_m2 = 6e-5
taper = 1.0
floor_fraction = 0.0333333333
[objective]
terms = {peak_force = 1.0, stroke = 0.1}
aggregate = "worst"
[optimizer]
adam_iterations = 8
learning_rate = 0.05
warmup_iterations = 2
log_every = 1
checkpoint_every = 3
"""


@pytest.mark.slow
def test_optimize_writes_design_history_plots_and_exports(tmp_path, capsys):
    config = tmp_path / "config.toml"
    config.write_text(CONFIG)
    out = tmp_path / "out"
    assert main(["optimize", "--config", str(config), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["iterations"] == 8
    assert summary["objective_initial"] == pytest.approx(1.1, rel=1e-9)
    assert summary["objective_final"] < summary["objective_initial"]
    design = json.loads((out / "design.json").read_text())
    assert summary["design_file"] == str(out / "design.json")
    assert design["config"]["design"]["num_knots"] == 10 and "jax" in design["software"]
    assert summary["solver"] == design["solver"] and design["solver"]["step_s"] is None
    # The drops' solver, rebuilt from the record: the config's tolerances and samples,
    # the optimiser's step limit.
    assert (
        solver_from_record(design["solver"])
        == TRAINING_DROP_SETTINGS._replace(num_samples=256, rtol=1e-9, atol=1e-12).solver()
    )
    assert len(design["knot_stroke_m"]) == len(design["area_m2"]) == 10
    assert 0.035 <= design["max_stroke_m"] <= 0.040
    assert design["knot_stroke_m"][-1] == pytest.approx(design["max_stroke_m"])
    assert all(a > b for a, b in zip(design["area_m2"], design["area_m2"][1:]))
    history = (out / "history.csv").read_text().splitlines()
    assert history[0] == "iteration,phase,objective,max_violation,grad_norm,time_s" and len(history) == 9
    for name in ("orifice_schedule", "force_stroke", "objective_history", "metrics"):
        assert (out / f"{name}.png").stat().st_size > 1000
    check_orifice_schedule_csv(out)

    for units, length in (("SI", 1.0), ("mm-ms-kg", 1e3)):
        keyword = tmp_path / f"damper_{units}.k"
        assert main(["export-lsdyna", str(out / "design.json"), "-o", str(keyword), "--units", units]) == 0
        (material,) = parse_keyword_text(keyword.read_text())
        assert material["kh"] == pytest.approx(design["k_h"] * length**3, rel=1e-5)
        assert material["area"][0] == pytest.approx(design["area_m2"][0] * length**2, rel=1e-9)
        assert material["deflection"][100] == pytest.approx(design["max_stroke_m"] * length, rel=1e-9)


def test_force_stroke_of_a_matrix_design_uses_the_thim_ap_head():
    from helmetopt.io.config import config_from_dict
    from helmetopt.optimize.problem import build_batch

    config = config_from_dict({})
    drop, head = force_stroke_drop(build_batch(config), config.scenario)
    assert float(drop.head.total_mass_kg) == pytest.approx(4.54) and float(drop.head.skull_mass_kg) == 0.45
    assert np.asarray(drop.speed_m_s).tolist() == [5.5, 7.4, 9.3]
    assert head == "THIM A-P head (0.45 + 4.09 = 4.54 kg, the matrix design's sizing head)"


@pytest.mark.parametrize(
    "text, key",
    [("[design]\nmin_stroke_m = 0.05\n", "min_stroke_m"), ("[objective]\nterms = {fun = 1.0}\n", "terms")],
)
def test_bad_config_exits_2_with_one_line(tmp_path, capsys, text, key):
    config = tmp_path / "bad.toml"
    config.write_text(text)
    with pytest.raises(SystemExit) as exit_:
        main(["optimize", "--config", str(config), "--out", str(tmp_path / "o")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert key in err and "\n" not in err


def test_export_of_a_missing_design_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["export-lsdyna", str(tmp_path / "none.json"), "-o", str(tmp_path / "x.k")])
    assert exit_.value.code == 2
    assert "not found" in capsys.readouterr().err


def _optimize_json(capsys, *argv):
    assert main(["optimize", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_more_iterations_extend_the_run_and_init_starts_from_a_design(tmp_path, capsys):
    config = tmp_path / "config.toml"
    config.write_text(CONFIG + "[output]\nplots = false\n")
    out = tmp_path / "out"
    first = _optimize_json(capsys, "--config", str(config), "--out", str(out), "--iterations", "8")
    assert first["iterations"] == 8
    # Same --out, more iterations: the checkpoint is continued, not refused.
    extended = _optimize_json(capsys, "--config", str(config), "--out", str(out), "--iterations", "12")
    assert extended["iterations"] == 12
    rows = (out / "history.csv").read_text().splitlines()[1:]
    assert len(rows) == 12
    assert extended["objective_initial"] == first["objective_initial"]
    assert extended["objective_final"] <= first["objective_final"]
    # Fewer iterations than the checkpoint holds: one line, exit 2.
    with pytest.raises(SystemExit) as exit_:
        main(["optimize", "--config", str(config), "--out", str(out), "--iterations", "5"])
    assert exit_.value.code == 2 and "ask for at least 12" in capsys.readouterr().err
    # A new run from the saved design starts where the first one ended.
    again = _optimize_json(
        capsys,
        "--config",
        str(config),
        "--out",
        str(tmp_path / "again"),
        "--init",
        str(out / "design.json"),
        "--iterations",
        "2",
    )
    # To 1e-9, but HIC15 to 1e-7: the file's design is the run's to 2e-14 (its areas,
    # rebuilt into parameters), which can change the adaptive solver's steps and so its
    # impact end, on which the 256 samples' times hang; HIC15's window search on those
    # samples moved 1.5e-8 at 5.5 m/s when measured (peak force 2e-13, stroke 1e-11).
    for name, values in extended["metrics_final"].items():
        rtol = 1e-7 if name == "hic15" else 1e-9
        np.testing.assert_allclose(again["metrics_initial"][name], values, rtol=rtol, err_msg=name)
    assert again["objective_initial"] == pytest.approx(1.1, rel=1e-9)  # re-calibrated at the new start
    assert json.loads((tmp_path / "again" / "design.json").read_text())["config"]["design"]["init"] == str(
        out / "design.json"
    )
    # The starting design is part of the checkpoint's configuration.
    other = tmp_path / "other.json"
    record = json.loads((out / "design.json").read_text())
    other.write_text(
        json.dumps({**record, "max_stroke_m": 0.037, "knot_stroke_m": [0.037 * f for f in default_knot_fractions(10)]})
    )
    with pytest.raises(SystemExit) as exit_:
        main(
            [
                "optimize",
                "--config",
                str(config),
                "--out",
                str(tmp_path / "again"),
                "--init",
                str(other),
                "--iterations",
                "2",
            ]
        )
    assert exit_.value.code == 2 and "another configuration" in capsys.readouterr().err


def test_random_impacts_join_the_training_set_but_not_the_nfl_scores():
    """``[robust] samples = 8``: the batch is the 24 tests followed by 8 impacts drawn
    with ``seed``; the NFL scores average the 24 tests alone, the training-set scores
    all 32 (on stand-in metrics: a compiled run needs a step of its own)."""
    from types import SimpleNamespace

    from helmetopt.io.config import config_from_dict
    from helmetopt.optimize.problem import build_batch
    from helmetopt.optimize.study import _matrix_scores
    from helmetopt.scenarios.matrix import MatrixMetrics, load_test_matrix

    config = config_from_dict({"robust": {"samples": 8, "validation_samples": 0}})
    batch = build_batch(config)
    nfl = load_test_matrix()
    assert batch.num_tests == 32
    np.testing.assert_array_equal(np.asarray(batch.speed_m_s)[:24], np.asarray(nfl.speed_m_s))
    np.testing.assert_array_equal(np.asarray(batch.location_index)[:24], np.asarray(nfl.location_index))
    assert len(set(np.asarray(batch.speed_m_s)[24:]) - {5.5, 7.4, 9.3}) == 8  # drawn, not the matrix's
    metrics = {
        name: np.r_[np.full(24, 1.0 + k), np.full(8, 50.0 + k)]
        for k, name in enumerate(MatrixMetrics.__dataclass_fields__)
    }
    reported = dict.fromkeys(("initial", "final", "closed_form"), metrics)
    scores = _matrix_scores(SimpleNamespace(batch=batch), None, reported, config, lambda line: None)
    assert scores["training_set"] == {"nfl_tests": 24, "random_impacts": 8, "seed": 1}
    assert scores["score_final"]["mean_hic15"] == pytest.approx(np.mean(metrics["hic15"][:24]), rel=1e-12)
    assert scores["score_training_set"]["final"]["mean_hic15"] == pytest.approx(np.mean(metrics["hic15"]), rel=1e-12)
    assert "validation" not in scores


class _Stop(Exception):
    """Ends ``optimize`` where its study would start (the test needs the problem only)."""


def _configured_batch(monkeypatch, args: list[str]):
    """The batch ``helmetopt optimize ARGS`` would train on, and the config it built:
    the command runs up to the study, which is replaced by building the batch."""
    from helmetopt.cli import optimize
    from helmetopt.optimize.problem import build_batch

    seen = {}

    def study(config, *rest, **options):
        seen["config"], seen["batch"] = config, build_batch(config)
        raise _Stop

    monkeypatch.setattr(optimize, "run_study", study)
    with pytest.raises(_Stop):
        main(["optimize", *args])
    return seen["batch"], seen["config"]


def test_optimize_matrix_trains_on_the_file_s_tests(tmp_path, monkeypatch):
    """``--matrix FILE`` and ``[scenario] matrix`` (from the config's folder): the
    training batch is the file's tests (its speeds and locations, not the 24 NFL
    tests), and the file is in the config the design records."""
    from user_matrix import user_matrix

    path = user_matrix(tmp_path, speeds="[6.0, 8.0]", locations=("C", "F", "R"))
    batch, config = _configured_batch(monkeypatch, ["--matrix", str(path), "--out", str(tmp_path / "a")])
    assert batch.location_names == ("C", "F", "R") and batch.num_tests == 6
    assert sorted(set(np.asarray(batch.speed_m_s).tolist())) == [6.0, 8.0]
    assert config.scenario.matrix == str(path)

    (tmp_path / "cfg").mkdir()
    user_matrix(tmp_path / "cfg", speeds="[4.5]", locations=("D",), name="mine.toml")
    (tmp_path / "cfg" / "run.toml").write_text('[scenario]\nmatrix = "mine.toml"\n')
    batch, _ = _configured_batch(
        monkeypatch, ["--config", str(tmp_path / "cfg" / "run.toml"), "--out", str(tmp_path / "b")]
    )
    assert batch.location_names == ("D",) and np.asarray(batch.speed_m_s).tolist() == [4.5]


@pytest.mark.parametrize(
    "text, flags, message",
    [
        (
            '[scenario]\nkind = "matrix"\nspeeds_m_s = [6.0, 8.0]\n',
            [],
            '[scenario] speeds_m_s does not apply to kind = "matrix"',
        ),
        (
            '[scenario]\nkind = "drop"\nhead = "rigid"\n',
            ["--matrix", "m.toml"],
            '--matrix m.toml does not apply to [scenario] kind = "drop"',
        ),
        ("", ["--head", "rigid"], '--head rigid does not apply to [scenario] kind = "matrix"'),
    ],
)
def test_optimize_refuses_what_its_scenario_would_ignore(tmp_path, capsys, text, flags, message):
    config = tmp_path / "c.toml"
    config.write_text(text)
    with pytest.raises(SystemExit) as exit_:
        main(["optimize", "--config", str(config), "--out", str(tmp_path / "o"), *flags])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and message in err and err.count("\n") == 1


STAND_IN_SCORE = {"combined_metric": 0.6, "mean_damage": 0.479, "mean_peak_angular_accel_rad_s2": 4e3}
STAND_IN_SCORE |= {"mean_hic15": 60.0, "mean_mps95": 0.3, "expected_concussions": {"r": 1.0}}


def _stand_in_summary(**entries) -> dict:
    """A matrix run's summary as optimize's ``_render`` reads it, with ``entries``."""
    training = {"name": "ExponentialDIRKSolver", "step_s": 5e-5}
    summary = {"iterations": 2, "stop_reason": "iterations", "objective_solver": training}
    summary |= {"objective_terms": [], "objective_term_labels": []}
    summary |= {"objective_terms_initial": [], "objective_terms_final": []}
    summary |= {"solver": training | {"step_s": 1.25e-5}, "tests": {"speed_m_s": [5.5] * 24, "location": ["A"] * 24}}
    summary |= {"training_set": {"nfl_tests": 24, "random_impacts": 0}, "constraints": []}
    summary |= {"score_final": STAND_IN_SCORE, "score_closed_form": STAND_IN_SCORE, "design_file": "design.json"}
    return summary | entries


def test_objective_terms_and_report_rows_name_a_quantity_alike_and_name_their_solvers():
    """``damage 0.469`` against ``mean DAMAGE 0.479`` (the issue): the objective's rows now
    use the report's names, and each block names its solver (the objective's smooth
    surrogates by the training solver, the report's exact metrics by the reporting one)."""
    from helmetopt.cli.optimize import _render, objective_term_label

    assert objective_term_label("damage", "mean") == "mean DAMAGE"
    assert objective_term_label("combined_metric", "mean") == "combined metric"
    assert objective_term_label("hic15", "worst") == "worst HIC15"
    assert objective_term_label("expected_concussions", "mean", "r") == "mean concussion risk per test (r)"
    terms = ["damage", "combined_metric"]
    payload = _stand_in_summary(
        objective_initial=5.0,
        objective_final=4.9,
        objective_terms=terms,
        objective_term_labels=[objective_term_label(term, "mean") for term in terms],
        objective_terms_initial=[0.47, 0.61],
        objective_terms_final=[0.469, 0.6],
    )
    lines = _render(payload).splitlines()
    objective = next(i for i, line in enumerate(lines) if "objective terms" in line)
    report = next(i for i, line in enumerate(lines) if "the 24 NFL tests" in line)
    assert "training solver (ExponentialDIRKSolver, 50 us steps)" in lines[objective]
    assert "reporting solver, ExponentialDIRKSolver, 12.5 us steps" in lines[report]
    for label in ("mean DAMAGE", "combined metric"):  # one name, in both blocks
        assert any(line.strip().startswith(label) for line in lines[objective + 1 : report])
        assert any(line.strip().startswith(label) for line in lines[report + 1 :])


def _drops_report(severity_indices: list[float], limit: float = 1200.0) -> dict:
    """A certification report of two locations, two speeds, one head (as
    :func:`helmetopt.cli._report.certification_report` writes one)."""
    where = [(loc, v) for loc in ("A", "B") for v in (3.46, 5.47)]
    drops = [
        {"drop": f"{loc} @ {v:.2f} m/s, rigid", "head": "rigid", "location": loc, "speed_m_s": v}
        | {"severity_index": si, "peak_linear_accel_g": si / 10, "passed": si <= limit}
        for (loc, v), si in zip(where, severity_indices)
    ]
    locations = []
    for loc in ("A", "B"):
        mine = [d for d in drops if d["location"] == loc]
        worst = max(mine, key=lambda d: d["severity_index"])
        locations.append(
            {"location": loc, "max_severity_index": worst["severity_index"], "worst_drop": worst["drop"]}
            | {"max_peak_linear_accel_g": worst["peak_linear_accel_g"], "passed": all(d["passed"] for d in mine)}
        )
    protocol = {"source": "the standard protocol", "heads": ["rigid"], "speeds_m_s": [3.46, 5.47]}
    protocol |= {"severity_index_limit": limit, "peak_accel_limit_g": None}
    return {"protocol": protocol, "solver": {"name": "ExponentialDIRKSolver", "step_s": 5e-5}} | {
        "passed": all(d["passed"] for d in drops),
        "locations": locations,
        "drops": drops,
    }


def test_the_report_shows_the_objective_against_its_start_the_helmets_and_the_certification():
    """The issue's ``7 -> 6.747`` gets its scale (-3.6 % of the start, each term over
    its start value); the NFL table has a column per conventional helmet; the
    certification table gives each location's largest Severity Index over its drops,
    PASS where every drop is within the limit and FAIL where one is not, and counts the
    failed drops (on a stand-in summary: a compiled run is the slow tests' job)."""
    from helmetopt.cli.optimize import _change_percent, _render

    assert _change_percent(6.747, 7.0) == pytest.approx(-3.614, abs=1e-3) and _change_percent(1.0, 0.0) is None
    small = _render(_stand_in_summary(objective_initial=7.0, objective_final=6.99838, objective_change_percent=-0.0231))
    assert "(-0.023 % from the start;" in small  # two iterations of the default run: not "-0.0 %"
    helmet = STAND_IN_SCORE | {"combined_metric": 0.9}
    payload = _stand_in_summary(
        objective_initial=7.0,
        objective_final=6.747,
        objective_change_percent=_change_percent(6.747, 7.0),
        conventional_helmets={name: helmet for name in ("foam", "cone", "air", "beam")},
        certification={"final": _drops_report([300, 900, 200, 1300]), "closed_form": _drops_report([1, 2, 3, 4])},
    )
    text = _render(payload)
    assert "objective  7 -> 6.747  (-3.6 % from the start; sum of the weighted terms, each scaled by its start" in text
    lines = text.splitlines()
    header = next(line for line in lines if "optimised" in line and "closed form" in line)
    assert header.split()[-4:] == ["foam", "cone", "air", "beam"]
    combined = next(line for line in lines if line.strip().startswith("combined metric"))
    assert combined.split()[-6:] == ["0.6", "0.6", "0.9", "0.9", "0.9", "0.9"]
    table = lines.index(next(line for line in lines if line.startswith("  drop certification (Gadd SI <= 1200")))
    assert lines[table + 2].split() == ["A", "900", "PASS", "2", "PASS"]  # worst of 300 and 900; of 1 and 2
    assert lines[table + 3].split() == ["B", "1300", "FAIL", "4", "PASS"]
    assert lines[table + 4].split() == ["every", "drop", "1/4", "FAIL", "all", "4", "PASS"]


def test_the_conventional_helmets_scores_are_kept_per_matrix_in_the_cache_folder(tmp_path, monkeypatch):
    """With the cache on, the four helmets' scores are computed once per matrix and read
    back after (same numbers, JSON being exact for floats); another matrix is computed
    afresh; with the cache off nothing is kept (a stand-in scorer: the real one is the
    slow tests' job)."""
    import equinox as eqx

    from helmetopt.cli import _cache, _report
    from helmetopt.scenarios.matrix import load_test_matrix

    calls = []

    def scorer(matrix, model="planar"):
        calls.append(matrix)
        return {"foam": {"combined_metric": 1 / 3 + float(matrix.speed_m_s[0]), "expected_concussions": {"r": 0.1}}}

    monkeypatch.setattr(_report, "score_conventional_helmets", scorer)
    matrix = load_test_matrix()
    faster = eqx.tree_at(lambda m: m.speed_m_s, matrix, matrix.speed_m_s + 1.0)
    monkeypatch.setattr(_cache, "_active", None)
    assert _report.kept_path(matrix) is None and _report.conventional_scores(matrix) == scorer(matrix)
    calls.clear()
    monkeypatch.setattr(_cache, "_active", tmp_path)
    first = _report.conventional_scores(matrix)
    assert _report.conventional_scores(matrix) == first and len(calls) == 1
    assert _report.kept_path(matrix).parent == tmp_path / _report.KEPT_FOLDER
    assert _report.conventional_scores(faster) == scorer(faster) != first and len(calls) == 3
    assert _report.kept_path(faster) != _report.kept_path(matrix)


def test_compare_puts_designs_of_one_protocol_in_one_certification_table():
    """compare's certification: one table per protocol and location set, a column per
    design; a design certified by another protocol gets a table of its own."""
    from helmetopt.cli.compare import _certification_lines

    one, two = _drops_report([300, 900, 200, 1300]), _drops_report([1, 2, 3, 4])
    lines = _certification_lines({"a.json": one, "b.json": two})
    assert sum(line.startswith("  drop certification") for line in lines) == 1
    assert lines[1].split()[-2:] == ["a.json", "b.json"] and lines[3].split() == ["B", "1300", "FAIL", "4", "PASS"]
    strict = _drops_report([1, 2, 3, 4], limit=3.0)
    lines = _certification_lines({"a.json": one, "strict.json": strict})
    assert [line.split("(")[1].split(";")[0] for line in lines if line.startswith("  drop cert")] == [
        "Gadd SI <= 1200",
        "Gadd SI <= 3",
    ]
    assert lines[-1].split() == ["every", "drop", "1/4", "FAIL"]


def test_the_held_out_table_names_every_risk_function_whole():
    """One row per risk function, each row's label different (no name cut to a shared
    prefix), the numbers in one column."""
    from helmetopt.cli.optimize import _render_validation
    from helmetopt.metrics.risk import RISK_FUNCTIONS

    def design(offset):
        return {
            "metrics": {"damage": {"mean": 0.1 + offset}, "mps95": {"mean": 0.2 + offset}},
            "expected_concussions_per_1000_impacts": {name: i + offset for i, name in enumerate(RISK_FUNCTIONS)},
        }

    lines = _render_validation(
        {"validation": {"samples": 8, "seed": 2, "designs": {"final": design(0.0), "closed_form": design(0.5)}}}
    )
    rows = lines[1:]
    assert len(rows) == 2 + len(RISK_FUNCTIONS)
    labels = [row.rsplit(maxsplit=2)[0].strip() for row in rows]
    assert len(set(labels)) == len(labels)
    assert labels[2:] == [f"concussions/1000 {name}" for name in RISK_FUNCTIONS]
    assert len({len(row) for row in rows}) == 1  # the columns line up
