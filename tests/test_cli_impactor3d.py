"""``evaluate --model 3d`` and ``compare --model 3d`` on a two-test user matrix: the 3-D
model behind the commands (docs/model.md section 16.7)."""

import contextlib
import csv
import io
import json

import numpy as np
import pytest
from test_liner_commands import _shared_design
from user_matrix import user_matrix

from helmetopt.cli import main


def _run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.mark.slow
def test_evaluate_and_compare_run_the_3d_model(tmp_path):
    """Test F (front, in the mid-sagittal plane) at 9.3 and 7.4 m/s with a per-location
    design's dampers on the liner (tests/test_liner_commands.py's eq. 7 design, 38 mm,
    8 knots: the two-row program that file and tests/test_sweep3d.py's chunks compile,
    tests/conftest.py SHARED_COMPILES): one JSON object with every metric, the
    bottomed-out and strain flags; each J211 export is the record that was scored (its
    peak resultant rotation speed is the row's) and, the strike being symmetric, turns
    the head about the J211 y axis only; compare on the same program reports evaluate's
    numbers."""
    path = user_matrix(tmp_path, speeds="[9.3, 7.4]", locations=("F",))
    design = _shared_design(tmp_path / "design.json")
    folder = tmp_path / "kinematics"
    code, out, err = _run(
        "evaluate", "--helmet", "liquid", "--design", str(design), "--model", "3d", "--matrix", str(path), "--json",
        "--kinematics", str(folder), "--no-helmets",
    )  # fmt: skip
    assert code == 0
    payload = json.loads(out)
    assert "3-D" in err  # progress on stderr
    assert payload["model"] == "3d" and payload["num_tests"] == 2 and payload["solver"]["name"] == "Tsit5Solver"
    rows = payload["tests"]
    assert len(rows) == len(payload["kinematics_files"]) == 2
    for row, kinematics_file in zip(rows, payload["kinematics_files"]):
        for key in ("hic15", "bric", "damage", "mps95", "peak_angular_velocity_rad_s"):
            assert np.isfinite(row[key]) and row[key] > 0, key
        assert 0.0 <= row["csdm15"] <= 1.0
        assert isinstance(row["bottomed_out"], bool) and isinstance(row["strain_out_of_distribution"], bool)
        assert row["bottomed_out"] == (row["stroke_used_m"] > 0.038)  # the design's 38 mm; the stop's onset ~1 mm
        with open(kinematics_file, newline="") as handle:
            table = np.array([[float(v) for v in r.values()] for r in csv.DictReader(handle)])
        omega = table[:, 4:7]
        assert np.max(np.linalg.norm(omega, axis=1)) == pytest.approx(row["peak_angular_velocity_rad_s"], rel=1e-6)
        assert np.max(np.abs(omega[:, [0, 2]])) < 1e-6 * np.max(np.abs(omega[:, 1]))
    assert rows[0]["hic15"] > rows[1]["hic15"]  # the faster strike is the harder one
    assert set(payload["expected_concussions"]) and payload["combined_metric"] > 0

    code, out, _ = _run("compare", str(design), str(design), "--model", "3d", "--matrix", str(path), "--json")
    assert code == 0
    compared = json.loads(out)
    assert compared["model"] == "3d"
    mean_hic15 = np.mean([row["hic15"] for row in rows])
    assert compared["summary"][compared["designs"][0]]["mean_hic15"] == pytest.approx(mean_hic15, rel=1e-12)


def test_the_3d_model_refuses_a_location_it_has_no_geometry_for(tmp_path):
    """A user matrix's own location name has no 3-D strike point: one line, exit 2."""
    path = user_matrix(tmp_path, locations=("F",), edit=lambda text: text.replace('name = "F"', 'name = "Q"'))
    with pytest.raises(SystemExit) as raised, contextlib.redirect_stderr(io.StringIO()) as err:
        main(["evaluate", "--helmet", "foam", "--model", "3d", "--matrix", str(path)])
    assert raised.value.code == 2
    assert "location 'Q' has no 3-D strike geometry" in err.getvalue() and "Traceback" not in err.getvalue()


def test_a_helmet_without_a_design_is_its_own_liner_on_every_test(tmp_path):
    """``evaluate --helmet foam --model 3d``'s batched model (no design file) is every
    test's own 3-D model of that helmet (its shell and its liner, built as
    tests/test_impactor3d.py simulates them), stacked along the test axis, leaf for leaf:
    a built model, no solve (the scoring program is the design's, checked above)."""
    import jax

    from helmetopt.cli._matrix import models3d
    from helmetopt.scenarios.impactor3d_build import impactor3d_for_test, load_impactor3d_data
    from helmetopt.scenarios.matrix import load_test_matrix

    matrix = load_test_matrix(user_matrix(tmp_path, speeds="[9.3, 7.4]", locations=("F", "C")))
    batched = models3d("foam", None, matrix)
    data = load_impactor3d_data()
    for i in range(matrix.num_tests):
        one = impactor3d_for_test(matrix, i, "foam", data)
        row = jax.tree.map(lambda leaf: leaf[i], batched)
        assert jax.tree.structure(row) == jax.tree.structure(one)
        for ours, theirs in zip(jax.tree.leaves(row), jax.tree.leaves(one)):
            np.testing.assert_array_equal(np.asarray(ours), np.asarray(theirs))
