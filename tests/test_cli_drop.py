"""``helmetopt drop`` end to end: physics in the JSON, one-line errors for bad input."""

import json

import pytest
from png_file import is_png
from readme_examples import run_commands

from helmetopt.cli import main


def _run_json(capsys, *args):
    assert main(["drop", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def thim_drop(tmp_path_factory):
    """``drop --json --plot`` of THIM L-R: the JSON, the plot folder and the arrays the
    command handed to :func:`helmetopt.io.plots.plot_drop` (which still draws)."""
    import contextlib
    import io
    from unittest import mock

    from helmetopt.io import plots

    folder = tmp_path_factory.mktemp("drop_plot")
    drawn = {}

    def record(path, *arrays):
        drawn.update(zip(("time_s", "force_N", "head_accel_g", "stroke_m", "relative_displacement_m"), arrays))
        return real(path, *arrays)

    real = plots.plot_drop
    buffer = io.StringIO()
    args = ["drop", "--head", "thim-lr", "--speed", "7.4", "--stroke", "0.035", "--plot", str(folder), "--json"]
    with mock.patch.object(plots, "plot_drop", record), contextlib.redirect_stdout(buffer):
        assert main(args) == 0
    return json.loads(buffer.getvalue()), folder, drawn


@pytest.mark.slow
def test_thim_drop_json_reports_reproducible_parameters_and_balanced_energy(thim_drop):
    out = thim_drop[0]
    for key in ["peak_force_N", "peak_accel_g", "stroke_used_m", "duration_s", "hic15", "bottomed_out"]:
        assert key in out
    assert out["head"]["skull_mass_kg"] == 0.25 and out["head"]["brain_mass_kg"] == 4.09
    assert {"k1_N_m", "c1_N_s_m", "c2_N_s_m"} <= out["head"].keys()
    assert out["max_relative_displacement_m"] > 0
    energy = out["energy_J"]
    assert energy["initial"] == pytest.approx(0.5 * 4.34 * 7.4**2, rel=1e-12)
    assert energy["pad"] + energy["brain_dissipated"] + energy["residual"] == pytest.approx(energy["initial"], rel=1e-6)


@pytest.mark.slow
def test_the_readme_s_thim_drops_run(thim_drop, capsys, tmp_path, monkeypatch):
    """The README's THIM A-P drops, on the THIM drop program ``thim_drop`` compiled."""
    monkeypatch.chdir(tmp_path)
    readable, plotted = run_commands("helmetopt drop --head thim-ap", capsys)
    assert "9.3" in readable and is_png(tmp_path / "plots" / "drop.png")


@pytest.mark.slow
def test_drop_plot_draws_the_simulated_histories(thim_drop):
    import numpy as np

    out, folder, drawn = thim_drop
    png = folder / "drop.png"
    assert out["plot_file"] == str(png)
    assert is_png(png, min_bytes=20_000)
    time, force, stroke = drawn["time_s"], drawn["force_N"], drawn["stroke_m"]
    # The same samples the summary reduces: its peaks are their maxima, exactly.
    assert force.max() == out["peak_force_N"] and stroke.max() == out["stroke_used_m"]
    assert drawn["head_accel_g"].max() == out["peak_accel_g"]
    assert time[0] == 0.0 and time[-1] == pytest.approx(out["duration_s"] + 0.02, rel=1e-12)
    # The force-stroke curve is the pad's: its area is the work the pad absorbed.
    work = np.sum(0.5 * (force[1:] + force[:-1]) * np.diff(stroke))
    assert work == pytest.approx(out["energy_J"]["pad"], rel=2e-3)
    # THIM's brain-skull displacement, whose exact peak lies between two samples.
    relative = np.abs(drawn["relative_displacement_m"])
    assert relative.max() == pytest.approx(out["max_relative_displacement_m"], rel=1e-3)
    assert relative.max() <= out["max_relative_displacement_m"] * (1 + 1e-12)


@pytest.mark.slow
def test_rigid_drop_peak_accel_matches_closed_form(capsys, tmp_path):
    out = _run_json(
        capsys, "--head", "rigid", "--mass", "5.0", "--speed", "5.5", "--stroke", "0.04", "--plot", str(tmp_path)
    )
    assert out["max_relative_displacement_m"] is None
    assert is_png(tmp_path / "drop.png")  # three panels: no brain-skull motion
    expected_g = 5.5**2 / (2 * 0.04) / 9.80665
    assert out["peak_accel_g"] == pytest.approx(expected_g, rel=0.01)
    assert out["head"]["skull_mass_kg"] == 5.0


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--speed", "-3", "--stroke", "0.04"], "speed must be > 0"),
        (["--speed", "5", "--stroke", "0"], "stroke must be > 0"),
        (["--speed", "nan", "--stroke", "0.04"], "speed must be > 0"),
        (["--speed", "5", "--stroke", "0.04", "--mass", "-1"], "mass must be > 0"),
        (["--speed", "5", "--stroke", "0.04", "--head", "gorilla"], "invalid choice: 'gorilla'"),
        (["--speed", "5", "--stroke", "0.04", "--head", "thim-ap", "--mass", "5"], "applies to --head rigid only"),
        (["--speed", "5", "--stroke", "0.04", "--pad", "jelly"], "invalid choice: 'jelly'"),
        (["--speed", "fast", "--stroke", "0.04"], "speed must be a number"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, args, needle):
    with pytest.raises(SystemExit) as exit_info:
        main(["drop", *args])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_head_registry_builds_the_published_heads_and_names_the_choices():
    from helmetopt._validate import InputError
    from helmetopt.models.head import HEADS, build_head

    lateral = build_head("thim-lr")
    assert (float(lateral.skull_mass_kg), float(lateral.brain_mass_kg)) == (0.25, 4.09)  # paper, after Willinger
    front = build_head("thim-ap")
    assert (float(front.skull_mass_kg), float(front.brain_mass_kg)) == (0.45, 4.09)  # paper, after Willinger
    assert float(build_head("rigid").total_mass_kg) == 4.54  # Hybrid III 50th head
    assert float(build_head("rigid", 5.0).total_mass_kg) == 5.0
    with pytest.raises(InputError, match="unknown head 'gorilla'; choose one of: rigid, thim-ap, thim-lr"):
        build_head("gorilla")
    with pytest.raises(InputError, match="rigid head only"):
        build_head("thim-ap", 5.0)
    assert tuple(HEADS) == ("rigid", "thim-ap", "thim-lr")


def _two_location_design(tmp_path, strokes_m=(0.035, 0.040), names=("front", "side"), config=None):
    """A design whose locations (``names``) differ in stroke, with a tapering schedule
    sized for a 4.54 kg head (constant force at the first knot: A_0 = sqrt(2 D k_h / m)),
    written to ``tmp_path/design.json``."""
    from helmetopt.models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2 as K_H

    fractions = [0.0, 0.25, 0.5, 0.9]  # four knots, as tests/test_lsdyna_drop.py's design: one compiled drop
    area_0 = (2 * max(strokes_m) * K_H / 4.54) ** 0.5
    record = {
        "location_names": list(names),
        "knot_stroke_m": [[f * d for f in fractions] for d in strokes_m],
        "area_m2": [[area_0 * (1 - f) ** 0.5 for f in fractions]] * 2,
        "k_h": K_H,
        "max_stroke_m": list(strokes_m),
    }
    if config is not None:  # the configuration optimize records beside the design
        record["config"] = config
    tmp_path.mkdir(exist_ok=True)
    path = tmp_path / "design.json"
    path.write_text(json.dumps(record))
    return path


@pytest.mark.slow
def test_the_readme_s_design_drop_runs(capsys, tmp_path, monkeypatch):
    """The README's ``drop --design results/design.json --location F``: the same damper
    program as the test above (same knots), on a design with a location F."""
    monkeypatch.chdir(tmp_path)
    _two_location_design(tmp_path / "results", names=("C", "F"))
    (out,) = run_commands("helmetopt drop --design", capsys)
    assert "design results/design.json at location F" in out


@pytest.mark.slow
def test_drop_onto_a_design_uses_the_chosen_location_s_damper(capsys, tmp_path):
    design = _two_location_design(tmp_path)
    out = _run_json(capsys, "--design", str(design), "--location", "side", "--speed", "4.0")
    assert out["design"] == {"file": str(design), "location": "side"}
    assert out["max_stroke_m"] == pytest.approx(0.040, rel=1e-12) == out["pad"]["max_stroke_m"]
    assert out["stroke_used_m"] > 0.5 * out["max_stroke_m"]  # the damper took the impact
    energy = out["energy_J"]
    assert energy["initial"] == pytest.approx(0.5 * 4.54 * 4.0**2, rel=1e-12)
    assert energy["pad"] + energy["residual"] == pytest.approx(energy["initial"], rel=1e-6)


@pytest.mark.parametrize(
    "args,needle",
    [
        ([], "has locations front, side; choose one with --location"),
        (["--location", "side", "--stroke", "0.04"], "--stroke 0.04 does not apply with --design"),
        (["--location", "top"], "not top"),
    ],
)
def test_drop_design_errors_name_the_fix(capsys, tmp_path, args, needle):
    with pytest.raises(SystemExit) as exit_info:
        main(["drop", "--speed", "4", "--design", str(_two_location_design(tmp_path)), *args])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_the_head_a_design_was_optimised_on_is_read_from_its_config(capsys):
    from helmetopt.cli.drop import design_head

    drop = {"kind": "drop", "head": "thim-lr", "rigid_mass_kg": 4.54}
    assert design_head({"config": {"scenario": drop}})[:2] == ("thim-lr", None)
    rigid = {"kind": "drop", "head": "rigid", "rigid_mass_kg": 5.0}
    assert design_head({"config": {"scenario": rigid}})[:2] == ("rigid", 5.0)
    head, mass, why = design_head({"config": {"scenario": {"kind": "matrix", "head": "thim-ap"}}})
    assert (head, mass) == ("thim-ap", None) and "matrix design's sizing head" in why
    assert design_head({})[0] == "rigid" and "records no scenario" in design_head({})[2]
    for scenario, named in (({"kind": "drop", "head": "gorilla"}, "head 'gorilla'"), ({"kind": "sled"}, "kind 'sled'")):
        with pytest.raises(SystemExit) as exit_:  # refused, not replaced by the rigid head
            design_head({"config": {"scenario": scenario}})
        assert exit_.value.code == 2 and named in capsys.readouterr().err


@pytest.mark.slow
def test_drop_onto_a_design_uses_its_head_and_says_so(capsys, tmp_path):
    """A design optimised on a 5 kg rigid head is dropped with that head (the energy is
    5 kg's), named on stderr and in the JSON; --head overrides it, and says so."""
    config = {"scenario": {"kind": "drop", "head": "rigid", "rigid_mass_kg": 5.0}}
    design = _two_location_design(tmp_path, config=config)
    args = ["drop", "--design", str(design), "--location", "side", "--speed", "4.0", "--json"]
    assert main(args) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["head"]["model"] == "rigid" and out["head"]["source"] == "design"
    assert out["head"]["skull_mass_kg"] == 5.0
    assert out["energy_J"]["initial"] == pytest.approx(0.5 * 5.0 * 4.0**2, rel=1e-12)
    assert "drop: head rigid (5 kg): the head the drop design was optimised on" in captured.err
    assert main([*args, "--head", "rigid"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["head"]["source"] == "--head" and out["head"]["skull_mass_kg"] == 4.54
    assert "drop: head rigid (4.54 kg): given with --head" in captured.err
