"""Monte Carlo sweep: one design over many random impacts, in bounded memory.

Impacts are drawn, simulated and scored one fixed-size chunk at a time (one compiled
function for every chunk; the last is padded and its padding masked out). Only
streaming statistics survive a chunk: count, sum, sum of squares, min, max and a
fixed-bin histogram per metric, and the summed concussion risk per risk function.
They merge by addition, which is how processes of a multi-host run combine theirs.
"""

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import equinox as eqx
import jax
import numpy as np
from jax.experimental import multihost_utils

from ..metrics.risk import RISK_FUNCTIONS
from ..models.pads.base import AbstractPad
from .matrix import BATCH_SOLVER, TestMatrix, evaluate_matrix
from .result_checks import problems_text, result_problems
from .sampling import ImpactDistribution, sample_impacts

HISTOGRAM_RANGES = {
    "peak_linear_accel_g": 400.0,
    "hic15": 2000.0,
    "peak_angular_accel_rad_s2": 20000.0,
    "peak_angular_velocity_rad_s": 100.0,
    "bric": 2.0,
    "damage": 1.0,
    "max_relative_displacement_m": 0.02,
    "mps95": 1.0,
    "csdm15": 1.0,
    # A flag: its mean is the share of impacts whose strains extrapolate the network.
    "strain_out_of_distribution": 1.0,
    "strain_max_abs_feature_z": 50.0,
}
"""Upper edge of each metric's histogram (lower edge 0); larger values fall in the last
bin, and the exact maximum is kept separately."""
HISTOGRAM_BINS = 200
SWEEP_FIELDS = tuple(
    sorted(
        set(HISTOGRAM_RANGES)
        | {name for function in RISK_FUNCTIONS.values() for name in function.inputs}
        | {"bottomed_out", "solver_succeeded", "newton_residual"}
    )
)
"""The metrics a sweep keeps; the rest (smooth stand-ins for objectives) is never
computed, as XLA drops outputs nobody returns."""


SWEEP_SOLVER = BATCH_SOLVER
"""The sweep's integrator (named in its JSON output)."""


def _sweep_metrics(batch: TestMatrix, pads: AbstractPad) -> dict:
    metrics = evaluate_matrix(batch, pads, SWEEP_SOLVER)
    return {name: getattr(metrics, name) for name in SWEEP_FIELDS}


def sweep_metrics_for(pads_for: Callable[[TestMatrix], AbstractPad]) -> Callable[[TestMatrix], dict]:
    """The sweep's per-impact metrics of the design ``pads_for(batch)`` (one compiled
    function for every chunk)."""
    evaluate = eqx.filter_jit(_sweep_metrics)
    return lambda batch: evaluate(batch, pads_for(batch))


@dataclass
class StreamingStatistics:
    """Mergeable running statistics of the per-impact metrics and risks."""

    count: int = 0
    sums: dict = field(default_factory=lambda: {name: 0.0 for name in HISTOGRAM_RANGES})
    squares: dict = field(default_factory=lambda: {name: 0.0 for name in HISTOGRAM_RANGES})
    minima: dict = field(default_factory=lambda: {name: np.inf for name in HISTOGRAM_RANGES})
    maxima: dict = field(default_factory=lambda: {name: -np.inf for name in HISTOGRAM_RANGES})
    histograms: dict = field(default_factory=lambda: {name: np.zeros(HISTOGRAM_BINS) for name in HISTOGRAM_RANGES})
    risk_sums: dict = field(default_factory=lambda: {name: 0.0 for name in RISK_FUNCTIONS})
    bottomed_out: int = 0

    def add(self, metrics: dict, valid: np.ndarray) -> None:
        """Fold in one chunk's metrics (:data:`SWEEP_FIELDS`); ``valid`` masks padding."""
        self.count += int(valid.sum())
        self.bottomed_out += int(np.asarray(metrics["bottomed_out"])[valid].sum())
        for name, upper in HISTOGRAM_RANGES.items():
            values = np.asarray(metrics[name])[valid]
            self.sums[name] += float(values.sum())
            self.squares[name] += float((values**2).sum())
            self.minima[name] = min(self.minima[name], float(values.min()))
            self.maxima[name] = max(self.maxima[name], float(values.max()))
            bins = np.clip((values / upper * HISTOGRAM_BINS).astype(int), 0, HISTOGRAM_BINS - 1)
            self.histograms[name] += np.bincount(bins, minlength=HISTOGRAM_BINS)
        # Over the whole chunk, padding included (drawn impacts too), then masked: one
        # shape for every chunk, so the risk functions' array operations compile once.
        inputs = {name: np.asarray(values) for name, values in metrics.items()}
        for name, function in RISK_FUNCTIONS.items():
            self.risk_sums[name] += float(np.sum(np.asarray(function.probability(inputs))[valid]))

    def merged_across_processes(self) -> "StreamingStatistics":
        """The statistics of every process of a multi-host run, summed (a no-op alone):
        one ``process_allgather`` of every field, then the same sums, minima and maxima
        that :meth:`add` takes, so the merge does not depend on how chunks were shared."""
        if jax.process_count() == 1:
            return self
        fields = {
            "count": np.int64(self.count),
            "bottomed_out": np.int64(self.bottomed_out),
            "sums": self.sums,
            "squares": self.squares,
            "minima": self.minima,
            "maxima": self.maxima,
            "histograms": self.histograms,
            "risk_sums": self.risk_sums,
        }
        gathered = multihost_utils.process_allgather(jax.tree.map(np.asarray, fields))
        reduce = {"minima": np.min, "maxima": np.max}
        merged = {
            key: jax.tree.map(lambda stacked, r=reduce.get(key, np.sum): r(stacked, axis=0), value)
            for key, value in gathered.items()
        }
        floats = ("sums", "squares", "minima", "maxima", "risk_sums")
        scalars = {key: jax.tree.map(float, merged[key]) for key in floats}
        return StreamingStatistics(
            count=int(merged["count"]),
            bottomed_out=int(merged["bottomed_out"]),
            histograms={name: np.asarray(value) for name, value in merged["histograms"].items()},
            **scalars,
        )

    def summary(self) -> dict:
        """Mean, standard deviation, min, max and 5/50/95th percentiles (from the
        histogram, to one bin width) per metric; mean risk per impact per function."""
        metrics = {}
        for name, upper in HISTOGRAM_RANGES.items():
            mean = self.sums[name] / self.count
            variance = max(self.squares[name] / self.count - mean**2, 0.0)
            cumulative = np.cumsum(self.histograms[name]) / self.count
            edges = np.linspace(0.0, upper, HISTOGRAM_BINS + 1)
            percentiles = {
                f"p{q}": float(np.interp(q / 100, np.concatenate([[0.0], cumulative]), edges)) for q in (5, 50, 95)
            }
            metrics[name] = {
                "mean": mean,
                "sd": variance**0.5,
                "min": self.minima[name],
                "max": self.maxima[name],
                **percentiles,
                "percentile_resolution": upper / HISTOGRAM_BINS,
            }
        return {
            "samples": self.count,
            "bottomed_out_fraction": self.bottomed_out / self.count,
            "strain_out_of_distribution_fraction": self.sums["strain_out_of_distribution"] / self.count,
            "metrics": metrics,
            "mean_concussion_risk_per_impact": {name: total / self.count for name, total in self.risk_sums.items()},
            "expected_concussions_per_1000_impacts": {
                name: 1000 * total / self.count for name, total in self.risk_sums.items()
            },
        }


