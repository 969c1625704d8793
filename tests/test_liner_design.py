"""The liner design file (helmetopt-design/2): the helmet as dampers at positions. A round
trip gives back the design; a per-location design maps onto the liner with the pads the
3-D model has always given it; the default helmet is eq. 7 for each region's stroke;
bad files are refused with one line; ``drop --damper`` drops one damper."""

import copy
import functools
import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_errors import exit_2_one_line
from test_design_file import _assert_same_pads as _assert_same_leaves
from test_schemas import _cases, put
from user_matrix import user_matrix

from helmetopt import InputError
from helmetopt.cli import main
from helmetopt.constants import HYBRID_III_HEAD_MASS_KG
from helmetopt.io.design import read_design
from helmetopt.io.liner_design import (
    LINER_SCHEMA,
    default_liner_design,
    liner_from_design_file,
    liner_from_record,
    liner_text,
    read_liner_design,
)
from helmetopt.io.results import design_record, write_design
from helmetopt.models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2
from helmetopt.models.pads.orifice import ConstantForceOrifice, default_knot_fractions, sampled_area_m2
from helmetopt.optimize.parameters import DamperDesign
from helmetopt.scenarios.impactor3d_build import (
    element_pads,
    element_share,
    impactors3d_for_matrix,
    liner_layout,
    liner_pads_from_tests,
    load_impactor3d_data,
    nearest_location,
)
from helmetopt.scenarios.impactor3d_liner import impactors3d_for_liner, liner_shear
from helmetopt.scenarios.matrix import load_test_matrix


def _per_location_file(path, regions=None, strokes=None, seed=0, closed_form=False, knots=6):
    """A per-location design file on the NFL matrix's eight locations: each its own
    region (or ``regions``), random schedules and k_h, strokes inside [35, 40] mm; with
    ``closed_form``, each location's schedule eq. 7 for the Hybrid III head at its stroke
    (a damper that stops the head short of bottoming out)."""
    rng = np.random.default_rng(seed)
    regions = np.arange(8) if regions is None else np.asarray(regions)
    count = int(regions.max()) + 1
    fractions = default_knot_fractions(knots)
    areas = np.sort(rng.uniform(2e-6, 2e-4, size=(count, knots)), axis=1)[:, ::-1]
    k_h = DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2 * rng.uniform(0.8, 1.2, size=count)
    strokes = rng.uniform(0.036, 0.039, 8) if strokes is None else np.asarray(strokes)
    if closed_form:
        areas = np.asarray(
            [
                sampled_area_m2(ConstantForceOrifice.for_head(HYBRID_III_HEAD_MASS_KG, k, d), fractions * d, d)
                for k, d in zip(k_h, strokes)
            ]
        )
    design = DamperDesign.from_knot_areas(fractions, areas, k_h, strokes, (0.035, 0.040), regions)
    write_design(path, design_record(design, load_test_matrix().location_names), {}, {})
    return path


@pytest.fixture(scope="module")
def matrix():
    return load_test_matrix()


@pytest.fixture(scope="module")
def data():
    return load_impactor3d_data()


@pytest.mark.slow
def test_a_per_location_design_gives_each_element_the_pad_the_3d_model_gave_it(tmp_path, matrix, data):
    """The old file, read as today (per-test pads onto the elements by
    liner_pads_from_tests), and the file mapped onto a liner give every element the same
    damper, and every 3-D test the same model, to 1e-12; also after the mapped liner is
    written and read back."""
    path = _per_location_file(tmp_path / "design.json")
    old = read_design(path).design_for(matrix.location_names)
    per_test = old.pads(matrix.location_index)
    today = liner_pads_from_tests(per_test, matrix, data)
    liner = read_liner_design(path)
    assert liner.mapped_from == str(path)
    _assert_same_leaves(today, liner.liner.pads())
    points, normals = liner_layout(data)
    np.testing.assert_array_equal(liner.liner.positions_m, points)
    np.testing.assert_array_equal(liner.liner.axes, normals)
    # One region per shell location an element is nearest to, named after it.
    used = sorted(set(nearest_location(matrix, data).tolist()))
    assert liner.region_names == tuple(matrix.location_names[i] for i in used)
    # Written as a liner design and read back: the same pads.
    (tmp_path / "liner.json").write_text(liner_text(liner))
    again = read_liner_design(tmp_path / "liner.json")
    _assert_same_leaves(today, again.liner.pads())
    assert again.damper_ids == liner.damper_ids and again.mapped_from == str(path)


