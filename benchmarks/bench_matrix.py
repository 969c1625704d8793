"""24-test matrix: forward and value+grad, fixed-step solver vs naive Diffrax vs scipy.

Run: ``python benchmarks/bench_matrix.py [--quick] [--host-devices N]`` (writes
benchmarks/out/bench_matrix_<N>dev.json, or bench_matrix_quick_<N>dev.json with
``--quick``; with N > 1 emulated CPU devices the 24 tests are split over them).

- Accuracy first: the worst relative error of the peak metrics (``bench_accuracy.METRICS``)
  over the 24 tests, liquid helmet, against the rtol 1e-10 Tsit5 reference on the same
  sample times (``bench_accuracy.same_grid_reference``), for the fixed-step solver and
  for every baseline. Each baseline gets the loosest tolerance of
  ``_common.RTOL_LADDER`` whose worst error is at most the fixed-step solver's.
- scipy: ``solve_ivp`` with RK45, LSODA and Radau (``_common.SCIPY_METHODS``), each at
  its matched tolerance, test by test, on the same linear system and contact forces (the
  right-hand side is NumPy matrices plus the jitted contact-force law, one ~10 us
  dispatch per evaluation; LSODA and Radau estimate the Jacobian by finite
  differences); timed on trajectories only, no metrics, which flatters the baselines.
  Their loops are interleaved with the fixed-step forward (:data:`SCIPY_ROUNDS`
  rounds: each method's loop, then the best of ``ROUND_CALLS`` forwards), so that a
  shared machine's slow spells hit every side; the JSON keeps every round and its ratio
  against the round's fastest scipy method.
- naive Diffrax: ``Tsit5Solver()`` (Tsit5, PID, rtol 1e-7), vmapped, with metrics;
  and Diffrax Kvaerno5 + PID (``_baselines.Kvaerno5Solver``) at its matched tolerance.
- fixed: ``BATCH_SOLVER`` (helmetopt's default, exponential DIRK, 50 us steps), vmapped,
  with metrics;
- fixed_reporting: ``REPORTING_SOLVER`` (12.5 us steps), the same way.
"Forward" returns the reported metrics (every :class:`MatrixMetrics` field but the
``smooth_*`` stand-ins, which only objectives use and XLA then never computes: the
sweep's path); "forward with smooth" returns all of them. Value+grad is that of the
mean smooth DAMAGE over the 24 tests, with respect to the liquid helmet's damper
parameters. For equal resources run it on one core (``taskset -c 1``): scipy uses one.

``--quick`` checks that the benchmark runs: the fixed-step solver only (no reporting
solver, no value+grad), the Kvaerno5 ladder cut to one rung (rtol 1e-4), two rounds of
three calls.
"""

import _host_devices  # noqa: F401, I001  (first: the device count is fixed when JAX starts)

import argparse
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

import helmetopt  # noqa: F401
from _baselines import Kvaerno5Solver, TabulatedSolver, scipy_ladder
from _common import (
    RTOL_LADDER,
    SCIPY_METHODS,
    best_time_s,
    first_call_s,
    ladder_result,
    round_record,
    worst_relative_error,
    write,
)
from bench_accuracy import METRICS, same_grid_reference
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.solvers import Tsit5Solver, LinearContactSystem
from helmetopt.scenarios.matrix import (
    BATCH_SOLVER,
    REPORTING_SOLVER,
    MatrixMetrics,
    evaluate_matrix,
    evaluate_test,
    impactor_for_test,
    load_test_matrix,
    pad_for_test,
)

REPORTED = tuple(name for name in MatrixMetrics.__dataclass_fields__ if not name.startswith("smooth_"))

SCIPY_ROUNDS = 5
"""Rounds of (each scipy method's loop, best of ``ROUND_CALLS`` fixed-step forwards),
interleaved so that every side sees the same state of a shared machine."""
ROUND_CALLS = 10
KVAERNO_LADDER = RTOL_LADDER[:-1]
"""Kvaerno5's rtols, loosest first (each a compile of its own): 1e-3 to 1e-8."""
QUICK_KVAERNO_LADDER = (1e-4,)
"""``--quick``'s one rung: loose, as the solve's time grows fast with the tolerance."""


def scipy_problems(matrix, pads) -> list:
    """Each test's flat linear contact system and initial state."""
    problems = []
    for index in range(matrix.num_tests):
        impactor = impactor_for_test(matrix, index, pad_for_test(pads, index))
        y0 = impactor.initial_state(matrix.speed_m_s[index])
        system, _ = LinearContactSystem.from_model(impactor, y0)
        problems.append((system, ravel_pytree(y0)[0]))
    return problems


def peak_metrics(metrics) -> dict:
    """The peak metrics of a :class:`MatrixMetrics` or of a dict of its fields."""
    get = metrics.get if isinstance(metrics, dict) else lambda name: getattr(metrics, name)
    return {name: np.asarray(get(name)) for name in METRICS}