def run_sweep(
    matrix: TestMatrix,
    metrics_for: Callable[[TestMatrix], dict],
    num_samples: int,
    chunk_size: int = 4096,
    seed: int = 0,
    distribution: ImpactDistribution = ImpactDistribution(),
    progress: bool = True,
) -> StreamingStatistics:
    """Statistics of ``metrics_for(batch)`` (per-impact metrics with at least
    :data:`SWEEP_FIELDS`, e.g. :func:`sweep_metrics_for`) over ``num_samples`` random
    impacts of ``matrix``'s locations (:func:`sample_impacts`), by :func:`sweep_chunks`."""

    def draw(count: int, first: int) -> TestMatrix:
        return sample_impacts(matrix, count, seed, distribution, first)

    return sweep_chunks(draw, metrics_for, num_samples, chunk_size, seed, progress)


def sweep_chunks(
    draw: Callable[[int, int], object],
    metrics_for: Callable[[object], dict],
    num_samples: int,
    chunk_size: int,
    seed: int,
    progress: bool = True,
) -> StreamingStatistics:
    """Statistics of ``metrics_for(draw(chunk_size, first))`` over impacts
    ``0 .. num_samples - 1``, one chunk at a time: ``draw(count, first)`` gives impacts
    ``first .. first + count - 1`` of ``seed`` (a batch ``metrics_for`` takes; the
    planar :func:`sample_impacts` or the 3-D sampler), ``metrics_for`` their per-impact
    metrics (at least :data:`SWEEP_FIELDS`). Every chunk has ``chunk_size`` impacts, the
    last one's tail drawn past ``num_samples`` and masked out, so one compiled function
    serves them all; each chunk's metrics pass the result checks before they count.

    Impact ``i`` is impact ``i`` of ``seed``, whatever the chunk size and the number of
    processes, so those change the speed only (and a mean by the order of its
    floating-point sums: ulps). Chunks are shared round-robin among processes.
    """
    stats = StreamingStatistics()
    chunks = -(-num_samples // chunk_size)
    mine = range(jax.process_index(), chunks, jax.process_count())
    share = sum(min(chunk_size, num_samples - chunk * chunk_size) for chunk in mine)
    whose = "" if jax.process_count() == 1 else f" (process {jax.process_index()}'s share of {num_samples})"
    start = time.perf_counter()
    for done, chunk in enumerate(mine, start=1):
        size = min(chunk_size, num_samples - chunk * chunk_size)
        metrics = metrics_for(draw(chunk_size, chunk * chunk_size))
        valid = {name: np.asarray(value)[:size] for name, value in metrics.items()}
        labels = [f"impact {chunk * chunk_size + i} of seed {seed}" for i in range(size)]
        if problems := result_problems(valid, labels):
            raise RuntimeError(problems_text(problems, f"sweep chunk {chunk}"))
        stats.add(metrics, np.arange(chunk_size) < size)
        if progress:
            elapsed = time.perf_counter() - start
            rate = stats.count / elapsed
            sys.stderr.write(
                f"\rsweep: {stats.count}/{share} impacts{whose} ({100 * done / len(mine):.0f} %), "
                f"{rate:,.0f} impacts/s, {(share - stats.count) / rate:.0f} s left "
            )
    if progress:
        sys.stderr.write("\n")
    return stats.merged_across_processes()