@pytest.mark.slow
def test_the_3d_model_takes_the_liner_design_directly(tmp_path, data):
    """Every 3-D test built from a mapped liner design's elements is the model the
    per-location file gives today, leaf for leaf to 1e-12 (no solve; a user's matrix of
    two locations at one speed, so that the rule maps onto its own regions)."""
    matrix = load_test_matrix(user_matrix(tmp_path, locations=("AP", "C", "F")))
    path = _per_location_file(tmp_path / "design.json", seed=1)
    old = read_design(path)
    per_test = old.design_for(matrix.location_names).pads(matrix.location_index)
    liner = liner_from_design_file(old, matrix, data)
    assert liner.region_names == ("C", "F")  # the facemask location AP reaches the liner through the shell
    _assert_same_leaves(
        impactors3d_for_matrix(matrix, "liquid", per_test, data),
        impactors3d_for_liner(matrix, liner.liner.elements(*liner_shear(data)), "liquid", data),
    )


@pytest.mark.slow
def test_locations_sharing_a_schedule_and_a_stroke_become_one_region(tmp_path, matrix, data):
    """All eight locations on one schedule at one stroke: one region, named after the
    shell locations it serves; at their own strokes: one region per location."""
    shared = read_liner_design(_per_location_file(tmp_path / "a.json", np.zeros(8, int), np.full(8, 0.038)))
    names = [matrix.location_names[i] for i in sorted(set(nearest_location(matrix, data).tolist()))]
    assert shared.region_names == ("-".join(names),)
    per_location = read_liner_design(_per_location_file(tmp_path / "b.json", np.zeros(8, int)))
    assert per_location.region_names == tuple(names)
    _assert_same_leaves(
        liner_pads_from_tests(read_design(tmp_path / "b.json").pads(matrix), matrix, data), per_location.liner.pads()
    )


@pytest.mark.slow
def test_the_default_liner_is_eq7_for_each_region_s_stroke(matrix, data):
    """Each element's damper has its region's shell-location stroke and the liner's
    share of k_h, as today's 3-D liquid helmet's; its knot areas are eq. 7's exactly,
    and between knots its area stays within 2 % of the exact schedule's over the first
    95 % of the stroke (the monotone cubic in log area of the optimiser's start)."""
    liner = default_liner_design(matrix, data)
    pads = liner.liner.pads()
    today = element_pads("liquid", matrix, data)
    np.testing.assert_allclose(pads.max_stroke_m, today.max_stroke_m, rtol=1e-12)
    np.testing.assert_allclose(pads.hydraulic_constant_N_s2_m2, today.hydraulic_constant_N_s2_m2, rtol=1e-12)
    share = element_share(matrix, data)
    for region in liner.regions():
        stroke = region["max_stroke_m"]
        exact = ConstantForceOrifice.for_head(HYBRID_III_HEAD_MASS_KG * share, region["k_h"], stroke)
        np.testing.assert_allclose(
            region["area_m2"], sampled_area_m2(exact, np.asarray(region["knot_stroke_m"]), stroke), rtol=1e-12
        )
        np.testing.assert_allclose(region["knot_stroke_m"], default_knot_fractions(8) * stroke, rtol=1e-12)
    k = int(np.argmax(np.asarray(liner.liner.damper_region) == 0))
    stroke = float(pads.max_stroke_m[k])
    s = np.linspace(0.0, 0.95 * stroke, 200)
    pad = jax.tree.map(lambda leaf: leaf[k], pads)
    ratio = np.asarray(sampled_area_m2(pad.orifice, s, stroke)) / np.asarray(
        sampled_area_m2(jax.tree.map(lambda leaf: leaf[k], today.orifice), s, stroke)
    )
    assert np.max(np.abs(ratio - 1)) < 0.02
    # Its file reads back to the same dampers.
    _assert_same_leaves(pads, liner_from_record(json.loads(liner_text(liner))).liner.pads())


@functools.cache
def _default_text():
    return liner_text(default_liner_design())


def _record():
    return json.loads(_default_text())


@pytest.mark.parametrize("path, field, label, value", _cases(LINER_SCHEMA))
def test_every_liner_field_is_typed_and_bounded(path, field, label, value):
    """A value below its range, above it, and of the wrong type, in every field of the
    schema (of the first region and damper): refused with one line naming the field."""
    record = _record()
    target = record
    for name in path[1:]:
        target = target.setdefault(name, {})
        target = target[0] if isinstance(target, list) else target
    target[field.name] = put(field, value)
    with pytest.raises(InputError) as error:
        liner_from_record(record, "liner.json")
    assert field.name in str(error.value) and "\n" not in str(error.value), str(error.value)


