"""Batch throughput of the fixed-step solver: simulations per second vs batch size.

Run: ``python benchmarks/bench_throughput.py [--quick] [--max-batch N] [--drops-only] [--host-devices N]``
(writes benchmarks/out/bench_throughput_<N>dev.json, or bench_throughput_quick_<N>dev.json
with ``--quick``; with N > 1 emulated CPU devices each batch is split over them). Two
workloads, batch sizes 1 to 100,000:

- ``drop``: the issue's unit of work, a THIM + fluid-damper drop (A-P THIM, the
  closed-form damper of 40 mm, speeds uniform in 3-10 m/s), peaks over every step
  (:func:`helmetopt.scenarios.drop_peaks_batch`). Baselines: scipy ``solve_ivp`` with
  RK45, LSODA and Radau on the same equations, drop by drop, each at the loosest rtol
  of ``_common.RTOL_LADDER`` whose worst peak error over :data:`SCIPY_DROPS` drops is
  at most the fixed-step solver's, both measured against scipy DOP853 at rtol 1e-10,
  atol 1e-13, all peaks taken over the fixed-step solver's step ends. The scipy loops
  are interleaved with the fixed-step batch of :data:`ROUND_BATCH` drops
  (:data:`ROUNDS` rounds), and each round's ratio is against its fastest scipy method;
- ``impactor``: the NFL linear-impactor model (16 states, three contacts) on random
  impacts from the sweep's distribution, liquid helmet, with the sweep's metrics
  (HIC15, peaks, BrIC, DAMAGE, THIM displacement).

The floor quoted for comparison is issue 19's flop estimate for the drop, ~140,000
drops/s on 2 cores (benchmarks/RESULTS.md, throughput, counts the flops of a step).
``--quick`` checks that it runs: batches up to 1,000 (impactor: 100), two rounds at 1,000
drops. ``--drops-only`` leaves out the impactor rows; ``--impactor-only`` runs the impactor
rows alone (writes bench_throughput_impactor_<N>dev.json).
"""

import _host_devices  # noqa: F401, I001  (first: the device count is fixed when JAX starts)

import argparse

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import helmetopt as ho
from _baselines import scipy_ladder
from _common import SCIPY_METHODS, best_time_s, first_call_s, scipy_loop, worst_relative_error, write
from helmetopt.scenarios import DROP_BATCH_SOLVER, drop_peaks_batch
from helmetopt.scenarios.drop_fast import head_on_pad_system
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, sample_impacts
from helmetopt.scenarios.sweep import _sweep_metrics

FLOOR_SIMULATIONS_PER_S = 140_000
BATCH_SIZES = [1, 10, 100, 1000, 10_000, 100_000]
SPEED_RANGE_M_S = (3.0, 10.0)
SCIPY_DROPS = 20
PEAKS = ("max_relative_displacement_m", "max_spring_deflection_m", "peak_force_N", "stroke_used_m")
"""The drop's peak metrics (:class:`helmetopt.scenarios.drop_fast.DropPeaks`)."""
ROUNDS = 3
ROUND_BATCH = 10_000


def _drop() -> ho.DropImpact:
    head = ho.THIM.anterior_posterior()
    return ho.DropImpact(head, ho.FluidDamper.constant_force(head.total_mass_kg, 0.04))


def peak_scorer(drop: ho.DropImpact):
    """The drop's peaks from scipy's states at the fixed-step solver's step ends."""
    head = drop.head

    @jax.jit
    def score(states):
        def observe(y):
            force = drop.contact_force_N(head.skull_position_m(y), head.skull_velocity_m_s(y))
            return (
                jnp.abs(head.relative_displacement_m(y)),
                jnp.abs(head.spring_deflection_m(y)),
                force,
                head.skull_position_m(y),
            )

        return [jnp.max(leaf, axis=1) for leaf in jax.vmap(jax.vmap(observe))(states)]

    return lambda states: dict(zip(PEAKS, (np.asarray(x) for x in score(jnp.asarray(np.stack(states))))))