def tabulated_scorer(matrix, pads):
    """Peak metrics of the 24 tests from given states at ``BATCH_SOLVER``'s sample times."""
    pad_arrays, pad_static = eqx.partition(pads, eqx.is_array)

    @eqx.filter_jit
    def score(states):
        def one(index, pad_leaves, test_states):
            solver = TabulatedSolver(test_states, BATCH_SOLVER)
            return evaluate_test(matrix, index, eqx.combine(pad_leaves, pad_static), solver)

        return jax.vmap(one)(jnp.arange(matrix.num_tests), pad_arrays, states)

    return lambda states: peak_metrics(score(jnp.asarray(np.stack(states))))


def kvaerno_ladder(matrix, pads, reference: dict, target_error: float, ladder) -> dict:
    """Kvaerno5 down ``ladder`` until its worst peak-metric error is at most the target;
    at the chosen rtol, its jitted forward (reported metrics) and that forward's first
    call [s]."""
    errors, forwards, compile_s = {}, {}, {}
    for rtol in ladder:
        forwards[rtol] = reported_forward(matrix, Kvaerno5Solver(BATCH_SOLVER, rtol))
        start = time.perf_counter()
        metrics = jax.block_until_ready(forwards[rtol](pads))
        compile_s[rtol] = time.perf_counter() - start
        succeeded = bool(np.all(np.asarray(metrics["solver_succeeded"])))
        errors[rtol] = worst_relative_error(peak_metrics(metrics), reference) if succeeded else float("inf")
        print(f"Kvaerno5 rtol {rtol:.0e}: worst peak-metric error {errors[rtol]:.2e}", flush=True)
        if errors[rtol] <= target_error:
            break
    result = ladder_result(errors, target_error)
    return {**result, "forward": forwards[result["rtol"]], "forward_compile_s": compile_s[result["rtol"]]}


def reported_forward(matrix, solver):
    def reported(p):
        metrics = evaluate_matrix(matrix, p, solver)
        return {field: getattr(metrics, field) for field in REPORTED}

    return eqx.filter_jit(reported)


