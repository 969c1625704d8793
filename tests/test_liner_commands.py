"""Liner designs (helmetopt-design/2) through ``evaluate``, ``compare`` and ``sweep`` on the
3-D model (docs/liner.md sections 6-8): a liner mapped from a per-location design scores
as that design does on the 3-D model, compare reports evaluate's numbers, the liner's
certification is its regions' dampers carrying their share of the head, the sweep's
chunk changes nothing, the plots are PNG files, and what cannot be done is refused with
one line.

The 3-D programs compile slowly (~35 s each on a busy two-core host), so the slow tests
share one module fixture: one evaluate program (a two-test matrix, F at 9.3 and 7.4 m/s:
the liner, the mapped design on the 3-D model, the closed-form start and compare all run
it; the program of tests/test_sweep3d.py's two-impact chunks of this file's design and of
tests/test_cli_impactor3d.py, tests/conftest.py SHARED_COMPILES); the sweep's simulation
is a stand-in."""

import contextlib
import io
import json

import equinox as eqx
import jax
import numpy as np
import pytest
from cli_errors import exit_2_one_line
from png_file import is_png
from readme_examples import scaled_commands
from user_matrix import user_matrix

from helmetopt.cli import main
from helmetopt.constants import HYBRID_III_HEAD_MASS_KG
from helmetopt.io.config import config_from_dict
from helmetopt.io.design import read_design
from helmetopt.io.liner_design import (
    closed_form_start,
    damper_share,
    default_liner_design,
    liner_from_design_file,
    liner_text,
)
from helmetopt.io.plots import plot_liner, plot_location_schedules
from helmetopt.io.results import design_record, write_design
from helmetopt.models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2
from helmetopt.models.pads.orifice import ConstantForceOrifice, default_knot_fractions, sampled_area_m2
from helmetopt.optimize.parameters import DamperDesign
from helmetopt.scenarios.matrix import load_test_matrix
from helmetopt.scenarios.sweep import HISTOGRAM_RANGES
from helmetopt.scenarios.sweep3d import struck

ROW_KEYS = ("hic15", "bric", "damage", "mps95", "csdm15", "peak_angular_velocity_rad_s", "stroke_used_m")
K_H_FACTOR = 1.1
"""The per-location design's k_h over the default: eq. 7 at another k_h is the same force
law with other areas, so its closed-form start must score as it does."""


def _run(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(word) for word in argv])
        except SystemExit as stop:
            code = stop.code
    return code, out.getvalue(), err.getvalue()


def _shared_design(path, config=None):
    """A per-location design of one location, F (it applies to every location): eq. 7 for
    the Hybrid III head at a 38 mm stroke and 1.1 times the default k_h, at the default
    liner's 8 knots (so that every liner here, tests/test_sweep3d.py's sweep and
    tests/test_cli_impactor3d.py compile one 3-D program)."""
    fractions = default_knot_fractions(8)
    k_h, stroke = K_H_FACTOR * DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2, 0.038
    orifice = ConstantForceOrifice.for_head(HYBRID_III_HEAD_MASS_KG, k_h, stroke)
    areas = sampled_area_m2(orifice, fractions * stroke, stroke)
    design = DamperDesign.from_knot_areas(fractions, np.asarray(areas)[None], [k_h], [stroke], (0.035, 0.040), [0])
    write_design(path, design_record(design, ("F",)), {}, {} if config is None else config)
    return path


