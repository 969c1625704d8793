"""Monte Carlo sweep of the 3-D impactor (docs/model.md section 16.10): random strikes lie
on the shell within their cone, an impact depends on its seed and index alone, the
chunked sweep equals the impacts solved one by one, its memory does not grow with the
chunks, and ``helmetopt sweep --model 3d`` reports the library's statistics.

The simulated sweep is of tests/test_liner_commands.py's per-location design (eq. 7, 38 mm,
8 knots) on the liquid helmet's shell in chunks of two: the program of that file's and
tests/test_cli_impactor3d.py's two-test ``evaluate --model 3d`` (one compile for the three
files, tests/conftest.py SHARED_COMPILES)."""

import json
from pathlib import Path

import jax
import numpy as np
import pytest
from test_liner_commands import _shared_design

from helmetopt.cli import main
from helmetopt.io.design import read_design
from helmetopt.models.rigid_body import rotation_matrix
from helmetopt.scenarios import impactor3d_score
from helmetopt.scenarios.impactor3d_build import impactor3d_for_strike, liner_pads_from_tests, load_impactor3d_data
from helmetopt.scenarios.matrix import load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, draw_speeds
from helmetopt.scenarios.sampling3d import Impact3DDistribution, outer_surface, sample_impacts3d
from helmetopt.scenarios.sweep import HISTOGRAM_RANGES, SWEEP_FIELDS
from helmetopt.scenarios.sweep3d import helmet_impactor3d, run_sweep3d, struck, sweep_metrics3d_for

SEED, SAMPLES, CHUNK = 7, 3, 2
"""The simulated sweep: two chunks, the second padded (one compiled program, shared by
the fixture, the memory test and the command line)."""


@pytest.mark.slow
def test_3d_impacts_depend_on_their_seed_and_index_alone():
    """Impacts 0..299 drawn at once and in chunks of 128 (the last running past them)
    are the same impacts; their speeds are the planar sampler's impacts 0..299; another
    seed draws others."""
    distribution = Impact3DDistribution()
    whole = sample_impacts3d(300, 31337, distribution)
    pieces = [sample_impacts3d(128, 31337, distribution, first=first) for first in (0, 128, 256)]
    for name in ("speed_m_s", "direction", "strike_point_m", "mount_orientation", "skull_mass_kg"):
        joined = np.concatenate([np.asarray(getattr(piece, name)) for piece in pieces])[:300]
        np.testing.assert_array_equal(joined, np.asarray(getattr(whole, name)), err_msg=name)
    np.testing.assert_array_equal(np.asarray(whole.speed_m_s), draw_speeds(300, 31337, ImpactDistribution()))
    other = sample_impacts3d(300, 31338, distribution)
    assert not np.any(np.asarray(other.strike_point_m) == np.asarray(whole.strike_point_m))


@pytest.mark.slow
def test_3d_strikes_lie_on_the_shell_within_their_cone():
    """20,000 strikes: every point on the shell's outer ellipsoid, every travel a unit
    vector into it within 30 deg of the normal that the mounted head sends along world
    x; sin(elevation), azimuth and cos(tilt) uniform on their ranges (the solid-angle
    draw: means and quartiles within 4 standard errors)."""
    distribution = Impact3DDistribution()
    impacts = sample_impacts3d(20_000, 2, distribution)
    semi_axes, centre = outer_surface(load_impactor3d_data())
    relative = np.asarray(impacts.strike_point_m) - centre
    np.testing.assert_allclose(np.sum((relative / semi_axes) ** 2, axis=1), 1.0, atol=1e-12)
    normal = relative / semi_axes**2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    travel = np.asarray(impacts.direction)
    np.testing.assert_allclose(np.linalg.norm(travel, axis=1), 1.0, atol=1e-12)
    cos_tilt = -np.sum(travel * normal, axis=1)
    assert cos_tilt.min() >= np.cos(np.radians(30.0)) - 1e-12 and cos_tilt.max() <= 1.0 + 1e-12
    rotations = jax.vmap(rotation_matrix)(impacts.mount_orientation)
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", rotations, travel), np.tile([1.0, 0.0, 0.0], (20_000, 1)), atol=1e-12
    )
    ray = relative / np.linalg.norm(relative, axis=1, keepdims=True)
    low, high = np.sin(np.radians(-30.0)), 1.0
    uniform01 = {
        "sin elevation": (ray[:, 2] - low) / (high - low),
        "azimuth": np.mod(np.arctan2(ray[:, 1], ray[:, 0]), 2 * np.pi) / (2 * np.pi),
        "cos tilt": (1.0 - cos_tilt) / (1.0 - np.cos(np.radians(30.0))),
    }
    error = 4 * np.sqrt(1 / 12 / 20_000)
    for name, u in uniform01.items():
        assert abs(u.mean() - 0.5) < error, name
        assert abs(np.mean(u < 0.25) - 0.25) < 4 * np.sqrt(0.25 * 0.75 / 20_000), name


