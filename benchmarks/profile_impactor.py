"""Where the NFL impactor's batch time goes: a per-step profile of the sweep's evaluation.

Run: ``python benchmarks/profile_impactor.py [--batch N] [--chunks 16,64,256]`` (prints
a table; writes benchmarks/out/profile_impactor.json). For the sweep's evaluation
(:func:`helmetopt.scenarios.sweep._sweep_metrics`, liquid helmet, random impacts of the
sweep's distribution, chunks of ``MATRIX_CHUNK``):

- the compiled step loop: kernels (XLA fusions and library calls) per step, the HLO
  instructions inside them, and XLA's cost analysis (flops, bytes) of the whole call;
- the wall time split into the per-impact setup (the system's matrices and the two
  augmented exponentials), the step loop and the metrics, by timing the setup alone,
  the setup plus the loop, and the whole evaluation on the same impacts;
- the time per step and per impact as the chunk (the vmapped width) changes.
"""

import argparse
import collections
import re
import time

import equinox as eqx
import jax
import jax.numpy as jnp
from _common import best_time_s, write
from jax.flatten_util import ravel_pytree

import helmetopt.scenarios.matrix as matrix_module
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import BATCH_SOLVER, impactor_for_test, load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, sample_impacts
from helmetopt.scenarios.sweep import _sweep_metrics
from helmetopt.solvers.exponential_dirk import LinearContactSystem
from helmetopt.solvers.matrix_exponential import augmented_exponential


def _computations(hlo_text: str) -> dict[str, list[str]]:
    """Each HLO computation's instruction lines, by name."""
    computations, current = {}, None
    for line in hlo_text.splitlines():
        if line and not line.startswith(" ") and line.endswith("{"):
            words = line.split()
            current = (words[1] if words[0] == "ENTRY" else words[0]).lstrip("%")
            computations[current] = []
        elif current is not None and line.startswith("  "):
            computations[current].append(line)
    return computations


def step_loop_profile(hlo_text: str, num_steps: int) -> dict:
    """Kernels and instructions of the ``while`` body that runs ``num_steps`` times with
    the largest carry (the solver's step scan)."""
    computations = _computations(hlo_text)
    candidates = []
    for lines in computations.values():
        for line in lines:
            if " while(" in line and f'"n":"{num_steps}"' in line.replace(" ", ""):
                candidates.append((len(line), re.search(r"body=%([\w.\-]+)", line).group(1)))
    body_name = max(candidates)[1] if candidates else None
    if body_name is None:
        return {}
    kinds, inside = collections.Counter(), 0
    for line in computations[body_name]:
        match = re.search(r"= \S+ ([\w\-]+)\(", line)
        op = match.group(1) if match else "other"
        if op == "fusion":
            library = re.search(r'"kind":"(\w+)"', line)
            op = "fusion " + re.search(r"kind=(\w+)", line).group(1) + (f" ({library.group(1)})" if library else "")
        called = re.search(r"calls=%([\w.\-]+)", line)
        if called and called.group(1) in computations:
            inside += len(computations[called.group(1)])
        kinds[op] += 1
    kernels = {k: v for k, v in kinds.items() if k.startswith("fusion") or k in ("dot", "custom-call", "copy")}
    return {
        "body": body_name,
        "kernels_per_step": sum(kernels.values()),
        "kernels": kernels,
        "instructions_in_fusions": inside,
    }


def _setup(batch, pads):
    """Per impact: the contact system and the step's propagators (what the solver builds
    before its loop)."""

    def one(index, pad):
        impactor = impactor_for_test(batch, index, pad)
        y0 = impactor.initial_state(batch.speed_m_s[index])
        system, _ = LinearContactSystem.from_model(impactor, y0)
        h = BATCH_SOLVER.step_s
        stage = augmented_exponential(system.state_matrix, system.impulse_matrix, 0.29 * h, with_phi2=False)
        full = augmented_exponential(system.state_matrix, system.impulse_matrix, h, with_phi2=True)
        return sum(jnp.sum(m) for m in stage + full)

    return _chunked(one, batch, pads)


