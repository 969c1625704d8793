"""``helmetopt export-lsdyna``: the design is validated as ``evaluate`` validates it,
nothing is overwritten unasked (its own input never), and path errors are one line."""

import json

import numpy as np
import pytest
from cli_errors import exit_2_one_line

from helmetopt.cli import main
from helmetopt.io.lsdyna import parse_keyword_text

DESIGN = {
    "format": "helmetopt-design/1",
    "knot_stroke_m": [0.0, 0.01, 0.02, 0.04],
    "area_m2": [4e-5, 3e-5, 2e-5, 1e-6],
    "k_h": 1.7634528193746e-6,
    "max_stroke_m": 0.04,
}


def _write(tmp_path, **changes):
    path = tmp_path / "design.json"
    path.write_text(json.dumps({**DESIGN, **changes}))
    return path


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"k_h": float("nan")}, "k_h must be finite, got nan"),
        ({"k_h": 0.0}, "k_h = 0 is outside [1e-13, 10] N s^2 m^2 (physical:"),
        ({"k_h": -1e-6}, "k_h = -1e-06 is outside [1e-13, 10] N s^2 m^2"),
        ({"k_h": float("inf")}, "k_h must be finite, got inf"),
        ({"k_h": True}, "k_h must be a number, got true"),
        ({"max_stroke_m": float("nan")}, "max_stroke_m must be finite, got nan"),
        ({"max_stroke_m": -0.04}, "max_stroke_m = -0.04 is outside [0.002, 0.15] m"),
        ({"knot_stroke_m": [0.0, None, 0.02, 0.04]}, "knot_stroke_m[1] must be a number, got null"),
        ({"area_m2": [[4e-5, 3e-5], [2e-5]]}, "ragged"),
        ({"area_m2": ["a", 3e-5, 2e-5, 1e-6]}, 'area_m2[0] must be a number, got "a"'),
        ({"area_m2": [4e-5, float("nan"), 2e-5, 1e-6]}, "area_m2[1] must be finite, got nan"),
        ({"k_h": [1e-6, 2e-6, 3e-6]}, "k_h has shape [3]; give one value or 8"),  # no location names
        ({"piston_area_m2": "big"}, 'piston_area_m2 must be a number, got "big"'),
    ],
)
def test_invalid_designs_are_refused_as_evaluate_refuses_them(tmp_path, capsys, changes, fragment):
    path = _write(tmp_path, **changes)
    deck = tmp_path / "deck.k"
    assert fragment in exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(deck)])
    assert not deck.exists()
    evaluate = exit_2_one_line(capsys, ["evaluate", "--helmet", "liquid", "--design", str(path)])
    assert fragment in evaluate


@pytest.mark.slow
def test_nothing_is_overwritten_unasked(tmp_path, capsys):
    path = _write(tmp_path)
    original = path.read_text()
    err = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(path)])
    assert "is the design file itself" in err and path.read_text() == original
    err = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(path), "--force"])
    assert "is the design file itself" in err and path.read_text() == original
    deck = tmp_path / "deck.k"
    deck.write_text("keep me")
    err = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(deck)])
    assert f"{deck} exists; use --force" in err and deck.read_text() == "keep me"
    assert main(["export-lsdyna", str(path), "-o", str(deck), "--force", "--first-id", "41"]) == 0
    assert "IDs 41..41" in capsys.readouterr().out
    (material,) = parse_keyword_text(deck.read_text())
    assert material["mid"] == material["lcid"] == 41
    assert material["kh"] == pytest.approx(DESIGN["k_h"], rel=1e-9)
    np.testing.assert_allclose(material["area"][0], DESIGN["area_m2"][0], rtol=1e-12)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deck.k", "design.json"]  # no temporary left


def test_output_path_problems_are_one_line_errors(tmp_path, capsys):
    path = _write(tmp_path)
    err = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(tmp_path / "none" / "deck.k")])
    assert f"folder {tmp_path / 'none'} does not exist" in err
    err = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(tmp_path)])
    assert f"-o {tmp_path} is a folder" in err
    err = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(tmp_path / "d.k"), "--first-id", "0"])
    assert "first ID must be a whole number" in err
    err = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(tmp_path / "d.k"), "--id-offset", "99999999"])
    assert "ID offset must be a whole number in 0..99999998" in err and not (tmp_path / "d.k").exists()
    directory = tmp_path / "dir.json"
    directory.mkdir()
    err = exit_2_one_line(capsys, ["export-lsdyna", str(directory), "-o", str(tmp_path / "d.k")])
    assert f"design file {str(directory)!r} is a folder" in err


def test_json_names_the_deck_its_units_and_the_ids_the_deck_holds(tmp_path, capsys):
    path = _write(tmp_path)
    deck = tmp_path / "deck.k"
    argv = ["export-lsdyna", str(path), "-o", str(deck), "--units", "mm-ms-kg", "--first-id", "7", "--json"]
    assert main(argv) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["output_file"] == str(deck) and payload["design_file"] == str(path)
    assert payload["units"] == "mm-ms-kg" and "length mm" in payload["unit_system"]
    materials = parse_keyword_text(deck.read_text())
    assert [(row["mid"], row["lcid"]) for row in payload["locations"]] == [(m["mid"], m["lcid"]) for m in materials]
    assert payload["first_id"] == payload["last_id"] == 7
    (row,) = payload["locations"]
    assert row["pid"] == row["secid"] == 7
    assert materials[0]["kh"] == pytest.approx(DESIGN["k_h"] * 1e9, rel=1e-9)  # kg mm^3: the units it names