def interleaved_rounds(loops: dict, forward, pads, rounds: int, calls: int) -> list[dict]:
    """Per round: each scipy method's loop time [s], the best fixed-step forward [s]
    right after them, and its ratio to the round's fastest scipy method."""
    results = []
    for _ in range(rounds):
        scipy_s = {method: loop()[0] for method, loop in loops.items()}
        forward_s = best_time_s(forward, pads, repeats=calls)
        record = round_record(scipy_s, forward_s, "fixed_forward_s")
        results.append(record | {"ratio_rk45": scipy_s["RK45"] / forward_s})
        print(results[-1], flush=True)
    return results


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="check that it runs: fewer solvers, rounds and calls")
    args = parser.parse_args()
    matrix = load_test_matrix()
    pads = helmet_pads("liquid", matrix)

    # Accuracy of every side against one reference, on the fixed-step solver's grid.
    reference = peak_metrics(eqx.filter_jit(evaluate_matrix)(matrix, pads, same_grid_reference(BATCH_SOLVER)))
    fixed_error = worst_relative_error(peak_metrics(eqx.filter_jit(evaluate_matrix)(matrix, pads)), reference)
    print(f"fixed-step worst peak-metric error: {fixed_error:.2e}", flush=True)
    problems = scipy_problems(matrix, pads)
    score = tabulated_scorer(matrix, pads)
    t_eval = BATCH_SOLVER.sample_times_s()
    baselines = {
        method: scipy_ladder(problems, BATCH_SOLVER.horizon_s, t_eval, score, reference, fixed_error, method)
        for method in SCIPY_METHODS
    }
    kvaerno_rtols = QUICK_KVAERNO_LADDER if args.quick else KVAERNO_LADDER
    kvaerno = kvaerno_ladder(matrix, pads, reference, fixed_error, kvaerno_rtols)

    results = {
        "quick": args.quick,
        "accuracy": {
            "reference": "diffrax Tsit5 + PID, rtol 1e-10, atol 1e-13, at BATCH_SOLVER's sample times",
            "metrics": list(METRICS),
            "fixed_worst_error": fixed_error,
            "atol_over_rtol": 1e-2,
            **{method: {k: v for k, v in b.items() if k != "loop"} for method, b in baselines.items()},
            "diffrax_kvaerno5": {k: v for k, v in kvaerno.items() if k != "forward"},
        },
    }
    solvers = [("fixed", BATCH_SOLVER), ("diffrax_kvaerno5", Kvaerno5Solver(BATCH_SOLVER, kvaerno["rtol"]))]
    if not args.quick:
        solvers += [("fixed_reporting", REPORTING_SOLVER), ("diffrax", Tsit5Solver())]
    forwards = {}
    for name, solver in solvers:
        # Kvaerno5's forward was compiled (and its first call timed) by its ladder.
        slow = name == "diffrax_kvaerno5"
        forward = kvaerno["forward"] if slow else reported_forward(matrix, solver)
        forwards[name] = forward
        results[name] = {
            "forward_compile_s": kvaerno["forward_compile_s"]
            if name == "diffrax_kvaerno5"
            else first_call_s(forward, pads),
            "forward_s": best_time_s(forward, pads, repeats=(1 if slow else 3) if args.quick else (3 if slow else 20)),
        }
        # Kvaerno5 is a forward baseline only: its value+grad would be a compile of minutes.
        if not args.quick and name != "diffrax_kvaerno5":
            forward_all = eqx.filter_jit(lambda p, s=solver: evaluate_matrix(matrix, p, s))
            objective = eqx.filter_jit(
                eqx.filter_value_and_grad(lambda p, s=solver: jnp.mean(evaluate_matrix(matrix, p, s).smooth_damage))
            )
            results[name] |= {
                "forward_with_smooth_s": best_time_s(forward_all, pads, repeats=20),
                "value_and_grad_compile_s": first_call_s(objective, pads),
                "value_and_grad_s": best_time_s(objective, pads, repeats=20),
            }
        print(name, results[name], flush=True)

    loops = {method: baselines[method]["loop"] for method in SCIPY_METHODS}
    rounds = interleaved_rounds(
        loops, forwards["fixed"], pads, rounds=2 if args.quick else SCIPY_ROUNDS, calls=3 if args.quick else ROUND_CALLS
    )
    results["interleaved_rounds"] = rounds
    results["scipy_loop_s"] = {m: min(r["scipy_loop_s"][m] for r in rounds) for m in SCIPY_METHODS}
    fastest = min(results["scipy_loop_s"], key=results["scipy_loop_s"].get)
    fixed = results["fixed"]
    fixed["forward_s"] = min([fixed["forward_s"]] + [r["fixed_forward_s"] for r in rounds])
    per_round = sorted(r["ratio_fastest_scipy"] for r in rounds)
    ratios = {
        "fastest_scipy_method": fastest,
        "fastest_scipy_over_fixed_forward": results["scipy_loop_s"][fastest] / fixed["forward_s"],
        "fastest_scipy_over_fixed_forward_per_round_min": per_round[0],
        "fastest_scipy_over_fixed_forward_per_round_median": per_round[len(per_round) // 2],
        **{f"scipy_{m.lower()}_over_fixed_forward": s / fixed["forward_s"] for m, s in results["scipy_loop_s"].items()},
        "diffrax_kvaerno5_over_fixed_forward": results["diffrax_kvaerno5"]["forward_s"] / fixed["forward_s"],
    }
    if not args.quick:
        ratios |= {
            "fastest_scipy_over_fixed_forward_with_smooth": results["scipy_loop_s"][fastest]
            / fixed["forward_with_smooth_s"],
            "fastest_scipy_over_fixed_reporting_forward": results["scipy_loop_s"][fastest]
            / results["fixed_reporting"]["forward_s"],
            "diffrax_over_fixed_forward": results["diffrax"]["forward_s"] / fixed["forward_s"],
            "fixed_value_and_grad_over_forward": fixed["value_and_grad_s"] / fixed["forward_s"],
            "diffrax_value_and_grad_over_fixed": results["diffrax"]["value_and_grad_s"] / fixed["value_and_grad_s"],
        }
    results["ratios"] = ratios
    path = write(f"bench_matrix_{'quick_' if args.quick else ''}{jax.device_count()}dev", results)

    print(f"worst peak-metric error vs rtol 1e-10 reference: fixed {fixed_error:.2e}")
    for method in SCIPY_METHODS:
        b = baselines[method]
        print(
            f"  scipy {method:6} rtol {b['rtol']:.0e}: {b['worst_error']:.2e}{'' if b['matched'] else ' (NOT matched)'}"
        )
    print(f"  Kvaerno5     rtol {kvaerno['rtol']:.0e}: {kvaerno['worst_error']:.2e}")
    names = [name for name, _ in solvers]
    print(f"{'':28}" + "".join(f"{name:>18}" for name in names))
    for key in results["fixed"]:
        cells = (f"{results[name][key]:18.4f}" if key in results[name] else f"{'-':>18}" for name in names)
        print(f"{key:28}" + "".join(cells))
    for method, seconds in results["scipy_loop_s"].items():
        print(f"scipy {method} loop (24 tests) {seconds:.3f} s (best of {len(rounds)} interleaved rounds)")
    for key, value in ratios.items():
        print(f"{key:48} {value if isinstance(value, str) else f'{value:10.1f}'}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
