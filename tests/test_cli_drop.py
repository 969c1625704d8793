"""``helmetopt drop`` end to end: physics in the JSON, one-line errors for bad input."""

import json

import pytest

from helmetopt.cli import main


def _run_json(capsys, *args):
    assert main(["drop", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_thim_drop_json_reports_reproducible_parameters_and_balanced_energy(capsys):
    out = _run_json(capsys, "--head", "thim-lr", "--speed", "7.4", "--stroke", "0.035")
    for key in ["peak_force_N", "peak_accel_g", "stroke_used_m", "duration_s", "hic15", "bottomed_out"]:
        assert key in out
    assert out["head"]["skull_mass_kg"] == 0.25 and out["head"]["brain_mass_kg"] == 4.09
    assert {"k1_N_m", "c1_N_s_m", "c2_N_s_m"} <= out["head"].keys()
    assert out["max_relative_displacement_m"] > 0
    energy = out["energy_J"]
    assert energy["initial"] == pytest.approx(0.5 * 4.34 * 7.4**2, rel=1e-12)
    assert energy["pad"] + energy["brain_dissipated"] + energy["residual"] == pytest.approx(energy["initial"], rel=1e-6)


def test_rigid_drop_peak_accel_matches_closed_form(capsys):
    out = _run_json(capsys, "--head", "rigid", "--mass", "5.0", "--speed", "5.5", "--stroke", "0.04")
    assert out["max_relative_displacement_m"] is None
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
    assert float(build_head("rigid").total_mass_kg) == 4.54  # Hybrid III 50th head
    assert float(build_head("rigid", 5.0).total_mass_kg) == 5.0
    with pytest.raises(InputError, match="unknown head 'gorilla'; choose one of: rigid, thim-ap, thim-lr"):
        build_head("gorilla")
    with pytest.raises(InputError, match="rigid head only"):
        build_head("thim-ap", 5.0)
    assert tuple(HEADS) == ("rigid", "thim-ap", "thim-lr")
