"""Compile time of the optimisation step, split into tracing + lowering and XLA compile.

Run: ``python benchmarks/bench_compile.py [NAME]`` (writes benchmarks/out/NAME.json,
default ``bench_compile``; benchmarks/bench_xla_emitters.py runs it under two XLA flags).
The step is :func:`helmetopt.optimize.loop._step` on the problem of the default config
(:func:`helmetopt.optimize.problem.build_problem` of ``load_config(None)``: the 24-test
matrix): :func:`~helmetopt.optimize.loop.evaluate_merit` (the augmented Lagrangian's
metrics, value and gradient over the batch), the expensive program, then the Adam update
in a small compiled call of its own. ``build_problem`` calibrates the objective with
``evaluate_merit`` itself, so it holds that program's compile; the step's lowering and
compile are timed here on a cleared cache (``jax.clear_caches()`` after
``build_problem``) so that they are cold, and ``first_run_s`` is the first step after
``build_problem`` as :func:`~helmetopt.optimize.loop.optimize` sees it (the cache kept).
``_merit_fields.plain.lower(...)`` (the program behind ``evaluate_merit``) traces the
Python and lowers the jaxpr to StableHLO;
``.compile()`` is XLA's optimisation and code generation. The persistent compilation
cache is not used here (JAX's default: off); a second ``lower`` of the same arguments
shows how much of the tracing Equinox's own cache saves within one process.
"""

import os
import sys
import time

import equinox as eqx
import jax
from _common import write

import helmetopt  # noqa: F401
from helmetopt.io.config import load_config
from helmetopt.optimize.loop import _initial_state, _merit_fields, _step, merit_inputs
from helmetopt.optimize.problem import build_problem


def step_arguments(problem, settings) -> tuple:
    """``_step``'s arguments for the first Adam iteration, as :func:`optimize` passes them."""
    _, frozen = eqx.partition(problem.design, problem.spec)
    num_constraints = problem.constraints.count(problem.batch.num_tests, problem.design.num_regions)
    state = _initial_state(problem.design, problem.spec, settings, num_constraints)
    return (
        state.trainable,
        state.opt_state,
        frozen,
        problem.objective,
        problem.constraints,
        *merit_inputs(state.multipliers, state.penalty),
        problem.training_batch,
        settings.optimizer(state.phase),
    )


def timed(function):
    start = time.perf_counter()
    value = function()
    return value, time.perf_counter() - start


def main() -> None:
    config = load_config(None)
    (problem, build_s) = timed(lambda: build_problem(config))
    args = step_arguments(problem, config.optimizer)
    result, first_run_s = timed(lambda: jax.block_until_ready(_step(*args)))
    _, warm_run_s = timed(lambda: jax.block_until_ready(_step(*args)))
    jax.clear_caches()
    merit_args = (args[0], args[2], args[3], args[4], args[5], args[6], args[7])
    # The compiled program behind evaluate_merit (its plain filter_jit: no program folder here).
    lowered, lower_s = timed(lambda: _merit_fields.plain.lower(*merit_args))
    _, relower_s = timed(lambda: _merit_fields.plain.lower(*merit_args))
    _, compile_s = timed(lowered.compile)
    text = lowered.as_text()
    payload = {
        "build_problem_s": build_s,
        "first_run_s": first_run_s,
        "to_iteration_0_s": build_s + first_run_s,
        "trace_and_lower_s": lower_s,
        "trace_and_lower_again_s": relower_s,
        "xla_compile_s": compile_s,
        "warm_step_s": warm_run_s,
        "stablehlo_chars": len(text),
        "stablehlo_lines": text.count("\n"),
        "num_tests": problem.batch.num_tests,
        "objective": float(result.objective),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }
    for key, value in payload.items():
        print(f"{key:28} {value}")
    name = sys.argv[1] if len(sys.argv) > 1 else "bench_compile"
    print(f"wrote {write(name, payload)}")


if __name__ == "__main__":
    main()
