"""LS-DYNA export of a liner design: read back by an independent reader, the include has
every damper as a discrete beam between nodes at its position and along its axis, a part
per damper, a MAT_070 and an orifice curve per region, unique IDs above the offset, the
chosen units, and every curve the design's schedule."""

import json

import numpy as np
import pytest
from cli_errors import exit_2_one_line
from keyword_deck import read_deck
from readme_examples import run_commands

from helmetopt import InputError
from helmetopt.cli import main
from helmetopt.io.liner_design import (
    damper_share_mass_kg,
    default_liner_design,
    liner_from_record,
    liner_text,
    read_liner_design,
)
from helmetopt.io.lsdyna import MAX_ID, beam_mass_kg, schedule_curve
from helmetopt.io.lsdyna_liner import liner_keyword_text

LENGTH_M = 0.045


@pytest.fixture(scope="module")
def liner():
    """The default liner with its four regions given different schedules and k_h, so
    that a curve or a material swapped between regions shows."""
    record = json.loads(liner_text(default_liner_design()))
    for r, region in enumerate(record["regions"]):
        region["area_m2"] = [a * (1.0 + 0.1 * r) for a in region["area_m2"]]
        region["k_h"] *= 1.0 + 0.2 * r
    return liner_from_record(record, "liner.json")


def _ints(card):
    return [int(field) for field in card]


def _floats(card):
    return [float(field) for field in card]


@pytest.mark.parametrize("units, length, area_scale", [("SI", 1.0, 1.0), ("mm-ms-kg", 1e3, 1e6)])
def test_the_include_round_trips_every_damper_and_every_curve(liner, units, length, area_scale):
    offset = 5000
    text = liner_keyword_text(liner, LENGTH_M, units, offset)
    assert text.startswith("*KEYWORD\n") and text.endswith("*END\n") and f"$ units ({units})" in text
    deck = read_deck(text)
    dampers, regions = liner.dampers(), liner.regions()
    n, r = len(dampers), len(regions)
    # IDs: unique within each kind, all above the offset, as many as the liner needs.
    nodes = {int(card[0]): _floats(card[1:4]) for card in deck["NODE"][0]}
    beams = [_ints(card) for card in deck["ELEMENT_BEAM"][0]]
    parts = {int(block[1][0]): ("".join(block[0]), _ints(block[1])) for block in deck["PART"]}
    sections = {int(block[0][0]): block for block in deck["SECTION_BEAM"]}
    materials = {int(block[0][0]): block for block in deck["MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM"]}
    curves = {int(block[0][0]): block for block in deck["DEFINE_CURVE"]}
    assert len(nodes) == len(deck["NODE"][0]) == 3 * n and len(parts) == len(deck["PART"]) == n
    assert len({b[0] for b in beams}) == len(beams) == n
    assert len(sections) == len(materials) == len(curves) == r
    for ids in (nodes, parts, sections, materials, curves, [b[0] for b in beams]):
        assert min(ids) == offset + 1 and max(ids) <= offset + 3 * n
    for k, (damper, beam) in enumerate(zip(dampers, beams)):
        eid, pid, n1, n2, n3 = beam
        title, part = parts[pid]
        assert damper["id"] in title and part[1] == part[2]
        region = liner.region_names.index(damper["region"])
        mid = part[2]
        assert mid == offset + 1 + region and int(sections[mid][0][1]) == 6  # ELFORM 6: discrete beam
        # Nodes: N1 at the damper's head point, N2 LENGTH_M along its axis, N3 off it.
        head, shell, side = (np.asarray(nodes[i]) / length for i in (n1, n2, n3))
        np.testing.assert_allclose(head, damper["position_m"], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(shell - head, LENGTH_M * np.asarray(damper["axis"]), rtol=1e-9, atol=1e-15)
        assert np.linalg.norm(side - head) == pytest.approx(LENGTH_M, rel=1e-9)
        assert abs(np.dot(side - head, damper["axis"])) < 1e-12
    for rid, region in enumerate(regions, start=offset + 1):
        card1, card2 = (_floats(card) for card in materials[rid])
        assert card1[7] == pytest.approx(region["k_h"] * length**3, rel=1e-12)
        assert card1[6] == pytest.approx(region["piston_area_m2"] * area_scale, rel=1e-12)
        assert card1[4] == card1[5] == 0.0 and card1[2] > region["max_stroke_m"] * length  # gas off
        assert int(card2[0]) == rid and card2[1:] == [1.0, 1.0, 0.0]
        points = np.asarray([_floats(card) for card in curves[rid][1:]])
        deflection, area = schedule_curve(region)
        np.testing.assert_allclose(points[:, 0] / length, deflection, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(points[:, 1] / area_scale, area, rtol=1e-12)
        # The curve is the design's schedule: its knot areas at its knots.
        for s, a in zip(region["knot_stroke_m"], region["area_m2"]):
            hits = np.flatnonzero(np.isclose(deflection, s, rtol=0, atol=1e-15))
            if hits.size:
                assert area[hits[0]] == pytest.approx(a, rel=1e-12)


def test_the_include_refuses_what_it_cannot_write(liner):
    with pytest.raises(InputError, match="not longer than the longest stroke"):
        liner_keyword_text(liner, 0.039)
    with pytest.raises(InputError, match="ID offset"):
        liner_keyword_text(liner, LENGTH_M, id_offset=MAX_ID - 74)
    assert "*END" in liner_keyword_text(liner, LENGTH_M, id_offset=MAX_ID - 75)


def test_export_lsdyna_of_a_liner_design_names_its_ids(tmp_path, capsys, liner):
    path = tmp_path / "liner.json"
    path.write_text(liner_text(liner))
    deck = tmp_path / "liner.k"
    main(["export-lsdyna", str(path), "-o", str(deck), "--id-offset", "100", "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert payload["first_id"] == 101 and payload["last_id"] == 175 and payload["damper_length_m"] == LENGTH_M
    assert [r["mid"] for r in payload["regions"]] == [101, 102, 103, 104]
    assert payload["dampers"][24]["nodes"] == [173, 174, 175]
    assert deck.read_text() == liner_keyword_text(liner, LENGTH_M, "SI", 100)
    exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(tmp_path / "a.k"), "--damper", "M000_25"])
    line = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(tmp_path / "b.k"), "--damper-length", "0.03"])
    assert "not longer than the longest stroke" in line
    line = exit_2_one_line(
        capsys, ["export-lsdyna", str(path), "-o", str(tmp_path / "c.k"), "--drop", "5", "--damper", "M000_2"]
    )
    assert "did you mean 'M000_25'?" in line
    line = exit_2_one_line(capsys, ["export-lsdyna", str(path), "-o", str(tmp_path / "d.k"), "--drop", "5"])
    assert "choose one with --damper" in line


