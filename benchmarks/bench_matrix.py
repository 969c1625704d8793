"""24-test matrix: forward and value+grad, fixed-step solver vs naive Diffrax vs scipy.

Run: ``python benchmarks/bench_matrix.py [--host-devices N]`` (writes
benchmarks/out/bench_matrix_<N>dev.json; with N > 1 emulated CPU devices the 24 tests
are split over them).

- scipy: ``solve_ivp`` (RK45, rtol 1e-8, atol 1e-10) test by test, on the same linear
  system and contact forces (the right-hand side is NumPy matrices plus the jitted
  contact-force law, one ~10 us dispatch per evaluation); trajectories only, no metrics, which
  flatters the baseline. Its loops are interleaved with the fixed-step forward
  (:data:`SCIPY_ROUNDS` rounds), so that a shared machine's slow spells hit both; the
  JSON keeps every round's pair and ratio as well as the best of each.
- naive Diffrax: ``ImpactorSolver()`` (Tsit5, PID, rtol 1e-7), vmapped, with metrics.
- fixed: ``BATCH_SOLVER`` (helmetopt's default, exponential DIRK, 50 us steps), vmapped,
  with metrics;
- fixed_reporting: ``REPORTING_SOLVER`` (12.5 us steps), the same way.
"Forward" returns the reported metrics (every :class:`MatrixMetrics` field but the
``smooth_*`` stand-ins, which only objectives use and XLA then never computes: the
sweep's path); "forward with smooth" returns all of them. Value+grad is that of the
mean smooth DAMAGE over the 24 tests, with respect to the liquid helmet's damper
parameters. For equal resources run it on one core (``taskset -c 1``): scipy uses one.
"""

import _host_devices  # noqa: F401, I001  (first: the device count is fixed when JAX starts)

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

import helmetopt  # noqa: F401
from _common import best_time_s, first_call_s, scipy_rk45_loop, write
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.solvers import ImpactorSolver, LinearContactSystem
from helmetopt.scenarios.matrix import (
    BATCH_SOLVER,
    REPORTING_SOLVER,
    MatrixMetrics,
    evaluate_matrix,
    impactor_for_test,
    load_test_matrix,
    pad_for_test,
)

REPORTED = tuple(name for name in MatrixMetrics.__dataclass_fields__ if not name.startswith("smooth_"))

SCIPY_ROUNDS = 5
"""Rounds of (one scipy loop, best of ``ROUND_CALLS`` fixed-step forwards), interleaved so
that both see the same state of a shared machine."""
ROUND_CALLS = 10


def scipy_loop(matrix, pads):
    """One run of 24 scipy solves over the 30 ms horizon (``_common.scipy_rk45_loop``)."""
    problems = []
    for index in range(matrix.num_tests):
        impactor = impactor_for_test(matrix, index, pad_for_test(pads, index))
        y0 = impactor.initial_state(matrix.speed_m_s[index])
        system, _ = LinearContactSystem.from_model(impactor, y0)
        problems.append((system, ravel_pytree(y0)[0]))
    return scipy_rk45_loop(problems, BATCH_SOLVER.horizon_s, t_eval=BATCH_SOLVER.sample_times_s())


def interleaved_rounds(run_scipy, forward, pads) -> list[dict]:
    """Per round: the scipy loop's time [s], the best fixed-step forward [s] right after
    it, and their ratio."""
    rounds = []
    for _ in range(SCIPY_ROUNDS):
        scipy_s = run_scipy()[0]
        forward_s = best_time_s(forward, pads, repeats=ROUND_CALLS)
        rounds.append({"scipy_rk45_loop_s": scipy_s, "fixed_forward_s": forward_s, "ratio": scipy_s / forward_s})
        print(rounds[-1], flush=True)
    return rounds


def main() -> None:
    matrix = load_test_matrix()
    pads = helmet_pads("liquid", matrix)
    results = {}
    forwards = {}
    for name, solver in [("fixed", BATCH_SOLVER), ("fixed_reporting", REPORTING_SOLVER), ("diffrax", ImpactorSolver())]:

        def reported(p, s=solver):
            metrics = evaluate_matrix(matrix, p, s)
            return {field: getattr(metrics, field) for field in REPORTED}

        forward = eqx.filter_jit(reported)
        forward_all = eqx.filter_jit(lambda p, s=solver: evaluate_matrix(matrix, p, s))
        objective = eqx.filter_jit(
            eqx.filter_value_and_grad(lambda p, s=solver: jnp.mean(evaluate_matrix(matrix, p, s).smooth_damage))
        )
        forwards[name] = forward
        results[name] = {
            "forward_compile_s": first_call_s(forward, pads),
            "forward_s": best_time_s(forward, pads, repeats=20),
            "forward_with_smooth_s": best_time_s(forward_all, pads, repeats=20),
            "value_and_grad_compile_s": first_call_s(objective, pads),
            "value_and_grad_s": best_time_s(objective, pads, repeats=20),
        }
        print(name, results[name], flush=True)
    rounds = interleaved_rounds(scipy_loop(matrix, pads), forwards["fixed"], pads)
    ratios = sorted(r["ratio"] for r in rounds)
    results["interleaved_rounds"] = rounds
    results["scipy_rk45_loop_s"] = min(r["scipy_rk45_loop_s"] for r in rounds)
    fixed = results["fixed"]
    fixed["forward_s"] = min([fixed["forward_s"]] + [r["fixed_forward_s"] for r in rounds])
    results["ratios"] = {
        "scipy_over_fixed_forward": results["scipy_rk45_loop_s"] / fixed["forward_s"],
        "scipy_over_fixed_forward_per_round_min": ratios[0],
        "scipy_over_fixed_forward_per_round_median": ratios[len(ratios) // 2],
        "scipy_over_fixed_forward_with_smooth": results["scipy_rk45_loop_s"] / fixed["forward_with_smooth_s"],
        "scipy_over_fixed_reporting_forward": results["scipy_rk45_loop_s"] / results["fixed_reporting"]["forward_s"],
        "diffrax_over_fixed_forward": results["diffrax"]["forward_s"] / fixed["forward_s"],
        "fixed_value_and_grad_over_forward": fixed["value_and_grad_s"] / fixed["forward_s"],
        "diffrax_value_and_grad_over_fixed": results["diffrax"]["value_and_grad_s"] / fixed["value_and_grad_s"],
    }
    path = write(f"bench_matrix_{jax.device_count()}dev", results)
    print(f"{'':28}{'fixed':>12}{'reporting':>12}{'diffrax':>12}")
    for key in [
        "forward_compile_s",
        "forward_s",
        "forward_with_smooth_s",
        "value_and_grad_compile_s",
        "value_and_grad_s",
    ]:
        print(f"{key:28}" + "".join(f"{results[name][key]:12.4f}" for name in ("fixed", "fixed_reporting", "diffrax")))
    print(
        f"scipy RK45 loop (24 tests)  {results['scipy_rk45_loop_s']:.3f} s (best of {SCIPY_ROUNDS} interleaved rounds)"
    )
    for key, value in results["ratios"].items():
        print(f"{key:40} {value:10.1f}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
