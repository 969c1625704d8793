"""Monte Carlo sweep: sampling follows its distribution, streaming statistics equal the
batch statistics, the CLI writes its summary, and two processes under jax.distributed
give the statistics of one."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from readme_examples import run_commands, scaled_commands

from helmetopt import InputError
from helmetopt.cli import main
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, sample_impacts, with_random_impacts
from helmetopt.scenarios.sweep import HISTOGRAM_RANGES, SWEEP_SOLVER, run_sweep, sweep_metrics_for
from helmetopt.solvers import solver_from_record


def test_sampled_speeds_follow_the_truncated_log_normal():
    matrix = load_test_matrix()
    distribution = ImpactDistribution(median_speed_m_s=6.0, log_speed_sd=0.3, min_speed_m_s=4.0, max_speed_m_s=9.0)
    batch = sample_impacts(matrix, 40_000, 1, distribution)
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


def test_an_impact_depends_on_its_seed_and_index_alone():
    """Impacts 0..299 drawn at once, in chunks of 128 (the last one running past them),
    and as a robust training set are the same impacts; another seed draws others."""
    matrix = load_test_matrix()
    distribution = ImpactDistribution()
    whole = sample_impacts(matrix, 300, 31337, distribution)
    pieces = [sample_impacts(matrix, 128, 31337, distribution, first=first) for first in (0, 128, 256)]
    training = with_random_impacts(matrix, 300, 31337, distribution)
    for name in ("speed_m_s", "location_index", "eccentricity_m"):
        expected = np.asarray(getattr(whole, name))
        np.testing.assert_array_equal(np.concatenate([np.asarray(getattr(p, name)) for p in pieces])[:300], expected)
        np.testing.assert_array_equal(np.asarray(getattr(training, name))[matrix.num_tests :], expected)
    other = sample_impacts(matrix, 300, 31338, distribution)
    assert not np.any(np.asarray(other.speed_m_s) == np.asarray(whole.speed_m_s))


def _stand_in_metrics(batch) -> dict:
    """Per-impact values of every sweep field from the impact's speed and geometry, with
    no simulation: the statistics and the draw are under test (the simulation's metrics
    of one impact do not depend on its batch; the two-process test below runs it)."""
    speed = np.asarray(batch.speed_m_s)
    shape = 1.0 + np.asarray(batch.eccentricity_m) + np.asarray(batch.location_index) / 10
    metrics = {name: 0.5 * upper * (speed / 11.0) ** 2 * shape / 1.7 for name, upper in HISTOGRAM_RANGES.items()}
    return {**metrics, "bottomed_out": speed > 9.0, "solver_succeeded": np.ones(speed.shape, dtype=bool)}


@pytest.mark.slow
def test_the_chunk_changes_nothing_but_the_speed():
    """``helmetopt sweep --samples 300 --seed 31337`` in chunks of 128 and of 4096 (one
    padded chunk) gives the same statistics: impacts depend on their index, not on the
    chunk; only the order of the floating-point sums differs (1e-12 allows that)."""
    matrix = load_test_matrix()
    runs = [run_sweep(matrix, _stand_in_metrics, 300, chunk, seed=31337, progress=False) for chunk in (128, 4096)]
    reference = runs[0].summary()
    for stats in runs[1:]:
        summary = stats.summary()
        assert summary["samples"] == 300 and summary["bottomed_out_fraction"] == reference["bottomed_out_fraction"]
        for name, metric in reference["metrics"].items():
            for key, value in metric.items():
                assert summary["metrics"][name][key] == pytest.approx(value, rel=1e-12, abs=1e-300), (name, key)
        for name, risk in reference["mean_concussion_risk_per_impact"].items():
            assert summary["mean_concussion_risk_per_impact"][name] == pytest.approx(risk, rel=1e-12)
    # Not a constant: the seed moves the statistics.
    other = run_sweep(matrix, _stand_in_metrics, 300, 128, seed=0, progress=False).summary()
    assert other["metrics"]["hic15"]["mean"] != pytest.approx(reference["metrics"]["hic15"]["mean"], rel=1e-6)


@pytest.mark.slow
def test_streaming_statistics_match_one_batch_with_padding():
    matrix = load_test_matrix()
    distribution = ImpactDistribution()
    samples, chunk = 60, 24  # three chunks, the last one padded; the README sweeps' chunk (readme_examples.SIZES)
    metrics_for = sweep_metrics_for(lambda b: helmet_pads("liquid", b))
    stats = run_sweep(matrix, metrics_for, samples, chunk, seed=3, progress=False)
    # The same impacts, drawn chunk by chunk, in one batch; the statistics are under
    # test, so the per-impact metrics come from the same compiled function.
    pieces = [sample_impacts(matrix, chunk, 3, distribution, first=k * chunk) for k in range(3)]
    values = {name: [] for name in HISTOGRAM_RANGES}
    for k, piece in enumerate(pieces):
        metrics = metrics_for(piece)
        keep = slice(0, min(chunk, samples - k * chunk))
        for name in HISTOGRAM_RANGES:
            values[name].append(np.asarray(metrics[name])[keep])
    summary = stats.summary()
    assert summary["samples"] == samples
    for name in HISTOGRAM_RANGES:
        joined = np.concatenate(values[name])
        assert summary["metrics"][name]["mean"] == pytest.approx(joined.mean(), rel=1e-12)
        assert summary["metrics"][name]["sd"] == pytest.approx(joined.std(), rel=1e-9)
        assert summary["metrics"][name]["max"] == joined.max()
        width = summary["metrics"][name]["percentile_resolution"]
        # The histogram's p50 lies between the two middle order statistics, to a bin width
        # each side (sparse metrics such as MPS95 over 60 impacts leave gaps between them).
        ranked = np.sort(joined)
        lower, upper = ranked[(ranked.size - 1) // 2], ranked[ranked.size // 2]
        assert lower - 2 * width <= summary["metrics"][name]["p50"] <= upper + 2 * width, name


@pytest.mark.slow
def test_sweep_cli_writes_summary_and_histogram(tmp_path, capsys):
    out = tmp_path / "sweep"
    # The streaming test's helmet and chunk: the same compiled sweep function.
    assert main(["sweep", "--samples", "20", "--chunk", "24", "--helmet", "liquid", "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((out / "sweep_summary.json").read_text())
    assert printed["samples"] == saved["samples"] == 20
    assert (out / "sweep_histograms.png").stat().st_size > 1000
    assert 0 <= saved["mean_concussion_risk_per_impact"]["rowson2012_rotational"] <= 1
    assert printed["solver"] == saved["solver"]
    assert solver_from_record(saved["solver"]) == SWEEP_SOLVER and saved["solver"]["step_s"] == 5e-5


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


def _sweep_processes(tmp_path, *args, timeout_s=300):
    """``helmetopt sweep --processes ...`` in a fresh interpreter (its processes start
    their own JAX), with stdout, stderr and the exit code. The processes use this run's
    compilation cache (tests/conftest.py), so they load what this process compiled."""
    import jax

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    if jax.config.jax_compilation_cache_dir is not None:
        env.update(HELMETOPT_NO_CACHE="0", HELMETOPT_CACHE_DIR=jax.config.jax_compilation_cache_dir)
    command = [sys.executable, "-m", "helmetopt", "sweep", *args]
    return subprocess.run(command, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=timeout_s)


@pytest.mark.slow
def test_two_processes_merge_to_the_single_process_statistics(tmp_path, monkeypatch, capsys):
    """The README's sweeps at the tests' size (readme_examples.SIZES: two chunks of 24):
    ``--helmet liquid`` in this process, then ``--processes 2`` with the same defaults
    (helmet liquid, seed 0) and no ``--chunk``, which must choose one that gives each
    process a chunk (24, so the compiled sweep is shared) and give the statistics."""
    monkeypatch.chdir(tmp_path)
    (printed,) = run_commands("helmetopt sweep --samples 100000 --helmet liquid", capsys)
    single = json.loads((tmp_path / "results" / "sweep" / "sweep_summary.json").read_text())
    assert printed.startswith(f"sweep: {single['samples']} impacts, helmet liquid")
    ((_, *words),) = scaled_commands("helmetopt sweep --samples 1000000 --processes 2")
    at = words.index("--chunk")
    words = words[:at] + words[at + 2 :]
    (tmp_path / "two").mkdir()
    result = _sweep_processes(tmp_path / "two", *words)
    assert result.returncode == 0, result.stderr
    # stdout is process 0's result alone (Gloo's banner goes to stderr).
    assert result.stdout.startswith(f"sweep: {single['samples']} impacts, helmet liquid")
    merged = json.loads((tmp_path / "two" / "results" / "sweep" / "sweep_summary.json").read_text())
    assert merged["processes"] == 2 and single["processes"] == 1
    assert (merged["samples"], merged["chunk"], merged["seed"]) == (single["samples"], single["chunk"], single["seed"])
    assert -(-merged["samples"] // merged["chunk"]) == 2  # one chunk per process
    # Each process evaluates whole chunks of the same impacts (each drawn from its own
    # index), run by the same compiled function as one process would, so every per-impact value
    # is the same; only the order of the floating-point sums differs (each process adds
    # its chunks, then the processes' sums are added), which moves a mean or risk by a
    # few ulps: 1e-12 relative allows that and nothing else. Counts, histograms (hence
    # the percentiles), minima and maxima do not depend on the order at all.
    assert merged["bottomed_out_fraction"] == single["bottomed_out_fraction"]
    for name, stats in single["metrics"].items():
        for key in ("min", "max", "p5", "p50", "p95"):
            assert merged["metrics"][name][key] == stats[key], (name, key)
        assert merged["metrics"][name]["mean"] == pytest.approx(stats["mean"], rel=1e-12, abs=0)
        # sd = sqrt(E[x^2] - mean^2): the cancellation can amplify the sums' round-off.
        assert merged["metrics"][name]["sd"] == pytest.approx(stats["sd"], rel=1e-9, abs=0)
    for name, risk in single["mean_concussion_risk_per_impact"].items():
        assert merged["mean_concussion_risk_per_impact"][name] == pytest.approx(risk, rel=1e-12, abs=0)


@pytest.mark.slow
def test_a_failing_process_stops_the_others_with_one_line(tmp_path):
    from helmetopt.cli._lock import hold_output_folder

    start = time.perf_counter()
    with hold_output_folder(tmp_path / "out"):  # process 0 cannot take the folder; process 1 would wait for it
        result = _sweep_processes(tmp_path, "--processes", "2", "--samples", "32", "--chunk", "16", "--out", "out")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("helmetopt: error: process 0 of 2: ")
    assert f"in use by PID {os.getpid()}" in lines[0]
    assert result.stdout == ""
    # Process 1 was stopped, not left to time out in the merge (jax's heartbeat: 100 s).
    assert time.perf_counter() - start < 90


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--processes", "4", "--samples", "16", "--chunk", "8"], "needs at least 4 chunks"),
        (["--processes", "2", "--distributed", "--samples", "16"], "leave out --distributed"),
        (["--processes", "0", "--samples", "16"], "count must be > 0"),
        (["--processes", "65", "--samples", "16"], "expected 1..64 local processes"),
    ],
)
def test_processes_bad_input_is_one_line_before_any_process_starts(args, needle, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", *args])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "env,needle",
    [
        ({"JAX_NUM_PROCESSES": "two", "JAX_PROCESS_ID": "0"}, "$JAX_NUM_PROCESSES must be a whole number, got 'two'"),
        ({"JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "2"}, "$JAX_PROCESS_ID must be in 0..1, got 2"),
        ({"JAX_NUM_PROCESSES": "0", "JAX_PROCESS_ID": "0"}, "$JAX_NUM_PROCESSES must be at least 1, got 0"),
    ],
)
def test_bad_process_variables_are_refused_before_jax_is_asked(env, needle, monkeypatch):
    from helmetopt.parallel import initialize_distributed

    for name, value in env.items():
        monkeypatch.setenv(name, value)
    with pytest.raises(InputError) as error:
        initialize_distributed()
    assert needle in str(error.value)
