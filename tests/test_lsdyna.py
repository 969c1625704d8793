"""LS-DYNA export: fixed 10-character cards, hydraulic only, and a round trip of the
orifice curve and KH through the file in both unit systems."""

import numpy as np
import pytest

from helmetopt.io.lsdyna import keyword_text, parse_keyword_text, schedule_curve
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


@pytest.mark.parametrize("units, length", [("SI", 1.0), ("mm-ms-kg", 1e3)])
def test_round_trip_recovers_curve_and_kh(units, length):
    location = _location()
    text = keyword_text([location, _location("side")], units)
    lines = text.splitlines()
    assert lines[0] == "*KEYWORD" and lines[-1] == "*END"
    assert any(line.startswith("$ units") and units in line for line in lines)
    materials = parse_keyword_text(text)
    assert [m["mid"] for m in materials] == [1, 2] and [m["lcid"] for m in materials] == [1, 2]
    material = materials[0]
    # KH [kg m^3] -> kg mm^3 is 1e9; mass and time units do not enter (F = KH (V/a0)^2).
    assert material["kh"] == pytest.approx(K_H * length**3, rel=1e-5)
    assert material["ap"] == pytest.approx(PISTON_M2 * length**2, rel=1e-5)
    assert material["p0"] == 0.0 and material["pa"] == 0.0
    assert material["sclf"] == 1.0 and material["fr"] == 1.0
    assert material["co"] > STROKE_M * length  # CO - S never vanishes over the stroke
    # The curve is the simulated schedule: knots are hit exactly, in the file's units.
    orifice = KnotOrifice.from_areas(np.asarray(location["knot_stroke_m"]) / STROKE_M, location["area_m2"])
    deflection = material["deflection"] / length
    expected = np.asarray([float(orifice.area_m2(min(s, STROKE_M), STROKE_M)) for s in deflection])
    np.testing.assert_allclose(material["area"] / length**2, expected, rtol=1e-9)
    assert deflection[0] == 0.0 and deflection[-1] == pytest.approx(2 * STROKE_M)
    assert np.all(np.diff(material["area"]) <= 0)


def test_cards_are_fixed_width_fields():
    text = keyword_text([_location()], "mm-ms-kg")
    lines = text.splitlines()
    card1 = lines[lines.index("*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM") + 2]
    card2 = lines[lines.index("*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM") + 4]
    assert len(card1) == 80 and len(card2) == 40
    fields = [card1[i : i + 10] for i in range(0, 80, 10)]
    assert all(field.strip() and field == field.rjust(10) for field in fields)
    assert float(fields[7]) == pytest.approx(K_H * 1e9, rel=1e-5)


def test_schedule_curve_matches_the_knots():
    location = _location()
    deflection, area = schedule_curve(location)
    for s, a in zip(location["knot_stroke_m"], location["area_m2"]):
        i = np.argmin(np.abs(deflection - s))
        if abs(deflection[i] - s) < 1e-12:
            assert area[i] == pytest.approx(a, rel=1e-9)
    assert area[0] == pytest.approx(location["area_m2"][0], rel=1e-12)
    assert area[-1] == pytest.approx(location["area_m2"][-1], rel=1e-9)