"""The liner tutorial's commands (docs/liner.md) run here, in its folder, on a two-test
matrix (``--matrix``) and stand-ins where the tests say so."""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The tutorial's folder: ``run1/design.json`` (a per-location design), ``liner.json``
    (it mapped onto the liner, on the two-test matrix, as ``evaluate --model 3d`` puts
    the design on the liner there) and the matrix, F at 9.3 and 7.4 m/s."""
    folder = tmp_path_factory.mktemp("liner_commands")
    matrix_file = user_matrix(folder, speeds="[9.3, 7.4]", locations=("F",))
    (folder / "run1").mkdir()
    design = _shared_design(folder / "run1" / "design.json")
    mapped = liner_from_design_file(read_design(design), load_test_matrix(matrix_file))
    (folder / "liner.json").write_text(liner_text(mapped))
    return {"folder": folder, "matrix": matrix_file, "design": design, "mapped": folder / "liner.json"}


def _guide_runs(commands: list[list[str]], *extra) -> list[dict]:
    """The tutorial's commands (:func:`scaled_commands`) with ``extra`` words added (the
    one-test matrix); each one's JSON object."""
    outputs = []
    for words in commands:
        code, out, err = _run(*words, *extra)
        assert code == 0, (words, err)
        outputs.append(json.loads(out))
    return outputs


@pytest.fixture(scope="module")
def evaluated(files):
    """The tutorial's ``evaluate --design liner.json --json --plot plots --kinematics
    kinematics`` and ``compare liner.json run1/design.json --json``, and ``evaluate
    --design run1/design.json --model 3d``, on one compiled program (two tests). The conventional
    helmets' 3-D columns and bars are left out (four more 3-D programs, minutes): the
    side-by-side table keeps the closed-form start."""
    from helmetopt.cli import _report, evaluate

    matrix = ["--matrix", str(files["matrix"])]
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(files["folder"])
        patch.setattr(_report, "conventional_scores", lambda matrix, model="planar": {})
        patch.setattr(evaluate, "_plot", lambda path, args, matrix, metrics: path)
        (liner,) = _guide_runs(scaled_commands("helmetopt evaluate --helmet liquid --design liner.json"), *matrix)
        (compared,) = _guide_runs(scaled_commands("helmetopt compare liner.json"), *matrix)
        code, out, err = _run(
            "evaluate", "--helmet", "liquid", "--design", "run1/design.json", "--model", "3d", *matrix, "--json",
            "--no-helmets",
        )  # fmt: skip
    assert code == 0, err
    return {"liner": liner, "design": json.loads(out), "compare": compared}


@pytest.mark.slow
def test_a_liner_mapped_from_a_design_scores_as_the_design_on_the_3d_model(evaluated):
    """Every per-test metric of both tests, the combined metric and every expected
    concussion count of the mapped liner equal those of the per-location design on the
    3-D model (1e-9: the same model, k_h scaled in another order); the liner's model is
    recorded as its own."""
    liner, design = evaluated["liner"], evaluated["design"]
    assert liner["model"] == design["model"] == "3d" and liner["model_source"] == "liner design"
    assert len(liner["tests"]) == len(design["tests"]) == 2
    for mine, theirs in zip(liner["tests"], design["tests"]):
        for key in ROW_KEYS:
            assert mine[key] == pytest.approx(theirs[key], rel=1e-9), key
    assert liner["combined_metric"] == pytest.approx(design["combined_metric"], rel=1e-9)
    for name, value in design["expected_concussions"].items():
        assert liner["expected_concussions"][name]["expected"] == pytest.approx(value["expected"], rel=1e-9), name


@pytest.mark.slow
def test_the_liner_report_holds_its_dampers_kinematics_and_closed_form(evaluated, files):
    """The deepest damper's peak stroke (each damper's over the tests) is the largest
    stroke used of the tests (the 3-D metric is the deepest element's); the front strike
    loads front dampers and not the rear one; the J211 export's peak rotation speed is
    the row's; the closed-form start (eq. 7 at the
    share of the default k_h) is the same force law as this design's eq. 7 at 1.1 times
    it, so both score alike (1e-5: round-off through the adaptive steps, rtol 1e-6)."""
    import csv

    liner = evaluated["liner"]
    row = liner["tests"][0]
    dampers = {entry["id"]: entry for entry in liner["dampers"]}
    assert len(dampers) == 25
    deepest = max(test["stroke_used_m"] for test in liner["tests"])
    assert max(entry["peak_stroke_m"] for entry in dampers.values()) == pytest.approx(deepest, rel=1e-12)
    assert dampers["M000_25"]["stroke_fraction"] > 0.3 and dampers["M180_25"]["peak_stroke_m"] == 0.0
    assert all(0.0 <= entry["stroke_fraction"] <= 1.2 for entry in dampers.values())
    with open(files["folder"] / liner["kinematics_files"][0], newline="") as handle:
        table = np.array([[float(v) for v in r.values()] for r in csv.DictReader(handle)])
    assert np.max(np.linalg.norm(table[:, 4:7], axis=1)) == pytest.approx(row["peak_angular_velocity_rad_s"], rel=1e-6)
    side = liner["side_by_side"]
    assert side["design"]["combined_metric"] == pytest.approx(liner["combined_metric"], rel=1e-12)
    for key in ("combined_metric", "mean_damage", "mean_mps95", "mean_hic15"):
        assert side["closed form"][key] == pytest.approx(side["design"][key], rel=1e-5), key
    assert all(is_png(files["folder"] / path) for path in liner["liner_plot_files"])


