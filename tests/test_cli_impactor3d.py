"""``evaluate --model 3d`` and ``compare --model 3d`` on a one-test user matrix: the 3-D
model behind the commands (docs/model.md section 16.7)."""

import contextlib
import csv
import io
import json

import numpy as np
import pytest
from user_matrix import user_matrix

from helmetopt.cli import main


def _run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.mark.slow
def test_evaluate_and_compare_run_the_3d_model(tmp_path):
    """Test F (front, in the mid-sagittal plane) at 9.3 m/s with the foam liner: one JSON
    object with every metric, the bottomed-out and strain flags; the J211 export is the
    record that was scored (its peak resultant rotation speed is the row's) and, the
    strike being symmetric, turns the head about the J211 y axis only; compare on the
    same program reports evaluate's numbers."""
    path = user_matrix(tmp_path, locations=("F",))
    folder = tmp_path / "kinematics"
    code, out, err = _run(
        "evaluate", "--helmet", "foam", "--model", "3d", "--matrix", str(path), "--json", "--kinematics", str(folder)
    )
    assert code == 0
    payload = json.loads(out)
    assert "3-D" in err  # progress on stderr
    assert payload["model"] == "3d" and payload["num_tests"] == 1 and payload["solver"]["name"] == "Tsit5Solver"
    (row,) = payload["tests"]
    for key in ("hic15", "bric", "damage", "mps95", "peak_angular_velocity_rad_s"):
        assert np.isfinite(row[key]) and row[key] > 0, key
    assert 0.0 <= row["csdm15"] <= 1.0
    assert isinstance(row["bottomed_out"], bool) and isinstance(row["strain_out_of_distribution"], bool)
    assert row["bottomed_out"] == (row["stroke_used_m"] > 0.040)  # F's 40 mm liner; the stop's onset is ~1 mm
    assert set(payload["expected_concussions"]) and payload["combined_metric"] > 0
    with open(payload["kinematics_files"][0], newline="") as handle:
        table = np.array([[float(v) for v in r.values()] for r in csv.DictReader(handle)])
    omega = table[:, 4:7]
    assert np.max(np.linalg.norm(omega, axis=1)) == pytest.approx(row["peak_angular_velocity_rad_s"], rel=1e-6)
    assert np.max(np.abs(omega[:, [0, 2]])) < 1e-6 * np.max(np.abs(omega[:, 1]))

    code, out, _ = _run("compare", "foam", "foam", "--model", "3d", "--matrix", str(path), "--json")
    assert code == 0
    compared = json.loads(out)
    assert compared["model"] == "3d"
    assert compared["summary"]["foam"]["mean_hic15"] == pytest.approx(row["hic15"], rel=1e-12)
