"""``helmetopt optimize`` and ``helmetopt export-lsdyna`` end to end, in process."""

import json
from pathlib import Path

import numpy as np
import pytest
from png_file import is_png
from readme_examples import run_commands

from helmetopt.cli.main import main
from helmetopt.io.design import read_design
from helmetopt.io.lsdyna import parse_keyword_text
from helmetopt.optimize.batches import force_stroke_drop
from helmetopt.scenarios.drop import TRAINING_DROP_SETTINGS
from helmetopt.solvers import solver_from_record

# Same problem as tests/design_problem.py, so the compiled step is shared.
CONFIG = """
[scenario]
kind = "drop"
head = "rigid"
num_samples = 256
rtol = 1e-9
atol = 1e-12
peak_sharpness = 20.0
[design]
num_knots = 5
initial_area_m2 = 6e-5
taper = 1.0
floor_fraction = 0.0333333333
[objective]
terms = {peak_force = 1.0, stroke = 0.1}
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
    assert design["config"]["design"]["num_knots"] == 5 and "jax" in design["software"]
    assert summary["solver"] == design["solver"] and design["solver"]["step_s"] is None
    # The drops' solver, rebuilt from the record: the config's tolerances and samples,
    # the optimiser's step limit.
    assert (
        solver_from_record(design["solver"])
        == TRAINING_DROP_SETTINGS._replace(num_samples=256, rtol=1e-9, atol=1e-12).solver()
    )
    assert len(design["knot_stroke_m"]) == len(design["area_m2"]) == 5
    assert 0.035 <= design["max_stroke_m"] <= 0.040
    assert design["knot_stroke_m"][-1] == pytest.approx(design["max_stroke_m"])
    assert all(a > b for a, b in zip(design["area_m2"], design["area_m2"][1:]))
    history = (out / "history.csv").read_text().splitlines()
    assert history[0] == "iteration,phase,objective,max_violation,grad_norm,time_s" and len(history) == 9
    for name in ("orifice_schedule", "force_stroke", "objective_history", "metrics"):
        assert (out / f"{name}.png").stat().st_size > 1000
    _check_orifice_schedule_csv(out)

    for units, length in (("SI", 1.0), ("mm-ms-kg", 1e3)):
        keyword = tmp_path / f"damper_{units}.k"
        assert main(["export-lsdyna", str(out / "design.json"), "-o", str(keyword), "--units", units]) == 0
        (material,) = parse_keyword_text(keyword.read_text())
        assert material["kh"] == pytest.approx(design["k_h"] * length**3, rel=1e-5)
        assert material["area"][0] == pytest.approx(design["area_m2"][0] * length**2, rel=1e-9)
        assert material["deflection"][100] == pytest.approx(design["max_stroke_m"] * length, rel=1e-9)


def _check_orifice_schedule_csv(out):
    """orifice_schedule.csv parses; per location it runs every 0.25 mm from 0 to the
    stroke (last row within 1 um of D), with positive areas that never grow with
    stroke and equal the design's own schedule at those strokes to 1e-9."""
    import csv

    design = read_design(out / "design.json")
    with open(out / "orifice_schedule.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["location", "stroke_mm", "orifice_area_mm2"]
    assert [name for name in dict.fromkeys(r["location"] for r in rows)] == list(design.location_names)
    strokes_mm = 1e3 * np.asarray(design.design.max_stroke_m())
    for i, name in enumerate(design.location_names):
        stroke = np.asarray([float(r["stroke_mm"]) for r in rows if r["location"] == name])
        area = np.asarray([float(r["orifice_area_mm2"]) for r in rows if r["location"] == name])
        assert stroke[0] == 0.0 and np.allclose(np.diff(stroke)[:-1], 0.25, rtol=0, atol=1e-12)
        assert 0 < np.diff(stroke)[-1] <= 0.25 and strokes_mm[i] - 1e-3 <= stroke[-1] <= strokes_mm[i]
        assert np.all(area > 0) and np.all(np.diff(area) <= 0)
        expected = 1e6 * np.asarray(design.design.location_area_m2(i, 1e-3 * stroke))
        np.testing.assert_allclose(area, expected, rtol=1e-9, atol=0)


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
    for name, values in extended["metrics_final"].items():
        np.testing.assert_allclose(again["metrics_initial"][name], values, rtol=1e-9, err_msg=name)
    assert again["objective_initial"] == pytest.approx(1.1, rel=1e-9)  # re-calibrated at the new start
    assert json.loads((tmp_path / "again" / "design.json").read_text())["config"]["design"]["init"] == str(
        out / "design.json"
    )
    # The starting design is part of the checkpoint's configuration.
    other = tmp_path / "other.json"
    record = json.loads((out / "design.json").read_text())
    other.write_text(
        json.dumps(
            {**record, "max_stroke_m": 0.037, "knot_stroke_m": [0.037 * f for f in (0, 0.4375, 0.75, 0.9375, 1)]}
        )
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


MATRIX_CONFIG = """
[robust]
validation_samples = 40
[optimizer]
adam_iterations = 2
warmup_iterations = 1
[output]
checkpoint = false
plots = false
"""


@pytest.mark.slow
def test_matrix_optimize_reports_what_evaluate_gives_for_its_design(tmp_path, capsys, monkeypatch):
    """One number per quantity: optimize's final metrics are those of evaluate --design
    on the design.json it writes (same solver), and both name that solver; its
    held-out figures are what sweep --design gives with the seed and chunk it names.
    The README's matrix run is this run (``my.toml``), and its design sweep and
    comparison run on this design's compiled programs. It trains on the 24 tests, as
    the built-in default does, so that the README's default run below reuses its
    compiled step (random training impacts: the test after it)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my.toml").write_text(MATRIX_CONFIG)
    (printed,) = run_commands("helmetopt optimize --config my.toml", capsys)
    summary = json.loads(printed)
    out = tmp_path / "run1"
    assert summary["iterations"] == 2 and summary["design_file"] == str(Path("run1") / "design.json")
    assert summary["solver"]["name"] == "ExponentialDIRKSolver" and summary["solver"]["step_s"] == 1.25e-5
    assert summary["objective_solver"]["name"] == "ExponentialDIRKSolver"
    assert summary["objective_solver"]["step_s"] == 5e-5
    design = json.loads((out / "design.json").read_text())
    assert design["solver"] == summary["solver"] and design["score_final"] == summary["score_final"]
    assert main(["evaluate", "--helmet", "liquid", "--design", str(out / "design.json"), "--json"]) == 0
    evaluated = json.loads(capsys.readouterr().out)
    assert evaluated["solver"] == summary["solver"]
    final = summary["score_final"]
    assert final["combined_metric"] == pytest.approx(evaluated["combined_metric"], rel=1e-3)
    assert final["mean_damage"] == pytest.approx(np.mean([r["damage"] for r in evaluated["tests"]]), rel=1e-3)
    nfl = summary["metrics_final"]["combined_metric"][:24]  # the matrix tests come first
    assert final["combined_metric"] == pytest.approx(np.mean(nfl), rel=1e-12)
    # Same solver and the same damper, so per test they agree to round-off, not only 0.1 %.
    for name in ("hic15", "damage", "peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "bric"):
        np.testing.assert_allclose(
            summary["metrics_final"][name][:24], [r[name] for r in evaluated["tests"]], rtol=1e-9, err_msg=name
        )
    for name, value in evaluated["expected_concussions"].items():
        assert final["expected_concussions"][name] == pytest.approx(value["expected"], rel=1e-9), name
    _check_report_of_every_protocol(summary, evaluated, capsys)
    _check_orifice_schedule_csv(out)  # eight locations
    assert summary["training_set"] == {"nfl_tests": 24, "random_impacts": 0, "seed": None}
    held_out = summary["validation"]
    assert (held_out["samples"], held_out["seed"], held_out["chunk"]) == (40, 2, 24)
    sweep = ["sweep", "--design", str(out / "design.json"), "--samples", "40", "--seed", "2", "--chunk", "24"]
    assert main([*sweep, "--out", str(tmp_path / "sweep"), "--json"]) == 0
    swept = json.loads(capsys.readouterr().out)
    assert swept["solver"] == held_out["solver"]
    mine = held_out["designs"]["final"]
    for name in ("damage", "hic15", "peak_angular_accel_rad_s2"):
        assert mine["metrics"][name]["mean"] == pytest.approx(swept["metrics"][name]["mean"], rel=1e-9), name
    for name, value in swept["expected_concussions_per_1000_impacts"].items():
        assert mine["expected_concussions_per_1000_impacts"][name] == pytest.approx(value, rel=1e-9), name
    # The README's design sweep, at the tests' size: the held-out check's chunk, so its program.
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "design.json").write_text((out / "design.json").read_text())
    (readme_sweep,) = map(json.loads, run_commands("helmetopt sweep --samples 1000000 --design", capsys))
    assert (readme_sweep["chunk"], readme_sweep["design_file"]) == (held_out["chunk"], "results/design.json")
    assert readme_sweep["solver"] == held_out["solver"] and readme_sweep["samples"] > held_out["chunk"]
    # The closed-form design optimize writes beside the result is the one it scored.
    assert main(["evaluate", "--helmet", "liquid", "--design", str(out / "closed_form.json"), "--json"]) == 0
    closed = json.loads(capsys.readouterr().out)
    assert summary["score_closed_form"]["combined_metric"] == pytest.approx(closed["combined_metric"], rel=1e-9)
    # The README's evaluate of a saved design and its comparison with the air helmet, on
    # this design's compiled program.
    (readable,) = run_commands("helmetopt evaluate --helmet liquid --design", capsys)
    assert f"combined metric (paper eq. 8): {evaluated['combined_metric']:.3f}" in readable
    side = next(line for line in readable.splitlines() if line.startswith("side by side on the 24 tests"))
    header = readable.splitlines()[readable.splitlines().index(side) + 1]
    assert header.split() == ["design", "closed", "form", "foam", "cone", "air", "beam"]
    verdict = "all 64 PASS" if evaluated["certification"]["passed"] else "FAIL"
    assert next(line for line in readable.splitlines() if line.strip().startswith("every drop")).endswith(verdict)
    (compared,) = map(json.loads, run_commands("helmetopt compare results/design.json air", capsys))
    assert compared["designs"] == ["results/design.json", "air"]
    assert compared["summary"]["results/design.json"]["combined_metric"] == evaluated["combined_metric"]
    assert list(compared["certification"]) == ["results/design.json"]  # the design's; air is no damper
    assert compared["certification"]["results/design.json"]["drops"] == evaluated["certification"]["drops"]


def _check_report_of_every_protocol(summary: dict, evaluated: dict, capsys) -> None:
    """The conventional helmets' columns are ``evaluate --helmet X``'s numbers (one program
    for the four, a pad choice whose forces are each helmet's own: tests/test_pads.py;
    checked here against ``evaluate --helmet air``, which the README's ``compare`` below
    runs too); ``evaluate --design`` of the written design gives the
    run's certification drops (the protocol its recorded config names) and, side by
    side, the run's closed-form start and the same helmets."""
    helmets = summary["conventional_helmets"]
    assert list(helmets) == ["foam", "cone", "air", "beam"]
    assert len({column["combined_metric"] for column in helmets.values()}) == 4  # four helmets, not one four times
    for helmet, column in {"air": helmets["air"]}.items():
        assert main(["evaluate", "--helmet", helmet, "--json"]) == 0
        alone = json.loads(capsys.readouterr().out)
        assert column["combined_metric"] == pytest.approx(alone["combined_metric"], rel=1e-12), helmet
        assert column["mean_mps95"] == pytest.approx(alone["mean_mps95"], rel=1e-12), helmet
        mean_damage = np.mean([row["damage"] for row in alone["tests"]])
        assert column["mean_damage"] == pytest.approx(mean_damage, rel=1e-12), helmet
        for name, value in alone["expected_concussions"].items():
            assert column["expected_concussions"][name] == pytest.approx(value["expected"], rel=1e-12), name
    side = evaluated["side_by_side"]
    assert list(side) == ["design", "closed form", "foam", "cone", "air", "beam"]
    assert side["closed form"]["combined_metric"] == pytest.approx(
        summary["score_closed_form"]["combined_metric"], rel=1e-9
    )
    assert side["beam"] == helmets["beam"]
    # The held-out set the run scored, as recorded (the run's own check against sweep --design is above).
    assert evaluated["held_out"]["designs"] == summary["validation"]["designs"]
    assert "sweep --design FILE --samples 40 --seed 2 --chunk 24" in evaluated["held_out"]["source"]
    (row,) = [r for r in summary["constraints"] if r["name"] == "certification.severity_index"]
    mine = summary["certification"]["final"]
    assert [d["value"] for d in row["drops"]] == [d["severity_index"] for d in mine["drops"]]
    assert mine["passed"] == row["feasible"] and len(mine["locations"]) == 8
    theirs = evaluated["certification"]
    assert "recorded config" in theirs["protocol"]["source"] and theirs["protocol"] == mine["protocol"] | {
        "source": theirs["protocol"]["source"]
    }
    np.testing.assert_allclose(
        [d["severity_index"] for d in theirs["drops"]], [d["severity_index"] for d in mine["drops"]], rtol=1e-9
    )


@pytest.mark.slow
def test_the_readme_s_main_job_writes_its_results(tmp_path, monkeypatch, capfd):
    """``helmetopt optimize`` (the quickstart's and *Designing a damper*'s, one command)
    on the built-in defaults, two iterations: results/ holds a design the design reader
    reads for the eight locations, the two iterations' history, the plots and the
    checkpoint, and the summary scores the held-out impacts. Its step is the matrix
    test's (same batch, same objective), which runs first in this file."""
    monkeypatch.chdir(tmp_path)
    (printed,) = run_commands("helmetopt optimize", capfd)
    results = tmp_path / "results"
    assert len(read_design(results / "design.json").location_names) == 8
    assert len((results / "history.csv").read_text().splitlines()) == 1 + 2
    for name in ("orifice_schedule", "force_stroke", "objective_history", "metrics"):
        assert is_png(results / f"{name}.png"), name
    assert (results / "checkpoint.npz").stat().st_size > 0
    assert printed.startswith("optimize: 2 iterations") and "held out (1200 random impacts, seed 2)" in printed
    assert "design     results/design.json" in printed
    # Drop certification is part of the main job: 2 heads x 8 locations x 4 speeds, all passed.
    assert "64 drops (heads x locations x speeds): every drop passes" in printed
    # The report of every protocol: the certification table, PASS at every location for
    # the design and its closed-form start, and the conventional helmets beside them.
    lines = printed.splitlines()
    table = next(i for i, line in enumerate(lines) if line.startswith("  drop certification (Gadd SI <= 1200"))
    rows = [lines[table + 2 + k].split() for k in range(8)]
    assert [row[0] for row in rows] == ["A", "AP", "B", "C", "D", "F", "R", "UT"]
    assert all(row[2] == row[4] == "PASS" and float(row[1]) <= 1200 for row in rows)
    assert lines[table + 10].split() == ["every", "drop", "all", "64", "PASS", "all", "64", "PASS"]
    header = next(line for line in lines if "optimised" in line and "foam" in line)
    assert header.split() == ["optimised", "closed", "form", "foam", "cone", "air", "beam"]
    assert "% from the start; sum of the weighted terms, each scaled by its start value" in printed


@pytest.mark.slow
def test_a_design_that_cannot_pass_drop_certification_is_exit_4_naming_the_worst_drop(tmp_path, capsys):
    """A Severity Index limit of 100, below what the starting dampers give at 5.47 m/s
    (about 150): two iterations cannot reach it, so the run ends infeasible (exit 4),
    names the certification constraint and its worst drop, and keeps the least
    infeasible design apart. Same step as the main job above (the limit is an array)."""
    config = tmp_path / "strict.toml"
    config.write_text(
        "[constraints]\ncertification_severity_index_max = 100.0\n[robust]\nvalidation_samples = 0\n"
        "[output]\ncheckpoint = false\nplots = false\ncompare_helmets = false\n"
    )
    out = tmp_path / "strict"
    with pytest.raises(SystemExit) as stop:
        main(["optimize", "--config", str(config), "--out", str(out), "--iterations", "2", "--json"])
    assert stop.value.code == 4
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    (row,) = [r for r in summary["constraints"] if r["name"] == "certification.severity_index"]
    assert not row["feasible"] and row["value"] > 100.0 and len(row["drops"]) == 64
    worst = max(row["drops"], key=lambda drop: drop["value"])
    assert row["worst_drop"] == worst["drop"] and worst["drop"].split(", ")[0].endswith("5.47 m/s")
    assert "no feasible design" in captured.err and "certification.severity_index" in captured.err
    assert worst["drop"] in captured.err
    assert (out / "design_infeasible.json").exists() and not (out / "design.json").exists()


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