def _set(path, value):
    def change(record):
        *outer, last = path
        target = record
        for key in outer:
            target = target[key]
        target[last] = value
        return record

    return change


def _rename(path, new):
    def change(record):
        *outer, last = path
        target = record
        for key in outer:
            target = target[key]
        target[new] = target.pop(last)
        return record

    return change


@pytest.mark.parametrize(
    "change, fragment",
    [
        (_rename(("regions", 0, "k_h"), "kh"), "key 'kh' is unknown; did you mean 'k_h'?"),
        (_rename(("dampers", 2, "axis"), "axes"), "key 'axes' is unknown; did you mean 'axis'?"),
        (_rename(("dampers",), "damper"), "did you mean 'dampers'?"),
        (_set(("regions", 1, "max_stroke_m"), 38.0), "did you mean 0.038 m (38 mm)?"),
        (_set(("regions", 0, "area_m2", 2), "big"), "area_m2[2] must be a number"),
        (_set(("dampers", 0, "position_m"), [0.1, 0.0]), "position_m must hold 3 to 3 entries"),
        (_set(("dampers", 0, "position_m", 0), 1.5), "position_m[0] = 1.5 is outside [-0.3, 0.3] m"),
        (_set(("dampers", 3, "axis"), [0.6, 0.6, 0.0]), "has length 0.848528; give a unit vector"),
        (_set(("dampers", 3, "axis"), [-1.0, 0.0, 0.0]), "points into the head"),
        (_set(("dampers", 3, "region"), "Cc"), "names region 'Cc'; did you mean 'C'?"),
        (_set(("dampers", 0, "region"), "R"), "region 'F'"),  # placeholder, replaced below
        (_set(("dampers", 1, "id"), "M000_25"), "damper id 'M000_25' is given more than once"),
        (_set(("dampers", 1, "id"), "bad id"), "must be a name of 1 to 32 letters"),
        (_set(("regions", 0, "area_m2", 3), 2e-4), "must strictly decrease"),
        (_set(("regions", 0, "knot_stroke_m", 1), 0.011), "same fractions"),
        (_set(("format",), "helmetopt-design/3"), "choose one of: helmetopt-design/2"),
        (_set(("stroke_bounds_m",), [0.036, 0.045]), "the bounds must hold every stroke"),
    ],
)
def test_bad_liner_files_are_refused_with_one_line(change, fragment):
    record = change(_record())
    if fragment == "region 'F'":
        # Every damper of region R moved to F: region R has none left.
        for damper in record["dampers"]:
            if damper["region"] == "R":
                damper["region"] = "F"
        fragment = "region 'R' has no damper"
    with pytest.raises(InputError) as error:
        liner_from_record(record, "liner.json")
    message = str(error.value)
    assert fragment in message and "\n" not in message, message


def test_per_location_readers_refuse_a_liner_design_saying_what_takes_it(tmp_path):
    (tmp_path / "liner.json").write_text(liner_text(default_liner_design()))
    with pytest.raises(InputError) as error:
        read_design(tmp_path / "liner.json")
    line = str(error.value)
    assert "is a liner design" in line and "evaluate, compare, sweep" in line and "\n" not in line


def test_drop_refuses_an_unknown_damper_naming_the_valid_ones(tmp_path, capsys):
    path = tmp_path / "liner.json"
    main(["liner-design", "-o", str(path)])
    capsys.readouterr()
    line = exit_2_one_line(capsys, ["drop", "--design", str(path), "--damper", "L025_5", "--speed", "5"])
    assert "no damper 'L025_5'; did you mean 'L025_05'?" in line and "M000_25, M180_25" in line
    line = exit_2_one_line(capsys, ["drop", "--design", str(path), "--speed", "5"])
    assert "has 25 dampers; choose one with --damper" in line
    line = exit_2_one_line(capsys, ["drop", "--design", str(path), "--location", "C", "--speed", "5"])
    assert "give --damper ID" in line
    line = exit_2_one_line(capsys, ["drop", "--damper", "L025_05", "--speed", "5", "--stroke", "0.04"])
    assert "give --design LINER.json" in line


