"""design.json round trip: read_design gives back the DamperDesign that was written,
and unreadable design files stop every command with one line and exit 2."""

import dataclasses
import json
import re

import jax
import numpy as np
import pytest

from helmetopt import InputError
from helmetopt.cli import main
from helmetopt.io.design import DesignFile, read_design
from helmetopt.io.results import design_record, write_design
from helmetopt.models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2
from helmetopt.models.pads.orifice import default_knot_fractions
from helmetopt.optimize.parameters import DamperDesign
from helmetopt.scenarios.matrix import load_test_matrix


def _assert_same_pads(a, b, rtol=1e-12):
    leaves_a, tree_a = jax.tree.flatten(a)
    leaves_b, tree_b = jax.tree.flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b):
        np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=rtol, atol=0)


def _per_region_design(seed=0):
    """Eight locations, each its own region, strokes inside [35, 40] mm."""
    rng = np.random.default_rng(seed)
    fractions = default_knot_fractions(6)
    areas = np.sort(rng.uniform(2e-6, 2e-4, size=(8, 6)), axis=1)[:, ::-1]
    k_h = DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2 * rng.uniform(0.8, 1.2, size=8)
    return DamperDesign.from_knot_areas(
        fractions, areas, k_h, rng.uniform(0.036, 0.039, 8), (0.035, 0.040), np.arange(8)
    )


def test_single_location_design_round_trips_through_design_json(tmp_path):
    """Any design the optimiser can reach: every trained leaf moved off the starting
    design by a random amount (an optimised design adds nothing a round trip can see)."""
    fractions = default_knot_fractions(5)
    design = DamperDesign.from_knot_areas(
        fractions, 6e-5 * np.exp(-fractions), DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2, [0.0375], (0.035, 0.040), [0]
    )
    rng = np.random.default_rng(3)
    trained = ("raw_log_area_steps", "log_full_area_m2", "log_hydraulic_constant", "stroke_logit")
    moved = dataclasses.replace(
        design, **{name: getattr(design, name) + rng.normal(0.0, 0.3, getattr(design, name).shape) for name in trained}
    )
    location_index = np.zeros(3, dtype=int)  # the drop's three speeds
    path = tmp_path / "design.json"
    write_design(path, design_record(moved, ("drop",)), {"objective_final": 1.0}, {})
    read = read_design(path)
    assert isinstance(read, DesignFile) and isinstance(read.design, DamperDesign)
    assert read.location_names == ("drop",) and read.metadata["objective_final"] == 1.0
    _assert_same_pads(moved.pads(location_index), read.design.pads(location_index))
    # The same design serves every location of the matrix (one design for the helmet).
    matrix = load_test_matrix()
    _assert_same_pads(moved.pads(np.zeros(matrix.num_tests, dtype=int)), read.pads(matrix))
    # As the start of a new run with the same bounds it is the same design again.
    start = read.starting_design(("drop",), (0.035, 0.040))
    _assert_same_pads(moved.pads(location_index), start.pads(location_index))


def test_per_region_matrix_design_round_trips_by_location(tmp_path):
    matrix = load_test_matrix()
    design = _per_region_design()
    path = tmp_path / "design.json"
    write_design(path, design_record(design, matrix.location_names), {}, {})
    read = read_design(path)
    assert read.location_names == matrix.location_names
    _assert_same_pads(design.pads(matrix.location_index), read.pads(matrix))
    np.testing.assert_array_equal(read.design.region_index, np.arange(8))
    # Locations are matched by name, not by position.
    record = json.loads(path.read_text())
    order = [7, 3, 0, 1, 2, 4, 6, 5]
    shuffled = {
        **record,
        "location_names": [record["location_names"][i] for i in order],
        "knot_stroke_m": [record["knot_stroke_m"][i] for i in order],
        "area_m2": [record["area_m2"][i] for i in order],
        "k_h": [record["k_h"][i] for i in order],
        "region_index": list(range(8)),
    }
    path.write_text(json.dumps(shuffled))
    _assert_same_pads(design.pads(matrix.location_index), read_design(path).pads(matrix))
    # The LS-DYNA view gives each location its own schedule and k_h.
    locations = read.locations()
    assert [loc["name"] for loc in locations] == list(matrix.location_names)
    np.testing.assert_allclose(locations[3]["area_m2"], np.asarray(design.knot_areas_m2())[3], rtol=1e-12)
    assert locations[3]["k_h"] == pytest.approx(float(design.hydraulic_constant_N_s2_m2()[3]), rel=1e-12)


def test_regions_shared_by_locations_with_k_h_per_region_round_trip(tmp_path):
    """Four regions over the eight locations, k_h trained per region: design.json lists
    k_h per location (a list), and it reads back as four regions with their k_h."""
    matrix = load_test_matrix()
    fractions = default_knot_fractions(5)
    areas = np.outer([1.0, 0.9, 0.8, 0.7], 6e-5 * np.exp(-fractions))
    k_h = DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2 * np.asarray([0.8, 0.9, 1.1, 1.2])
    regions = [0, 0, 1, 1, 2, 2, 3, 3]
    design = DamperDesign.from_knot_areas(fractions, areas, k_h, np.full(8, 0.038), (0.035, 0.040), regions)
    path = tmp_path / "design.json"
    write_design(path, design_record(design, matrix.location_names), {}, {})
    assert isinstance(json.loads(path.read_text())["k_h"], list)
    read = read_design(path)
    np.testing.assert_array_equal(read.design.region_index, regions)
    np.testing.assert_allclose(read.design.hydraulic_constant_N_s2_m2(), k_h, rtol=1e-12)
    _assert_same_pads(design.pads(matrix.location_index), read.pads(matrix))


