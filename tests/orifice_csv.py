"""The check of an ``optimize`` run's orifice_schedule.csv (the drop and the matrix study's)."""

import csv

import numpy as np

from helmetopt.io.design import read_design


def check_orifice_schedule_csv(out):
    """orifice_schedule.csv parses; per location it runs every 0.25 mm from 0 to the
    stroke (last row within 1 um of D), with positive areas that never grow with
    stroke and equal the design's own schedule at those strokes to 1e-9."""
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