def _stand_in_metrics(impacts) -> dict:
    """Every sweep field from the impact's speed and strike, with no simulation: the
    draw, chunking and statistics are under test."""
    speed = np.asarray(impacts.speed_m_s)
    shape = 1.0 + np.asarray(impacts.strike_point_m)[:, 2] + 0.3 * np.asarray(impacts.direction)[:, 1]
    metrics = {name: 0.5 * upper * (speed / 11.0) ** 2 * shape / 1.7 for name, upper in HISTOGRAM_RANGES.items()}
    return {**metrics, "bottomed_out": speed > 9.0, "solver_succeeded": np.ones(speed.shape, dtype=bool)}


@pytest.mark.slow
def test_the_3d_chunk_changes_nothing_but_the_speed():
    """The 3-D sweep's draw in chunks of 2 (seven chunks, the last padded) and of 5 gives
    the same statistics (1e-12: the order of the sums); another seed others."""
    runs = [run_sweep3d(_stand_in_metrics, 13, chunk, seed=4, progress=False).summary() for chunk in (2, 5)]
    for name, metric in runs[0]["metrics"].items():
        for key, value in metric.items():
            assert runs[1]["metrics"][name][key] == pytest.approx(value, rel=1e-12, abs=1e-300), (name, key)
    assert runs[0]["samples"] == runs[1]["samples"] == 13
    other = run_sweep3d(_stand_in_metrics, 13, 2, seed=5, progress=False).summary()
    assert other["metrics"]["hic15"]["mean"] != pytest.approx(runs[0]["metrics"]["hic15"]["mean"], rel=1e-6)


@pytest.fixture(scope="module")
def design_sweep(tmp_path_factory):
    """The design's sweep (module docstring): the NFL matrix, the design file, its
    per-test pads, the compiled chunk metrics and the sweep's statistics."""
    matrix = load_test_matrix()
    design_file = _shared_design(tmp_path_factory.mktemp("sweep3d") / "design.json")
    pads = read_design(design_file).pads(matrix)
    metrics_for = sweep_metrics3d_for(helmet_impactor3d(matrix, "liquid", pads))
    stats = run_sweep3d(metrics_for, SAMPLES, CHUNK, seed=SEED, progress=False)
    return matrix, design_file, pads, metrics_for, stats


