"""The 3-D model's gradient (issue 30 item 8, docs/model.md section 16.8): per solver,
the compile of the value and gradient, warm forward and value-and-gradient times, and the
gradient along one direction against central differences.

Run: ``cd benchmarks && taskset -c 1 python bench_gradient3d.py SOLVER [SOLVER ...]``
(``rk4``, ``tsit5``: the optimiser's training solvers, ``TRAINING_SOLVERS_3D``;
``tsit5:RTOL``: Tsit5 + PID at that rtol, atol 1e-3 rtol, diffrax's default
checkpoints; ``rk4:STEPS``: classical RK4 at STEPS steps a sample; the 24 tests' 301
samples over 30 ms; JSON
benchmarks/out/bench_gradient3d_SOLVERS.json, one entry per solver; the 2026-12-24 run
wrote bench_gradient3d.json).

- Objective: the mean exact DAMAGE over the 24 tests, liquid liner
  (``evaluate_impacts3d``), as ``bench_impactor3d.py``'s value and gradient: with respect
  to every float leaf of the liner's pads (the compile), and its component along the
  hydraulic constant of every element scaled together, against central differences of
  the same forward at steps 1e-4 and 1e-3.
- Times: the first call of ``jax.jit(jax.value_and_grad(objective))`` split into lowering
  and XLA compile, wall and this process's CPU seconds (a busy host inflates the wall
  time, not the CPU time); warm forward and value-and-gradient, best of 3.
"""

import resource
import sys
import time

import _common
import equinox as eqx
import jax
import jax.numpy as jnp
from bench_impactor3d import split_compile, stacked_models

from helmetopt.scenarios.impactor3d_score import TRAINING_SOLVERS_3D, evaluate_impacts3d
from helmetopt.solvers import FixedStepRK4Solver, Tsit5Solver


def solver_named(name: str):
    if name in TRAINING_SOLVERS_3D:
        return TRAINING_SOLVERS_3D[name]
    kind, value = name.split(":")
    if kind == "tsit5":
        rtol = float(value)
        return Tsit5Solver(duration_s=0.03, num_samples=301, rtol=rtol, atol=1e-3 * rtol)
    return FixedStepRK4Solver(duration_s=0.03, num_samples=301, steps_per_sample=int(value))


def measure(solver) -> dict:
    _, stacked, speeds = stacked_models(range(24))
    pad_leaves, pad_static = eqx.partition(stacked.liner.pads, eqx.is_inexact_array)

    def objective(pad_values):
        model = eqx.tree_at(lambda m: m.liner.pads, stacked, eqx.combine(pad_values, pad_static))
        return jnp.mean(evaluate_impacts3d(model, speeds, solver)["damage"])

    record = {"solver": solver.record()}
    start, cpu = time.perf_counter(), time.process_time()
    record["value_and_grad_compile"], value_and_grad = split_compile(jax.value_and_grad(objective), pad_leaves)
    value, gradient = jax.block_until_ready(value_and_grad(pad_leaves))
    record["value_and_grad_first_call_wall_s"] = time.perf_counter() - start
    record["value_and_grad_first_call_cpu_s"] = time.process_time() - cpu
    record["value_and_grad_s"] = _common.best_time_s(value_and_grad, pad_leaves, repeats=3)
    forward = jax.jit(objective)
    start, cpu = time.perf_counter(), time.process_time()
    jax.block_until_ready(forward(pad_leaves))
    record["forward_first_call_wall_s"] = time.perf_counter() - start
    record["forward_first_call_cpu_s"] = time.process_time() - cpu
    record["forward_s"] = _common.best_time_s(forward, pad_leaves, repeats=3)
    record["value_and_grad_over_forward"] = record["value_and_grad_s"] / record["forward_s"]
    # the process's high-water mark so far: one solver a process for a per-solver figure
    record["peak_resident_MiB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    leaf = pad_leaves.hydraulic_constant_N_s2_m2

    def at(scale):
        return float(forward(eqx.tree_at(lambda p: p.hydraulic_constant_N_s2_m2, pad_leaves, leaf * scale)))

    record["objective"] = float(value)
    record["autodiff_along_hydraulic_scale"] = float(jnp.sum(gradient.hydraulic_constant_N_s2_m2 * leaf))
    record["central_differences"] = {str(h): (at(1 + h) - at(1 - h)) / (2 * h) for h in (1e-4, 1e-3)}
    return record


def main() -> None:
    results = {}
    for name in sys.argv[1:]:
        results[name] = measure(solver_named(name))
        print(name, results[name], flush=True)
    label = "_".join(solver.replace(":", "-") for solver in sys.argv[1:])
    print(_common.write(f"bench_gradient3d_{label}", {"runs": results}), flush=True)


if __name__ == "__main__":
    main()
