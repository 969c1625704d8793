"""Batch throughput of the split-step solver: impacts per second vs batch size.

Run: ``python benchmarks/bench_throughput.py [--max-batch N]`` (writes
benchmarks/out/bench_throughput.json). Each batch is random impacts from the sweep's
distribution, liquid helmet, the sweep's metrics (HIC15, peaks, BrIC, DAMAGE, THIM
displacement, risks' inputs). The floor quoted for comparison is the issue's estimate
of ~50,000 simulations/s for a fixed-step explicit scheme on this CPU class.
"""

import argparse

import equinox as eqx
import numpy as np

import helmetopt  # noqa: F401
from _common import best_time_s, first_call_s, write
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, sample_impacts
from helmetopt.scenarios.sweep import _sweep_metrics

FLOOR_SIMULATIONS_PER_S = 50_000


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--max-batch", type=int, default=100_000)
    args = parser.parse_args()
    matrix = load_test_matrix()
    evaluate = eqx.filter_jit(_sweep_metrics)
    rows = []
    for batch_size in [1, 10, 100, 1000, 10_000, 100_000]:
        if batch_size > args.max_batch:
            break
        batch = sample_impacts(matrix, batch_size, np.random.default_rng(batch_size), ImpactDistribution())
        pads = helmet_pads("liquid", batch)
        compile_s = first_call_s(evaluate, batch, pads)
        seconds = best_time_s(evaluate, batch, pads, repeats=3 if batch_size < 10_000 else 1)
        rate = batch_size / seconds
        rows.append({"batch": batch_size, "compile_s": compile_s, "seconds": seconds, "simulations_per_s": rate,
                     "fraction_of_floor": rate / FLOOR_SIMULATIONS_PER_S})
        print(rows[-1], flush=True)
        # Written after every batch size, so a run stopped at a large batch keeps the rest.
        path = write("bench_throughput", {"rows": rows, "floor_simulations_per_s": FLOOR_SIMULATIONS_PER_S})
    print(f"{'batch':>8}{'s/call':>10}{'sims/s':>12}{'of floor':>10}")
    for row in rows:
        print(f"{row['batch']:8d}{row['seconds']:10.4f}{row['simulations_per_s']:12.0f}{row['fraction_of_floor']:10.2f}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