def scipy_baselines(drop: ho.DropImpact, speeds_m_s: np.ndarray) -> dict:
    """Each scipy method at its matched rtol (module docstring), with the accuracy of
    every side and each method's prepared loop."""
    system = head_on_pad_system(drop.head, drop.contact_force_N)
    problems = [(system, drop.head.initial_state(speed)) for speed in speeds_m_s]
    horizon_s = DROP_BATCH_SOLVER.horizon_s
    step_ends_s = np.arange(1, DROP_BATCH_SOLVER.num_steps + 1) * DROP_BATCH_SOLVER.step_s
    score = peak_scorer(drop)
    # The tight reference: DOP853, rtol 1e-10, atol 1e-12 (ATOL_OVER_RTOL).
    reference = score(scipy_loop(problems, horizon_s, t_eval=step_ends_s, method="DOP853", rtol=1e-10)()[2])
    fixed = drop_peaks_batch(drop, jnp.asarray(speeds_m_s))
    fixed_error = worst_relative_error({name: getattr(fixed, name) for name in PEAKS}, reference)
    print(f"fixed-step worst peak error over {len(speeds_m_s)} drops: {fixed_error:.2e}", flush=True)
    baselines = {
        method: scipy_ladder(problems, horizon_s, step_ends_s, score, reference, fixed_error, method)
        for method in SCIPY_METHODS
    }
    # Timed loops: trajectories only, no t_eval (peaks left out, which flatters scipy).
    for method, baseline in baselines.items():
        baseline["loop"] = scipy_loop(problems, horizon_s, method=method, rtol=baseline["rtol"])
    return {"fixed_worst_error": fixed_error, "baselines": baselines}


def interleaved_rounds(loops: dict, evaluate, batch_size: int, rounds: int, num_drops: int) -> list[dict]:
    """Per round: each scipy method's time per drop [s], then the best of three
    fixed-step calls on ``batch_size`` drops, and the ratio of their per-drop times."""
    speeds = jnp.asarray(np.random.default_rng(batch_size).uniform(*SPEED_RANGE_M_S, batch_size))
    results = []
    for _ in range(rounds):
        scipy_s = {method: loop()[0] / num_drops for method, loop in loops.items()}
        fixed_s = best_time_s(evaluate, speeds, repeats=3) / batch_size
        fastest = min(scipy_s, key=scipy_s.get)
        results.append(
            {
                "scipy_seconds_per_drop": scipy_s,
                "fixed_seconds_per_drop": fixed_s,
                "batch": batch_size,
                "fastest_scipy": fastest,
                "ratio_fastest_scipy": scipy_s[fastest] / fixed_s,
                "ratio_rk45": scipy_s["RK45"] / fixed_s,
            }
        )
        print(results[-1], flush=True)
    return results


def drop_rows(sizes: list[int], evaluate) -> list[dict]:
    """Rows of ``evaluate(speeds)``, the jitted drop batch (compiled once per size)."""
    rows = []
    for batch_size in sizes:
        speeds = jnp.asarray(np.random.default_rng(batch_size).uniform(*SPEED_RANGE_M_S, batch_size))
        rows.append(_row("drop", batch_size, evaluate, speeds))
    return rows


def impactor_rows(sizes: list[int]) -> list[dict]:
    matrix = load_test_matrix()
    evaluate = eqx.filter_jit(_sweep_metrics)
    rows = []
    for batch_size in sizes:
        batch = sample_impacts(matrix, batch_size, batch_size, ImpactDistribution())
        rows.append(_row("impactor", batch_size, evaluate, batch, helmet_pads("liquid", batch)))
    return rows


