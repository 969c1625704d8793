"""Monte Carlo sweep: sampling follows its distribution, streaming statistics equal the
batch statistics, and the CLI writes its summary."""

import json

import equinox as eqx
import numpy as np
import pytest

from helmetopt.cli import main
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import evaluate_matrix, load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, sample_impacts
from helmetopt.scenarios.sweep import HISTOGRAM_RANGES, run_sweep, sweep_metrics_for


def test_sampled_speeds_follow_the_truncated_log_normal():
    matrix = load_test_matrix()
    distribution = ImpactDistribution(median_speed_m_s=6.0, log_speed_sd=0.3, min_speed_m_s=4.0, max_speed_m_s=9.0)
    batch = sample_impacts(matrix, 40_000, np.random.default_rng(1), distribution)
    speeds = np.asarray(batch.speed_m_s)
    assert speeds.min() >= 4.0 and speeds.max() <= 9.0
    # The truncation is symmetric enough in log space that the median stays near 6.0.
    assert np.median(speeds) == pytest.approx(6.0, rel=0.02)
    counts = np.bincount(np.asarray(batch.location_index), minlength=len(matrix.location_names))
    np.testing.assert_allclose(counts / counts.sum(), 1 / len(matrix.location_names), atol=0.01)
    # Each sample carries its own location's geometry.
    first = {int(i): k for k, i in reversed(list(enumerate(np.asarray(matrix.location_index))))}
    for name in ["max_stroke_m", "eccentricity_m", "facemask_fraction"]:
        expected = np.asarray(getattr(matrix, name))[[first[int(i)] for i in np.asarray(batch.location_index)]]
        np.testing.assert_array_equal(np.asarray(getattr(batch, name)), expected)


@pytest.mark.slow
def test_streaming_statistics_match_one_batch_with_padding():
    matrix = load_test_matrix()
    distribution = ImpactDistribution()
    samples, chunk = 40, 16  # three chunks, the last one padded
    stats = run_sweep(
        matrix, sweep_metrics_for(lambda b: helmet_pads("foam", b)), samples, chunk, seed=3, progress=False
    )
    # The same impacts, drawn chunk by chunk with the same generators, in one batch.
    pieces = [sample_impacts(matrix, chunk, np.random.default_rng((3, k)), distribution) for k in range(3)]
    values = {name: [] for name in HISTOGRAM_RANGES}
    for k, piece in enumerate(pieces):
        metrics = eqx.filter_jit(evaluate_matrix)(piece, helmet_pads("foam", piece))
        keep = slice(0, min(chunk, samples - k * chunk))
        for name in HISTOGRAM_RANGES:
            values[name].append(np.asarray(getattr(metrics, name))[keep])
    summary = stats.summary()
    assert summary["samples"] == samples
    for name in HISTOGRAM_RANGES:
        joined = np.concatenate(values[name])
        assert summary["metrics"][name]["mean"] == pytest.approx(joined.mean(), rel=1e-12)
        assert summary["metrics"][name]["sd"] == pytest.approx(joined.std(), rel=1e-9)
        assert summary["metrics"][name]["max"] == joined.max()
        width = summary["metrics"][name]["percentile_resolution"]
        assert abs(summary["metrics"][name]["p50"] - np.median(joined)) <= 2 * width


@pytest.mark.slow
def test_sweep_cli_writes_summary_and_histogram(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--samples", "20", "--chunk", "8", "--helmet", "beam", "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((out / "sweep_summary.json").read_text())
    assert printed["samples"] == saved["samples"] == 20
    assert (out / "sweep_histograms.png").stat().st_size > 1000
    assert 0 <= saved["mean_concussion_risk_per_impact"]["rowson2012_rotational"] <= 1
    assert (
        printed["solver"]
        == saved["solver"]
        == {"name": "ExponentialDIRKSolver", "step_s": 5e-5, "num_steps": 600, "horizon_s": pytest.approx(0.03)}
    )


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--samples", "0"], "count must be > 0"),
        (["--samples", "10", "--min-speed", "8", "--max-speed", "4"], "must be below the maximum"),
        (["--samples", "10", "--helmet", "cardboard"], "invalid choice"),
    ],
)
def test_sweep_bad_input_is_one_line(args, needle, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", *args])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