@pytest.mark.slow
def test_the_guide_s_liner_drops_run(tmp_path, monkeypatch, capsys):
    """The liner tutorial's ``drop --damper`` and ``export-lsdyna --drop --damper`` on
    the default liner (one drop program): the deck's material is the damper's region's,
    its mass and predicted stroke those of ``drop --damper``."""
    monkeypatch.chdir(tmp_path)
    main(["liner-design", "-o", "liner.json"])
    run_commands("helmetopt drop --damper", capsys)
    run_commands("helmetopt export-lsdyna liner.json -o drop_L090.k", capsys)
    liner = read_liner_design("liner.json")
    region = liner.regions()[liner.region_names.index(liner.damper_region("L090_05"))]
    deck = read_deck((tmp_path / "drop_L090.k").read_text())
    kh = float(deck["MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM"][0][0][7])
    assert kh == pytest.approx(region["k_h"], rel=1e-12)
    main(["drop", "--design", "liner.json", "--damper", "L090_05", "--speed", "5.5", "--json"])
    drop = json.loads(capsys.readouterr().out)
    assert drop["head"]["skull_mass_kg"] == pytest.approx(damper_share_mass_kg(), rel=1e-12)
    prediction = np.loadtxt(tmp_path / "drop_L090_prediction.csv", delimiter=",", skiprows=1)
    assert prediction[:, 1].max() == pytest.approx(drop["stroke_used_m"], rel=1e-9)
    mass = float(deck["ELEMENT_MASS"][0][0][2])
    assert mass + 0.5 * beam_mass_kg(region) == pytest.approx(damper_share_mass_kg(), rel=1e-12)
