"""``helmetopt optimize`` of the matrix study end to end, in process: the README's
matrix run against ``evaluate``/``sweep``/``compare`` of its design, the README's main
job, and a design that cannot pass certification; the three share the built-in
default's compiled step (one work unit with tests/test_cli_evaluate.py, tests/conftest.py
SHARED_COMPILES: the built-in helmets' program)."""

import json
from pathlib import Path

import numpy as np
import pytest
from orifice_csv import check_orifice_schedule_csv
from png_file import is_png
from readme_examples import run_commands

from helmetopt.cli.main import main
from helmetopt.io.design import read_design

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
    check_orifice_schedule_csv(out)  # eight locations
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