@pytest.mark.slow
def test_a_liner_certifies_each_region_s_damper_as_the_design_s_location(evaluated):
    """The mapped liner's region F damper carries its share of the head: its drops are
    the per-location design's damper's at F under the whole head (1e-9)."""
    liner, design = evaluated["liner"]["certification"], evaluated["design"]["certification"]
    assert [row["location"] for row in liner["locations"]] == ["F"]
    assert "share" in liner["dampers"] and len(liner["drops"]) == len(design["drops"]) == 8
    for mine, theirs in zip(liner["drops"], design["drops"]):
        assert mine["severity_index"] == pytest.approx(theirs["severity_index"], rel=1e-9)
        assert mine["peak_linear_accel_g"] == pytest.approx(theirs["peak_linear_accel_g"], rel=1e-9)


@pytest.mark.slow
def test_compare_of_liners_runs_the_3d_model_and_reports_evaluate_s_numbers(evaluated, files):
    """Without --model a liner puts every entry on the 3-D model; its numbers are
    evaluate's (1e-12, one program)."""
    compared = evaluated["compare"]
    assert compared["model"] == "3d" and compared["model_source"] == "liner design"
    for name, run in (("liner.json", "liner"), ("run1/design.json", "design")):
        summary = compared["summary"][name]
        assert summary["combined_metric"] == pytest.approx(evaluated[run]["combined_metric"], rel=1e-12)
        assert summary["mean_mps95"] == pytest.approx(evaluated[run]["mean_mps95"], rel=1e-12)
    assert compared["certification"]["liner.json"]["locations"][0]["location"] == "F"


@eqx.filter_jit
def _damper_forces_N(pads):
    """Each damper's force [N] at 10 mm and 3 m/s (one compiled program: op by op, the
    vmapped force law compiles some thirty small ones)."""
    arrays, static = eqx.partition(pads, eqx.is_array)
    return jax.vmap(lambda leaves: eqx.combine(leaves, static).force_N(0.01, 3.0))(arrays)


def _stand_in_sweep(model, solver=None):
    """The sweep's per-chunk metrics from the struck liner model, with no simulation (the
    3-D sweep's simulation of a helmet is tested in test_sweep3d): each impact's
    alignment with the damper whose axis its travel meets most squarely, that damper's
    force at 10 mm and 3 m/s (its schedule and k_h) and its stroke. Two helmets give the
    same numbers only if their liners hold the same dampers."""
    axes = np.asarray(model.liner.normals)
    force = np.asarray(_damper_forces_N(model.liner.pads))
    stroke = np.asarray(model.liner.pads.max_stroke_m)

    def metrics_for(impacts):
        alignment = -np.asarray(struck(model, impacts).geometry.direction) @ axes.T  # [impacts, dampers]
        nearest = np.argmax(alignment, axis=1)
        speed = np.asarray(impacts.speed_m_s)
        shape = np.max(alignment, axis=1) * force[nearest] / 1e3 * stroke[nearest] / 0.04
        values = {name: 0.5 * upper * (speed / 11.0) ** 2 * shape for name, upper in HISTOGRAM_RANGES.items()}
        return values | {"bottomed_out": speed > 9.0, "solver_succeeded": np.ones(speed.shape, dtype=bool)}

    return metrics_for