def _impactor_sizes(max_batch: int, quick: bool) -> list[int]:
    """The impactor's batch sizes: up to ``max_batch``, and to 100 with ``--quick``."""
    return [n for n in BATCH_SIZES if n <= (min(max_batch, 100) if quick else max_batch)]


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
    parser.add_argument("--quick", action="store_true", help="check that it runs: small batches, two rounds")
    only = parser.add_mutually_exclusive_group()
    only.add_argument("--drops-only", action="store_true", help="leave out the impactor rows")
    only.add_argument(
        "--impactor-only", action="store_true", help="only the impactor rows (no drops, no scipy baselines)"
    )
    args = parser.parse_args()
    max_batch = min(args.max_batch, 1000) if args.quick else args.max_batch
    if args.impactor_only:
        rows = impactor_rows(_impactor_sizes(max_batch, args.quick))
        path = write(f"bench_throughput_impactor_{jax.device_count()}dev", {"rows": rows})
        print(f"wrote {path}")
        return
    drop = _drop()
    speeds = np.random.default_rng(0).uniform(*SPEED_RANGE_M_S, SCIPY_DROPS)
    scipy = scipy_baselines(drop, speeds)
    baselines = scipy["baselines"]
    loops = {method: baseline.pop("loop") for method, baseline in baselines.items()}
    payload = {
        "quick": args.quick,
        "floor_simulations_per_s": FLOOR_SIMULATIONS_PER_S,
        "accuracy": {
            "reference": "scipy DOP853, rtol 1e-10, atol 1e-12, at the fixed-step solver's step ends",
            "peaks": list(PEAKS),
            "drops": SCIPY_DROPS,
            "fixed_worst_error": scipy["fixed_worst_error"],
            "atol_over_rtol": 1e-2,
            **baselines,
        },
    }
    variant = ("quick_" if args.quick else "") + ("drops_" if args.drops_only else "")
    name = f"bench_throughput_{variant}{jax.device_count()}dev"
    sizes = [n for n in BATCH_SIZES if n <= max_batch]
    impactor_sizes = [] if args.drops_only else _impactor_sizes(max_batch, args.quick)
    evaluate = eqx.filter_jit(lambda s: drop_peaks_batch(drop, s))
    rows = []
    for make_rows in (lambda: drop_rows(sizes, evaluate), lambda: impactor_rows(impactor_sizes)):
        rows += make_rows()
        # Written after each workload, so a run stopped at a large batch keeps the rest.
        write(name, {"rows": rows, **payload})
    # After the rows, so that their compile times are first calls; the batch is compiled.
    rounds = interleaved_rounds(
        loops, evaluate, min(ROUND_BATCH, max_batch), 2 if args.quick else ROUNDS, num_drops=SCIPY_DROPS
    )
    scipy_s = {m: min(r["scipy_seconds_per_drop"][m] for r in rounds) for m in SCIPY_METHODS}
    fastest = min(scipy_s, key=scipy_s.get)
    per_round = sorted(r["ratio_fastest_scipy"] for r in rounds)
    payload |= {
        "interleaved_rounds": rounds,
        "scipy_seconds_per_drop": scipy_s,
        "fastest_scipy_method": fastest,
        "fastest_scipy_over_fixed_per_round_min": per_round[0],
        "fastest_scipy_over_fixed_per_round_median": per_round[len(per_round) // 2],
    }
    path = write(name, {"rows": rows, **payload})
    print(f"fixed-step worst peak error {scipy['fixed_worst_error']:.2e}")
    for method, baseline in baselines.items():
        print(
            f"scipy {method:6} rtol {baseline['rtol']:.0e}: worst peak error {baseline['worst_error']:.2e}"
            f"{'' if baseline['matched'] else ' (NOT matched)'}, {scipy_s[method] * 1e3:.2f} ms per drop"
        )
    print(f"{'workload':>9}{'batch':>8}{'s/call':>10}{'sims/s':>12}{'of floor':>10}{'x ' + fastest:>10}")
    for row in rows:
        speedup = row["simulations_per_s"] * scipy_s[fastest] if row["workload"] == "drop" else float("nan")
        print(
            f"{row['workload']:>9}{row['batch']:8d}{row['seconds']:10.4f}{row['simulations_per_s']:12.0f}"
            f"{row['fraction_of_floor']:10.2f}{speedup:10.0f}"
        )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
