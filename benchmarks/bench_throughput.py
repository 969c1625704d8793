"""Batch throughput of the fixed-step solver: simulations per second vs batch size.

Run: ``python benchmarks/bench_throughput.py [--max-batch N] [--host-devices N]``
(writes benchmarks/out/bench_throughput_<N>dev.json; with N > 1 emulated CPU devices
each batch is split over them). Two workloads, batch sizes 1 to 100,000:

- ``drop``: the issue's unit of work, a THIM + fluid-damper drop (A-P THIM, the
  closed-form damper of 40 mm, speeds uniform in 3-10 m/s), peaks over every step
  (:func:`helmetopt.scenarios.drop_peaks_batch`); baseline: scipy ``solve_ivp``
  (RK45, rtol 1e-8, atol 1e-10) on the same equations, drop by drop;
- ``impactor``: the NFL linear-impactor model (16 states, three contacts) on random
  impacts from the sweep's distribution, liquid helmet, with the sweep's metrics
  (HIC15, peaks, BrIC, DAMAGE, THIM displacement).

The floor quoted for comparison is the issue's estimate of ~50,000 simulations/s for a
fixed-step explicit scheme on the drop.
"""

import _host_devices  # noqa: F401, I001  (first: the device count is fixed when JAX starts)

import argparse

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import helmetopt as ho
from _common import best_time_s, first_call_s, scipy_rk45_loop, write
from helmetopt.scenarios import DROP_BATCH_SOLVER, drop_peaks_batch
from helmetopt.scenarios.drop_fast import head_on_pad_system
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, sample_impacts
from helmetopt.scenarios.sweep import _sweep_metrics

FLOOR_SIMULATIONS_PER_S = 50_000
BATCH_SIZES = [1, 10, 100, 1000, 10_000, 100_000]
SPEED_RANGE_M_S = (3.0, 10.0)
SCIPY_DROPS = 20


def _drop() -> ho.DropImpact:
    head = ho.THIM.anterior_posterior()
    return ho.DropImpact(head, ho.FluidDamper.constant_force(head.total_mass_kg, 0.04))


def scipy_drop_s(drop: ho.DropImpact, speeds_m_s: np.ndarray) -> tuple[float, float]:
    """Wall time [s] per drop of scipy RK45 over the batch solver's horizon, and the
    mean number of right-hand-side calls per drop (``_common.scipy_rk45_loop``, one run)."""
    system = head_on_pad_system(drop.head, drop.contact_force_N)
    problems = [(system, drop.head.initial_state(speed)) for speed in speeds_m_s]
    seconds, calls = scipy_rk45_loop(problems, DROP_BATCH_SOLVER.horizon_s)()
    return seconds / len(speeds_m_s), calls / len(speeds_m_s)


def drop_rows(max_batch: int) -> list[dict]:
    drop = _drop()
    evaluate = eqx.filter_jit(lambda speeds: drop_peaks_batch(drop, speeds))
    rows = []
    for batch_size in [n for n in BATCH_SIZES if n <= max_batch]:
        speeds = jnp.asarray(np.random.default_rng(batch_size).uniform(*SPEED_RANGE_M_S, batch_size))
        rows.append(_row("drop", batch_size, evaluate, speeds))
    return rows


def impactor_rows(max_batch: int) -> list[dict]:
    matrix = load_test_matrix()
    evaluate = eqx.filter_jit(_sweep_metrics)
    rows = []
    for batch_size in [n for n in BATCH_SIZES if n <= max_batch]:
        batch = sample_impacts(matrix, batch_size, np.random.default_rng(batch_size), ImpactDistribution())
        rows.append(_row("impactor", batch_size, evaluate, batch, helmet_pads("liquid", batch)))
    return rows


def _row(workload: str, batch_size: int, function, *args) -> dict:
    compile_s = first_call_s(function, *args)
    # The drop's largest batch takes seconds, the impactor's minutes: the best of five
    # for every drop row, so that one slow spell of a shared machine does not set a row.
    seconds = best_time_s(function, *args, repeats=5 if workload == "drop" or batch_size < 10_000 else 1)
    rate = batch_size / seconds
    row = {
        "workload": workload,
        "batch": batch_size,
        "compile_s": compile_s,
        "seconds": seconds,
        "simulations_per_s": rate,
        "fraction_of_floor": rate / FLOOR_SIMULATIONS_PER_S,
    }
    print(row, flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--max-batch", type=int, default=100_000)
    args = parser.parse_args()
    speeds = np.random.default_rng(0).uniform(*SPEED_RANGE_M_S, SCIPY_DROPS)
    scipy_s, scipy_calls = scipy_drop_s(_drop(), speeds)
    print(f"scipy RK45: {scipy_s * 1e3:.1f} ms and {scipy_calls:.0f} right-hand sides per drop", flush=True)
    rows = []
    for make_rows in (drop_rows, impactor_rows):
        rows += make_rows(args.max_batch)
        # Written after each workload, so a run stopped at a large batch keeps the rest.
        path = write(
            f"bench_throughput_{jax.device_count()}dev",
            {
                "rows": rows,
                "floor_simulations_per_s": FLOOR_SIMULATIONS_PER_S,
                "scipy_rk45_seconds_per_drop": scipy_s,
                "scipy_rk45_rhs_calls_per_drop": scipy_calls,
            },
        )
    print(f"{'workload':>9}{'batch':>8}{'s/call':>10}{'sims/s':>12}{'of floor':>10}{'x scipy':>10}")
    for row in rows:
        speedup = row["simulations_per_s"] * scipy_s if row["workload"] == "drop" else float("nan")
        print(
            f"{row['workload']:>9}{row['batch']:8d}{row['seconds']:10.4f}{row['simulations_per_s']:12.0f}"
            f"{row['fraction_of_floor']:10.2f}{speedup:10.0f}"
        )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