def _setup_and_loop(batch, pads):
    """The setup and the step loop, observing one state (no metrics)."""

    def one(index, pad):
        impactor = impactor_for_test(batch, index, pad)
        y0 = impactor.initial_state(batch.speed_m_s[index])
        system, _ = LinearContactSystem.from_model(impactor, y0)
        final, samples, maxima = BATCH_SOLVER.integrate(
            system, ravel_pytree(y0)[0], lambda y, forces: {"a": y[0] + forces[0]}
        )
        return jnp.sum(final) + jnp.sum(samples["a"]) + jnp.sum(maxima["a"])

    return _chunked(one, batch, pads)


def _chunked(one, batch, pads):
    pad_arrays, pad_static = eqx.partition(pads, eqx.is_array)

    def item(inputs):
        index, leaves = inputs
        return one(index, eqx.combine(leaves, pad_static))

    return jax.lax.map(item, (jnp.arange(batch.num_tests), pad_arrays), batch_size=matrix_module.MATRIX_CHUNK)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--batch", type=int, default=2048)
    parser.add_argument("--chunks", default="16,32,64,128,256")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    matrix = load_test_matrix()
    batch = sample_impacts(matrix, args.batch, args.batch, ImpactDistribution())
    pads = helmet_pads("liquid", batch)
    arrays, static = eqx.partition((batch, pads), eqx.is_array)

    def jitted(function):
        return jax.jit(lambda leaves: function(*eqx.combine(leaves, static)))

    full = jitted(_sweep_metrics)
    compiled = full.lower(arrays).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    profile = step_loop_profile(compiled.as_text(), BATCH_SOLVER.num_steps)
    steps = BATCH_SOLVER.num_steps
    print(f"step loop: {profile}")
    print(
        f"whole call, XLA cost analysis: {cost.get('flops', 0) / args.batch:,.0f} flops and "
        f"{cost.get('bytes accessed', 0) / args.batch:,.0f} bytes per impact"
    )
    parts = {}
    for name, function in (("setup", _setup), ("setup + loop", _setup_and_loop), ("all", _sweep_metrics)):
        parts[name] = best_time_s(jitted(function), arrays, repeats=args.repeats) / args.batch
    split = {
        "setup_us_per_impact": 1e6 * parts["setup"],
        "loop_us_per_impact": 1e6 * (parts["setup + loop"] - parts["setup"]),
        "metrics_us_per_impact": 1e6 * (parts["all"] - parts["setup + loop"]),
        "total_us_per_impact": 1e6 * parts["all"],
        "impacts_per_s": 1.0 / parts["all"],
    }
    split["loop_ns_per_step_per_impact"] = 1e3 * split["loop_us_per_impact"] / steps
    print(split)
    chunk_rows = []
    default_chunk = matrix_module.MATRIX_CHUNK
    try:
        for chunk in (int(c) for c in args.chunks.split(",")):
            matrix_module.MATRIX_CHUNK = chunk
            loop_s = best_time_s(jitted(_setup_and_loop), arrays, repeats=args.repeats) / args.batch
            all_s = best_time_s(jitted(_sweep_metrics), arrays, repeats=args.repeats) / args.batch
            row = {
                "chunk": chunk,
                "setup_and_loop_us_per_step_per_chunk": 1e6 * loop_s * chunk / steps,
                "setup_and_loop_us_per_impact": 1e6 * loop_s,
                "impacts_per_s": 1.0 / all_s,
            }
            print(row, flush=True)
            chunk_rows.append(row)
    finally:
        matrix_module.MATRIX_CHUNK = default_chunk
    payload = {
        "batch": args.batch,
        "num_steps": steps,
        "step_loop": profile,
        "cost_analysis_per_impact": {k: v / args.batch for k, v in cost.items() if k in ("flops", "bytes accessed")},
        "split": split,
        "chunks": chunk_rows,
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
    }
    print(f"wrote {write('profile_impactor', payload)}")


if __name__ == "__main__":
    main()