@pytest.mark.slow
def test_sweep_takes_a_liner_whose_chunk_changes_nothing_but_the_speed(files, monkeypatch):
    """The tutorial's ``sweep --design liner.json`` (3-D without --model; 48 impacts in
    chunks of 24, the liner mapped on the NFL matrix, as the sweep puts a design on the
    liner), the same in chunks of 20 (the last padded), and ``sweep --design
    run1/design.json --model 3d``: the same statistics (1e-12: the order of the sums;
    the same dampers on the liner); the liner's summary records its model's source. The
    simulation is a stand-in (:func:`_stand_in_sweep`)."""
    from helmetopt.scenarios import sweep3d

    monkeypatch.setattr(sweep3d, "sweep_metrics3d_for", _stand_in_sweep)
    folder = files["folder"] / "nfl"
    (folder / "run1").mkdir(parents=True)
    (folder / "run1" / "design.json").write_text(files["design"].read_text())
    (folder / "liner.json").write_text(liner_text(liner_from_design_file(read_design(files["design"]))))
    monkeypatch.chdir(folder)
    (words,) = scaled_commands("helmetopt sweep --design liner.json")
    (guide,) = _guide_runs([words], "--json")
    runs = [guide]
    for out_folder, extra in (
        ("chunk20", ["--chunk", "20"]),
        ("design", ["--design", "run1/design.json", "--model", "3d"]),
    ):
        code, out, err = _run(*words, "--json", *extra, "--out", out_folder)
        assert code == 0, err
        runs.append(json.loads(out))
    assert guide["model"] == "3d" and guide["model_source"] == "liner design" and guide["samples"] == 48
    assert runs[1]["chunk"] == 20 and runs[2]["design_file"] == "run1/design.json"
    for other in runs[1:]:
        for name, metric in guide["metrics"].items():
            for key, value in metric.items():
                assert other["metrics"][name][key] == pytest.approx(value, rel=1e-12, abs=1e-300), (name, key)
    assert guide["metrics"]["hic15"]["sd"] > 0  # not one value for every impact


def test_the_default_liner_is_its_own_closed_form_start():
    """The default liner is its own closed form (1e-12); a liner mapped from a design
    scaled to the whole head gives back the design's k_h (1e-12)."""
    liner = default_liner_design()
    closed = closed_form_start(liner)
    np.testing.assert_allclose(closed.liner.regions.knot_areas_m2(), liner.liner.regions.knot_areas_m2(), rtol=1e-12)
    np.testing.assert_allclose(
        closed.liner.regions.hydraulic_constant_N_s2_m2(), liner.liner.regions.hydraulic_constant_N_s2_m2(), rtol=1e-12
    )
    assert closed.damper_ids == liner.damper_ids and closed.region_names == liner.region_names


def test_drop_dampers_give_back_the_mapped_design_s_damper(tmp_path):
    design = read_design(_shared_design(tmp_path / "design.json"))
    mapped = liner_from_design_file(design)
    whole = mapped.liner.drop_dampers(damper_share())
    np.testing.assert_allclose(
        whole.hydraulic_constant_N_s2_m2(), K_H_FACTOR * DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2, rtol=1e-12
    )
    assert mapped.region_names == ("C-D-F-R",)  # one damper for every location: one region
    np.testing.assert_allclose(whole.knot_areas_m2(), design.design.knot_areas_m2(), rtol=1e-12)


def test_the_liner_plots_are_png_files(tmp_path):
    liner = default_liner_design()
    fractions = np.linspace(0.0, 1.1, liner.liner.num_dampers)
    regions = list(liner.region_names)
    plot_liner(tmp_path / "liner.png", liner.liner.positions_m, liner.liner.damper_region, regions, fractions, "t")
    stroke = np.linspace(0.0, 0.04, 20)
    curves = {name: (stroke, 1e-5 * np.sqrt(0.04 - stroke)) for name in regions}
    plot_location_schedules(tmp_path / "schedules.png", curves, curves, "regions", "closed form")
    assert is_png(tmp_path / "liner.png", 20_000) and is_png(tmp_path / "schedules.png")