@pytest.mark.slow
def test_a_mapped_damper_drops_as_its_location_s_damper_at_its_share_of_the_mass(tmp_path, capsys):
    """A rigid mass M A_e/A_engaged on a damper of k_h A_e/A_engaged decelerates as M on
    the location's damper (F/m is unchanged): ``drop --damper`` of the mapped liner, at
    its default mass, gives ``drop --location``'s peak acceleration, stroke and duration."""
    # 8 knots, as the default liner's: the drop program the guide's liner drops compile.
    path = _per_location_file(tmp_path / "design.json", closed_form=True, knots=8)
    liner = read_liner_design(path)
    damper = liner.damper_ids[int(np.argmax(np.asarray(liner.liner.damper_region) == 1))]
    region = liner.damper_region(damper)
    results = []
    for extra in (["--damper", damper], ["--location", region]):
        main(["drop", "--design", str(path), "--speed", "6", "--json", *extra])
        results.append(json.loads(capsys.readouterr().out))
    by_damper, by_location = results
    assert by_damper["design"]["region"] == region and by_damper["head"]["source"] == "damper"
    share = element_share(load_test_matrix(), load_impactor3d_data())
    assert by_damper["head"]["skull_mass_kg"] == pytest.approx(HYBRID_III_HEAD_MASS_KG * share, rel=1e-12)
    assert not by_location["bottomed_out"]  # the end stop does not scale with the mass
    for key in ("peak_accel_g", "stroke_used_m", "duration_s"):
        assert by_damper[key] == pytest.approx(by_location[key], rel=1e-6), key
    assert by_damper["peak_force_N"] == pytest.approx(share * by_location["peak_force_N"], rel=1e-6)


def test_liner_design_command_writes_the_default_or_maps_a_design(tmp_path, capsys):
    main(["liner-design", "-o", str(tmp_path / "liner.json"), "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert payload["num_dampers"] == 25 and sum(len(r["dampers"]) for r in payload["regions"]) == 25
    record = json.loads((tmp_path / "liner.json").read_text())
    assert record["format"] == "helmetopt-design/2" and "ASSUMED" in record["layout"]
    exit_2_one_line(capsys, ["liner-design", "-o", str(tmp_path / "liner.json")])  # exists, no --force
    old = _per_location_file(tmp_path / "design.json")
    main(["liner-design", "-o", str(tmp_path / "mapped.json"), "--from", str(old), "--json"])
    capsys.readouterr()
    mapped = copy.deepcopy(json.loads((tmp_path / "mapped.json").read_text()))
    assert mapped["mapped_from"] == str(old)


def test_a_liner_starts_a_run_with_its_bounds_and_keeps_its_dampers(matrix, data):
    """The optimiser's start from a liner: the same dampers under the run's stroke
    bounds; bounds that exclude a stroke are refused with both."""
    liner = default_liner_design(matrix, data)
    start = liner.starting_liner((0.034, 0.041))
    _assert_same_leaves(liner.liner.pads(), start.pads(), rtol=1e-12)
    assert float(start.regions.min_stroke_m) == 0.034 and float(start.regions.max_stroke_bound_m) == 0.041
    with pytest.raises(InputError, match="strictly inside the bounds"):
        liner.starting_liner((0.036, 0.041))


@pytest.mark.slow
def test_the_3d_tests_are_built_from_a_traced_liner(tmp_path, data):
    """The optimiser's path: the 3-D tests built inside a trace of the liner's region
    parameters, so that gradients reach each region's k_h through its dampers (here
    d/d log k_h of the summed element k_h: each region's k_h times its damper count)."""
    matrix = load_test_matrix(user_matrix(tmp_path, locations=("F",)))
    liner = default_liner_design(load_test_matrix(), data).liner

    def total_k_h(log_k_h):
        trained = eqx.tree_at(lambda d: d.regions.log_hydraulic_constant, liner, log_k_h)
        models = impactors3d_for_liner(matrix, trained.elements(*liner_shear(data)), "liquid", data)
        return jnp.sum(models.liner.pads.hydraulic_constant_N_s2_m2)

    gradient = jax.grad(total_k_h)(liner.regions.log_hydraulic_constant)
    counts = np.bincount(np.asarray(liner.damper_region), minlength=liner.num_regions)
    expected = matrix.num_tests * counts * np.asarray(liner.regions.hydraulic_constant_N_s2_m2())
    np.testing.assert_allclose(gradient, expected, rtol=1e-12)
