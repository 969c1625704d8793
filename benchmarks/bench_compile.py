"""Compile time of the optimisation step, split into tracing + lowering and XLA compile.

Run: ``python benchmarks/bench_compile.py [--no-cache-check]`` (writes
benchmarks/out/bench_compile.json). The step is :func:`helmetopt.optimize.loop._step`
(the augmented Lagrangian's value and gradient over the batch, and the Adam update) on
the problem of the default config (:func:`helmetopt.optimize.problem.build_problem` of
``load_config(None)``: the 24-test matrix). ``_step.lower(...)`` traces the Python and
lowers the jaxpr to StableHLO; ``.compile()`` is XLA's optimisation and code
generation. The persistent compilation cache is not used here (JAX's default: off), so
both are cold; a second ``lower`` of the same arguments shows how much of the tracing
Equinox's own cache saves within one process.
"""

import time

import equinox as eqx
import jax
import jax.numpy as jnp
from _common import write

import helmetopt  # noqa: F401
from helmetopt.io.config import load_config
from helmetopt.optimize.loop import _initial_state, _step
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
        jnp.asarray(state.multipliers),
        jnp.asarray(state.penalty),
        problem.batch,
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
    lowered, lower_s = timed(lambda: _step.lower(*args))
    _, relower_s = timed(lambda: _step.lower(*args))
    compiled, compile_s = timed(lowered.compile)
    text = lowered.as_text()
    result, first_run_s = timed(lambda: jax.block_until_ready(compiled(*args)))
    _, warm_run_s = timed(lambda: jax.block_until_ready(compiled(*args)))
    payload = {
        "build_problem_s": build_s,
        "trace_and_lower_s": lower_s,
        "trace_and_lower_again_s": relower_s,
        "xla_compile_s": compile_s,
        "first_run_s": first_run_s,
        "warm_step_s": warm_run_s,
        "stablehlo_chars": len(text),
        "stablehlo_lines": text.count("\n"),
        "num_tests": problem.batch.num_tests,
        "objective": float(result.objective),
    }
    for key, value in payload.items():
        print(f"{key:28} {value}")
    print(f"wrote {write('bench_compile', payload)}")


if __name__ == "__main__":
    main()
