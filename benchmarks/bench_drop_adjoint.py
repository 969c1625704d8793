"""The drop study's reverse pass: every step's loop state kept, or diffrax's default.

The optimiser differentiates each training drop (``TRAINING_DROP_SETTINGS``: Tsit5 with
a PID controller, at most 4096 steps per segment) through diffrax's
``RecursiveCheckpointAdjoint``. Its default keeps about sqrt(2 max_steps) loop states (90) and
recomputes the steps between them in the backward pass; ``checkpoints = max_steps``
keeps every step's (``helmetopt.solvers.adaptive.FULL_CHECKPOINT_MAX_STEPS``). Both are
timed on a drop study's own optimisation step (``helmetopt.optimize.loop``'s compiled
evaluation, value and gradient), for two studies (:data:`STUDIES`): tracing and
lowering, XLA's compile (wall and CPU seconds of this process), XLA's temporary buffer
size and the warm call (best of 20), the variants alternating for 2 rounds. They must
agree to round-off (:data:`TOLERANCE`) in the value and every gradient leaf.
JSON: benchmarks/out/bench_drop_adjoint.json.
Run: ``python benchmarks/bench_drop_adjoint.py``.
"""

import time

import equinox as eqx
import jax
import numpy as np
from _common import best_time_s, speed_probe, write

import helmetopt  # noqa: F401
from helmetopt.io.config import config_from_dict
from helmetopt.optimize.loop import _merit_fields, merit_inputs
from helmetopt.optimize.problem import build_problem
from helmetopt.solvers import adaptive

STUDIES = {
    "built-in drop scenario": {"scenario": {"kind": "drop"}, "objective": {"terms": {"peak_force": 1.0, "hic15": 1.0}}},
    "rigid head, 256 samples (shaped like the suite's design problem)": {
        "scenario": {"kind": "drop", "head": "rigid", "num_samples": 256, "rtol": 1e-9, "atol": 1e-12},
        "design": {"num_knots": 10},
        "objective": {"terms": {"peak_force": 1.0, "stroke": 0.1}, "aggregate": "worst"},
    },
}
"""Two drop studies: the built-in drop scenario (THIM A-P head, 1024 samples) with a
peak-force and HIC15 objective, and one shaped like tests/design_problem.py's (a rigid
head, 256 samples, tighter tolerances, 10 knots, the worst peak force and the stroke)."""

TOLERANCE = 1e-12
"""Largest relative difference allowed between the variants' values and gradient leaves:
the recomputed steps of the default may round differently in their own fusions."""

KEPT = {"default": lambda solver: None, "every_step": lambda solver: solver.max_steps}
"""The variants: the reverse pass's stored loop states, by the solver (``None``: diffrax's
default), stated outright rather than read off the library's rule, so that a change of the
rule cannot relabel them."""


def _compiled(variant: str, args):
    """The step's evaluation traced, lowered and compiled with ``variant``'s checkpoints."""
    adaptive.Tsit5Solver._checkpoints = KEPT[variant]
    step = eqx.filter_jit(lambda *a: _merit_fields.__wrapped__(*a))  # a fresh trace per call
    start = time.perf_counter()
    lowered = step.lower(*args)
    traced_s = time.perf_counter() - start
    start, cpu = time.perf_counter(), time.process_time()
    compiled = lowered.compile()
    compile_s, compile_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    memory = compiled.compiled.memory_analysis()
    temp_bytes = None if memory is None else int(memory.temp_size_in_bytes)
    return compiled, {"trace_and_lower_s": traced_s, "compile_s": compile_s, "compile_cpu_s": compile_cpu_s}, temp_bytes


def _relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-300)))


def study(table: dict) -> dict:
    """Both variants on the drop study ``table`` (a config): their records and how far apart they are."""
    problem = build_problem(config_from_dict(table))
    trainable, frozen = eqx.partition(problem.design, problem.spec)
    count = problem.constraints.count(
        problem.training_batch.num_tests, problem.design.num_regions, problem.design.num_locations
    )
    multipliers, penalty = merit_inputs(np.zeros(count), 1.0)
    args = (trainable, frozen, problem.objective, problem.constraints, multipliers, penalty, problem.training_batch)
    records, outputs = {}, {}
    original = adaptive.Tsit5Solver._checkpoints
    try:
        for _ in range(2):
            for variant in KEPT:
                compiled, times, temp_bytes = _compiled(variant, args)
                outputs[variant] = jax.block_until_ready(compiled(*args))
                run_s = best_time_s(compiled, *args, repeats=20)
                best = records.setdefault(variant, {"temp_buffer_bytes": temp_bytes, "run_s": np.inf})
                best["run_s"] = min(best["run_s"], run_s)
                for name, value in times.items():
                    best.setdefault(f"{name}_rounds", []).append(value)
    finally:
        adaptive.Tsit5Solver._checkpoints = original
    pairs = list(zip(jax.tree.leaves(outputs["default"]), jax.tree.leaves(outputs["every_step"])))
    same_bits = all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in pairs)
    relative = max(_relative_difference(np.asarray(a, float), np.asarray(b, float)) for a, b in pairs if np.size(a))
    for variant, record in records.items():
        print(
            f"{variant:10s} trace+lower {record['trace_and_lower_s_rounds']} s  compile {record['compile_s_rounds']} s "
            f"(CPU {record['compile_cpu_s_rounds']} s)  temp {record['temp_buffer_bytes']} B  "
            f"warm {1e3 * record['run_s']:.2f} ms"
        )
    print(f"same bits: {same_bits}; largest relative difference (value and gradient): {relative:.2e}")
    if relative > TOLERANCE:
        raise SystemExit(f"keeping every step moved the value or gradient by {relative:.1e} > {TOLERANCE:g} relative")
    return {"variants": records, "same_bits": same_bits, "largest_relative_difference": relative}


def main() -> None:
    results = {}
    for name, table in STUDIES.items():
        print(name)
        results[name] = study(table)
    path = write("bench_drop_adjoint", {"speed_probe": speed_probe(), "studies": results})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
