"""LS-DYNA export: fixed 10-character cards, hydraulic only, and a round trip of the
orifice curve and KH through the file in both unit systems."""

import numpy as np
import pytest

from helmetopt import InputError
from helmetopt.io.lsdyna import MAX_ID, keyword_text, parse_keyword_text, schedule_curve
from helmetopt.models.pads.orifice import KnotOrifice, default_knot_fractions

STROKE_M = 0.038
K_H = 1.76e-6  # kg m^3 (N s^2 m^2)
PISTON_M2 = 1.2566e-3


def _location(name="front"):
    fractions = default_knot_fractions(6)
    areas = 4e-5 * np.sqrt(1.0 - 0.98 * fractions)
    return {
        "name": name,
        "region": 0,
        "max_stroke_m": STROKE_M,
        "knot_stroke_m": (fractions * STROKE_M).tolist(),
        "area_m2": areas.tolist(),
        "k_h": K_H,
        "piston_area_m2": PISTON_M2,
    }


def _read_deck(text: str) -> dict[str, list[list[list[str]]]]:
    """An independent reader of a keyword deck: per keyword name (without ``+``), its
    blocks, each a list of cards split into fixed-width fields (20 characters after a
    ``*NAME+`` line, else 10; the points of ``*DEFINE_CURVE`` are 20 wide)."""
    deck, name = {}, None
    for line in text.splitlines():
        if line.startswith("$"):
            continue
        if line.startswith("*"):
            name, width = line[1:].rstrip("+"), 20 if line.endswith("+") else 10
            deck.setdefault(name, []).append([])
            continue
        block = deck[name][-1]
        step = 20 if name == "DEFINE_CURVE" and block else width
        block.append([line[k : k + step] for k in range(0, len(line), step)])
    return deck


@pytest.mark.slow
@pytest.mark.parametrize("units, length", [("SI", 1.0), ("mm-ms-kg", 1e3)])
def test_deck_is_self_contained_and_its_numbers_round_trip(units, length):
    """Parts, sections, materials and curves reference each other by IDs from
    --first-id on; every field is separated from the next; KH, AP and the curve come
    back to 1e-9 relative (they are written to 12 digits)."""
    k_h = 1.7634528193746e-6  # more digits than a 10-character field can hold
    locations = [{**_location("front"), "k_h": k_h}, {**_location("side"), "k_h": 2.1e-6, "region": 1}]
    text = keyword_text(locations, units, first_id=1000)
    assert text.startswith("*KEYWORD\n") and text.endswith("*END\n")
    deck = _read_deck(text)
    for name, blocks in deck.items():
        for block in blocks:
            for card in block[1:] if name == "PART" else block:  # a part's first card is its title
                assert all(f[0] == " " and f.strip() for f in card), (name, card)
    parts = [block[1] for block in deck["PART"]]
    sections = {int(block[0][0]): block for block in deck["SECTION_BEAM"]}
    materials = {int(block[0][0]): block for block in deck["MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM"]}
    curves = {int(block[0][0]): block for block in deck["DEFINE_CURVE"]}
    assert [int(p[0]) for p in parts] == [1000, 1001]
    for part in parts:
        assert int(part[1]) in sections and int(part[2]) in materials
        assert int(sections[int(part[1])][0][1]) == 6  # ELFORM 6: discrete beam
    for mid, block in materials.items():
        assert int(block[1][0]) in curves
    for location, mid in zip(locations, (1000, 1001)):
        card1, card2 = ([float(f) for f in card] for card in materials[mid])
        assert card1[7] == pytest.approx(location["k_h"] * length**3, rel=1e-9)
        assert card1[6] == pytest.approx(PISTON_M2 * length**2, rel=1e-9)
        assert card1[4] == card1[5] == 0.0 and card1[2] > STROKE_M * length  # gas off; CO - S > 0
        assert card2[1:] == [1.0, 1.0, 0.0]
        points = np.asarray([[float(f) for f in card] for card in curves[int(card2[0])][1:]])
        deflection, area = (points / [length, length**2]).T
        orifice = KnotOrifice.from_areas(np.asarray(location["knot_stroke_m"]) / STROKE_M, location["area_m2"])
        expected = np.asarray([float(orifice.area_m2(min(s, STROKE_M), STROKE_M)) for s in deflection])
        np.testing.assert_allclose(area, expected, rtol=1e-9)
        assert deflection[0] == 0.0 and deflection[-1] == pytest.approx(2 * STROKE_M, rel=1e-12)
    # The package's own reader agrees with the independent one.
    ours = parse_keyword_text(text)
    assert [m["mid"] for m in ours] == [1000, 1001] and ours[0]["kh"] == pytest.approx(k_h * length**3, rel=1e-9)


def test_ids_must_fit_the_fields():
    with pytest.raises(InputError, match="first ID"):
        keyword_text([_location()], first_id=0)
    with pytest.raises(InputError, match="first ID"):
        keyword_text([_location(), _location()], first_id=MAX_ID)


def test_schedule_curve_matches_the_knots():
    location = _location()
    deflection, area = schedule_curve(location)
    for s, a in zip(location["knot_stroke_m"], location["area_m2"]):
        i = np.argmin(np.abs(deflection - s))
        if abs(deflection[i] - s) < 1e-12:
            assert area[i] == pytest.approx(a, rel=1e-9)
    assert area[0] == pytest.approx(location["area_m2"][0], rel=1e-12)
    assert area[-1] == pytest.approx(location["area_m2"][-1], rel=1e-9)