def test_a_design_put_on_a_matrix_s_locations_gives_that_matrix_its_pads(tmp_path):
    """``design_for`` (how evaluate --design scores a file): a design written for the
    locations in another order, with regions shared, gives each test of the matrix the
    damper its location has in the file; in the file's own order it is the design itself."""
    matrix = load_test_matrix()
    shuffled = ("F", "C", "A", "AP", "B", "D", "UT", "R")
    fractions = default_knot_fractions(5)
    areas = np.outer([1.0, 0.9, 0.8, 0.7], 6e-5 * np.exp(-fractions))
    design = DamperDesign.from_knot_areas(
        fractions,
        areas,
        DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2,
        np.linspace(0.036, 0.039, 8),
        (0.035, 0.040),
        [3, 0, 1, 1, 2, 0, 3, 2],
    )
    path = tmp_path / "design.json"
    write_design(path, design_record(design, shuffled), {}, {})
    read = read_design(path)
    placed = read.design_for(matrix.location_names)
    _assert_same_pads(read.pads(matrix), placed.pads(matrix.location_index))
    assert read.design_for(shuffled) is read.design
    stroke_of = dict(zip(shuffled, np.asarray(design.max_stroke_m())))
    np.testing.assert_allclose(placed.max_stroke_m(), [stroke_of[n] for n in matrix.location_names], rtol=1e-12)


def test_starting_design_checks_the_new_bounds(tmp_path):
    matrix = load_test_matrix()
    path = tmp_path / "design.json"
    write_design(path, design_record(_per_region_design(), matrix.location_names), {}, {})
    with pytest.raises(InputError, match="starting design .* strictly inside the bounds"):
        read_design(path).starting_design(matrix.location_names, (0.030, 0.036))
    with pytest.raises(InputError, match="has locations A, AP, .* not drop"):
        read_design(path).starting_design(("drop",), (0.035, 0.040))


@pytest.mark.parametrize(
    "content, fragment",
    [
        (None, "not found"),
        ("{not json", "cannot read design file"),
        (b"\xff\xfe\x00binary", "cannot read design file"),
        ("[1, 2]", "must hold a JSON object"),
        (json.dumps({"k_h": 0.002, "area_m2": [1e-5, 1e-6]}), "lacks knot_stroke_m, max_stroke_m"),
        (
            json.dumps({"knot_stroke_m": [0, 0.02], "area_m2": [1e-6, 1e-5], "k_h": 1e-6, "max_stroke_m": 0.04}),
            "strictly decrease",
        ),
        (
            json.dumps({"knot_stroke_m": [0, "x"], "area_m2": [1e-5, 1e-6], "k_h": 1e-6, "max_stroke_m": 0.04}),
            r"knot_stroke_m\[1\] must be a number",
        ),
        # Implausible values (found by experiments/fuzz_cli.py: they were computed, exit 0).
        (
            json.dumps({"knot_stroke_m": [0, 20, 40], "area_m2": [1e-5, 5e-6, 1e-6], "k_h": 1e-6, "max_stroke_m": 40}),
            r"max_stroke_m = 40 is outside \[0.002, 0.15\] m .*did you mean 0.04 m \(40 mm\)",
        ),
        (
            json.dumps({"knot_stroke_m": [0, 0.04], "area_m2": [1e-5, 1e-6], "k_h": 1e300, "max_stroke_m": 0.04}),
            r"k_h = 1e\+300 is outside \[1e-13, 10\] N s\^2 m\^2 \(physical: ",
        ),
        (
            json.dumps({"knot_stroke_m": [0, 0.04], "area_m2": [2.0, 1.0], "k_h": 1e-6, "max_stroke_m": 0.04}),
            r"area_m2\[0\] = 2 is outside \[1e-09, 0.001\] m\^2",
        ),
    ],
)
def test_unreadable_design_files_exit_2_with_one_line_in_every_command(tmp_path, capsys, content, fragment):
    path = tmp_path / "design.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(InputError, match=fragment):
        read_design(path)
    config = tmp_path / "c.toml"
    config.write_text('[scenario]\nkind = "drop"\nhead = "rigid"\nnum_samples = 256\n')
    commands = [
        ["evaluate", "--helmet", "liquid", "--design", str(path)],
        ["export-lsdyna", str(path), "-o", str(tmp_path / "x.k")],
        ["optimize", "--config", str(config), "--init", str(path), "--out", str(tmp_path / "o")],
        ["sweep", "--samples", "10", "--design", str(path), "--out", str(tmp_path / "s")],
    ]
    for argv in commands:
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        err = capsys.readouterr().err
        assert exit_.value.code == 2, argv
        assert err.startswith("helmetopt: error: ") and err.count("\n") == 1 and "Traceback" not in err, argv
        assert re.search(fragment, err), argv
    assert not (tmp_path / "o").exists()  # nothing written for a bad start


def test_design_pads_takes_a_callers_numpy_arrays_but_no_booleans():
    from helmetopt.io.design import design_pads

    record = {
        "knot_stroke_m": np.array([0.0, 0.01, 0.02, 0.04]),
        "area_m2": (4e-5, 3e-5, 2e-5, 1e-6),
        "k_h": np.float64(1.7e-6),
        "max_stroke_m": 0.04,
        "region_index": np.array([0]),
    }
    matrix = load_test_matrix()
    twin = {**record, "knot_stroke_m": [0.0, 0.01, 0.02, 0.04], "k_h": 1.7e-6, "region_index": [0]}
    json_pads = design_pads(json.loads(json.dumps(twin)), matrix)
    _assert_same_pads(json_pads, design_pads(record, matrix))
    with pytest.raises(InputError, match="k_h must be a number, got true"):
        design_pads({**record, "k_h": np.bool_(True)}, matrix)
