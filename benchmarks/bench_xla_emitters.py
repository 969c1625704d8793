"""XLA's CPU fusion emitters against its earlier LLVM emitters, on the optimiser's step.

Run: ``python benchmarks/bench_xla_emitters.py`` (writes benchmarks/out/bench_xla_emitters.json).
helmetopt asks XLA for its earlier emitters (``--xla_cpu_use_fusion_emitters=false``,
helmetopt/_xla_flags.py); this runs benchmarks/bench_compile.py in fresh interpreters
under each setting, alternating (A B A B) so that a drift of the shared host's speed
falls on both, and reports each run's trace-and-lower, XLA compile and warm-step
seconds, and the objective (the two must agree to round-off: same program, other code).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

from _common import OUT, machine, write

HERE = Path(__file__).resolve().parent
SETTINGS = {"mlir_fusion_emitters": "true", "llvm_emitters": "false"}
ROUNDS = 2


def run(label: str, value: str, round_index: int) -> dict:
    """One bench_compile.py run in a fresh interpreter with the emitter flag set."""
    name = f"bench_xla_emitters_{label}_{round_index}"
    env = {**os.environ, "XLA_FLAGS": f"--xla_cpu_use_fusion_emitters={value}"}
    subprocess.run([sys.executable, str(HERE / "bench_compile.py"), name], check=True, env=env, cwd=HERE)
    return json.loads((OUT / f"{name}.json").read_text())


def main() -> None:
    runs = {label: [] for label in SETTINGS}
    for round_index in range(ROUNDS):
        for label, value in SETTINGS.items():
            runs[label].append(run(label, value, round_index))
    keys = ("trace_and_lower_s", "xla_compile_s", "warm_step_s", "objective")
    payload = {
        "machine": machine(),
        "runs": {label: [{key: r[key] for key in keys} for r in rows] for label, rows in runs.items()},
        "best": {label: {key: min(r[key] for r in rows) for key in keys[:3]} for label, rows in runs.items()},
    }
    best = payload["best"]
    payload["xla_compile_ratio_llvm_over_mlir"] = (
        best["llvm_emitters"]["xla_compile_s"] / best["mlir_fusion_emitters"]["xla_compile_s"]
    )
    payload["warm_step_ratio_llvm_over_mlir"] = (
        best["llvm_emitters"]["warm_step_s"] / best["mlir_fusion_emitters"]["warm_step_s"]
    )
    print(json.dumps(payload["best"], indent=1))
    print(f"wrote {write('bench_xla_emitters', payload)}")


if __name__ == "__main__":
    main()
