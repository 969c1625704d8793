#!/usr/bin/env bash
# The matrix, throughput and sweep benchmarks on a CUDA device in one go, under 8
# minutes, results in one JSON (benchmarks/out/gpu_check.json, or $1).
#
# Usage, from anywhere:   benchmarks/gpu_check.sh [OUT.json]
# Environment:
#   PYTHON                           interpreter with helmetopt and jax[cuda] (default: python)
#   HELMETOPT_GPU_CHECK_ALLOW_CPU=1  run without a GPU (to test this script; quick mode)
#
# Installs nothing. Each step runs under its own time limit (the three sum to 7 min 20 s),
# and a step that fails or runs out of time is recorded in the JSON with its exit
# status, so the other steps' results still come back. The matrix benchmark runs in
# --quick mode (fixed-step forward, every baseline at matched accuracy, 2 interleaved
# rounds; no value+grad): its full mode compiles ~6 programs, too many for the budget.
set -u -o pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
python="${PYTHON:-python}"
out_json="${1:-$here/out/gpu_check.json}"
cpu_ok="${HELMETOPT_GPU_CHECK_ALLOW_CPU:-0}"

cd "$root" || exit 1
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"

if ! backend="$("$python" -c 'import jax; print(jax.default_backend(), jax.devices())' 2>&1 | tail -n 1)"; then
    echo "gpu_check: error: '$python' cannot import jax: $backend" >&2
    exit 1
fi
if [[ "$backend" != gpu* && "$cpu_ok" != 1 ]]; then
    echo "gpu_check: error: JAX sees no GPU ($backend). Install jax[cuda] for this machine's CUDA," >&2
    echo "  or set HELMETOPT_GPU_CHECK_ALLOW_CPU=1 to test the script on the CPU." >&2
    exit 1
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
export HELMETOPT_BENCH_OUT="$work/json"
mkdir -p "$HELMETOPT_BENCH_OUT"

if [[ "$backend" == gpu* ]]; then
    limit_scale=1
    throughput_args=(--max-batch 10000)
    sweep_samples=10000
    sweep_chunk=1024
else
    # Testing the script on a CPU: every step in its smallest form, and time limits
    # for a slow shared CPU (the 8-minute budget is the GPU run's).
    limit_scale=3
    throughput_args=(--quick)
    sweep_samples=256
    sweep_chunk=128
fi

statuses="$work/statuses"
: >"$statuses"
step() {  # step NAME LIMIT_S COMMAND...: run, log, record exit status and wall time
    local name="$1" limit="$(($2 * limit_scale))"
    shift 2
    echo "gpu_check: $name (limit ${limit} s): $*" >&2
    local start end rc
    start="$(date +%s.%N)"
    timeout --kill-after=10 "$limit" "$@" >"$work/$name.out" 2>"$work/$name.log"
    rc=$?
    end="$(date +%s.%N)"
    tail -n 5 "$work/$name.out" "$work/$name.log" >&2
    echo "$name $rc $start $end" >>"$statuses"
}

step matrix 200 "$python" benchmarks/bench_matrix.py --quick
step throughput 150 "$python" benchmarks/bench_throughput.py "${throughput_args[@]}"
step sweep 90 "$python" -m helmetopt sweep --samples "$sweep_samples" --chunk "$sweep_chunk" \
    --out "$work/sweep" --json --quiet --no-cache

"$python" - "$work" "$out_json" "$sweep_samples" <<'EOF'
import json, sys
from pathlib import Path

work, out_json, sweep_samples = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
result = {"steps": {}}
for line in (work / "statuses").read_text().splitlines():
    name, rc, start, end = line.split()
    log = (work / f"{name}.out").read_text(errors="replace") + (work / f"{name}.log").read_text(errors="replace")
    result["steps"][name] = {
        "exit_status": int(rc),
        "timed_out": int(rc) in (124, 137),
        "wall_s": float(end) - float(start),
        "log_tail": log[-4000:],
    }
for path in sorted((work / "json").glob("*.json")):
    result[path.stem] = json.loads(path.read_text())
sweep = result["steps"].get("sweep")
if sweep and sweep["exit_status"] == 0:
    summary = json.loads((work / "sweep.out").read_text())
    sweep |= {
        "samples": sweep_samples,
        "impacts_per_s_with_compile": sweep_samples / sweep["wall_s"],
        "summary": summary,
    }
out_json.parent.mkdir(parents=True, exist_ok=True)
out_json.write_text(json.dumps(result, indent=2))
failed = [name for name, step in result["steps"].items() if step["exit_status"] != 0]
print(f"gpu_check: wrote {out_json}" + (f"; failed: {', '.join(failed)}" if failed else ""), file=sys.stderr)
sys.exit(1 if failed else 0)
EOF
