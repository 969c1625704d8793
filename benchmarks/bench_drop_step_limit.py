"""Cost of a drop design gradient against the solver's step limit.

Run: ``python benchmarks/bench_drop_step_limit.py`` (writes
benchmarks/out/bench_drop_step_limit.json). The problem is the closed-form check's
(:func:`helmetopt.optimize.closed_form_check.closed_form_settings`: rigid head at 5.5/7.4/9.3 m/s, 10
knots, 256 samples, the reporting tolerances); the timed call is the optimisation step's
merit value and gradient (:func:`helmetopt.optimize.loop._merit` under
``eqx.filter_value_and_grad``), compiled once per step limit and timed warm, the limits
interleaved over rounds. The reverse pass carries dense-output buffers as long as the
limit, so the limit, not the steps taken (176 per impact here), sets the cost; the two
limits give the same numbers, which the JSON records as their largest difference.
"""

import time

import equinox as eqx
import jax
import jax.flatten_util
import numpy as np
from _common import best_time_s, write

import helmetopt  # noqa: F401
import helmetopt.optimize.batches as batches
from helmetopt.optimize import loop
from helmetopt.optimize.closed_form_check import closed_form_settings
from helmetopt.optimize.constraints import DesignConstraints
from helmetopt.optimize.problem import build_problem

LIMITS = (65536, 4096)
ROUNDS = 3


def main():
    problem = build_problem(closed_form_settings(knots=10, iterations=1, num_samples=256))
    trainable, frozen = eqx.partition(problem.design, problem.spec)
    constraints = DesignConstraints()
    multipliers, penalty = loop.merit_inputs(np.zeros(0), 1.0)
    original = batches.TRAINING_DROP_SETTINGS
    calls, compile_s, values = {}, {}, {}
    for limit in LIMITS:
        batches.TRAINING_DROP_SETTINGS = original._replace(max_steps=limit)
        value_and_grad = eqx.filter_value_and_grad(loop._merit, has_aux=True)
        arguments = (frozen, problem.objective, constraints, multipliers, penalty, problem.batch)
        call = eqx.filter_jit(lambda t, f=value_and_grad: f(t, *arguments))
        start = time.perf_counter()
        (merit, _), grad = jax.block_until_ready(call(trainable))
        compile_s[limit] = time.perf_counter() - start
        calls[limit] = call
        values[limit] = np.r_[float(merit), np.asarray(jax.flatten_util.ravel_pytree(grad)[0])]
    batches.TRAINING_DROP_SETTINGS = original
    rounds = {limit: [] for limit in LIMITS}
    for _ in range(ROUNDS):
        for limit in LIMITS:
            rounds[limit].append(best_time_s(calls[limit], trainable, repeats=5))
    best = {limit: min(times) for limit, times in rounds.items()}
    payload = {
        "problem": "closed-form check: rigid head, 5.5/7.4/9.3 m/s, 10 knots, 256 samples, rtol 1e-9",
        "call": "merit value and gradient (the optimisation step's program)",
        "first_call_s": {str(k): v for k, v in compile_s.items()},
        "warm_call_s_per_round": {str(k): v for k, v in rounds.items()},
        "best_warm_call_s": {str(k): v for k, v in best.items()},
        "speedup": best[LIMITS[0]] / best[LIMITS[1]],
        "max_abs_difference": float(np.max(np.abs(values[LIMITS[0]] - values[LIMITS[1]]))),
        "max_abs_value": float(np.max(np.abs(values[LIMITS[0]]))),
    }
    path = write("bench_drop_step_limit", payload)
    print(path)
    for limit in LIMITS:
        print(f"max_steps {limit:6d}: warm {best[limit] * 1e3:.1f} ms per value and gradient")
    print(f"speedup {payload['speedup']:.2f}, largest difference {payload['max_abs_difference']:.3g}")


if __name__ == "__main__":
    main()