@pytest.mark.slow
def test_the_3d_sweep_equals_its_impacts_solved_one_by_one(design_sweep):
    """Three impacts swept in chunks of 2 (the second padded, vmapped, the strike put
    into one model of the helmet) against each built by the 3-D builder on its own
    (``impactor3d_for_strike``: its own THIM and mounted orientation, the design's
    dampers on the liner elements of their regions) and solved in a
    chunk of its own (the impact twice, on its own model: the sweep's compiled program,
    so no second 3-D program compiles; impacts 0 and 1 shared a chunk in the sweep, so
    lanes that leaked into each other would show): count, bottomed-out count, mean, min
    and max of every metric to 1e-9. The builder's strike (travel, struck point, mount,
    skull mass, no facemask) is the sampler's (1e-12), so the program's own strike of
    the built model (:func:`struck`) changes nothing of it."""
    matrix, _, pads, _, stats = design_sweep
    impacts = sample_impacts3d(SAMPLES, SEED, Impact3DDistribution())
    data = load_impactor3d_data()
    liner_pads = liner_pads_from_tests(pads, matrix, data)
    alone = []
    for i in range(SAMPLES):
        direction, point = np.asarray(impacts.direction[i]), np.asarray(impacts.strike_point_m[i])
        model = impactor3d_for_strike(matrix, "liquid", direction, point, 0.0, data, liner_pads)
        twice = jax.tree.map(lambda leaf: leaf[np.array([i] * CHUNK)], impacts)
        for built, put in zip(
            jax.tree.leaves(model), jax.tree.leaves(struck(model, jax.tree.map(lambda a: a[i], impacts)))
        ):
            np.testing.assert_allclose(np.asarray(put), np.asarray(built), rtol=1e-12, atol=1e-15)
        metrics = sweep_metrics3d_for(model)(twice)
        alone.append({name: float(np.asarray(metrics[name])[0]) for name in SWEEP_FIELDS})
    assert all(a["solver_succeeded"] for a in alone)
    assert stats.count == SAMPLES and stats.bottomed_out == sum(a["bottomed_out"] for a in alone)
    for name in HISTOGRAM_RANGES:
        values = np.array([a[name] for a in alone])
        assert stats.sums[name] / SAMPLES == pytest.approx(values.mean(), rel=1e-9, abs=1e-12), name
        assert stats.minima[name] == pytest.approx(values.min(), rel=1e-9, abs=1e-12), name
        assert stats.maxima[name] == pytest.approx(values.max(), rel=1e-9, abs=1e-12), name
    # Not a degenerate record: the strikes turn the head.
    assert stats.minima["peak_angular_velocity_rad_s"] > 1.0


def _resident_MiB() -> float:
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * 4096 / 2**20


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="reads the resident set from /proc")
def test_the_3d_sweeps_memory_does_not_grow_with_its_chunks(design_sweep):
    """Six chunks of the compiled sweep (12 impacts): the resident memory after the
    sixth is within 16 MiB of that after the second (a chunk's trajectories are freed,
    nothing compiles again; a second compile of the program alone takes far more)."""
    _, _, _, metrics_for, _ = design_sweep
    resident = []

    def measured(impacts):
        metrics = metrics_for(impacts)
        jax.block_until_ready(metrics)
        resident.append(_resident_MiB())
        return metrics

    run_sweep3d(measured, 6 * CHUNK, CHUNK, seed=SEED + 1, progress=False)
    assert len(resident) == 6
    assert resident[-1] - resident[1] < 16.0, resident


@pytest.mark.slow
def test_sweep_cli_model_3d_reports_the_library_statistics(design_sweep, tmp_path, capsys):
    """``sweep --model 3d --design FILE``: the library's sweep of the design's dampers
    in the liquid helmet's shell, its summary printed and saved (1e-12)."""
    _, design_file, _, _, stats = design_sweep
    out = tmp_path / "sweep3d"
    args = ["sweep", "--model", "3d", "--samples", str(SAMPLES), "--chunk", str(CHUNK), "--seed", str(SEED)]
    assert main([*args, "--helmet", "liquid", "--design", str(design_file), "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((out / "sweep_summary.json").read_text())
    assert printed["model"] == saved["model"] == "3d" and printed["samples"] == SAMPLES
    assert printed["solver"] == impactor3d_score.SOLVER_3D.record()
    assert "strike_points" in printed["distribution"]
    expected = stats.summary()
    for name in HISTOGRAM_RANGES:
        assert printed["metrics"][name]["mean"] == pytest.approx(expected["metrics"][name]["mean"], rel=1e-12), name
    assert (out / "sweep_histograms.png").stat().st_size > 1000