def test_what_a_liner_cannot_do_is_refused_with_one_line(tmp_path, capsys):
    """A liner on the planar model (evaluate, compare, sweep, pareto), a liner on a
    location without 3-D geometry, a pareto front from a liner file with a misspelt key
    (the schema's nearest name), and a compare of designs recorded on different models
    without --model: exit 2, one line saying what to do."""
    liner = tmp_path / "liner.json"
    liner.write_text(liner_text(default_liner_design()))
    planar = _shared_design(tmp_path / "planar.json", config_from_dict({"scenario": {"model": "planar"}}).as_dict())
    three_d = _shared_design(tmp_path / "3d.json", config_from_dict({"scenario": {"model": "3d"}}).as_dict())
    only = "only the 3-D model simulates"
    evaluate = ["evaluate", "--helmet", "liquid", "--design", str(liner)]
    assert only in exit_2_one_line(capsys, [*evaluate, "--model", "planar"])
    assert only in exit_2_one_line(capsys, ["compare", str(liner), "foam", "--model", "planar"])
    sweep = ["sweep", "--samples", "2", "--design", str(liner), "--out", str(tmp_path / "s")]
    assert only in exit_2_one_line(capsys, [*sweep, "--model", "planar"])
    matrix = user_matrix(tmp_path, locations=("F",), edit=lambda text: text.replace('name = "F"', 'name = "Q"'))
    line = exit_2_one_line(capsys, [*evaluate, "--matrix", str(matrix)])
    assert "location 'Q' has no 3-D strike geometry" in line and "3-D model only" in line
    pareto = ["pareto", "--out", str(tmp_path / "p")]
    for start in (["--liner"], ["--init", str(liner)]):
        line = exit_2_one_line(capsys, [*pareto, *start, "--model", "planar"])
        assert "a liner is optimised on the 3-D model; give --model 3d" in line
    misspelt = json.loads(liner.read_text())
    misspelt["dampers"][0]["axiz"] = misspelt["dampers"][0].pop("axis")
    (tmp_path / "misspelt.json").write_text(json.dumps(misspelt))
    line = exit_2_one_line(capsys, [*pareto, "--init", str(tmp_path / "misspelt.json")])
    assert "key 'axiz' is unknown; did you mean 'axis'?" in line
    assert not (tmp_path / "p").exists()  # refused before it held the folder
    line = exit_2_one_line(capsys, ["compare", str(planar), str(three_d)])
    assert "optimised on the planar model" in line and "give --model planar or --model 3d" in line


def test_compare_follows_the_models_its_design_files_record(tmp_path, monkeypatch):
    """A liner puts a planar-recorded design on the 3-D model, saying so; design files of
    one recorded model are scored on it; --model wins; nothing recorded is planar."""
    from helmetopt.cli import _progress
    from helmetopt.cli.compare import compare_model

    lines = []
    monkeypatch.setattr(_progress, "say", lines.append)
    liner = tmp_path / "liner.json"
    liner.write_text(liner_text(default_liner_design()))
    planar = _shared_design(tmp_path / "planar.json", config_from_dict({"scenario": {"model": "planar"}}).as_dict())
    three_d = _shared_design(tmp_path / "3d.json", config_from_dict({"scenario": {"model": "3d"}}).as_dict())
    bare = _shared_design(tmp_path / "bare.json")
    assert compare_model(None, [str(liner), str(planar)]) == ("3d", "liner design")
    assert len(lines) == 1 and "planar.json was optimised on the planar model" in lines[0] and "liner" in lines[0]
    assert compare_model(None, [str(three_d), str(bare)]) == ("3d", "design files")
    assert compare_model(None, [str(planar), str(bare)]) == ("planar", "design files")
    assert compare_model(None, [str(bare)]) == ("planar", "default")
    assert compare_model("planar", [str(three_d)]) == ("planar", "--model")
